import numpy as np
import pytest

from romo import kernels
from romo.bodies import default_template
from romo.io.bvh import read_bvh
from romo.synth.corrupt import PROFILES, CorruptionProfile
from romo.synth.motion import (
    BANDAI_TO_SMPLH, Motion, combine, finger_joint_indices, manipnet_map, mirror, procedural_fingers, resample, retarget,
)
from romo.synth.occlusion import OcclusionStats, gap_lengths, occlusion_mask
from romo.synth.rotations import matrix_to_quat, quat_to_matrix
from romo.synth.takes import SynthTake, make_take


@pytest.fixture(scope="module")
def template():
    return default_template()


@pytest.fixture(scope="module")
def stats(shared_data_module):
    occ = shared_data_module / "occlusion"
    return OcclusionStats.from_npz(occ / "front_waist.npz"), OcclusionStats.from_npz(occ / "ten_finger.npz")


@pytest.fixture(scope="module")
def walk(shared_data_module, template):
    bvh = read_bvh(shared_data_module / "motion" / "bandai1" / "dataset-1_walk_normal_001.bvh")
    return bvh, retarget(bvh, template.skeleton, BANDAI_TO_SMPLH)


def angles_deg(a, b):
    cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def bone_direction_errors(bvh, motion, skeleton, joint_map):
    """Max angle (degrees) between template and source bones whose two ends are mapped, over the take."""
    _, X = skeleton.forward(motion.local_rot, motion.root_trans)
    _, Xs = bvh.global_transforms()
    out = {}
    for k in range(1, skeleton.n_joints):
        child, parent = skeleton.names[k], skeleton.names[skeleton.parents[k]]
        if child in joint_map and parent in joint_map:
            a = X[:, k] - X[:, skeleton.parents[k]]
            b = Xs[:, bvh.index(joint_map[child])] - Xs[:, bvh.index(joint_map[parent])]
            out[(parent, child)] = angles_deg(a, b).max()
    return out


@pytest.mark.shared_data
def test_bandai_retarget_follows_the_source_bones(walk, template):
    bvh, motion = walk
    errors = bone_direction_errors(bvh, motion, template.skeleton, BANDAI_TO_SMPLH)
    single = {k: v for k, v in errors.items() if len(template.skeleton.children(template.skeleton.index(k[0]))) == 1}
    assert len(single) >= 12 and max(single.values()) < 0.1  # one child: the swing matches exactly (float32)
    assert max(errors.values()) < 8.0  # several children: a Kabsch fit of two rigs' rest shapes
    # Plausible: the feet go below the pelvis, the head above it.
    _, X = template.skeleton.forward(motion.local_rot, motion.root_trans)
    assert (X[:, template.skeleton.index("head"), 2] > X[:, 0, 2]).all()
    assert (X[:, template.skeleton.index("left_ankle"), 2] < X[:, 0, 2] - 0.5).all()


@pytest.mark.shared_data
@pytest.mark.parametrize("side", ["left", "right"])
def test_manipnet_retarget_follows_the_source_fingers(shared_data_module, template, side):
    bvh = read_bvh(shared_data_module / "motion" / "manipnet_hands" / f"mug1_{side}Hand.bvh", unit="m")
    motion = retarget(bvh, template.skeleton, manipnet_map(side))
    errors = bone_direction_errors(bvh, motion, template.skeleton, manipnet_map(side))
    fingers = {k: v for k, v in errors.items() if "wrist" not in k[0]}
    assert len(fingers) == 10 and max(fingers.values()) < 0.1
    # No spurious twist: finger joints turn by a physiological amount on average.
    idx = finger_joint_indices(template.skeleton, side)
    R = motion.local_rot[:, idx]
    angle = np.degrees(np.arccos(np.clip((np.trace(R, axis1=2, axis2=3) - 1) / 2, -1, 1)))
    assert angle.mean() < 60


def test_resample_and_slerp(rng):
    R = np.stack([np.eye(3)] * 2)[None].repeat(5, 0).astype(np.float32)
    angles = np.linspace(0, 1.0, 5)
    R[:, 1] = np.stack([[[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]] for a in angles])
    m = Motion(R, np.c_[angles, angles, angles].astype(np.float32), 30.0)
    up = resample(m, 60.0)
    assert up.n_frames == 9 and up.rate == 60.0
    got = np.arctan2(up.local_rot[:, 1, 1, 0], up.local_rot[:, 1, 0, 0])
    np.testing.assert_allclose(got, np.linspace(0, 1.0, 9), atol=1e-6)
    np.testing.assert_allclose(up.root_trans[:, 0], np.linspace(0, 1.0, 9), atol=1e-6)
    fast = resample(m, 30.0, speed=2.0)
    assert fast.n_frames == 3
    q = matrix_to_quat(R[:, 1])
    np.testing.assert_allclose(quat_to_matrix(q), R[:, 1], atol=1e-6)


