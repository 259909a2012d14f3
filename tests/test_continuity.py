"""The continuity check (romo.labeling.continuity) against frame-by-frame references, plus its
behaviour: short glitches of a label mended, right labels on jittered paths left alone."""
import dataclasses

import numpy as np
import pytest

from reference import shuffled_frames

from romo.labeling.continuity import ContinuityCheck, flank_predictions, mend_glitches


def flank_predictions_naive(markers, reach):
    """Frame by frame and label by label: the median of the flank pairs' interpolations."""
    T, L, _ = markers.shape
    pred = np.full((T, L, 3), np.nan)
    pairs = np.zeros((T, L), int)
    x = markers.astype(np.float64)
    for t in range(T):
        for lab in range(L):
            cands = []
            for i in range(1, reach + 1):
                for j in range(1, reach + 1):
                    if t - i >= 0 and t + j < T and np.isfinite(x[t - i, lab]).all() and np.isfinite(x[t + j, lab]).all():
                        a, c = x[t - i, lab], x[t + j, lab]
                        cands.append(a + i / (i + j) * (c - a))
            pairs[t, lab] = len(cands)
            if cands:
                pred[t, lab] = np.median(np.array(cands), 0)
    return pred, pairs


def _dist(a, b):
    return np.sqrt(((np.asarray(a, np.float64) - b) ** 2).sum(-1))


def mend_glitches_naive(points, offsets, labels, among, check, rate):
    """The same rule with plain loops: per pass, every candidate move from one set of
    predictions, then the moves taken nearest first while their points are unchanged."""
    labels = np.array(labels, np.int64)
    T = len(offsets) - 1
    among = [int(a) for a in among]
    reach = max(2, int(round(check.reach_s * rate)))
    for _ in range(check.passes):
        markers = np.full((T, len(among), 3), np.nan)
        holder = {}
        for t in range(T):
            for p in range(offsets[t], offsets[t + 1]):
                if labels[p] >= 0:
                    holder[t, int(labels[p])] = p
                    if labels[p] in among:
                        markers[t, among.index(labels[p])] = points[p]
        pred, pairs = flank_predictions_naive(markers, reach)
        known = pairs >= check.min_pairs
        moves = []
        for t in range(T):
            for s, lab in enumerate(among):
                if not known[t, s]:
                    continue
                b = holder.get((t, lab), -1)
                rb = _dist(points[b], pred[t, s]) if b >= 0 else np.inf
                if rb <= check.swap_above or offsets[t + 1] == offsets[t]:
                    continue
                d = [_dist(points[p], pred[t, s]) for p in range(offsets[t], offsets[t + 1])]
                j = offsets[t] + int(np.argmin(d))
                rj = d[j - offsets[t]]
                if j == b or rj > check.accept or rj > check.gain * rb:
                    continue
                q = int(labels[j])
                if q >= 0 and q not in among:
                    continue
                if q >= 0 and not known[t, among.index(q)]:
                    if not check.take_unpredicted:
                        continue
                    q = -1  # taken from a label without a prediction: the old point is left unlabeled
                elif q >= 0:
                    if b < 0:
                        continue
                    qs = among.index(q)
                    if not rj + _dist(points[b], pred[t, qs]) < check.gain * (rb + _dist(points[j], pred[t, qs])):
                        continue
                moves.append((rj, t, s, b, j, q))
        if not moves:
            break
        changed = set()
        for _, t, s, b, j, q in sorted(moves, key=lambda m: m[:3]):
            if j in changed or b in changed:
                continue
            labels[j] = among[s]
            changed.add(j)
            if b >= 0:
                labels[b] = q
                changed.add(b)
    return labels


def _paths(T, N, rng, speed=0.004, jitter=0.0, spacing=0.03):
    """N markers on smooth curved paths `spacing` apart or more at the start (metres), with
    uniform jitter."""
    start = np.stack([np.arange(N) * spacing, rng.uniform(-0.01, 0.01, N), rng.uniform(-0.01, 0.01, N)], 1)
    t = np.arange(T)[:, None, None]
    vel = rng.normal(0, speed, (N, 3))
    bend = rng.normal(0, speed / 40, (N, 3))
    pos = start[None] + vel[None] * t + bend[None] * t**2 / 2
    return pos + rng.uniform(-jitter, jitter, pos.shape)


