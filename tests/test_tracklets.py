from dataclasses import replace

import numpy as np
import pytest
from reference import (cluster_tracklets_ref, moving_markers, split_ambiguous_links_ref, sticky_parts_ref,
                       tracklet_edges_ref, tracklet_labels_ref)

from romo.kernels import (build_tracklets, label_candidates, labels_from_candidates, tracklet_edges, tracklet_labels,
                          tracklet_score_sums)
from romo.labeling.tracklets import (GROUP_SHIFT, MATCH_ITERATIONS, MATCH_MIN_PAIRS, PartMotion, PartTrackletStreams,
                                     ScorePool, StickyParts, TrackletConfig, TrackletStream, _matched_steps,
                                     majority_parts, split_ambiguous_links)

PARAMS = dict(window=4, th_pos=0.08, th_fet=0.6, lam=0.2)


def noisy_features(truth, rng, d=16, noise=0.3):
    """Features that identify the true marker (ghosts get random ones)."""
    proto = rng.normal(size=(truth.max() + 2, d))
    return (proto[truth] + noise * rng.normal(size=(len(truth), d))).astype(np.float32)


def edge_set(later, earlier):
    return set(zip(later.tolist(), earlier.tolist()))


@pytest.mark.parametrize("with_features", [False, True])
def test_edges_match_reference(rng, with_features):
    pts, off, truth = moving_markers(40, 12, rng, n_ghosts=3, drop=0.1, speed=0.02)
    pts[rng.random(len(pts)) < 0.02] = np.nan  # NaN rows take no part
    feats = noisy_features(truth, rng) if with_features else None
    later, earlier, w = tracklet_edges(pts, off, feats, **PARAMS)
    assert later.dtype == np.int64 and w.dtype == np.float32
    r_later, r_earlier, r_w, r_pos, r_fet = tracklet_edges_ref(pts, off, feats, **PARAMS)
    # Pairs within float32 rounding of a threshold may fall on either side.
    near = (np.abs(r_pos - PARAMS["th_pos"]) < 1e-5) | (with_features & (np.abs(r_fet - PARAMS["th_fet"]) < 1e-5))
    ours, ref = edge_set(later, earlier), edge_set(r_later, r_earlier)
    assert edge_set(r_later[~near], r_earlier[~near]) <= ours <= ref | edge_set(r_later[near], r_earlier[near])
    assert len(ref) > 100
    np.testing.assert_array_equal(np.lexsort((earlier, later)), np.arange(len(later)))  # sorted by (later, earlier)
    lookup = dict(zip(zip(r_later.tolist(), r_earlier.tolist()), r_w))
    np.testing.assert_allclose(w, [lookup[e] for e in zip(later.tolist(), earlier.tolist())], rtol=1e-5, atol=1e-6)
    frame = np.repeat(np.arange(len(off) - 1), np.diff(off))
    gaps = frame[later] - frame[earlier]
    assert gaps.min() >= 1 and gaps.max() <= PARAMS["window"]


def test_thresholds_growing_with_the_gap_match_reference(rng):
    pts, off, truth = moving_markers(40, 12, rng, n_ghosts=3, drop=0.2, speed=0.02)
    th = np.where(truth % 2 == 0, 0.03, 0.08).astype(np.float32)
    frame = np.repeat(np.arange(len(off) - 1), np.diff(off))
    for point_th in (None, th):
        kw = dict(window=4, th_pos=0.05, th_fet=0.6, lam=0.2, point_th_pos=point_th, gap_growth=0.4)
        later, earlier, w = tracklet_edges(pts, off, None, **kw)
        r_later, r_earlier, r_w, r_pos, _ = tracklet_edges_ref(pts, off, None, **kw)
        base = 0.05 if point_th is None else np.minimum(th[r_later], th[r_earlier])
        limit = base * (1 + 0.4 * (frame[r_later] - frame[r_earlier] - 1))
        near = np.abs(r_pos - limit) < 1e-5
        ours = edge_set(later, earlier)
        assert edge_set(r_later[~near], r_earlier[~near]) <= ours <= edge_set(r_later, r_earlier)
        flat = edge_set(*tracklet_edges(pts, off, None, **{**kw, "gap_growth": 0.0})[:2])
        assert flat < ours  # more edges over longer gaps, the same over one frame
        one = frame[later] - frame[earlier] == 1
        assert edge_set(later[one], earlier[one]) == {e for e in flat if frame[e[0]] - frame[e[1]] == 1}
        ids = build_tracklets(pts, off, None, **kw)
        np.testing.assert_array_equal(ids, cluster_tracklets_ref(later, earlier, w, off, 4, np.isfinite(pts).all(1)))
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match="gap_growth"):
            build_tracklets(pts, off, gap_growth=bad)


def test_window_growth_is_spread_over_the_window():
    cfg = TrackletConfig(window_s=1 / 60, window_growth=0.5)
    assert cfg.growth_per_frame(120.0) == 0.5  # W = 2: the second frame's edges at 1.5 th
    assert cfg.growth_per_frame(240.0) == pytest.approx(0.5 / 3)  # W = 4: 1.5 th at the window's end
    assert cfg.growth_per_frame(60.0) == 0.0  # W = 1: one threshold
    with pytest.raises(ValueError, match="window_growth"):
        TrackletConfig(window_growth=-1.0)


def test_share_prior_is_set_in_seconds():
    cfg = TrackletConfig(share_prior_s=0.125)
    assert cfg.share_prior(120.0) == 15.0 and cfg.share_prior(240.0) == 30.0
    assert TrackletConfig(share_prior_s=None).share_prior(120.0) is None
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match="share_prior_s"):
            TrackletConfig(share_prior_s=bad)


@pytest.mark.parametrize("with_features", [False, True])
def test_clustering_matches_reference(rng, with_features):
    pts, off, truth = moving_markers(60, 15, rng, n_ghosts=4, drop=0.15, speed=0.02)
    feats = noisy_features(truth, rng) if with_features else None
    ids = build_tracklets(pts, off, feats, **PARAMS)
    later, earlier, w = tracklet_edges(pts, off, feats, **PARAMS)
    valid = np.isfinite(pts).all(1)
    np.testing.assert_array_equal(ids, cluster_tracklets_ref(later, earlier, w, off, PARAMS["window"], valid))


def test_tracklets_are_cliques_with_one_point_per_frame(rng):
    pts, off, truth = moving_markers(80, 20, rng, n_ghosts=5, drop=0.1, speed=0.03)
    ids = build_tracklets(pts, off, **PARAMS)
    later, earlier, _ = tracklet_edges(pts, off, **PARAMS)
    edges = edge_set(later, earlier)
    frame = np.repeat(np.arange(len(off) - 1), np.diff(off))
    for t in np.unique(ids):
        members = np.nonzero(ids == t)[0]
        assert len(set(frame[members])) == len(members)
        for i, a in enumerate(members):
            for b in members[i + 1 :]:
                if abs(frame[a] - frame[b]) <= PARAMS["window"]:
                    assert (max(a, b), min(a, b)) in edges
    assert np.all(np.diff(np.unique(ids)) == 1) and ids.min() == 0
    first = [np.nonzero(ids == t)[0][0] for t in range(ids.max() + 1)]
    assert first == sorted(first)  # numbered in order of first point


