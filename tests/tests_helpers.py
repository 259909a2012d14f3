"""Small takes for tests (importable from the tests folder)."""
import numpy as np

from romo.bodies import default_template
from romo.synth.corrupt import CorruptionProfile
from romo.synth.motion import Motion
from romo.synth.takes import make_take

STILL_WITH_GHOSTS = CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0, jitter=0.0, duplicate_rate=1.0,
                                      reflection_rate=1.0, static_ghosts=1, slip_events=0.0, rotate="take")


def still_take(frames=40, profile=STILL_WITH_GHOSTS, seed=0):
    """The default template standing still in its rest pose (turned about the vertical), with ghosts."""
    t = default_template()
    motion = Motion(np.tile(np.eye(3, dtype=np.float32), (frames, 52, 1, 1)), np.zeros((frames, 3), np.float32), 120.0)
    return make_take(t, motion, profile, seed=seed, sample_actor=False)