@pytest.mark.shared_data
def test_mirror_is_an_involution_and_swaps_sides(walk, template):
    _, motion = walk
    twice = mirror(mirror(motion, template.skeleton), template.skeleton)
    np.testing.assert_allclose(twice.local_rot, motion.local_rot, atol=1e-6)
    _, X = template.skeleton.forward(motion.local_rot, motion.root_trans)
    _, Xm = template.skeleton.forward(*(lambda m: (m.local_rot, m.root_trans))(mirror(motion, template.skeleton)))
    li, ri = template.skeleton.index("left_wrist"), template.skeleton.index("right_wrist")
    np.testing.assert_allclose(Xm[:, li] * [-1, 1, 1], X[:, ri], atol=1e-4)


def test_procedural_fingers_and_combine(template, rng):
    sk = template.skeleton
    f = procedural_fingers(sk, 240, 120.0, rng)
    assert f.shape == (240, 30, 3, 3)
    np.testing.assert_allclose(f @ np.swapaxes(f, -1, -2), np.broadcast_to(np.eye(3), f.shape), atol=1e-5)
    angle = np.degrees(np.arccos(np.clip((np.trace(f, axis1=2, axis2=3) - 1) / 2, -1, 1)))
    assert angle.max() <= 101 and angle.std() > 5  # within the flexion limits, and moving
    assert np.abs(np.diff(angle, axis=0)).max() < 10  # smooth at 120 Hz
    body = Motion(np.tile(np.eye(3, dtype=np.float32), (100, sk.n_joints, 1, 1)), np.zeros((100, 3), np.float32), 120.0)
    hands = Motion(body.local_rot.copy(), body.root_trans, 120.0)
    hands.local_rot[:, 22:] = f[:100]
    both = combine(body, sk, left=hands, right=hands, rng=rng)
    assert not np.allclose(both.local_rot[:, 22:37], np.eye(3)) and np.allclose(both.local_rot[:, :22], np.eye(3))


def test_mix_fingers_plays_each_finger_from_its_own_start(template):
    from romo.synth.motion import finger_groups, mix_fingers

    sk = template.skeleton
    groups = finger_groups(sk, "right")
    assert len(groups) == 5 and all(len(g) == 3 for g in groups)
    assert sorted(np.concatenate(groups).tolist()) == sorted(finger_joint_indices(sk, "right").tolist())
    assert {sk.names[g[0]][:-1] for g in groups} == {f"right_{f}" for f in ("index", "middle", "ring", "pinky", "thumb")}
    # a hand take whose frame t turns every right finger joint by t degrees about x
    T = 200
    ang = np.radians(np.arange(T, dtype=np.float64))
    turn = np.zeros((T, 3, 3))
    turn[:, 0, 0] = 1
    turn[:, 1, 1], turn[:, 1, 2], turn[:, 2, 1], turn[:, 2, 2] = np.cos(ang), -np.sin(ang), np.sin(ang), np.cos(ang)
    rot = np.tile(np.eye(3, dtype=np.float32), (T, sk.n_joints, 1, 1))
    rot[:, finger_joint_indices(sk, "right")] = turn[:, None].astype(np.float32)
    hand = Motion(rot, np.zeros((T, 3), np.float32), 120.0)
    body = Motion(np.tile(np.eye(3, dtype=np.float32), (50, sk.n_joints, 1, 1)), np.zeros((50, 3), np.float32), 120.0)
    out = mix_fingers(body, hand, sk, "right", np.random.default_rng(3))
    starts = []
    for g in groups:
        frame = np.round(np.degrees(np.arctan2(out.local_rot[:, g, 2, 1], out.local_rot[:, g, 1, 1]))).astype(int) % 360
        assert (frame == frame[:, :1]).all()  # a finger's three joints share one frame
        step = np.diff(frame[:, 0]) % T
        assert ((step == 1) | (frame[1:, 0] == 0)).all()  # each plays on frame by frame (looping at T)
        starts.append(frame[0, 0])
    assert len(set(starts)) > 1  # the fingers start apart
    others = np.setdiff1d(np.arange(sk.n_joints), finger_joint_indices(sk, "right"))
    assert np.array_equal(out.local_rot[:, others], body.local_rot[:, others])