def test_well_separated_markers_give_pure_long_tracklets(rng):
    pts, off, truth = moving_markers(200, 10, rng, drop=0.0, speed=0.005)
    ids = build_tracklets(pts, off, window=2, th_pos=0.05)
    for t in np.unique(ids):
        assert len(np.unique(truth[ids == t])) == 1
    assert ids.max() + 1 < 3 * 10  # a handful of tracklets per marker at most


def test_no_edges_at_all():
    pts = np.array([[0, 0, 0], [5, 5, 5], [10, 10, 10]], np.float32)
    ids = build_tracklets(pts, np.array([0, 1, 2, 3]), th_pos=0.1)
    np.testing.assert_array_equal(ids, [0, 1, 2])
    later, _, _ = tracklet_edges(np.zeros((0, 3), np.float32), np.array([0]))
    assert later.shape == (0,)
    assert build_tracklets(np.zeros((0, 3), np.float32), np.array([0, 0, 0])).shape == (0,)


def test_nan_rows_get_no_tracklet():
    pts = np.array([[0, 0, 0], [np.nan, 0, 0], [0, 0, 0.01], [0, 0, 0.02]], np.float32)
    ids = build_tracklets(pts, np.array([0, 2, 3, 4]))
    np.testing.assert_array_equal(ids, [0, -1, 0, 0])


def test_float64_points_are_accepted(rng):
    pts, off, _ = moving_markers(20, 5, rng, dtype=np.float64)
    np.testing.assert_array_equal(build_tracklets(pts, off), build_tracklets(pts.astype(np.float32), off))


@pytest.mark.parametrize("share_prior", [None, 0.0, 6.0])
@pytest.mark.parametrize("split", [False, True])
@pytest.mark.parametrize("q", [0.0, 1.0, 2.0, 0.5])
def test_labels_match_reference(rng, q, split, share_prior):
    pts, off, truth = moving_markers(50, 12, rng, n_ghosts=3, drop=0.1, speed=0.005)
    ids = build_tracklets(pts, off, **PARAMS)
    L = 12
    logits = rng.normal(size=(len(pts), L + 1))
    logits[np.arange(len(pts)), np.where(truth >= 0, truth, L)] += 2.0
    conf = (np.exp(logits) / np.exp(logits).sum(1, keepdims=True)).astype(np.float32)
    point, per_tracklet = tracklet_labels(ids, off, conf, q, split, share_prior)
    ref_point, ref_tracklet = tracklet_labels_ref(ids, off, conf, q, split, share_prior)
    np.testing.assert_array_equal(per_tracklet, ref_tracklet)
    np.testing.assert_array_equal(point, ref_point)
    frame = np.repeat(np.arange(len(off) - 1), np.diff(off))
    real = point >= 0
    pairs = set()
    for f, lab in zip(frame[real], point[real]):
        assert (f, lab) not in pairs  # no two points of a frame share a real label
        pairs.add((f, lab))
    per_point = np.where(conf.argmax(1) == L, -1, conf.argmax(1))
    if share_prior != 0:  # at 0 a one-point tracklet's share is 1: it ranks first, right or wrong
        assert (point == truth).mean() > max(0.9, (per_point == truth).mean() + 0.1)  # pooling pays


def test_conflict_goes_to_the_stronger_tracklet():
    # Two tracklets in the same frames both prefer label 0; the stronger keeps it.
    off = np.array([0, 2, 4])
    ids = np.array([0, 1, 0, 1])
    conf = np.array([[0.9, 0.05, 0.05], [0.6, 0.3, 0.1], [0.9, 0.05, 0.05], [0.6, 0.3, 0.1]], np.float32)
    point, per = tracklet_labels(ids, off, conf, 1.0)
    np.testing.assert_array_equal(per, [0, 1])
    # With the dustbin above every free label, the loser becomes a ghost instead.
    conf[[1, 3]] = [0.6, 0.1, 0.3]
    _, per = tracklet_labels(ids, off, conf, 1.0)
    np.testing.assert_array_equal(per, [0, -1])


def test_split_conflicts_cost_only_the_frames_in_conflict():
    # Tracklet 0 (frames 0-1, sure of label 0) and tracklet 1 (frames 1-3, label 0 then 1)
    # meet in frame 1. Whole tracklets: 1 loses label 0 everywhere and takes label 1.
    # Split: 1 keeps label 0 in frames 2-3 and takes label 1 in frame 1 only.
    off = np.array([0, 1, 3, 4, 5])
    ids = np.array([0, 0, 1, 1, 1])
    conf = np.array([[0.95, 0.0, 0.05], [0.95, 0.0, 0.05], [0.6, 0.3, 0.1], [0.6, 0.3, 0.1], [0.6, 0.3, 0.1]], np.float32)
    point, per = tracklet_labels(ids, off, conf, 1.0)
    np.testing.assert_array_equal(point, [0, 0, 1, 1, 1])
    point, per = tracklet_labels(ids, off, conf, 1.0, split_conflicts=True)
    np.testing.assert_array_equal(point, [0, 0, 1, 0, 0])
    np.testing.assert_array_equal(per, [0, 0])
    # Without a second candidate (dustbin above label 1) the frame in conflict is a ghost.
    conf[2:] = [0.6, 0.1, 0.3]
    point, _ = tracklet_labels(ids, off, conf, 1.0, split_conflicts=True)
    np.testing.assert_array_equal(point, [0, 0, -1, 0, 0])


def test_a_long_tracklet_does_not_win_by_its_length_alone():
    # Tracklet 0 spans frames 0-9 and votes 6 times for label 0, 4 times for label 1;
    # tracklet 1 spans frames 0-3 beside it and votes 4 times for label 0, never for 1.
    votes_0, votes_1 = [0.8, 0.1, 0.1], [0.1, 0.8, 0.1]
    rows, ids, counts = [], [], []
    for f in range(10):
        rows.append(votes_0 if f < 6 else votes_1)
        ids.append(0)
        if f < 4:
            rows.append(votes_0)
            ids.append(1)
        counts.append(2 if f < 4 else 1)
    off, conf, ids = np.r_[0, np.cumsum(counts)], np.array(rows, np.float32), np.array(ids)
    # By votes (6 > 4) tracklet 0 takes label 0 and tracklet 1, with no other candidate, is a ghost.
    np.testing.assert_array_equal(tracklet_labels(ids, off, conf, 0.0)[1], [0, -1])
    # By share (4 / (4 + 2) > 6 / (10 + 2)) tracklet 1 keeps label 0 and tracklet 0 takes label 1.
    np.testing.assert_array_equal(tracklet_labels(ids, off, conf, 0.0, share_prior=2.0)[1], [1, 0])
    # A prior that outweighs the short tracklet's certainty gives the votes' order back.
    np.testing.assert_array_equal(tracklet_labels(ids, off, conf, 0.0, share_prior=100.0)[1], [0, -1])


