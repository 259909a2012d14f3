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


def unlabeled_c3d(path, frames=20, seed=0):
    """An unlabeled C3D file ('*0', '*1', ... trajectories) of a synthetic take's raw cloud; its cloud."""
    from romo.demo import procedural_motion
    from romo.io.c3d import write_c3d

    take = make_take(default_template(), procedural_motion(frames, seed=seed),
                     CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0), seed=seed)
    counts = np.diff(take.offsets)
    cloud = np.full((take.n_frames, counts.max(), 3), np.nan, np.float32)
    for t in range(take.n_frames):
        cloud[t, :counts[t]] = take.points[take.offsets[t]:take.offsets[t + 1]]
    write_c3d(path, [f"*{m}" for m in range(cloud.shape[1])], cloud, take.rate)
    return cloud


def assert_same_points_per_frame(got, want, atol=1e-5):
    """Two raw clouds (points (P, 3), offsets (T + 1,)) hold the same points in every frame, in any order."""
    np.testing.assert_array_equal(got[1], want[1])
    for t in range(len(want[1]) - 1):
        a, b = want[1][t], want[1][t + 1]
        rows = [p[a:b][np.lexsort(np.round(p[a:b] / atol).T[::-1])] for p in (got[0], want[0])]
        np.testing.assert_allclose(rows[0], rows[1], atol=atol)