def test_flex_fingers_turns_each_finger_joint_about_its_flexion_axis(template):
    from romo.synth.motion import finger_groups, flex_axis, flex_fingers, procedural_fingers

    sk = template.skeleton
    T = 40
    base = procedural_fingers(sk, T, 120.0, np.random.default_rng(5))
    rot = np.tile(np.eye(3, dtype=np.float32), (T, sk.n_joints, 1, 1))
    rot[:, finger_joint_indices(sk, "left")] = base[:, :15]
    rot[:, finger_joint_indices(sk, "right")] = base[:, 15:]
    motion = Motion(rot, np.zeros((T, 3), np.float32), 120.0)
    out = flex_fingers(motion, sk, "left", np.random.default_rng(2), 20.0)
    # the other hand and the body keep their rotations; the motion itself is untouched
    others = np.setdiff1d(np.arange(sk.n_joints), finger_joint_indices(sk, "left"))
    assert np.array_equal(out.local_rot[:, others], rot[:, others])
    assert np.array_equal(motion.local_rot, rot) and np.array_equal(out.root_trans, motion.root_trans)
    grips = []
    for joints in finger_groups(sk, "left"):
        axis = flex_axis(sk.names[joints[0]][len("left_"):-1], "left")
        offset = np.swapaxes(rot[:, joints], -1, -2).astype(np.float64) @ out.local_rot[:, joints]
        # one constant rotation per joint, about the axis, within grip + half of it
        np.testing.assert_allclose(offset, np.broadcast_to(offset[:1], offset.shape), atol=1e-5)
        R = offset[0]
        np.testing.assert_allclose(R @ axis, np.broadcast_to(axis, (len(joints), 3)), atol=1e-5)
        _, cos_sin = kernels.twist_swing(R, np.broadcast_to(axis, (len(joints), 3)).copy())
        deg = np.degrees(np.arctan2(cos_sin[:, 1], cos_sin[:, 0]))
        assert (np.abs(deg) <= 30 + 1e-3).all()
        grips.append(deg)
    grips = np.array(grips)
    assert grips.std() > 0.5  # joints of their own around one grip
    assert np.array_equal(flex_fingers(motion, sk, "left", np.random.default_rng(2), 0.0).local_rot, rot)
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="max_deg"):
            flex_fingers(motion, sk, "left", np.random.default_rng(2), bad)


def test_positive_flexion_closes_the_hand(template):
    from romo.synth.motion import finger_groups, flex_fingers

    class Largest:  # every draw at its upper bound: the whole grip and each joint's own, closing
        def uniform(self, lo, hi, size=None):
            return hi if size is None else np.full(size, hi, dtype=np.float64)

    sk = template.skeleton
    rest = Motion(np.tile(np.eye(3, dtype=np.float32), (1, sk.n_joints, 1, 1)), np.zeros((1, 3), np.float32), 120.0)
    for side in ("left", "right"):
        closed = flex_fingers(rest, sk, side, Largest(), 20.0)
        G, X = sk.forward(rest.local_rot, rest.root_trans)
        _, Xc = sk.forward(closed.local_rot, closed.root_trans)
        wrist = sk.index(f"{side}_wrist")
        palm_normal = G[0, wrist] @ np.array([0.0, 0.0, -1.0])  # the flat T-pose hands face down
        for joints in finger_groups(sk, side):
            assert (Xc[0, joints[-1]] - X[0, joints[-1]]) @ palm_normal > 0.005  # metres towards the palm


def test_occlusion_follows_the_real_statistics(stats, rng, tmp_path):
    body, hands = stats
    for st, target in ((body, 0.005), (hands, 0.06), (body, 0.15)):
        mask = occlusion_mask(st, 1_000_000, target, rng)
        assert abs(mask.mean() - target) < 0.1 * target  # within 10 % (relative) of the target
    # Gap lengths: close to the real histogram (total variation over 1..30 frames, pooled).
    mask = occlusion_mask(hands, 200_000, None, rng)
    sim = np.bincount(gap_lengths(mask), minlength=1000)[1:31].astype(float)
    real = hands.gap_hist.sum(0)[1:31]
    tv = 0.5 * np.abs(sim / sim.sum() - real / real.sum()).sum()
    assert tv < 0.1
    np.savez(tmp_path / "x.npz", gap_arr=np.zeros((2, 5)))
    with pytest.raises(ValueError, match="occlusion statistics"):
        OcclusionStats.from_npz(tmp_path / "x.npz")
    (tmp_path / "y.npz").write_text("not a zip")
    with pytest.raises(ValueError):
        OcclusionStats.from_npz(tmp_path / "y.npz")


