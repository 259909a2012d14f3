import numpy as np
import pytest

from romo.bodies import default_template
from romo.labeling.hands import MIRROR, HandRig, fill_missing_frames, fit_hand_frames, to_hand_frame
from romo.synth.rotations import axis_angle_to_matrix


@pytest.fixture(scope="module")
def rig():
    return HandRig.from_layout(default_template().layout)


def test_rig_reads_the_default_layout(rig):
    names = default_template().layout.names
    assert [names[i] for i in rig.wrist_index["right"]] == ["RIWR", "ROWR", "RIHAND", "ROHAND"]
    assert [names[i] for i in rig.wrist_index["left"]] == ["LIWR", "LOWR", "LIHAND", "LOHAND"]
    assert [names[i][1:] for i in rig.finger_index["left"]] == [names[i][1:] for i in rig.finger_index["right"]]


def test_the_default_template_is_mirror_symmetric_at_the_hands(rig):
    # Mirroring the left hand gives the right one: one hand net serves both.
    rest = default_template().layout.rest_positions
    for part in ("wrist_index", "finger_index"):
        left, right = rest[getattr(rig, part)["left"]], rest[getattr(rig, part)["right"]]
        np.testing.assert_allclose(left @ MIRROR.T, right, atol=1e-6)


def test_fit_recovers_a_rigid_motion_with_missing_markers(rig, rng):
    B = 50
    R = axis_angle_to_matrix(rng.normal(size=(B, 3))).astype(np.float32)
    t = rng.normal(size=(B, 3)).astype(np.float32)
    obs = np.einsum("bij,mj->bmi", R, rig.wrist) + t[:, None]
    obs[::3, 1] = np.nan  # one marker missing: still fitted
    obs[1, :2] = np.nan  # two missing: no fit
    R2, t2, ok = fit_hand_frames(obs, rig)
    assert not ok[1] and ok.sum() == B - 1
    np.testing.assert_allclose(R2[ok], R[ok], atol=1e-4)
    np.testing.assert_allclose(t2[ok], t[ok], atol=1e-4)
    np.testing.assert_array_equal(R2[1], np.eye(3))
    fingers = default_template().layout.rest_positions[rig.finger_index["right"]]
    cloud = np.einsum("bij,mj->bmi", R, fingers) + t[:, None]
    local = to_hand_frame(cloud, np.ones(cloud.shape[:2], bool), R2, t2, rig)
    np.testing.assert_allclose(local[ok], np.broadcast_to(fingers - rig.centre, local[ok].shape), atol=1e-4)
    with pytest.raises(ValueError, match=r"\(B, 4, 3\)"):
        fit_hand_frames(obs[:, :3], rig)


def test_frames_without_a_fit_borrow_the_nearest_rotation_and_centre_on_themselves(rig):
    R = np.stack([np.eye(3) * (i + 1) for i in range(5)]).astype(np.float32)  # tagged, not rotations
    t = np.zeros((5, 3), np.float32)
    ok = np.array([False, True, False, False, True])
    R2, t2, fitted = fill_missing_frames(R, t, ok)
    assert [R2[i, 0, 0] for i in range(5)] == [2, 2, 2, 5, 5]  # frame 2: tie, the earlier
    assert np.isnan(t2[~ok]).all() and (t2[ok] == 0).all() and (fitted == ok).all()
    _, t3, _ = fill_missing_frames(R, t, np.zeros(5, bool))
    assert np.isnan(t3).all()
    pts = np.array([[[1.0, 2, 3], [3, 2, 1], [9, 9, 9]]], np.float32)
    mask = np.array([[True, True, False]])
    local = to_hand_frame(pts, mask, np.eye(3, dtype=np.float32)[None], np.full((1, 3), np.nan, np.float32), rig)
    np.testing.assert_allclose(local[0, :2], [[-1, 0, 1], [1, 0, -1]])
    assert (local[0, 2] == 0).all()