def _scrambled(truth, offsets, rng, swap_share, drop_share=0.0):
    """truth with two labels of a frame exchanged in a swap_share of the frames, and one
    dropped in a drop_share of them."""
    labels = truth.copy()
    for t in range(len(offsets) - 1):
        idx = np.arange(offsets[t], offsets[t + 1])
        if len(idx) >= 2 and rng.random() < swap_share:
            a, b = rng.choice(idx, 2, replace=False)
            labels[a], labels[b] = labels[b], labels[a]
        if drop_share and len(idx) and rng.random() < drop_share:
            labels[rng.choice(idx)] = -1
    return labels


def _clean_take(pos, rng):
    """Marker positions (T, N, 3) as a raw take, every marker seen, no ghost: (points, offsets, truth)."""
    return shuffled_frames(pos, rng, n_ghosts=0, drop=0.0, ghost_low=0, ghost_high=0)


def _one_point_per_label_and_frame(labels, offsets):
    for t in range(len(offsets) - 1):
        got = labels[offsets[t]:offsets[t + 1]]
        got = got[got >= 0]
        if len(np.unique(got)) != len(got):
            return False
    return True


@pytest.mark.parametrize("reach", [1, 2, 3])
def test_flank_predictions_match_the_naive_loops(rng, reach):
    markers = rng.normal(size=(40, 5, 3))
    markers[rng.random((40, 5)) < 0.3] = np.nan
    for dtype in (np.float32, np.float64):
        pred, pairs = flank_predictions(markers.astype(dtype), reach)
        want, want_pairs = flank_predictions_naive(markers.astype(dtype), reach)
        np.testing.assert_array_equal(pairs, want_pairs)
        np.testing.assert_allclose(pred, want, rtol=0, atol=1e-12)
        assert np.array_equal(np.isnan(pred), np.isnan(want))


def test_flank_predictions_are_exact_on_straight_paths():
    """Constant velocity: every interpolation gives the true position (never the frame's own)."""
    T = 30
    path = np.array([0.1, -0.2, 0.3]) + np.arange(T)[:, None] * np.array([0.01, 0.002, -0.004])
    markers = path[:, None].copy()
    markers[12] = 5.0  # a glitch at frame 12 does not enter its own prediction
    pred, pairs = flank_predictions(markers, 3)
    np.testing.assert_allclose(pred[12, 0], path[12], atol=1e-12)
    assert pairs[0, 0] == 0 and pairs[1, 0] == 3 and pairs[15, 0] == 9


@pytest.mark.parametrize("config", [dict(), dict(passes=1), dict(gain=1.0, accept=0.02), dict(swap_above=0.0),
                                    dict(reach_s=0.05, min_pairs=1), dict(min_pairs=4, passes=3),
                                    dict(take_unpredicted=False), dict(take_unpredicted=False, min_pairs=4)])
def test_mend_glitches_matches_the_naive_loops(rng, config):
    """Crowded fingertip-like paths (1.2 cm apart, +-4 mm jitter), a third of the markers
    hidden per frame, ghosts beside markers, and neighbours' labels exchanged or dropped in
    most frames: many moves compete for the same points."""
    check = ContinuityCheck(**config)
    for trial in range(3):
        T, N = 60, 6
        pos = _paths(T, N, rng, jitter=0.004, spacing=0.012)
        points, offsets, truth = shuffled_frames(pos, rng, n_ghosts=0, drop=0.3, ghost_low=0, ghost_high=0)
        # A ghost 0.5-2 cm from a seen marker in every second frame.
        frames = [points[offsets[t]:offsets[t + 1]] for t in range(T)]
        labs = [truth[offsets[t]:offsets[t + 1]] for t in range(T)]
        for t in range(0, T, 2):
            if len(frames[t]):
                near = frames[t][rng.integers(len(frames[t]))] + rng.uniform(-0.012, 0.012, 3)
                frames[t] = np.vstack([frames[t], near[None]]).astype(np.float32)
                labs[t] = np.append(labs[t], -1)
        points, truth = np.concatenate(frames), np.concatenate(labs)
        offsets = np.cumsum([0] + [len(f) for f in frames])
        labels = _scrambled(truth, offsets, rng, swap_share=0.7, drop_share=0.2)
        among = np.array([0, 1, 2, 4])  # labels 3 and 5 are not checked
        got = mend_glitches(points, offsets, labels, among, check, 120.0)
        want = mend_glitches_naive(points, offsets, labels, among, check, 120.0)
        np.testing.assert_array_equal(got, want)
        assert _one_point_per_label_and_frame(got, offsets)
        assert (got != labels).sum() > 5  # the check did move labels


