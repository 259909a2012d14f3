"""AMASS pose sequences (SMPL-H, .npz) as motions of romo's default skeleton."""
from __future__ import annotations

import os

import numpy as np

from romo.bodies import Skeleton
from romo.io.axes import Y_UP_TO_Z_UP
from romo.synth.motion import Motion
from romo.synth.rotations import axis_angle_to_matrix

# The SMPL-H pelvis in the body model's rest coordinates, metres, for the mean
# shape. SMPL turns the body about this point, so the pelvis lands at
# trans + SMPLH_REST_PELVIS whatever the root rotation. Shape (betas) moves it
# by a few millimetres, ignored here.
SMPLH_REST_PELVIS = np.array([-0.0018, -0.2233, 0.0282])


def read_amass(path: str | os.PathLike, skeleton: Skeleton) -> Motion:
    """Reads an AMASS SMPL-H sequence onto a 52-joint SMPL-H-ordered skeleton (the default template's).

    `poses` (T, 156) are axis-angles of the 52 joints in SMPL-H order, in the body
    model's Y-up rest frame; `trans` (T, 3) metres in AMASS's Z-up world. The rest
    frame turns into romo's (facing -Y, Z up) by C = Y_UP_TO_Z_UP: local rotations
    become C R C^T and the root's global rotation R_root C^T.
    """
    with np.load(path, allow_pickle=True) as f:
        missing = {"poses", "trans"} - set(f.files)
        if missing:
            raise ValueError(f"{path}: not an AMASS sequence (missing {sorted(missing)})")
        poses, trans = np.asarray(f["poses"], np.float64), np.asarray(f["trans"], np.float64)
        rate = float(f["mocap_framerate"]) if "mocap_framerate" in f.files else 120.0
    if poses.ndim != 2 or poses.shape[1] != 156 or trans.shape != (len(poses), 3):
        raise ValueError(f"{path}: expected poses (T, 156) and trans (T, 3), got {poses.shape} and {trans.shape}")
    if skeleton.n_joints != 52:
        raise ValueError(f"read_amass needs a 52-joint SMPL-H skeleton, got {skeleton.n_joints} joints")
    C = Y_UP_TO_Z_UP
    R = axis_angle_to_matrix(poses.reshape(-1, 52, 3))
    local = C @ R @ C.T
    local[:, 0] = R[:, 0] @ C.T
    pelvis = trans + SMPLH_REST_PELVIS
    return Motion(local.astype(np.float32), (pelvis - skeleton.offsets[0]).astype(np.float32), rate)
