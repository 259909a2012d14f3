import dataclasses

import numpy as np

from romo.bodies import default_template
from romo.kernels import repack
from romo.labeling.hands import HandRig
from romo.train.batches import body_batch, hand_align_batch, hand_batch, sample_frames
from tests_helpers import still_take


def test_repack_keeps_order_and_pads():
    pts = np.arange(2 * 4 * 3, dtype=np.float32).reshape(2, 4, 3)
    keep = np.array([[False, True, False, True], [False, False, False, False]])
    lab = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    p, m, lab2 = repack(pts, keep, lab)
    assert p.shape == (2, 2, 3) and m.tolist() == [[True, True], [False, False]]
    np.testing.assert_array_equal(p[0], pts[0, [1, 3]])
    assert lab2.tolist() == [[1, 3], [-1, -1]] and (p[1] == 0).all()


def test_body_and_hand_batches_hold_what_each_net_labels(rng):
    t = default_template()
    take = still_take(frames=10)
    fb = sample_frames(take, t.layout.parts, 8, rng)
    pts, mask, labels = body_batch(fb, rng, noise_deg=0.0, leak=0.0)
    assert set(labels[mask].tolist()) <= set(range(53)) | {-1}
    assert (mask.sum(1) == ((fb.parts == 0) | (fb.parts == 3)).sum(1)).all()
    # Whole clouds (body_finger_share 1): every point, the fingers as nulls.
    pts, mask, labels = body_batch(fb, rng, noise_deg=0.0, leak=1.0)
    assert (mask.sum(1) == fb.mask.sum(1)).all()
    assert (labels[mask] == -1).sum() == ((fb.parts > 0) & fb.mask).sum()
    rig = HandRig.from_layout(t.layout)
    hp, hm, hl = hand_batch(fb, rig, rng, noise_deg=0.0, ghost_share=0.0, leak=0.0)
    assert len(hp) == 16 and set(hl[hm].tolist()) == set(range(10))
    # In the hand frame a still rest pose puts every finger at its rest place, both
    # hands alike (the left one mirrored).
    rest = t.layout.rest_positions[rig.finger_index["right"]] - rig.centre
    np.testing.assert_allclose(hp[hm], rest[hl[hm]], atol=1e-4)


def test_hand_batches_keep_the_share_of_near_ghosts_asked_for():
    t = default_template()
    take = still_take(frames=10)
    rng = np.random.default_rng(3)
    fb = sample_frames(take, t.layout.parts, 8, rng)
    rig = HandRig.from_layout(t.layout)
    # A duplicate ghost 1.5 cm from one right fingertip in each frame, another 1.5 cm
    # from a left one (within ghost_radius 4 cm of their hand, nearest to it).
    B, n, _ = fb.points.shape
    tips = [rig.finger_index[side][-1] for side in ("left", "right")]
    extra = np.stack([fb.points[np.arange(B), (fb.labels == m).argmax(1)] + [0.015, 0, 0] for m in tips], 1)
    fb = dataclasses.replace(fb, points=np.concatenate([fb.points, extra.astype(np.float32)], 1),
                             mask=np.concatenate([fb.mask, np.ones((B, 2), bool)], 1),
                             parts=np.concatenate([fb.parts, np.full((B, 2), 3)], 1),
                             labels=np.concatenate([fb.labels, np.full((B, 2), -1)], 1))
    kw = dict(noise_deg=0.0, leak=0.0, frame="own", centre_noise=0.0)
    for share, ghosts in ((0.0, 0), (1.0, 1)):
        hp, hm, hl = hand_batch(fb, rig, np.random.default_rng(0), ghost_share=share, **kw)
        assert (((hl == -1) & hm).sum(1) == ghosts).all()
        assert ((hl >= 0) & hm).sum() == 16 * 10