@pytest.mark.shared_data
def test_synthetic_take(walk, template, stats, tmp_path):
    _, motion = walk
    motion = resample(motion, 120.0)
    take = make_take(template, motion, "production", seed=3, body_stats=stats[0], hand_stats=stats[1])
    T, N = take.n_frames, 73
    assert take.markers.shape == (T, N, 3) and take.joints.shape == (T, 52, 3) and take.offsets[-1] == len(take.points)
    # Each visible marker appears exactly once per frame, with its true label.
    for t in (0, T // 2, T - 1):
        pts = take.points[take.offsets[t]:take.offsets[t + 1]]
        lab = take.labels[take.offsets[t]:take.offsets[t + 1]]
        real = lab >= 0
        assert sorted(lab[real]) == list(np.nonzero(take.visible[t])[0])
        np.testing.assert_allclose(pts[real], take.labeled[t, lab[real]], atol=1e-6)
        assert np.isnan(take.labeled[t, ~take.visible[t]]).all()
    assert np.abs(take.labeled - take.markers)[take.visible].max() <= PROFILES["production"].jitter + 1e-6
    ghosts = take.ghosts_per_frame()
    expected = PROFILES["production"].duplicate_rate + PROFILES["production"].reflection_rate + PROFILES["production"].static_ghosts
    assert abs(ghosts.mean() - expected) < 1.5 and ghosts.std() > 0  # counts vary per frame
    assert np.percentile(take.markers[..., 2].min(1), 2) == pytest.approx(0.01, abs=1e-4)  # on the floor
    # Same seed, same bytes; another seed, another take.
    again = make_take(template, motion, "production", seed=3, body_stats=stats[0], hand_stats=stats[1])
    assert all(np.array_equal(getattr(take, k), getattr(again, k), equal_nan=True) for k in ("points", "labels", "markers", "labeled"))
    other = make_take(template, motion, "production", seed=4, body_stats=stats[0], hand_stats=stats[1])
    assert not np.array_equal(take.points, other.points)
    path = tmp_path / "take.npz"
    take.save(path)
    again.save(tmp_path / "again.npz")
    assert path.read_bytes() == (tmp_path / "again.npz").read_bytes()  # same seed, same bytes
    back = SynthTake.load(path)
    assert np.array_equal(back.points, take.points) and back.marker_names == take.marker_names and back.rate == take.rate


def test_clean_profile_and_bad_profiles(template):
    motion = Motion(np.tile(np.eye(3, dtype=np.float32), (10, 52, 1, 1)), np.zeros((10, 3), np.float32), 120.0)
    take = make_take(template, motion, "clean", seed=0, sample_actor=False)
    assert take.visible.all() and (take.labels >= 0).all() and len(take.points) == 10 * 73
    with pytest.raises(ValueError, match="body_stats"):
        make_take(template, motion, "production")
    with pytest.raises(ValueError, match="profile"):
        make_take(template, motion, "nope")
    with pytest.raises(ValueError, match="jitter"):
        CorruptionProfile(jitter=-1)


def still_motion(T):
    return Motion(np.tile(np.eye(3, dtype=np.float32), (T, 52, 1, 1)), np.zeros((T, 3), np.float32), 120.0)


def test_ghost_counts_as_configured(template):
    prof = CorruptionProfile(body_occlusion=0, hand_occlusion=0, jitter=0, duplicate_rate=1.5, reflection_rate=0.7,
                             static_ghosts=3, slip_events=0, rotate="none", volume=0)
    take = make_take(template, still_motion(20000), prof, seed=1, sample_actor=False)
    g = take.ghosts_per_frame()
    assert abs(g.mean() - (1.5 + 0.7 + 3)) < 0.05 * (1.5 + 0.7 + 3) and g.std() > 0.5
    # Near-duplicates sit 1-3 cm from a marker; every ghost is off every marker by at least 1 cm minus rounding.
    t = 100
    pts = take.points[take.offsets[t]:take.offsets[t + 1]]
    ghosts = pts[take.labels[take.offsets[t]:take.offsets[t + 1]] < 0]
    d = np.linalg.norm(ghosts[:, None] - take.markers[t][None], axis=-1).min(1)
    assert (d > 0.0099).all() or len(ghosts) == 3


@pytest.mark.shared_data
def test_near_duplicates_ride_only_on_visible_markers(template, stats):
    prof = CorruptionProfile(body_occlusion=0.3, hand_occlusion=0.3, jitter=0, duplicate_rate=3.0, reflection_rate=0,
                             static_ghosts=0, slip_events=0, rotate="none", volume=0)
    T = 10000
    take = make_take(template, still_motion(T), prof, seed=3, body_stats=stats[0], hand_stats=stats[1], sample_actor=False)
    assert 0.2 < 1 - take.visible.mean() < 0.4
    # Anchors are drawn uniformly, so the frames where they are hidden carry no duplicate: about
    # 30 % fewer than the rate (within 10 %: seeds 0-5 gave 0.95-1.05 of it; ghosts on hidden
    # markers too would give 1.4).
    g = take.ghosts_per_frame()
    expected = prof.duplicate_rate * take.visible.mean()
    assert abs(g.mean() - expected) < 0.1 * expected
    frame = np.repeat(np.arange(T), np.diff(take.offsets))
    ghost = take.labels < 0
    seen = np.where(take.visible[..., None], take.markers, np.nan)[frame[ghost]]  # (G, N, 3), no jitter
    d = np.linalg.norm(take.points[ghost][:, None] - seen, axis=-1)  # NaN for hidden markers
    on_a_visible_marker = ((d >= 0.01 - 1e-5) & (d <= 0.03 + 1e-5)).any(1)
    assert ghost.sum() > 5000 and on_a_visible_marker.all()


def test_jitter_swaps_and_per_frame_rotation(template):
    prof = CorruptionProfile(body_occlusion=0, hand_occlusion=0, duplicate_rate=0, reflection_rate=0, static_ghosts=0,
                             slip_events=0, swap_events=20.0, rotate="frame", volume=1.0).with_jitter("1cm")
    take = make_take(template, still_motion(2000), prof, seed=2, sample_actor=False)
    err = np.abs(take.labeled - take.markers)
    swapped = (err > 0.01 + 1e-6).any(-1)  # more than the jitter allows: another marker's trajectory
    assert swapped.any() and swapped.mean() < 0.2
    assert err[~swapped].max() > 0.009  # uniform +-1 cm jitter everywhere else
    # Per-frame yaw: the pelvis heading changes from frame to frame.
    heading = np.arctan2(take.local_rot[:, 0, 1, 0], take.local_rot[:, 0, 0, 0])
    assert np.std(np.diff(heading)) > 0.5
    with pytest.raises(ValueError, match="jitter level"):
        prof.with_jitter("3cm")


@pytest.mark.shared_data
def test_random_full_body_motion(walk, template, shared_data_module):
    from romo.synth.motion import random_full_body_motion

    _, body = walk
    hand = retarget(read_bvh(shared_data_module / "motion/manipnet_hands/cup1_leftHand.bvh", unit="m"), template.skeleton, manipnet_map("left"))
    rng = np.random.default_rng(0)
    m = random_full_body_motion(template.skeleton, [body], {"left": [hand]}, rng)
    assert m.rate == 120.0 and 0.75 * body.n_frames * 4 < m.n_frames < 1.3 * body.n_frames * 4
    left, right = finger_joint_indices(template.skeleton, "left"), finger_joint_indices(template.skeleton, "right")
    assert not np.allclose(m.local_rot[:, left], np.eye(3), atol=1e-3) and not np.allclose(m.local_rot[:, right], np.eye(3), atol=1e-3)


def test_ghosts_per_frame_with_empty_frames(template):
    take = make_take(template, still_motion(5), "clean", seed=0, sample_actor=False)
    import dataclasses

    empty = dataclasses.replace(take, points=take.points[:0], labels=take.labels[:0], offsets=np.zeros(6, np.int64))
    assert empty.ghosts_per_frame().tolist() == [0, 0, 0, 0, 0]
    off = np.array([0, 2, 2, 3, 3, 3])
    odd = dataclasses.replace(take, points=take.points[:3], labels=np.array([-1, 4, -1], np.int32), offsets=off)
    assert odd.ghosts_per_frame().tolist() == [1, 0, 1, 0, 0]