def test_short_glitches_are_mended_and_right_labels_stay(rng):
    """Two neighbours exchanging labels for a frame or two, a ghost beside a marker holding its
    label while the marker goes unlabeled, a label missed for a frame: all mended; the right
    labels of jittered paths (grab: +-5 mm per axis) do not move."""
    T, N = 200, 8
    check = ContinuityCheck()
    pos = _paths(T, N, rng, jitter=0.005)
    points, offsets, truth = _clean_take(pos, rng)
    np.testing.assert_array_equal(mend_glitches(points, offsets, truth, np.arange(N), check, 120.0), truth)
    pos = _paths(T, N, rng, jitter=0.002)
    points, offsets, truth = _clean_take(pos, rng)
    wrong = truth.copy()
    planted = []
    for t in range(10, T - 10, 10):
        idx = np.arange(offsets[t], offsets[t + 1])
        kind = (t // 10) % 3
        if kind == 0:  # a one-frame exchange of neighbours
            m = (t // 10) % (N - 1)
            a, b = idx[truth[idx] == m][0], idx[truth[idx] == m + 1][0]
            wrong[a], wrong[b] = truth[b], truth[a]
            planted += [a, b]
        elif kind == 1:  # missed for a frame
            a = idx[truth[idx] == (t // 10) % N][0]
            wrong[a] = -1
            planted.append(a)
        else:  # two frames exchanged
            m = (t // 10) % (N - 1)
            for u in (t, t + 1):
                jdx = np.arange(offsets[u], offsets[u + 1])
                a, b = jdx[truth[jdx] == m][0], jdx[truth[jdx] == m + 1][0]
                wrong[a], wrong[b] = truth[b], truth[a]
                planted += [a, b]
    out = mend_glitches(points, offsets, wrong, np.arange(N), check, 120.0)
    np.testing.assert_array_equal(out, truth)
    # With accept 0 no point is near enough to take a label: nothing moves.
    off = mend_glitches(points, offsets, wrong, np.arange(N), dataclasses.replace(check, accept=0.0), 120.0)
    np.testing.assert_array_equal(off, wrong)
    assert len(planted) > 40


def test_a_ghost_holding_a_label_for_a_frame_gives_it_back(rng):
    T, N = 80, 4
    pos = _paths(T, N, rng)
    points, offsets, truth = _clean_take(pos, rng)
    # A ghost 2 cm from marker 2 in frame 40 holds its label; the marker is unlabeled.
    t = 40
    ghost = pos[t, 2] + np.array([0.0, 0.02, 0.0])
    points = np.insert(points, offsets[t + 1], ghost.astype(np.float32), 0)
    truth = np.insert(truth, offsets[t + 1], -1)
    offsets = offsets + (np.arange(len(offsets)) > t)
    wrong = truth.copy()
    marker = offsets[t] + np.nonzero(truth[offsets[t]:offsets[t + 1]] == 2)[0][0]
    wrong[marker], wrong[offsets[t + 1] - 1] = -1, 2
    out = mend_glitches(points, offsets, wrong, np.arange(N), ContinuityCheck(), 120.0)
    np.testing.assert_array_equal(out, truth)


def test_a_point_goes_to_the_label_that_predicts_it_best():
    """Label 0 is hidden in frame 10 and predicted 9 mm from marker 1's point, which is
    unlabeled there while a ghost 25 mm away holds label 1: label 1, predicted at the point,
    takes it (label 0 comes first in label order, and its move is as allowed)."""
    T = 21
    pos = np.zeros((T, 2, 3))
    pos[:, 0, 0] = 0.0
    pos[:, 1, 0] = 0.009
    pos[:, :, 2] = np.arange(T)[:, None] * 0.002
    points, offsets, labels = [], [0], []
    for t in range(T):
        if t == 10:
            frame, lab = [pos[t, 1], pos[t, 1] + [0.0, 0.025, 0.0]], [-1, 1]
        else:
            frame, lab = [pos[t, 0], pos[t, 1]], [0, 1]
        points += frame
        labels += lab
        offsets.append(len(points))
    points, offsets, labels = np.array(points, np.float32), np.array(offsets), np.array(labels)
    out = mend_glitches(points, offsets, labels, np.arange(2), ContinuityCheck(), 120.0)
    a = offsets[10]
    assert list(out[a:a + 2]) == [1, -1]
    assert (out[:a] == labels[:a]).all() and (out[a + 2:] == labels[a + 2:]).all()


def test_a_label_seen_for_one_frame_gives_up_its_point_only_with_take_unpredicted(rng):
    """Marker 1's point holds label 3 for one frame (label 3 is seen nowhere else, so it has
    no prediction there) while label 1 is missing: with take_unpredicted label 1 takes its
    point back and label 3 goes missing; without it nothing moves."""
    T, N = 40, 3
    pos = _paths(T, N, rng)
    points, offsets, truth = _clean_take(pos, rng)
    t = 20
    marker = offsets[t] + np.nonzero(truth[offsets[t]:offsets[t + 1]] == 1)[0][0]
    wrong = truth.copy()
    wrong[marker] = 3
    np.testing.assert_array_equal(mend_glitches(points, offsets, wrong, np.arange(4), ContinuityCheck(), 120.0), truth)
    np.testing.assert_array_equal(
        mend_glitches(points, offsets, wrong, np.arange(4), ContinuityCheck(take_unpredicted=False), 120.0), wrong)
    # Label 3 not checked at all: never taken, whatever take_unpredicted says.
    np.testing.assert_array_equal(mend_glitches(points, offsets, wrong, np.arange(3), ContinuityCheck(), 120.0), wrong)


def test_labels_outside_among_are_never_taken_nor_moved(rng):
    T, N = 60, 4
    pos = _paths(T, N, rng)
    points, offsets, truth = _clean_take(pos, rng)
    t = 30
    idx = np.arange(offsets[t], offsets[t + 1])
    a, b = idx[truth[idx] == 1][0], idx[truth[idx] == 2][0]
    wrong = truth.copy()
    wrong[a], wrong[b] = 2, 1
    # Label 2 not checked: label 1's marker holds it, so label 1 cannot be exchanged back.
    out = mend_glitches(points, offsets, wrong, np.array([0, 1, 3]), ContinuityCheck(), 120.0)
    np.testing.assert_array_equal(out, wrong)
    out = mend_glitches(points, offsets, wrong, np.arange(N), ContinuityCheck(), 120.0)
    np.testing.assert_array_equal(out, truth)


def test_mend_glitches_does_not_depend_on_point_order(rng):
    T, N = 60, 5
    pos = _paths(T, N, rng, jitter=0.003)
    points, offsets, truth = shuffled_frames(pos, rng, n_ghosts=1, drop=0.1, ghost_low=-0.05, ghost_high=0.2)
    wrong = truth.copy()
    for t in range(5, T - 5, 7):
        idx = np.arange(offsets[t], offsets[t + 1])
        a, b = rng.choice(idx, 2, replace=False)
        wrong[a], wrong[b] = wrong[b], wrong[a]
    out = mend_glitches(points, offsets, wrong, np.arange(N), ContinuityCheck(), 120.0)
    perm = np.concatenate([offsets[t] + rng.permutation(offsets[t + 1] - offsets[t]) for t in range(T)])
    out_perm = mend_glitches(points[perm], offsets, wrong[perm], np.arange(N), ContinuityCheck(), 120.0)
    np.testing.assert_array_equal(out_perm, out[perm])


def test_the_reach_follows_the_frame_rate():
    check = ContinuityCheck()
    assert [check.reach(r) for r in (30, 60, 120, 240)] == [2, 2, 3, 6]


def test_mend_glitches_keeps_the_label_dtype_and_leaves_its_input(rng):
    pos = _paths(20, 3, rng)
    points, offsets, truth = _clean_take(pos, rng)
    labels = truth.astype(np.int32)
    labels[offsets[10]:offsets[11]] = labels[offsets[10]:offsets[11]][::-1]
    before = labels.copy()
    out = mend_glitches(points, offsets, labels, np.arange(3), ContinuityCheck(), 120.0)
    assert out.dtype == np.int32
    np.testing.assert_array_equal(labels, before)
    # Short takes and no labels to check: unchanged.
    np.testing.assert_array_equal(mend_glitches(points[:offsets[2]], offsets[:3], labels[:offsets[2]], np.arange(3),
                                                ContinuityCheck(), 120.0), labels[:offsets[2]])
    np.testing.assert_array_equal(mend_glitches(points, offsets, labels, np.array([], int), ContinuityCheck(), 120.0),
                                  labels)


def test_mend_glitches_rejects_bad_input(rng):
    pos = _paths(10, 3, rng)
    points, offsets, truth = _clean_take(pos, rng)
    c = ContinuityCheck()
    ids = np.arange(3)
    bad = [
        ((points[:, :2], offsets, truth, ids, c, 120.0), "points"),
        ((points, offsets, truth[:-1], ids, c, 120.0), "labels"),
        ((points, offsets, truth.astype(float), ids, c, 120.0), "labels"),
        ((points, offsets, truth - 2, ids, c, 120.0), "labels"),
        ((points, offsets[:-1], truth, ids, c, 120.0), "offsets"),
        ((points, offsets[::-1], truth, ids, c, 120.0), "offsets"),
        ((points, offsets, truth, np.array([0, 0]), c, 120.0), "among"),
        ((points, offsets, truth, np.array([-1]), c, 120.0), "among"),
        ((points, offsets, truth, ids, None, 120.0), "config"),
        ((points, offsets, truth, ids, c, 0.0), "rate"),
        ((points, offsets, truth, ids, c, float("nan")), "rate"),
        ((points, offsets, truth, ids, c, 120.0, 0), "window_frames"),
    ]
    for args, what in bad:
        with pytest.raises(ValueError, match=what):
            mend_glitches(*args)
    for kw in (dict(reach_s=0), dict(reach_s=float("inf")), dict(min_pairs=0), dict(min_pairs=1.5),
               dict(min_pairs=True), dict(swap_above=-0.001), dict(accept=float("nan")), dict(gain=0),
               dict(gain=1.5), dict(passes=0), dict(passes=2.0), dict(before_rigid=1),
               dict(take_unpredicted=None)):
        with pytest.raises(ValueError, match="ContinuityCheck"):
            ContinuityCheck(**kw)


@pytest.mark.parametrize("name", ["KneeltoProne01", "PronetoRun01"])
def test_on_real_captures_right_labels_stay_and_short_glitches_are_mended(shared_data, name):
    """The labeled real captures (240 Hz, another suit): none of their own labels move, and
    nearly every planted one-frame exchange and miss is mended."""
    from romo.eval.metrics import shuffled_cloud
    from romo.io.c3d import read_c3d

    cap = read_c3d(shared_data / "c3d" / "raw" / f"{name}.c3d")
    points, offsets, truth = shuffled_cloud(cap.markers, np.random.default_rng(0))
    N = cap.markers.shape[1]
    check = ContinuityCheck()
    np.testing.assert_array_equal(mend_glitches(points, offsets, truth, np.arange(N), check, cap.rate), truth)
    rng = np.random.default_rng(1)
    wrong = truth.copy()
    for t in range(0, len(offsets) - 1, 10):
        idx = np.arange(offsets[t], offsets[t + 1])
        a, b, c = rng.choice(idx[truth[idx] >= 0], 3, replace=False)
        wrong[a], wrong[b], wrong[c] = truth[b], truth[a], -1
    out = mend_glitches(points, offsets, wrong, np.arange(N), check, cap.rate)
    # measured: 3 of 525 and 3 of 378 planted errors stay
    assert (out != truth).sum() < 0.02 * (wrong != truth).sum()
    assert _one_point_per_label_and_frame(out, offsets)


@pytest.mark.parametrize("window", [1, 7, 19, 40])
def test_windows_of_frames_give_the_labels_of_the_whole_take(rng, window):
    """Frame t depends on frames within passes * R of it alone: any window gives the same."""
    T, N = 90, 6
    pos = _paths(T, N, rng, jitter=0.004, spacing=0.012)
    points, offsets, truth = shuffled_frames(pos, rng, n_ghosts=1, drop=0.2, ghost_low=-0.02, ghost_high=0.08)
    labels = _scrambled(truth, offsets, rng, swap_share=0.6)
    whole = mend_glitches(points, offsets, labels, np.arange(N), ContinuityCheck(), 120.0, window_frames=10**6)
    assert (whole != labels).sum() > 10
    np.testing.assert_array_equal(
        mend_glitches(points, offsets, labels, np.arange(N), ContinuityCheck(), 120.0, window_frames=window), whole)
