"""Synthetic mocap: real motion on a template, markers by skinning, corruption
that follows real capture statistics.

    motion.py     retarget BVH rigs / AMASS onto the template, resample, mirror, fingers
    occlusion.py  occlusion gaps from real statistics
    corrupt.py    corruption profiles (occlusion, ghosts, jitter, slips, swaps, placement)
    takes.py      make_take: template + motion + profile -> SynthTake with ground truth
"""
from romo.synth.corrupt import PROFILES, CorruptionProfile
from romo.synth.motion import Motion
from romo.synth.occlusion import OcclusionStats
from romo.synth.takes import SynthTake, make_take

__all__ = ["PROFILES", "CorruptionProfile", "Motion", "OcclusionStats", "SynthTake", "make_take"]