def test_self_centred_hand_batches_and_hand_aligner_batches(rng):
    from romo.labeling.hands import MIRROR, fit_hand_frames

    t = default_template()
    take = still_take(frames=10)
    fb = sample_frames(take, t.layout.parts, 8, rng)
    rig = HandRig.from_layout(t.layout)
    # frame="own": the rest fingers again, but about their own mean (every finger seen).
    hp, hm, hl = hand_batch(fb, rig, rng, noise_deg=0.0, ghost_share=0.0, leak=0.0, frame="own", centre_noise=0.0)
    rest = t.layout.rest_positions[rig.finger_index["right"]]
    np.testing.assert_allclose(hp[hm], (rest - rest.mean(0))[hl[hm]], atol=1e-4)
    # With the hand's wrist and hand-back markers kept (as nulls): the same fingers at the
    # same places (those markers do not move the centre), 4 more points per hand.
    seed = rng.integers(1 << 30)
    kw = dict(noise_deg=0.0, ghost_share=0.0, leak=0.0, frame="own", centre_noise=0.0)
    hp0, hm0, hl0 = hand_batch(fb, rig, np.random.default_rng(seed), **kw)
    hp1, hm1, hl1 = hand_batch(fb, rig, np.random.default_rng(seed), wrist_share=1.0, **kw)
    assert (hm1.sum(1) == hm0.sum(1) + 4).all() and ((hl1 == -1) & hm1).sum(1).tolist() == [4] * 16
    fingers1 = hp1[hm1 & (hl1 >= 0)]
    np.testing.assert_allclose(fingers1, hp0[hm0], atol=1e-6)
    # As labels (wrist_labels): the same points, the 4 markers now labels 10..13 in
    # HandRig.wrist_index order, each at its rest place about the fingers' centre.
    hp2, hm2, hl2 = hand_batch(fb, rig, np.random.default_rng(seed), wrist_share=1.0, wrist_labels=True, **kw)
    np.testing.assert_array_equal(hm2, hm1)
    np.testing.assert_array_equal(np.where(hl2 >= 10, -1, hl2), hl1)
    assert [sorted(row[m].tolist()) for row, m in zip(hl2, hm2)] == [list(range(14))] * 16
    rest_all = t.layout.rest_positions
    for j, marker in enumerate(rig.wrist_index["right"]):
        np.testing.assert_allclose(hp2[8:][hl2[8:] == 10 + j], np.broadcast_to(rest_all[marker] - rest.mean(0), (8, 3)), atol=1e-4)
    # The hand aligner's samples: the points near each hand, centred on its fingers,
    # and the rotation that takes them to the rest hand frame.
    ap, am, R = hand_align_batch(fb, rig, rng, radius=0.17, centre_noise=0.0, other_keep=1.0)
    assert ap.shape[0] == R.shape[0] == 16 and am.sum(1).min() >= 14  # 10 fingers + 4 wrist markers
    # Without the other markers: exactly the hand's fingers and wrist markers (no ghost
    # near a still hand here).
    bare = hand_align_batch(fb, rig, rng, radius=0.17, centre_noise=0.0, other_keep=0.0)[1]
    assert (bare.sum(1) == 14).all() and (am.sum(1) >= bare.sum(1)).all()
    for i in (0, 8):  # a left (mirrored) and a right sample
        side = "left" if i < 8 else "right"
        pts = fb.points[i % 8] @ MIRROR.T if side == "left" else fb.points[i % 8]
        lab = fb.labels[i % 8]
        wrist = np.stack([pts[lab == m][0] for m in rig.wrist_index[side]])[None]
        np.testing.assert_allclose(R[i], fit_hand_frames(wrist, rig)[0][0], atol=1e-5)
        assert np.linalg.norm(ap[i][am[i]], axis=1).max() < 0.17
        # In the rest frame (R^T x per row) about the fingers' centroid, the sample's
        # fingers are the rest fingers about theirs.
        order = [np.nonzero(lab == m)[0][0] for m in rig.finger_index[side]]
        fingers = pts[order]
        centre = fingers.mean(0)
        in_sample = [np.nonzero(np.linalg.norm(ap[i] - (f - centre), axis=1) < 1e-5)[0].size == 1 for f in fingers]
        assert all(in_sample)
        np.testing.assert_allclose((fingers - centre) @ R[i], rest - rest.mean(0), atol=1e-4)


def test_hand_markers_are_placed_more_precisely_than_body_markers(rng):
    import dataclasses

    from romo.bodies.template import ActorVariation

    var = ActorVariation(height=0.0, segment=0.0, placement=0.015, hand_placement=0.005)
    t = dataclasses.replace(default_template(), variation=var)
    spread = np.std(np.stack([t.sample_actor(rng).layout.rest_positions for _ in range(400)]), axis=0)
    per_marker = np.sqrt((spread ** 2).sum(1) / 2)  # two tangential directions
    rig = HandRig.from_layout(t.layout)
    on_hand = np.r_[rig.finger_index["left"], rig.finger_index["right"], rig.wrist_index["left"][2:], rig.wrist_index["right"][2:]]
    body = np.nonzero(t.layout.parts == 0)[0]
    body = body[~np.isin(body, np.r_[rig.wrist_index["left"], rig.wrist_index["right"]])]
    np.testing.assert_allclose(per_marker[on_hand].mean(), 0.005, rtol=0.15)
    np.testing.assert_allclose(per_marker[body].mean(), 0.015, rtol=0.15)


def test_centre_frames_ignores_padding():
    from romo.kernels import centre_frames

    pts = np.array([[[1.0, 0, 0], [3.0, 2, 0], [99, 99, 99]], [[5.0, 5, 5], [0, 0, 0], [0, 0, 0]]], np.float32)
    mask = np.array([[True, True, False], [False, False, False]])
    out, centre = centre_frames(pts, mask)
    np.testing.assert_allclose(centre, [[2, 1, 0], [0, 0, 0]])
    np.testing.assert_allclose(out[0, :2], [[-1, -1, 0], [1, 1, 0]])
    assert out.dtype == np.float32 and (out[0, 2] == 0).all() and (out[1] == 0).all()
