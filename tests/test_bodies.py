import numpy as np
import pytest

from romo.bodies import ActorVariation, BodyTemplate, MarkerLayout, Skeleton, default_template
from romo.bodies.default import BODY_MARKERS, FINGER_MARKERS

SMPLH_BODY = (
    "pelvis left_hip right_hip spine1 left_knee right_knee spine2 left_ankle right_ankle spine3 left_foot right_foot "
    "neck left_collar right_collar head left_shoulder right_shoulder left_elbow right_elbow left_wrist right_wrist"
).split()


@pytest.fixture(scope="module")
def template():
    return default_template()


def test_skeleton_round_trip_and_validation(rng):
    joints = rng.normal(size=(4, 3))
    sk = Skeleton.from_rest_joints(["a", "b", "c", "d"], [-1, 0, 1, 1], joints)
    np.testing.assert_allclose(sk.rest_joints(), joints, atol=1e-6)
    assert sk.children(1) == [2, 3] and sk.index("c") == 2
    np.testing.assert_allclose(sk.bone_lengths()[1:], np.linalg.norm(joints[1:] - joints[[0, 1, 1]], axis=1), rtol=1e-6)
    with pytest.raises(ValueError, match="unique"):
        Skeleton(("a", "a"), np.array([-1, 0]), np.ones((2, 3)))
    with pytest.raises(ValueError, match="before their children"):
        Skeleton(("a", "b", "c"), np.array([-1, 2, 0]), np.ones((3, 3)))
    with pytest.raises(ValueError, match="zero-length"):
        Skeleton(("a", "b"), np.array([-1, 0]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="no joint named"):
        sk.index("z")


def test_layout_validation():
    with pytest.raises(ValueError, match="sum to 1"):
        MarkerLayout(("m",), np.array([0]), np.zeros((1, 3)), np.array([[0.5, 0.2]]))
    with pytest.raises(ValueError, match="parts"):
        MarkerLayout(("m",), np.array([5]), np.zeros((1, 3)), np.array([[1.0, 0.0]]))


def test_default_template_topology(template):
    sk = template.skeleton
    assert sk.n_joints == 52 and list(sk.names[:22]) == SMPLH_BODY
    assert list(sk.parents[:22]) == [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
    assert sk.names[22:25] == ("left_index1", "left_index2", "left_index3") and sk.names[49:] == ("right_thumb1", "right_thumb2", "right_thumb3")
    assert sk.parents[22] == 20 and sk.parents[37] == 21 and sk.parents[23] == 22


def test_default_template_markers(template):
    lay = template.layout
    assert lay.names == BODY_MARKERS + FINGER_MARKERS and lay.n_markers == 73
    assert np.bincount(lay.parts).tolist() == [53, 10, 10]
    per_marker = (lay.weights > 0).sum(1)
    assert per_marker.min() >= 1 and per_marker.max() <= 3
    for name in ("LELB", "RIEL", "LIWR", "ROWR", "LKNE", "RKNI", "LANK", "MFWT", "RBWT"):
        assert per_marker[lay.index(name)] >= 2, name  # skin slides over these joints
    # Left and right mirror each other (x -> -x).
    for i, n in enumerate(lay.names):
        if n[0] == "L" and "R" + n[1:] in lay.names:
            j = lay.index("R" + n[1:])
            np.testing.assert_allclose(lay.rest_positions[i] * [-1, 1, 1], lay.rest_positions[j], atol=1e-6)
    # Stature and ground: the top of the head marker 1 cm over 1.75 m, feet markers near the floor.
    assert abs(lay.rest_positions[lay.index("ARIEL"), 2] - 1.76) < 1e-6
    assert lay.rest_positions[:, 2].min() >= 0 and lay.rest_positions[lay.index("LHEL"), 2] < 0.05


def test_markers_sit_off_the_bones(template):
    J = template.skeleton.rest_joints()
    P = template.skeleton.parents
    M = template.layout.rest_positions
    a, b = J[P[1:]], J[1:]
    for i, m in enumerate(M):
        t = np.clip(((m - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0, 1)
        d = np.linalg.norm(a + t[:, None] * (b - a) - m, axis=1).min()
        assert 0.009 < d < 0.2, template.layout.names[i]


def test_template_save_load(template, tmp_path):
    path = tmp_path / "t.npz"
    template.save(path)
    back = BodyTemplate.load(path)
    assert back.skeleton.names == template.skeleton.names and back.layout.names == template.layout.names
    np.testing.assert_array_equal(back.skeleton.offsets, template.skeleton.offsets)
    np.testing.assert_array_equal(back.layout.weights, template.layout.weights)
    assert back.variation == template.variation
    assert not list(tmp_path.glob("*.tmp*"))


def test_synthetic_mocap_npz(template, tmp_path):
    path = tmp_path / "smpl.npz"
    parents = template.skeleton.parents.copy()
    parents[0] = 4294967295  # as some releases store it
    np.savez(path, t_pose_joint_pos=template.skeleton.rest_joints(), parents=parents,
             t_pose_marker_pos=template.layout.rest_positions, weights=template.layout.weights * 2)
    t = BodyTemplate.load(path)
    np.testing.assert_allclose(t.skeleton.rest_joints(), template.skeleton.rest_joints(), atol=1e-5)
    np.testing.assert_allclose(t.layout.weights, template.layout.weights, atol=1e-6)
    np.savez(tmp_path / "bad.npz", parents=parents)
    with pytest.raises(ValueError, match="not a romo template"):
        BodyTemplate.load(tmp_path / "bad.npz")


def test_sample_actor(template):
    a = template.sample_actor(np.random.default_rng(5))
    b = template.sample_actor(np.random.default_rng(5))
    np.testing.assert_array_equal(a.skeleton.offsets, b.skeleton.offsets)
    sk = a.skeleton
    L = sk.bone_lengths()
    assert L[sk.index("left_knee")] == pytest.approx(L[sk.index("right_knee")])  # symmetric segments
    ratio = L[1:] / template.skeleton.bone_lengths()[1:]
    assert 0.7 < ratio.min() and ratio.max() < 1.3 and ratio.std() > 0
    moved = np.linalg.norm(a.layout.rest_positions - template.layout.rest_positions, axis=1)
    assert np.median(moved) > 0.005
    with pytest.raises(ValueError, match="height"):
        ActorVariation(height=-1)