def test_voting_ignores_confidence_size():
    off = np.array([0, 1, 2, 3])
    ids = np.array([0, 0, 0])
    conf = np.array([[0.4, 0.35, 0.25], [0.4, 0.35, 0.25], [0.0, 1.0, 0.0]], np.float32)
    assert tracklet_labels(ids, off, conf, 0.0)[1][0] == 0  # two votes for label 0
    assert tracklet_labels(ids, off, conf, 1.0)[1][0] == 1  # sum 1.7 for label 1


def test_label_runtime_is_linear_in_frames(rng):
    # Not a timing: the number of edges (the work) per frame must not grow with the take.
    per_frame = []
    for T in (100, 400):
        pts, off, _ = moving_markers(T, 20, np.random.default_rng(1), n_ghosts=2, speed=0.01)
        later, _, _ = tracklet_edges(pts, off, window=8, th_pos=0.05)
        per_frame.append(len(later) / T)
    assert per_frame[1] < 1.5 * per_frame[0]


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: build_tracklets(np.zeros((3, 2), np.float32), np.array([0, 3])), r"points: expected shape \(P, 3\)"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([0, 2])), r"offsets\[-1\] = 2"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([1, 3])), r"offsets\[0\] = 1"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([0, 2, 1, 3])), "non-decreasing"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([0, 3.0])), "integer"),
        (lambda: build_tracklets(np.zeros((3, 3), np.int32), np.array([0, 3])), "float32 or float64"),
        (lambda: build_tracklets(np.full((3, 3), np.inf, np.float32), np.array([0, 3])), "inf"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([0, 3]), th_pos=0), "th_pos"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([0, 3]), window=-1), "window"),
        (lambda: build_tracklets(np.zeros((3, 3), np.float32), np.array([0, 3]), np.zeros((2, 4))), "features"),
        (lambda: tracklet_labels(np.array([0, 0]), np.array([0, 2]), np.ones((2, 3), np.float32)), "two points of frame 0"),
        (lambda: tracklet_labels(np.array([0, 1]), np.array([0, 2]), -np.ones((2, 3), np.float32)), "confidences"),
        (lambda: tracklet_labels(np.array([0, 1]), np.array([0, 2]), np.ones((2, 3), np.float32), q=-1), "q: expected"),
        (lambda: tracklet_labels(np.array([0, -2]), np.array([0, 2]), np.ones((2, 3), np.float32)), "ids"),
        (lambda: tracklet_labels(np.array([0, 1]), np.array([0, 3]), np.ones((2, 3), np.float32)), "offsets"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_tracklets_pool_noisy_confidences_on_a_toy_take():
    from romo.synth.toy import ToyConfig, noisy_confidences, synthetic_cloud

    cfg = ToyConfig(frames=120, seed=3)
    rng = np.random.default_rng(cfg.seed)
    points, offsets, truth = synthetic_cloud(cfg, rng)
    conf = noisy_confidences(truth, cfg.markers, rng, offsets)
    single = np.where(conf.argmax(1) == cfg.markers, -1, conf.argmax(1))
    ids = build_tracklets(points, offsets, window=4, th_pos=0.06)
    labels, _ = tracklet_labels(ids, offsets, conf.astype(np.float32), q=1.0)
    assert (labels == truth).mean() > 0.9
    assert (labels == truth).mean() > (single == truth).mean() - 0.02


def _split(pts, off, t):
    """(points, offsets) of frames [0, t) and [t, T)."""
    return (pts[:off[t]], off[:t + 1]), (pts[off[t]:], off[t:] - off[t])


@pytest.mark.parametrize("with_features", [False, True])
def test_continued_clustering_matches_reference(rng, with_features):
    # The second half of a take clustered after the last `window` frames of the first,
    # which keep the ids they got: kernel and reference agree exactly.
    pts, off, truth = moving_markers(50, 12, rng, n_ghosts=3, drop=0.15, speed=0.02)
    pts[rng.random(len(pts)) < 0.02] = np.nan
    feats = noisy_features(truth, rng) if with_features else None
    W, cut = PARAMS["window"], 23
    first_ids = build_tracklets(pts[:off[cut]], off[:cut + 1], None if feats is None else feats[:off[cut]], **PARAMS)
    a = off[cut - W]
    fixed = first_ids[a:]
    sub_pts, sub_off = pts[a:], off[cut - W:] - a
    sub_f = None if feats is None else feats[a:]
    n_new = int(first_ids.max()) + 1
    ids = build_tracklets(sub_pts, sub_off, sub_f, **PARAMS, fixed_ids=fixed, first_new_id=n_new)
    later, earlier, w = tracklet_edges(sub_pts, sub_off, sub_f, **PARAMS)
    valid = np.isfinite(sub_pts).all(1)
    np.testing.assert_array_equal(ids, cluster_tracklets_ref(later, earlier, w, sub_off, W, valid, fixed, n_new))
    np.testing.assert_array_equal(ids[:len(fixed)], fixed)  # the carried points keep their ids
    assert np.isin(ids[len(fixed):], fixed).any() and (ids[len(fixed):] >= n_new).any()


def test_stream_equals_whole_take_on_well_separated_markers(rng):
    pts, off, truth = moving_markers(300, 10, rng, drop=0.1, speed=0.004)
    cfg = TrackletConfig(window_s=2 / 120, th_pos=0.05)
    whole = build_tracklets(pts, off, window=cfg.window(120.0), th_pos=cfg.th_pos, th_fet=cfg.th_fet, lam=cfg.lam)
    for batch in (1, 7, 64, 300):
        stream = TrackletStream(120.0, cfg)
        ids = np.concatenate([stream.push(*_part(pts, off, t0, min(300, t0 + batch))) for t0 in range(0, 300, batch)])
        np.testing.assert_array_equal(ids, whole)
        assert stream.n_tracklets == whole.max() + 1
        assert len(stream._counts) <= cfg.window(120.0)  # only the window is kept between pushes


def _part(pts, off, t0, t1):
    return pts[off[t0]:off[t1]], off[t0:t1 + 1] - off[t0]


def _purity(ids, truth):
    real = ids >= 0
    hits = 0
    for t in np.unique(ids[real]):
        lab = truth[ids == t]
        hits += np.bincount(lab + 1).max()
    return hits / real.sum()


@pytest.mark.parametrize("with_features", [False, True])
def test_stream_keeps_tracklets_whole_across_batches(rng, with_features):
    # Ghosts and drop-outs: batch boundaries change little (purity, tracklet count), and
    # the streamed tracklets are still cliques with one point per frame.
    pts, off, truth = moving_markers(240, 15, rng, n_ghosts=4, drop=0.1, speed=0.01)
    feats = noisy_features(truth, rng) if with_features else None
    cfg = TrackletConfig(window_s=4 / 120, th_pos=0.08, th_fet=0.6, lam=0.2)
    kw = dict(window=4, th_pos=0.08, th_fet=0.6, lam=0.2, gap_growth=cfg.growth_per_frame(120.0))
    whole = build_tracklets(pts, off, feats, **kw)
    stream = TrackletStream(120.0, cfg)
    parts = []
    for t0 in range(0, 240, 32):
        p, o = _part(pts, off, t0, min(240, t0 + 32))
        parts.append(stream.push(p, o, None if feats is None else feats[off[t0]:off[t0] + len(p)]))
    ids = np.concatenate(parts)
    assert abs(_purity(ids, truth) - _purity(whole, truth)) < 0.01
    assert len(np.unique(ids)) <= 1.05 * len(np.unique(whole))
    frame = np.repeat(np.arange(240), np.diff(off))
    edges = edge_set(*tracklet_edges(pts, off, feats, **kw)[:2])
    for t in np.unique(ids):
        members = np.nonzero(ids == t)[0]
        assert len(set(frame[members])) == len(members)
        for i, a in enumerate(members):
            for b in members[i + 1:]:
                if frame[b] - frame[a] <= 4:
                    assert (b, a) in edges
    def crossing(ids):  # tracklets across the first boundary
        return sum((frame[ids == t] < 32).any() and (frame[ids == t] >= 32).any() for t in np.unique(ids[ids >= 0]))

    assert crossing(whole) >= 5 and crossing(ids) >= 0.7 * crossing(whole)


def _subset(pts, off, keep):
    """The points of `keep` (P,) bool as a take of their own: points, offsets."""
    frame = np.repeat(np.arange(len(off) - 1), np.diff(off))
    return pts[keep], np.r_[0, np.cumsum(np.bincount(frame[keep], minlength=len(off) - 1))]


@pytest.mark.parametrize("batch", [1, 9, 120])
def test_part_streams_are_two_streams_each_with_its_window(rng, batch):
    # Markers 0-5 are fingers (window of 4 frames, 6 cm), the rest body (2 frames, 8 cm):
    # each group's ids, halved, are those of a TrackletStream of its points alone, pushed
    # the same batches (in one push: a whole-take clustering).
    T = 120
    pts, off, truth = moving_markers(T, 12, rng, n_ghosts=2, drop=0.2, speed=0.004)
    fingers = (truth >= 0) & (truth < 6)
    th = np.where(fingers, 0.06, 0.08).astype(np.float32)
    cfg = TrackletConfig(window_s=2 / 120, hand_window_s=4 / 120, th_pos=0.08, th_pos_hand=0.06, window_growth=0.5)
    streams = PartTrackletStreams(120.0, cfg)
    cuts = list(range(0, T, batch)) + [T]
    ids = np.concatenate([streams.push(*_part(pts, off, t0, t1), None, th[off[t0]:off[t1]], fingers[off[t0]:off[t1]])
                          for t0, t1 in zip(cuts[:-1], cuts[1:])])
    for group, keep, window_s in ((0, ~fingers, 2 / 120), (1, fingers, 4 / 120)):
        sub_pts, sub_off = _subset(pts, off, keep)
        alone = TrackletStream(120.0, replace(cfg, window_s=window_s), cfg.hand_split_ratio if group else None)
        want = np.concatenate([alone.push(*_part(sub_pts, sub_off, t0, t1), None, th[keep][sub_off[t0]:sub_off[t1]])
                               for t0, t1 in zip(cuts[:-1], cuts[1:])])
        assert (ids[keep] % 2 == group).all()
        np.testing.assert_array_equal(ids[keep] // 2, want)
        if batch == T:
            W = round(window_s * 120)
            whole = build_tracklets(sub_pts, sub_off, window=W, th_pos=0.08, th_fet=cfg.th_fet, lam=cfg.lam,
                                    point_th_pos=th[keep], gap_growth=0.5 / (W - 1))
            if group:  # the fingers' stream cuts its ambiguous links
                whole = split_ambiguous_links_ref(sub_pts, sub_off, whole, cfg.hand_split_ratio)
            np.testing.assert_array_equal(ids[keep] // 2, whole)
    # Open: the tracklets of each group's last window (2 and 4 frames).
    recent = set(ids[off[-3]:][~fingers[off[-3]:]].tolist()) | set(ids[off[-5]:][fingers[off[-5]:]].tolist())
    assert streams.open_ids.tolist() == sorted(recent)
    # Every point has an id, and the fingers' tracklets outlast the body markers'.
    assert (ids >= 0).all()
    length = lambda sel: np.unique(ids[sel], return_counts=True)[1].mean()  # noqa: E731
    assert length(fingers) > 1.5 * length((truth >= 6))


def test_fingers_window_bridges_a_short_gap():
    # One finger and one body marker, both still and hidden in frames 5 and 6: with the
    # fingers' window of 4 frames the finger stays one tracklet, the body marker (2 frames)
    # breaks; with no window of their own (hand_window_s None) the finger breaks too.
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], np.float32)
    frames = [pos if t not in (5, 6) else pos[:0] for t in range(12)]
    pts = np.concatenate(frames)
    off = np.r_[0, np.cumsum([len(f) for f in frames])]
    fingers = np.tile([True, False], len(pts) // 2)
    for hand_window_s, finger_tracklets in ((4 / 120, 1), (None, 2)):
        cfg = TrackletConfig(window_s=2 / 120, hand_window_s=hand_window_s)
        ids = PartTrackletStreams(120.0, cfg).push(pts, off, None, None, fingers)
        assert len(np.unique(ids[fingers])) == finger_tracklets
        assert len(np.unique(ids[~fingers])) == 2


@pytest.mark.parametrize("ratio", [0.7, 1.0, 2.0])
@pytest.mark.parametrize("first", [0, 15])
def test_split_ambiguous_links_matches_reference(rng, ratio, first):
    # Markers a few cm apart that move about 1 cm a frame, and noisy features: many links
    # are ambiguous; the vectorised cut equals the plain loops, float32 and float64 alike.
    pts, off, truth = moving_markers(40, 10, rng, n_ghosts=1, drop=0.2, speed=0.01, extent=(0.03, 0.03, 0.03))
    ids = build_tracklets(pts, off, noisy_features(truth, rng, noise=1.0), window=3, th_pos=0.04, th_fet=1.0, lam=0.3)
    for dtype in (np.float32, np.float64):
        got = split_ambiguous_links(pts.astype(dtype), np.diff(off), ids, ratio, first)
        want = split_ambiguous_links_ref(pts.astype(np.float32), off, ids, ratio, first)
        np.testing.assert_array_equal(got, want)
    assert (got != ids).any()  # the case is not vacuous
    np.testing.assert_array_equal(got[:first], ids[:first])
    # Each piece stays within one tracklet of the input, and a cut never joins two.
    for k in np.unique(got):
        assert len(np.unique(ids[got == k])) == 1


def _stepping_tracklet():
    """A marker A still at the origin for frames 0-2 (features f1); from frame 3 on it is
    gone and two points stay still: B 2 mm from A's place (features f2, orthogonal) and C
    10 mm away (f1). By the features C continues A (edge 10 mm + 0 against B's
    2 mm + lam); by positions B lies 5 times closer to A's last point than C does."""
    f1, f2 = np.eye(4, dtype=np.float32)[:2]
    pts, feats, counts = [], [], []
    for t in range(6):
        here = [([0.0, 0, 0], f1)] if t < 3 else [([0.002, 0, 0], f2), ([0.0, 0.010, 0], f1)]
        pts += [p for p, _ in here]
        feats += [f for _, f in here]
        counts.append(len(here))
    return np.array(pts, np.float32), np.r_[0, np.cumsum(counts)].astype(np.int64), np.array(feats)


@pytest.mark.parametrize("cut_at", [6, 3, 2])
def test_stream_cuts_a_link_that_positions_contradict(cut_at):
    pts, off, feats = _stepping_tracklet()
    a, c = [0, 1, 2], [4, 6, 8]  # A's points, C's
    cfg = TrackletConfig(window_s=2 / 120, th_pos=0.05, lam=0.2, follow_body=False, window_growth=0.0)
    for ratio in (None, 0.5):
        stream = TrackletStream(120.0, cfg, ratio)
        ids = np.concatenate([stream.push(pts[off[t0]:off[t1]], off[t0:t1 + 1] - off[t0], feats[off[t0]:off[t1]])
                              for t0, t1 in ((0, cut_at), (cut_at, 6)) if t1 > t0])
        assert len(set(ids[a])) == 1 and len(set(ids[c])) == 1
        assert (ids[c[0]] == ids[a[0]]) == (ratio is None)
        assert len(set(ids[[3, 5, 7]])) == 1 and ids[3] not in set(ids[a + c])  # B is a tracklet of its own
        assert stream.n_tracklets == int(ids.max()) + 1


@pytest.mark.parametrize("call, match", [
    (lambda: TrackletConfig(hand_split_ratio=0.0), "hand_split_ratio"),
    (lambda: TrackletConfig(hand_split_ratio=float("nan")), "hand_split_ratio"),
    (lambda: TrackletStream(120.0, split_ratio=-1.0), "split_ratio"),
    (lambda: split_ambiguous_links(np.zeros((3, 3)), [1, 1], np.zeros(3), 0.5), "counts"),
    (lambda: split_ambiguous_links(np.zeros((3, 2)), [3], np.zeros(3), 0.5), "points"),
    (lambda: split_ambiguous_links(np.zeros((3, 3)), [3], np.zeros(3), 0.0), "ratio"),
    (lambda: TrackletConfig(hand_window_s=0.0), "hand_window_s"),
    (lambda: TrackletConfig(hand_window_s=float("inf")), "hand_window_s"),
    (lambda: PartTrackletStreams(120.0).push(np.zeros((2, 3)), [0, 2], None, None, np.ones(3, bool)), "fingers"),
    (lambda: PartTrackletStreams(120.0).push(np.zeros((2, 3)), [0, 2], None, None, np.ones(2)), "bool"),
    (lambda: PartTrackletStreams(120.0).push(np.zeros((2, 3)), [0, 3], None, None, np.ones(2, bool)), "offsets"),
])
def test_streams_and_cuts_reject_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize("split", [False, True])
@pytest.mark.parametrize("q", [0.0, 1.0, 2.0, 0.5])
def test_candidates_give_the_same_labels(rng, q, split):
    pts, off, truth = moving_markers(60, 8, rng, n_ghosts=2, drop=0.1)
    ids = build_tracklets(pts, off, **PARAMS)
    conf = rng.dirichlet(np.ones(9) * 0.3, len(pts)).astype(np.float32)
    n = int(ids.max()) + 1
    whole = tracklet_labels(ids, off, conf, q, split)
    sums = tracklet_score_sums(ids, conf, q, n)
    assert sums.shape == (n, 9) and sums.dtype == np.float64
    ptr, labels, scores = label_candidates(sums, q)
    assert ptr.shape == (n + 1,) and len(labels) == len(scores) == ptr[-1]
    # The candidates are exactly the labels above the dustbin (and above 0).
    want = [np.nonzero((sums[t, :8] > sums[t, 8]) & (sums[t, :8] > 0))[0] for t in range(n)]
    np.testing.assert_array_equal(np.diff(ptr), [len(w) for w in want])
    np.testing.assert_array_equal(labels, np.concatenate(want))
    root = sums if q in (0.0, 1.0) else sums ** (1 / q)
    np.testing.assert_allclose(scores, np.concatenate([root[t, w] for t, w in enumerate(want)]), rtol=1e-6)
    for got, want in zip(labels_from_candidates(ids, off, ptr, labels, scores, 8, split), whole):
        np.testing.assert_array_equal(got, want)
    shared = tracklet_labels(ids, off, conf, q, split, share_prior=4.0)
    for got, want in zip(labels_from_candidates(ids, off, ptr, labels, scores, 8, split, 4.0, q), shared):
        np.testing.assert_array_equal(got, want)
    # At most 2 kept: each tracklet's 2 best, in label order.
    ptr2, labels2, scores2 = label_candidates(sums, q, max_candidates=2)
    np.testing.assert_array_equal(np.diff(ptr2), np.minimum(np.diff(ptr), 2))
    for t in range(n):
        mine = labels[ptr[t]:ptr[t + 1]][np.lexsort((labels[ptr[t]:ptr[t + 1]], -scores[ptr[t]:ptr[t + 1]]))][:2]
        np.testing.assert_array_equal(labels2[ptr2[t]:ptr2[t + 1]], np.sort(mine))


@pytest.mark.parametrize("share_prior", [None, 5.0])
@pytest.mark.parametrize("split", [False, True])
@pytest.mark.parametrize("q", [0.0, 1.0, 2.0])
def test_score_pool_over_batches_gives_the_whole_take_labels(rng, q, split, share_prior):
    # The same tracklets pooled batch by batch, closed as they end, then resolved.
    pts, off, truth = moving_markers(90, 8, rng, n_ghosts=2, drop=0.1, speed=0.005)
    ids = build_tracklets(pts, off, **PARAMS)
    conf = rng.dirichlet(np.ones(9) * 0.3, len(pts)).astype(np.float32)
    frame = np.repeat(np.arange(90), np.diff(off))
    pool = ScorePool(9, q, split_conflicts=split, share_prior=share_prior)
    for t0 in range(0, 90, 20):
        a, b = off[t0], off[min(90, t0 + 20)]
        pool.add(ids[a:b], conf[a:b])
        recent = ids[(frame >= t0 + 20 - PARAMS["window"]) & (frame < t0 + 20)]
        pool.close_all_but(recent)
        assert len(pool.open_ids) <= len(np.unique(recent))
    np.testing.assert_array_equal(pool.labels(ids, off), tracklet_labels(ids, off, conf, q, split, share_prior)[0])
    assert (ids[np.diff(np.r_[-1, ids]) != 0] >= 0).all()


@pytest.mark.parametrize("call, match", [
    (lambda: build_tracklets(np.zeros((4, 3), np.float32), [0, 2, 4], fixed_ids=[0], first_new_id=1), "whole leading frames"),
    (lambda: build_tracklets(np.zeros((4, 3), np.float32), [0, 2, 4], fixed_ids=[0, 3], first_new_id=2), "first_new_id"),
    (lambda: build_tracklets(np.zeros((4, 3), np.float32), [0, 2, 4], fixed_ids=[1, 1], first_new_id=2), "two points of frame"),
    (lambda: tracklet_score_sums([0, 2], np.ones((2, 3), np.float32), 1.0, 2), "n_tracklets"),
    (lambda: label_candidates(np.ones((2, 3), np.float32)), "float64"),
    (lambda: label_candidates(-np.ones((2, 3))), "finite values >= 0"),
    (lambda: labels_from_candidates([0, 3], [0, 2], [0, 0, 0], [], [], 2), "a row per tracklet"),
    (lambda: labels_from_candidates([0, 1], [0, 2], [0, 1, 1], [5], [1.0], 2), "n_labels"),
    (lambda: labels_from_candidates([0, 1], [0, 2], [0, 2, 1], [0], [1.0], 2), "ptr"),
    (lambda: labels_from_candidates([0, 1], [0, 2], [0, 1, 1], [0], [1.0], 2, False, -1.0), "share_prior"),
    (lambda: labels_from_candidates([0, 1], [0, 2], [0, 1, 1], [0], [1.0], 2, False, 1.0, -2.0), "q: expected"),
    (lambda: tracklet_labels([0, 1], [0, 2], np.ones((2, 3), np.float32) / 3, 0.0, False, float("nan")), "share_prior"),
])
def test_batch_by_batch_kernels_reject_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_per_point_thresholds_match_reference(rng):
    # Half the markers (fingers) held to 2 cm, the rest to 8 cm: an edge needs the smaller.
    pts, off, truth = moving_markers(40, 12, rng, n_ghosts=3, drop=0.1, speed=0.01, extent=(0.2, 0.2, 0.2))
    th = np.where(truth % 2 == 0, 0.02, 0.08).astype(np.float32)
    kw = dict(window=4, th_pos=0.08, th_fet=0.6, lam=0.2)
    later, earlier, w = tracklet_edges(pts, off, None, **kw, point_th_pos=th)
    r_later, r_earlier, _, r_pos, _ = tracklet_edges_ref(pts, off, None, **kw, point_th_pos=th)
    limit = np.minimum(th[r_later], th[r_earlier])
    near = np.abs(r_pos - limit) < 1e-5
    ours = edge_set(later, earlier)
    assert edge_set(r_later[~near], r_earlier[~near]) <= ours <= edge_set(r_later, r_earlier) | edge_set(r_later[near], r_earlier[near])
    assert len(ours) < len(edge_set(*tracklet_edges(pts, off, None, **kw)[:2]))  # the 2 cm points lost edges
    ids = build_tracklets(pts, off, None, **kw, point_th_pos=th)
    np.testing.assert_array_equal(ids, cluster_tracklets_ref(later, earlier, w, off, 4, np.isfinite(pts).all(1)))
    # The stream takes them too, batch by batch: the same as the whole take here.
    stream = TrackletStream(120.0, TrackletConfig(window_s=4 / 120, th_pos=0.08, th_fet=0.6, lam=0.2, window_growth=0.0))
    streamed = np.concatenate([stream.push(*_part(pts, off, t0, min(40, t0 + 40)), None, th[off[t0]:off[min(40, t0 + 40)]])
                               for t0 in (0,)])
    np.testing.assert_array_equal(streamed, ids)
    with pytest.raises(ValueError, match="point_th_pos"):
        build_tracklets(pts, off, point_th_pos=-th)
    with pytest.raises(ValueError, match="point_th_pos"):
        build_tracklets(pts, off, point_th_pos=th[:-1])


# ----------------------------------------------------------------- part motion
def _fast_hands(T, rng, drop=0.1, step=0.02):
    """Two hands of 5 markers 15 mm apart, each on a random walk of about `step` m per
    frame, and 3 still body markers; labels 0-2 body, 3-7 left hand, 8-12 right hand.
    Returns points (P, 3) float32, offsets (T + 1,), truth (P,), one-hot confidences
    (P, 14) (0.9 on the true label, 0.1 dustbin), the hands' positions (2, T, 3)."""
    shape = np.array([[0.015 * i, 0.0, 0.0] for i in range(5)])
    walk = rng.normal(0, step, (2, T, 3)).cumsum(1) + np.array([[[0.0, 0.3, 1.0]], [[0.0, -0.3, 1.0]]])
    body = rng.uniform(-0.5, 0.5, (3, 3))
    pts, truth, off = [], [], [0]
    for t in range(T):
        pos = np.concatenate([body, walk[0, t] + shape, walk[1, t] + shape])
        keep = np.nonzero(rng.random(13) >= drop)[0]
        keep = rng.permutation(keep)
        pts.append(pos[keep])
        truth.append(keep)
        off.append(off[-1] + len(keep))
    truth = np.concatenate(truth)
    conf = np.zeros((len(truth), 14), np.float32)
    conf[np.arange(len(truth)), truth] = 0.9
    conf[:, -1] = 0.1
    return np.concatenate(pts).astype(np.float32), np.array(off, np.int64), truth, conf, walk


HANDS = [np.arange(3, 8), np.arange(8, 13)]


def test_hand_motion_takes_out_each_hands_translation(rng):
    pts, off, truth, conf, walk = _fast_hands(80, rng)
    track = PartMotion(HANDS).positions(pts, off, conf)
    body = truth < 3
    np.testing.assert_array_equal(track[body], pts[body])  # body points keep their positions
    for k, labels in enumerate(HANDS):
        for label in labels:
            mine = track[truth == label]
            # a pure translation is taken out exactly: each marker stays put (float32 at 1-2 km: 0.2 mm)
            np.testing.assert_allclose(mine, np.broadcast_to(mine[0], mine.shape), atol=5e-4)
            assert abs(mine[0, k] - GROUP_SHIFT) < 1.0  # each hand in its own space, far from the others
    # in world positions the same markers moved by the walk's metres
    assert np.ptp(pts[truth == 3], axis=0).max() > 0.1


@pytest.mark.parametrize("radius", [None, [0.03, 0.03]])
def test_hand_motion_is_the_same_batch_by_batch(rng, radius):
    pts, off, truth, conf, _ = _fast_hands(60, rng, drop=0.3)
    conf[rng.random(len(conf)) < 0.2, :-1] = 0.0  # some points lose their labels (and their hand)
    whole = PartMotion(HANDS, radius).positions(pts, off, conf)
    for batch in (1, 7, 25):
        motion = PartMotion(HANDS, radius)
        parts = []
        for t0 in range(0, 60, batch):
            t1 = min(60, t0 + batch)
            a, b = off[t0], off[t1]
            parts.append(motion.positions(pts[a:b], off[t0:t1 + 1] - a, conf[a:b]))
        np.testing.assert_allclose(np.concatenate(parts), whole, atol=1e-4)


def test_hand_motion_median_ignores_a_wrong_label(rng):
    pts, off, truth, conf, walk = _fast_hands(40, rng, drop=0.0)
    # in every frame a stray point 10 cm from the left hand is sure it is the left hand's label 3,
    # more so than the real marker 3, which now gives its mass to label 4
    frames = np.split(np.arange(len(pts)), off[1:-1])
    new_pts, new_conf, new_truth, new_off = [], [], [], [0]
    for t, rows in enumerate(frames):
        stray = walk[0, t] + rng.normal(0, 0.1, 3)
        c = np.zeros((1, 14), np.float32)
        c[0, 3], c[0, -1] = 0.95, 0.05
        new_pts += [pts[rows], stray[None].astype(np.float32)]
        new_conf += [conf[rows], c]
        new_truth += [truth[rows], [-1]]
        new_off.append(new_off[-1] + len(rows) + 1)
    pts, conf, truth, off = np.concatenate(new_pts), np.concatenate(new_conf), np.concatenate(new_truth), np.array(new_off)
    conf[truth == 3, 3], conf[truth == 3, 4] = 0.0, 0.9
    track = PartMotion(HANDS).positions(pts, off, conf)
    for label in range(5, 8):  # four of the five hand labels are found right in each frame
        mine = track[truth == label]
        np.testing.assert_allclose(mine, np.broadcast_to(mine[0], mine.shape), atol=5e-4)


def test_following_the_hands_keeps_fast_finger_tracklets_whole(rng):
    pts, off, truth, conf, _ = _fast_hands(120, rng, drop=0.05)
    cfg = TrackletConfig(window_s=2 / 120, th_pos=0.06, th_pos_hand=0.006)
    fingers = truth >= 3
    th = np.where(fingers, cfg.th_pos_hand, cfg.th_pos).astype(np.float32)
    lengths, purity = {}, {}
    for follow in (False, True):
        track = PartMotion(HANDS).positions(pts, off, conf) if follow else pts
        ids = TrackletStream(120.0, cfg).push(track, off, None, th)
        purity[follow] = _purity(ids[fingers], truth[fingers])
        lengths[follow] = np.mean(np.bincount(ids[fingers])[ids[fingers]])
    # 2 cm steps: in world positions finger tracklets seldom pass a frame, and where the
    # hand barely moves they may step onto the next marker; followed, they last and stay pure
    assert lengths[False] < 3 and purity[False] < 1.0
    assert lengths[True] > 50 and purity[True] == 1.0


def _matched_steps_naive(step, before, after, radius):
    """Frame by frame, point by point: the reference for tracklets._matched_steps."""
    step = np.array(step, np.float64)
    for t in range(len(step)):
        a = after[t][np.isfinite(after[t, :, 0])]
        b = before[t][np.isfinite(before[t, :, 0])]
        if not len(a) or not len(b):
            continue
        for _ in range(MATCH_ITERATIONS):
            residual = []
            for x in a:
                d = [np.linalg.norm(x - step[t] - y) for y in b]
                j = int(np.argmin(d))
                if d[j] <= radius:
                    residual.append(x - step[t] - b[j])
            if len(residual) >= MATCH_MIN_PAIRS:
                step[t] += np.median(np.array(residual), axis=0)
    return step


def test_matched_steps_match_the_naive_loop(rng):
    T, m = 30, 9
    before = rng.normal(0, 0.03, (T, m, 3))
    true_step = rng.normal(0, 0.02, (T, 3))
    after = before[:, rng.permutation(m)] + true_step[:, None] + rng.normal(0, 0.002, (T, m, 3))
    for arr in (before, after):  # frames with missing points, some with fewer than MATCH_MIN_PAIRS
        arr[rng.random((T, m)) < 0.3] = np.nan
    before[3, 1:] = np.nan
    step = true_step + rng.normal(0, 0.01, (T, 3))  # the labels' steps, off by about a centimetre
    for radius in (0.005, 0.02, 0.1):
        fast = _matched_steps(step, before, after, radius)
        np.testing.assert_allclose(fast, _matched_steps_naive(step, before, after, radius), atol=1e-12)
    np.testing.assert_array_equal(_matched_steps(step, before, after, 0.02)[3], step[3])  # one pair: kept
    # with a radius wider than the labels' error the refined steps are those of the points
    err = np.abs(_matched_steps(step, before, after, 0.04) - true_step)[np.isfinite(after[:, :, 0]).sum(1) >= 5]
    assert np.median(err) < 0.002 < np.median(np.abs(step - true_step))


def test_hand_motion_refined_by_points_where_labels_swap(rng):
    # one hand of 6 markers in an irregular shape on a walk of 1 cm steps; in every other
    # frame the labeler gives each marker the label of the one after next: the labels' median
    # step is then off by centimetres, while the points themselves barely moved
    T, M = 60, 6
    shape = np.array([[0.0, 0.0, 0.0], [0.035, 0.01, 0.0], [0.05, 0.045, 0.01], [0.01, 0.06, -0.01],
                      [-0.03, 0.035, 0.02], [0.02, 0.025, 0.05]])
    walk = rng.normal(0, 0.01, (T, 3)).cumsum(0)
    pts = (walk[:, None] + shape[None]).reshape(-1, 3).astype(np.float32)
    off = np.arange(T + 1, dtype=np.int64) * M
    truth = np.tile(np.arange(M), T)
    given = np.where(np.repeat(np.arange(T) % 2 == 1, M), (truth + 2) % M, truth)
    conf = np.zeros((T * M, M + 1), np.float32)
    conf[np.arange(T * M), given] = 0.9
    conf[:, -1] = 0.1
    spread = lambda track: max(np.ptp(track[truth == m], axis=0).max() for m in range(M))  # noqa: E731
    plain = PartMotion([np.arange(M)]).positions(pts, off, conf)
    refined = PartMotion([np.arange(M)], [0.03]).positions(pts, off, conf)
    assert spread(plain) > 0.01  # the labels' steps: each marker jumps by centimetres
    assert spread(refined) < 5e-4  # the points' steps: the walk is taken out (float32 at 1 km)


def test_part_motion_rejects_bad_input():
    for radius in ([0.01], [0.01, -0.01], [np.nan, 0.01]):
        with pytest.raises(ValueError, match="match_radius"):
            PartMotion(HANDS, radius)
    with pytest.raises(ValueError, match="hand_match_radius"):
        TrackletConfig(hand_match_radius=-0.01)
    with pytest.raises(ValueError, match="confidences"):
        PartMotion(HANDS).positions(np.zeros((4, 3), np.float32), np.array([0, 4]), np.zeros((3, 14), np.float32))
    with pytest.raises(ValueError, match="at most 3"):
        PartMotion([np.array([0])] * 4)
    with pytest.raises(ValueError, match="label"):
        PartMotion([np.array([20])]).positions(np.zeros((4, 3), np.float32), np.array([0, 4]),
                                               np.zeros((4, 14), np.float32))


PARTS = [np.arange(0, 3), np.arange(3, 8), np.arange(8, 13)]  # body, left hand, right hand of _fast_hands


def _wavering(T, rng, drop=0.1):
    """_fast_hands with random confidences: each point's label mass spread at random over
    the 13 labels (a third of the points mostly on their own part's labels)."""
    pts, off, truth, _, walk = _fast_hands(T, rng, drop=drop, step=0.005)
    conf = rng.random((len(truth), 14)).astype(np.float32)
    own = rng.random(len(truth)) < 1 / 3
    for k, g in enumerate(PARTS):
        mine = own & np.isin(truth, g)
        conf[np.ix_(mine, g)] *= 6
    return pts, off, truth, conf / conf.sum(1, keepdims=True)


def _sticky_in_batches(pts, off, conf, batch, radius=0.03, ratio=0.5):
    sticky, out = StickyParts(PARTS, radius, ratio), []
    T = len(off) - 1
    for t0 in range(0, T, batch):
        t1 = min(T, t0 + batch)
        a, b = off[t0], off[t1]
        out.append(sticky.parts(pts[a:b], off[t0:t1 + 1] - a, conf[a:b]))
    return np.concatenate(out)


@pytest.mark.parametrize("radius, ratio", [(0.03, 0.5), (0.01, 0.5), (0.05, 0.9)])
@pytest.mark.parametrize("batch", [1, 7, 200])
def test_sticky_parts_match_reference(rng, radius, ratio, batch):
    pts, off, truth, conf = _wavering(40, rng)
    expected = sticky_parts_ref(pts, off, conf, PARTS, radius, ratio)
    got = _sticky_in_batches(pts, off, conf, batch, radius, ratio)
    np.testing.assert_array_equal(got, expected)
    own = StickyParts(PARTS, radius, ratio).own_parts(conf)
    assert (got != own).mean() > 0.2  # the chains, not the points' own masses, decide most of them


def test_sticky_parts_do_not_depend_on_point_order(rng):
    pts, off, truth, conf = _wavering(30, rng)
    order = np.concatenate([rng.permutation(np.arange(off[t], off[t + 1])) for t in range(30)])
    parts = _sticky_in_batches(pts, off, conf, 8)
    shuffled = _sticky_in_batches(pts[order], off, conf[order], 8)
    np.testing.assert_array_equal(shuffled, parts[order])


def test_a_wavering_marker_keeps_its_part_and_its_tracklet(rng):
    # Left-hand marker 3 (the thumb by the hand-back marker, say) has its mass split about
    # one half between a body label and its own, now one side of it, now the other.
    pts, off, truth, conf, _ = _fast_hands(60, rng, drop=0.0, step=0.002)  # 3.5 mm steps, markers 15 mm apart
    rows = np.nonzero(truth == 3)[0]
    conf[rows] = 0.0
    side = rng.random(len(rows)) < 0.5
    conf[rows, 0] = np.where(side, 0.55, 0.4)
    conf[rows, 3] = np.where(side, 0.4, 0.55)
    sticky = StickyParts(PARTS, 0.03, 0.5)
    own = sticky.own_parts(conf)
    parts = sticky.parts(pts, off, conf)
    assert len(set(own[rows])) == 2 and len(set(parts[rows])) == 1
    np.testing.assert_array_equal(parts[truth != 3], own[truth != 3])  # the sure ones keep their own
    cfg = TrackletConfig(window_s=1 / 120, hand_window_s=1 / 120, th_pos=0.06, th_pos_hand=0.006)
    n_tracklets = {}
    for name, part in (("own", own), ("kept", parts)):
        track = PartMotion(PARTS).positions(pts, off, conf, part)
        th = np.where(part > 0, cfg.th_pos_hand, cfg.th_pos).astype(np.float32)
        ids = PartTrackletStreams(120.0, cfg).push(track, off, None, th, part > 0)
        n_tracklets[name] = len(set(ids[rows]))
    assert n_tracklets["kept"] == 1 and n_tracklets["own"] > 10


def test_majority_parts_match_a_plain_loop(rng):
    _, _, _, conf = _wavering(30, rng)
    expected = np.full(len(conf), -1)
    for i, row in enumerate(conf.astype(np.float64)):
        for k, g in enumerate(PARTS):
            if row[g].sum() > 0.5 * row[:-1].sum():
                expected[i] = k
    got = majority_parts(conf, PARTS)
    np.testing.assert_array_equal(got, expected)
    assert set(got) == {-1, 0, 1, 2}
    np.testing.assert_array_equal(majority_parts(conf, []), np.full(len(conf), -1))


def test_part_motion_with_the_own_parts_is_unchanged(rng):
    pts, off, truth, conf = _wavering(30, rng)
    own = StickyParts(PARTS, 0.03, 0.5).own_parts(conf)
    np.testing.assert_array_equal(PartMotion(PARTS).positions(pts, off, conf, own),
                                  PartMotion(PARTS).positions(pts, off, conf))


def test_part_keep_radius_follows_the_frame_rate():
    cfg = TrackletConfig()
    assert cfg.part_keep_radius(120.0) == pytest.approx(0.03)
    assert cfg.part_keep_radius(60.0) == pytest.approx(0.06)
    assert TrackletConfig(part_keep_speed=None).part_keep_radius(120.0) is None
    with pytest.raises(ValueError, match="rate"):
        cfg.part_keep_radius(0.0)


@pytest.mark.parametrize("call, match", [
    (lambda: StickyParts(PARTS, 0.0, 0.5), "radius"),
    (lambda: StickyParts(PARTS, np.nan, 0.5), "radius"),
    (lambda: StickyParts(PARTS, 0.03, 0.0), "ratio"),
    (lambda: StickyParts(PARTS, 0.03, 1.5), "ratio"),
    (lambda: StickyParts(PARTS, 0.03, 0.5).parts(np.zeros((4, 3)), np.array([0, 4]), np.zeros((3, 14))), "confidences"),
    (lambda: StickyParts(PARTS, 0.03, 0.5).parts(np.zeros((4, 3)), np.array([0, 5]), np.zeros((4, 14))), "offsets"),
    (lambda: PartMotion(PARTS).positions(np.zeros((4, 3)), np.array([0, 4]), np.zeros((4, 14)), np.zeros(3)), "part"),
    (lambda: TrackletConfig(part_keep_speed=0.0), "part_keep_speed"),
    (lambda: TrackletConfig(part_keep_speed=np.inf), "part_keep_speed"),
    (lambda: TrackletConfig(part_keep_ratio=0.0), "part_keep_ratio"),
    (lambda: TrackletConfig(part_keep_ratio=1.2), "part_keep_ratio"),
])
def test_sticky_parts_reject_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
