"""The rigid check (romo.labeling.rigid) against frame-by-frame references, plus its
behaviour on a rigid synthetic take: ghosts and swaps rejected, missed markers filled."""
import dataclasses
import warnings

import numpy as np
import pytest

from reference import shuffled_frames

from romo.labeling.rigid import (TAKEOVER_NEIGHBOURS, RigidCheck, RigidPairs, check_labels, labeled_markers, nan_median,
                                 rigid_pairs, swapped_sides)


def _nanmedian(a, axis):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(a, axis)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_nan_median_matches_numpy(rng, dtype, axis):
    a = rng.normal(size=(7, 6, 5)).astype(dtype)
    a[rng.random(a.shape) < 0.4] = np.nan
    a[:, 0, 0] = np.nan  # rows with no finite entry at all
    a[0, :, 1] = np.nan
    got, want = nan_median(a, axis), _nanmedian(a, axis)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got, want, rtol=1e-6 if dtype == np.float32 else 1e-12)


def rigid_pairs_naive(markers, check, voted=None, voted_labels=None, sure=None):
    """Label by label and pair by pair, with np.median; with sure (T, N) bool, a label of
    voted_labels left with fewer than check.sure_partners partners tries again on all the
    frames where both are sure, and keeps what it finds there when that is more."""
    T, N, _ = markers.shape
    step = max(1, -(-T // check.sample_frames))
    sample = markers[::step].astype(np.float64)
    rows = []
    for i in range(N):
        cands = []
        for j in range(N):
            if j == i:
                continue
            d = np.linalg.norm(sample[:, i] - sample[:, j], axis=1)
            d = d[np.isfinite(d)]
            if len(d) < check.min_frames:
                continue
            rest = np.median(d)
            spread = np.median(np.abs(d - rest))
            off = d
            if voted is not None and voted_labels is not None and voted_labels[i] and voted_labels[j]:
                off = np.linalg.norm(sample[:, i] - sample[:, j], axis=1)
                off = off[voted[::step, i] & voted[::step, j] & np.isfinite(off)]
            outside = np.mean(np.abs(off - rest) > check.reject) if len(off) else 0.0
            if off is not d and np.mean(np.abs(d - rest) > check.reject) > check.max_outside_unvoted:
                outside = np.inf
            if rest < check.max_distance and spread < check.max_spread and outside <= check.max_outside:
                cands.append((spread, j, rest))
        if len(cands) < check.sure_partners and sure is not None and voted_labels is not None and voted_labels[i] \
                and check.sure_pairs > 0 and sure[:, i].sum() >= check.min_frames:
            sampled, cands = cands, []
            for j in range(N):
                both = sure[:, i] & sure[:, j]
                d = np.linalg.norm(markers[both, i].astype(np.float64) - markers[both, j], axis=1)
                d = d[np.isfinite(d)]
                if j == i or len(d) < check.min_frames:
                    continue
                rest = np.median(d)
                spread = np.median(np.abs(d - rest))
                if rest < check.max_distance and spread < check.max_spread \
                        and np.mean(np.abs(d - rest) > check.reject) <= check.max_outside:
                    cands.append((spread, j, rest))
            if len(cands) <= len(sampled):
                cands = sampled
        rows.append(sorted(cands)[: check.partners])
    return rows


def _rigid_take(rng, T=120, segments=4, per_segment=4, spread=0.06, jitter=0.001):
    """Markers on `segments` rigid bodies moving and turning at random (T, N, 3), metres,
    each body's markers within `spread` of its centre, segments 0.5 m apart."""
    N = segments * per_segment
    local = rng.uniform(-spread, spread, size=(segments, per_segment, 3))
    out = np.empty((T, N, 3))
    for s in range(segments):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        for t in range(T):
            a = 0.02 * t
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            R = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
            centre = np.array([0.5 * s, 0.0, 1.0]) + 0.005 * t * np.array([1.0, 0.5, 0.0])
            out[t, s * per_segment:(s + 1) * per_segment] = local[s] @ R.T + centre
    return (out + rng.normal(scale=jitter, size=out.shape)).astype(np.float32)


def _cloud(markers, rng, ghosts_per_frame=2, drop=0.1):
    """Shuffled per-frame clouds of the visible markers plus far ghosts: points (P, 3),
    offsets (T + 1,), true labels (P,) int32."""
    points, offsets, truth = shuffled_frames(markers, rng, ghosts_per_frame, drop, [-1, -1, 0], [3, 1, 2])
    return points, offsets, truth.astype(np.int32)


def _one_point_per_label_and_frame(labels, offsets):
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    real = labels >= 0
    pairs = frame[real] * (labels.max() + 1) + labels[real]
    return len(np.unique(pairs)) == len(pairs)


def test_rigid_pairs_match_the_naive_loops(rng):
    markers = _rigid_take(rng, T=90)
    markers[rng.random(markers.shape[:2]) < 0.2] = np.nan
    # Two markers that wander on their segment: never rigid with anything.
    markers[:, 3] += np.sin(np.arange(90) / 5.0)[:, None] * 0.05
    markers[:, 9] += rng.normal(scale=0.03, size=(90, 3))
    for check in (RigidCheck(partners=3, min_frames=20), RigidCheck(partners=8, max_spread=0.003, min_frames=20),
                  RigidCheck(partners=2, sample_frames=40, min_frames=10, max_distance=0.1),
                  RigidCheck(partners=4, min_frames=20, reject=0.004, max_outside=0.2)):
        pairs = rigid_pairs(markers, check)
        want = rigid_pairs_naive(markers, check)
        for i, row in enumerate(want):
            k = len(row)
            assert pairs.valid[i].sum() == k and pairs.valid[i, :k].all()
            np.testing.assert_array_equal(pairs.partners[i, :k], [j for _, j, _ in row])
            np.testing.assert_allclose(pairs.rest[i, :k], [r for _, _, r in row], rtol=1e-5)
    pairs = rigid_pairs(markers, RigidCheck(partners=3, min_frames=20))
    assert not pairs.valid[3].any() and not pairs.valid[9].any()
    # A pair rigid for 70 % of the take and 5 cm off for the rest (a knee bent for a
    # while): a partner only when max_outside allows 30 % of the frames off.
    bent = _rigid_take(rng, T=100, segments=1, per_segment=2)
    bent[70:, 1] += np.float32([0.05, 0.0, 0.0])
    assert not rigid_pairs(bent, RigidCheck(min_frames=20)).valid.any()
    assert rigid_pairs(bent, RigidCheck(min_frames=20, max_outside=0.35)).valid.all()


def test_rigid_pairs_with_votes_match_the_naive_loops(rng):
    markers = _rigid_take(rng, T=90)
    markers[rng.random(markers.shape[:2]) < 0.1] = np.nan
    # 20 % of the frames off for two markers (5 cm): where they are off, they vote for
    # nothing, so only the pairs tested on the voted frames stay rigid.
    markers[:18, [2, 6]] += np.float32([0.05, 0.0, 0.0])
    voted = np.isfinite(markers[..., 0])
    voted[:18, [2, 6]] = False
    voted[rng.random(markers.shape[:2]) < 0.1] = False
    check = RigidCheck(partners=3, min_frames=20)
    for voted_labels in (np.arange(16) < 4, np.ones(16, bool), np.zeros(16, bool)):
        pairs = rigid_pairs(markers, check, voted, voted_labels)
        want = rigid_pairs_naive(markers, check, voted, voted_labels)
        for i, row in enumerate(want):
            k = len(row)
            assert pairs.valid[i].sum() == k and pairs.valid[i, :k].all()
            np.testing.assert_array_equal(pairs.partners[i, :k], [j for _, j, _ in row])
        # Marker 2's pairs (segment 0) pass only where segment 0's labels are voted ones.
        assert pairs.valid[2].any() == bool(voted_labels[:4].all())
        assert pairs.valid[6].any() == bool(voted_labels[4:8].all())
    np.testing.assert_array_equal(rigid_pairs(markers, check, voted, None).valid, rigid_pairs(markers, check).valid)
    with pytest.raises(ValueError, match="voted"):
        rigid_pairs(markers, check, voted[:-1], np.ones(16, bool))
    # Off in over max_outside_unvoted of all frames: out, however the votes fall.
    strict = RigidCheck(partners=3, min_frames=20, max_outside_unvoted=0.15)
    pairs = rigid_pairs(markers, strict, voted, np.ones(16, bool))
    assert not pairs.valid[2].any() and not pairs.valid[6].any()
    want = rigid_pairs_naive(markers, strict, voted, np.ones(16, bool))
    assert [int(v.sum()) for v in pairs.valid] == [len(row) for row in want]


def _seldom_seen(rng, T=150, label=2, seen=45, ghost=50, off=0.03):
    """A rigid take (_rigid_take) whose marker `label` is seen in `seen` frames only, and in
    `ghost` of the others a point `off` metres from its place (a new direction each frame)
    holds its label: markers (T, N, 3) as labeled, the true ones, and the frames of each kind."""
    truth = _rigid_take(rng, T=T)
    order = rng.permutation(T)
    true_frames, ghost_frames = np.sort(order[:seen]), np.sort(order[seen:seen + ghost])
    labeled = truth.copy()
    hidden = np.setdiff1d(np.arange(T), true_frames)
    labeled[hidden, label] = np.nan
    way = rng.normal(size=(ghost, 3))
    labeled[ghost_frames, label] = truth[ghost_frames, label] + off * way / np.linalg.norm(way, axis=1, keepdims=True)
    return labeled, truth, true_frames, ghost_frames


def test_rigid_pairs_with_sure_votes_match_the_naive_loops(rng):
    # Label 2 is seen in 45 of 150 frames and held by a ghost 3 cm off in 50 more: too
    # few sampled frames, and bent pairs over all of them. Its sure frames are the true ones.
    markers, _, true_frames, ghost_frames = _seldom_seen(rng)
    markers[rng.random(markers.shape[:2]) < 0.05] = np.nan
    voted = np.isfinite(markers[..., 0])  # the ghost votes for the label it holds, as the networks' ghosts mostly do
    sure = voted.copy()
    sure[ghost_frames, 2] = False
    sure[rng.random(sure.shape) < 0.1] = False
    every = np.ones(16, bool)
    # Markers 6 and 7 moved together, 5 cm off their segment, in 30 frames where they are
    # unsure (every third frame, as the sample of 50 frames falls): there each keeps the
    # other as a partner and loses some of the rest, which its sure frames give back.
    moved = np.arange(0, 90, 3)
    markers[moved[:, None], [6, 7]] += np.float32([0.05, 0.0, 0.0])
    sure[moved[:, None], [6, 7]] = False
    for check in (RigidCheck(partners=3, min_frames=20, sample_frames=50, sure_partners=1),
                  RigidCheck(partners=4, min_frames=25, sure_partners=1),
                  RigidCheck(partners=3, min_frames=20, sample_frames=50, max_spread=0.002, sure_partners=1),
                  RigidCheck(partners=3, min_frames=20, sample_frames=50), RigidCheck(partners=4, min_frames=25),
                  RigidCheck(partners=2, min_frames=20, sample_frames=50, sure_partners=3)):
        plain = rigid_pairs(markers, check, voted, every)
        assert not plain.valid[2].any()
        for voted_labels in (every, np.arange(16) != 2):
            pairs = rigid_pairs(markers, check, voted, voted_labels, sure)
            want = rigid_pairs_naive(markers, check, voted, voted_labels, sure)
            for i, row in enumerate(want):
                k = len(row)
                assert pairs.valid[i].sum() == k and pairs.valid[i, :k].all()
                np.testing.assert_array_equal(pairs.partners[i, :k], [j for _, j, _ in row])
                np.testing.assert_allclose(pairs.rest[i, :k], [r for _, _, r in row], rtol=1e-5)
            # Label 2 is learned again only when it is a voted label; its partners are
            # its segment's markers (0-3); with sure_partners 1 no other label changes.
            assert pairs.valid[2].any() == bool(voted_labels[2])
            assert set(pairs.partners[2][pairs.valid[2]]) <= {0, 1, 3}
            if check.sure_partners == 1:
                np.testing.assert_array_equal(pairs.valid[np.arange(16) != 2], plain.valid[np.arange(16) != 2])
            else:  # never fewer partners than the sampled frames gave; 6 or 7 gains some
                assert (pairs.valid.sum(1) >= plain.valid.sum(1)).all()
                assert pairs.valid[[6, 7]].sum() > plain.valid[[6, 7]].sum()
        off = dataclasses.replace(check, sure_pairs=0.0)
        np.testing.assert_array_equal(rigid_pairs(markers, off, voted, every, sure).valid, plain.valid)
    # Too few sure frames: nothing is learned again.
    few = sure.copy()
    few[true_frames[15:], 2] = False
    assert not rigid_pairs(markers, RigidCheck(min_frames=20, sample_frames=50), voted, every, few).valid[2].any()
    with pytest.raises(ValueError, match="sure"):
        rigid_pairs(markers, RigidCheck(), voted, every, sure[:-1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_ghost_holding_a_seldom_seen_label_is_rejected_once_sure_votes_give_its_pairs(seed):
    # Marker 2 is seen in 45 of 150 frames; a ghost 6 cm off its place holds its label in
    # 50 others and votes for it too, but never surely. The sampled frames leave label 2
    # without pairs, so nothing checks the ghost; its sure frames give them back.
    rng = np.random.default_rng(seed)
    labeled, _, _, ghost_frames = _seldom_seen(rng, off=0.06)
    points, offsets, pred = _cloud(labeled, rng, drop=0.0)
    points, offsets, pred = _kept(points, offsets, pred, np.isfinite(points[:, 0]))  # the hidden marker's NaN rows out
    frame = np.repeat(np.arange(150), np.diff(offsets))
    on_ghost = (pred == 2) & np.isin(frame, ghost_frames)
    votes = pred.copy()
    sure_votes = np.where(on_ghost, -1, votes)
    every = np.ones(16, bool)
    check = RigidCheck(sample_frames=50)
    out = check_labels(points, offsets, pred, 16, check, votes, every, sure_votes=sure_votes)
    # Distances only: a ghost off across its partners' directions fits them within
    # `reject` (measured: 62-78 % of the ghost's labels dropped on these seeds).
    assert (out[on_ghost] == -1).mean() >= 0.5
    np.testing.assert_array_equal(out[~on_ghost], pred[~on_ghost])  # the right labels stay
    for off in (dict(check=dataclasses.replace(check, sure_pairs=0.0), sure_votes=sure_votes), dict(check=check)):
        kept = check_labels(points, offsets, pred, 16, votes=votes, voted_labels=every, **off)
        np.testing.assert_array_equal(kept, pred)
    # A ghost voted surely is counted in the pairs: they bend again and nothing is learned.
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 16, check, votes, every, sure_votes=votes), pred)


def test_votes_let_the_check_mend_a_long_swap_of_two_crossing_markers(rng):
    # Two segments side by side (knees 15 cm apart); the tracklets swap a marker of each
    # for the first 20 % of the take, longer than max_outside lets a rigid pair be off.
    markers = _rigid_take(rng, T=150, segments=2)
    # Segment 1 beside segment 0, swinging 5 cm to and fro: no pair across them is rigid.
    swing = 0.05 * np.sin(np.arange(150) / 8.0)
    markers[:, 4:] += (np.float32([-0.35, 0.0, 0.0]) + swing[:, None] * np.float32([0.0, 1.0, 0.0]))[:, None]
    points, offsets, truth = _cloud(markers, rng, drop=0.0)
    frame = np.repeat(np.arange(150), np.diff(offsets))
    pred = truth.copy()
    early = frame < 30
    pred[early & (truth == 0)], pred[early & (truth == 4)] = 4, 0
    swapped = early & ((truth == 0) | (truth == 4))
    # Without votes the swapped pairs look bent and the swap stays.
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 8)[swapped], pred[swapped])
    # Every point votes for its own marker (its labeler was right frame by frame).
    mended = check_labels(points, offsets, pred, 8, votes=truth, voted_labels=np.ones(8, bool))
    np.testing.assert_array_equal(mended, truth)
    # Pairs with a label outside voted_labels are tested as without votes.
    others = ~np.isin(np.arange(8), [0, 4])
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 8, votes=truth, voted_labels=others),
                                  check_labels(points, offsets, pred, 8))


def swapped_sides_naive(pairs, mirror, side):
    """Label by label, partner by partner (swapped_sides' rule)."""
    N = len(mirror)

    def wrong(i):
        partners = [p for p, ok in zip(pairs.partners[i], pairs.valid[i]) if ok]
        other = same = 0
        for p in partners:
            if side[i] == 0 or mirror[p] == i or (mirror[p] >= 0 and mirror[p] in partners):
                continue
            other += side[p] == -side[i]
            same += side[p] == side[i]
        return other >= 2 and other > same

    return np.array([mirror[i] >= 0 and wrong(i) and wrong(mirror[i]) for i in range(N)])


def check_labels_naive(points, offsets, labels, n_labels, check, misfit_labels=None, relabel_from=None,
                       mirror=None, side=None):
    """Point by point, then frame by frame and label by label (the module's rules), pass by
    pass. misfit_labels: (N,) bool, the labels a doubtful point (or, with relabel_from
    (N,) bool, a point holding one of those labels) may be moved to (None: any); mirror,
    side (N,) int: the labels' mirrors and sides for the side check."""
    for _ in range(check.passes):
        if check.side_check and mirror is not None:
            pairs = rigid_pairs(labeled_markers(points, offsets, labels, n_labels), check)
            if pairs.valid.any():
                swap = swapped_sides_naive(pairs, mirror, side)
                labels = np.array([mirror[l] if l >= 0 and swap[l] else l for l in labels], labels.dtype)
        labels = _one_pass_naive(points, offsets, labels, n_labels, check, misfit_labels, relabel_from)
    return labels


def _one_pass_naive(points, offsets, labels, n_labels, check, misfit_labels=None, relabel_from=None):
    markers = labeled_markers(points, offsets, labels, n_labels)
    pairs = rigid_pairs(markers, check)
    out = labels.copy()

    def residual(x, t, i, M):
        r = [abs(np.linalg.norm(x.astype(np.float64) - M[t, j]) - rest)
             for j, rest, ok in zip(pairs.partners[i], pairs.rest[i], pairs.valid[i]) if ok and np.isfinite(M[t, j, 0])]
        return (np.median(r) if r else np.nan), len(r)

    T = len(offsets) - 1
    if check.swap_above < np.inf:
        swaps = []
        for t in range(T):
            doubtful = []
            for p in range(offsets[t], offsets[t + 1]):
                if labels[p] >= 0:
                    r, n = residual(points[p], t, labels[p], markers)
                    if n >= 2 and r > check.swap_above:
                        doubtful.append((p, r))
            free = [p for p in range(offsets[t], offsets[t + 1]) if labels[p] < 0]
            for i, (a, r_a) in enumerate(doubtful):
                # with a later doubtful point: the two swap labels; with a free one: it takes a's
                for b, r_b in doubtful[i + 1:] + [(p, None) for p in free]:
                    if np.sum((points[a] - points[b]) ** 2) >= check.max_distance ** 2:
                        continue
                    exchanged = markers.copy()
                    exchanged[t, labels[a]] = points[b]
                    after = residual(points[b], t, labels[a], exchanged)[0]
                    if r_b is not None:
                        exchanged[t, labels[b]] = points[a]
                        after = residual(points[b], t, labels[a], exchanged)[0] + residual(points[a], t, labels[b], exchanged)[0]
                    before = r_a + (r_b or 0.0)
                    if np.isfinite(after) and after < check.swap_gain * before:
                        swaps.append((-(before - after), len(swaps), a, b))
        used = set()
        for _, _, a, b in sorted(swaps):
            if a not in used and b not in used:
                used |= {a, b}
                out[a], out[b] = labels[b], labels[a]
        labels = out.copy()
        markers = labeled_markers(points, offsets, labels, n_labels)
    if check.relabel_held and check.relabel_within > 0 and relabel_from is not None:
        # An unlabeled point or one holding a label of relabel_from, among the holder's
        # nearest, takes a held target label on a strict fit (its own label counted
        # missing) that beats the holder's residual by swap_gain.
        takeovers = []
        for t in range(T):
            frame_points = range(offsets[t], offsets[t + 1])
            for a in frame_points:
                if labels[a] < 0 or (misfit_labels is not None and not misfit_labels[labels[a]]):
                    continue
                r_a, n_a = residual(points[a], t, labels[a], markers)
                if n_a < 2:
                    continue
                nearest = sorted(frame_points, key=lambda p: (np.sum((points[p] - points[a]) ** 2), p))
                for b in nearest[:TAKEOVER_NEIGHBOURS + 1]:  # a itself among them
                    if b == a or (labels[b] >= 0 and not relabel_from[labels[b]]):
                        continue
                    without = markers.copy()
                    if labels[b] >= 0:
                        without[t, labels[b]] = np.nan
                    r_b, n_b = residual(points[b], t, labels[a], without)
                    if n_b >= check.relabel_partners and r_b < check.relabel_within and r_b < check.swap_gain * r_a:
                        takeovers.append((-(r_a - r_b), len(takeovers), a, b))
        used = set()
        for _, _, a, b in sorted(takeovers):
            if a not in used and b not in used:
                used |= {a, b}
                out[b], out[a] = labels[a], -1
        labels = out.copy()
        markers = labeled_markers(points, offsets, labels, n_labels)
    doubtful = {}  # point -> its residual, for the fill from misfits
    for t in range(T):
        for p in range(offsets[t], offsets[t + 1]):
            if labels[p] >= 0:
                r, n = residual(points[p], t, labels[p], markers)
                if n >= 2 and r > check.reject:
                    out[p] = -1
                elif n >= 2 and r > check.swap_above:
                    doubtful[p] = r
    markers = labeled_markers(points, offsets, out, n_labels)
    fills = {}
    for t in range(T):
        # Free: unlabeled, or (fill_from_unchecked) labeled with no partner seen to check it,
        # or (fill_from_misfits) doubtful, with its own residual to beat, or (relabel_within)
        # holding a label of relabel_from and not doubtful, on a strict fit.
        own, relabel = {}, set()
        for p in range(offsets[t], offsets[t + 1]):
            if out[p] < 0 or (check.fill_from_unchecked and residual(points[p], t, out[p], markers)[1] == 0):
                own[p] = np.inf
            elif check.fill_from_misfits and p in doubtful:
                own[p] = doubtful[p]
            elif check.relabel_within > 0 and relabel_from is not None and relabel_from[out[p]] and p not in doubtful:
                own[p] = np.inf
                relabel.add(p)
        claims = []
        for i in range(n_labels):
            n_seen = residual(points[offsets[t]], t, i, markers)[1] if offsets[t + 1] > offsets[t] else 0
            moving = lambda p: np.isfinite(own[p]) or p in relabel  # noqa: E731
            free = [p for p in own if (not moving(p) or misfit_labels is None or misfit_labels[i])
                    and (p not in relabel or n_seen >= check.relabel_partners)]
            if np.isfinite(markers[t, i, 0]) or not free:
                continue
            scored = [(residual(points[p], t, i, markers), p) for p in free]
            if scored[0][0][1] < check.fill_partners:
                continue
            scores = sorted((s[0], p) for s, p in scored)
            best, second = scores[0][0], scores[1][0] if len(scores) > 1 else np.inf
            strict = scores[0][1] not in relabel or best < check.relabel_within
            if (best < check.accept and second >= check.margin * best and best < check.swap_gain * own[scores[0][1]]
                    and strict):
                claims.append((scores[0][1], best, i))
        for p, s, i in sorted(claims, key=lambda c: (c[0], c[1])):
            fills.setdefault(p, i)
    for p, i in fills.items():
        out[p] = i
    return out


def _wandering(markers, label=3, amplitude=0.05):
    """The markers with one of them swinging on its segment (no rigid partner)."""
    out = markers.copy()
    out[:, label] += (amplitude * np.sin(np.arange(len(markers)) / 5.0))[:, None]
    return out


def test_check_labels_matches_the_naive_loops(rng):
    markers = _wandering(_rigid_take(rng, T=80, jitter=0.002))
    points, offsets, truth = _cloud(markers, rng, ghosts_per_frame=3)
    # Labels with errors of every kind: ghosts labeled, markers missed, neighbours swapped,
    # and a marker given the wandering label 3 (whose own marker is missed) while its label
    # goes missing.
    pred = truth.copy()
    given_3 = []
    for t in rng.choice(80, 36, replace=False):
        idx = np.arange(offsets[t], offsets[t + 1])
        real, ghost = idx[(truth[idx] >= 0) & (truth[idx] != 3)], idx[truth[idx] < 0]
        kind = rng.integers(4)
        if kind == 0:
            pred[ghost[0]], pred[real[0]] = pred[real[0]], -1
        elif kind == 1:
            pred[real[:2]] = -1
        elif kind == 2:
            pred[real[0]], pred[real[1]] = pred[real[1]], pred[real[0]]
        else:
            pred[idx[truth[idx] == 3]] = -1
            pred[real[0]] = 3
            given_3.append(real[0])
    some = np.arange(16) % 3 != 0  # the labels a doubtful point may move to, in the last cases
    loose_relabel = RigidCheck(min_frames=20, relabel_within=0.05, relabel_partners=2, accept=0.05, margin=1.0)
    for check, targets, *relabel_from in (
                           (RigidCheck(min_frames=20), None), (RigidCheck(min_frames=20, fill_from_unchecked=False), None),
                           (RigidCheck(partners=3, reject=0.01, accept=0.004, min_frames=20, passes=1), None),
                           (RigidCheck(margin=1.0, accept=0.05, min_frames=20, sample_frames=40, passes=2,
                                       swap_above=np.inf), None),
                           (RigidCheck(min_frames=20, swap_above=0.0, swap_gain=0.9, passes=1), None),
                           (RigidCheck(min_frames=20, fill_partners=3, fill_from_misfits=False), None),
                           (RigidCheck(min_frames=20, fill_partners=1, swap_above=0.001), some),
                           (RigidCheck(min_frames=20, swap_above=0.001, accept=0.05, margin=1.0), None),
                           (loose_relabel, some, ~some), (loose_relabel, None, some),
                           (RigidCheck(min_frames=20, relabel_partners=2), some, np.ones(16, bool))):
        relabel_from = relabel_from[0] if relabel_from else None
        got = check_labels(points, offsets, pred, 16, check, misfit_labels=targets, relabel_from=relabel_from)
        want = check_labels_naive(points, offsets, pred, 16, check, targets, relabel_from)
        np.testing.assert_array_equal(got, want)
        if check is loose_relabel:  # the loose relabelling moves labeled points that the rule without it leaves
            off = dataclasses.replace(check, relabel_within=0.0)
            assert (got != check_labels(points, offsets, pred, 16, off, misfit_labels=targets)).any()
        assert _one_point_per_label_and_frame(got, offsets)
        # The rules are exercised: some labels dropped, some filled, some exchanged, and
        # (fill_from_unchecked) some points taken from the unchecked label 3.
        assert ((got == -1) & (pred >= 0)).any() and ((got >= 0) & (pred == -1)).any()
        assert ((got >= 0) & (pred >= 0) & (got != pred)).any() or check.swap_above == np.inf
        assert (got[given_3] != 3).any() == check.fill_from_unchecked


def _kept(points, offsets, truth, keep):
    """The cloud's points where keep (P,) bool: points, offsets, truth (no frame is emptied)."""
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    counts = np.bincount(frame[keep], minlength=len(offsets) - 1)
    return points[keep], np.r_[0, np.cumsum(counts)].astype(np.int64), truth[keep]


def _hidden_every_sixth_frame(points, offsets, truth, label):
    """The cloud without `label`'s marker in frames 0, 6, 12, ...: points, offsets, truth
    and the frame of each point."""
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    points, offsets, truth = _kept(points, offsets, truth, ~((truth == label) & (frame % 6 == 0)))
    return points, offsets, truth, np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))


def test_a_missing_label_takes_its_marker_back_from_a_label_nothing_checks(rng):
    # Label 3 wanders on its segment, so no pair holds it. In every sixth frame its marker
    # is missed and the marker of label 5 is called 3: label 5, missing, takes it back
    # (its partners 4, 6, 7 say where it is), and label 3 goes missing there.
    markers = _wandering(_rigid_take(rng, T=120))
    points, offsets, truth, frame = _hidden_every_sixth_frame(*_cloud(markers, rng, drop=0.0), label=3)
    pred = truth.copy()
    planted = np.nonzero((truth == 5) & (frame % 6 == 0))[0]
    pred[planted] = 3
    out = check_labels(points, offsets, pred, 16)
    np.testing.assert_array_equal(out, truth)
    assert (out[planted] == 5).all()
    # Off, nothing can check those labels: they stay as they were.
    off = check_labels(points, offsets, pred, 16, RigidCheck(fill_from_unchecked=False))
    np.testing.assert_array_equal(off[planted], 3)
    # A marker that label 3 holds while no label is missing stays (nothing claims it).
    np.testing.assert_array_equal(check_labels(points, offsets, truth, 16), truth)


def test_a_missing_label_takes_its_marker_back_from_a_label_that_misfits_it(rng):
    # Label 2 sits 1.6 cm from label 1 on its segment (a thumb's base beside a hand-back
    # marker). In every sixth frame marker 1 is hidden and marker 2's point is called 1:
    # it fits label 1 worse than swap_above but not past reject, so neither the exchange
    # nor the reject moves it, while label 2, missing, fits it at the jitter's level.
    markers = _rigid_take(rng, T=120)
    along = markers[0, 0] - markers[0, 1]
    markers[:, 2] = markers[:, 1] + 0.016 / np.linalg.norm(along) * (markers[:, 0] - markers[:, 1])
    points, offsets, truth, frame = _hidden_every_sixth_frame(*_cloud(markers, rng, drop=0.0), label=1)
    planted = np.nonzero((truth == 2) & (frame % 6 == 0))[0]
    pred = truth.copy()
    pred[planted] = 1
    out = check_labels(points, offsets, pred, 16)
    np.testing.assert_array_equal(out, truth)
    # Without the fill from misfits, or where label 2 may not take a doubtful point, it stays.
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 16, RigidCheck(fill_from_misfits=False)), pred)
    others = np.arange(16) != 2
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 16, misfit_labels=others), pred)
    np.testing.assert_array_equal(check_labels_naive(points, offsets, pred, 16, RigidCheck()), truth)
    np.testing.assert_array_equal(check_labels_naive(points, offsets, pred, 16, RigidCheck(), others), pred)


def test_a_missing_body_label_takes_its_marker_from_a_finger_label_that_fits_it(rng):
    # Label 19 (a "finger" of segment 3) is never seen: its marker is hidden throughout.
    # Marker 8 (segment 1) carries label 19 in 7 frames out of 10, so 19's pairs are
    # learned from marker 8 and fit it (the hand-back marker holding a hidden thumb
    # marker's label); label 8 is then missing, and its own pairs, learned from the
    # other frames, place its marker on that point within the jitter.
    points, offsets, truth = _cloud(_rigid_take(rng, T=120, per_segment=6), rng, drop=0.0)
    points, offsets, truth = _kept(points, offsets, truth, truth != 19)
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    planted = np.nonzero((truth == 8) & (frame % 10 < 7))[0]
    pred = truth.copy()
    pred[planted] = 19
    body, fingers = np.arange(24) < 18, np.arange(24) >= 18
    out = check_labels(points, offsets, pred, 24, misfit_labels=body, relabel_from=fingers)
    np.testing.assert_array_equal(out, truth)
    np.testing.assert_array_equal(check_labels_naive(points, offsets, pred, 24, RigidCheck(), body, fingers), truth)
    # Without the rule, with too few of label 8's partners (5 in all) to go by, where label
    # 8 is no target or label 19 may not yield, or asked for a fit closer than the
    # jitter (1 mm) allows: it stays.
    for check, targets, yielding in ((RigidCheck(relabel_within=0.0), body, fingers),
                                     (RigidCheck(relabel_partners=6), body, fingers),
                                     (RigidCheck(), body & (np.arange(24) != 8), fingers),
                                     (RigidCheck(), body, fingers & (np.arange(24) != 19)),
                                     (RigidCheck(relabel_within=1e-6), body, fingers)):
        np.testing.assert_array_equal(check_labels(points, offsets, pred, 24, check, misfit_labels=targets,
                                                   relabel_from=yielding), pred)
        np.testing.assert_array_equal(check_labels_naive(points, offsets, pred, 24, check, targets, yielding), pred)
    # Nor without relabel_from (check_labels' default).
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 24, misfit_labels=body), pred)


def _thumb_beside_hand_back(rng, T=120):
    """A take of 24 labels (18 "body", 6 "fingers") where finger marker 19 swings 1.4 cm
    about body marker 8, on no segment (a thumb beside a hand-back marker), the two
    given each other's labels in frames 40-75: points, offsets, truth, pred, stretch
    (P,) bool (the points of those frames)."""
    markers = _rigid_take(rng, T=T, per_segment=6)
    swing = 1.5 * np.sin(np.arange(T) / 4.0)[:, None]
    along = markers[:, 9] - markers[:, 8]
    along /= np.linalg.norm(along, axis=1, keepdims=True)
    normal = np.cross(along, markers[:, 10] - markers[:, 8])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    markers[:, 19] = markers[:, 8] + 0.014 * (np.cos(swing) * normal + np.sin(swing) * np.cross(normal, along))
    points, offsets, truth = _cloud(markers, rng, drop=0.0)
    frame = np.repeat(np.arange(T), np.diff(offsets))
    stretch = (frame >= 40) & (frame < 76)
    pred = truth.copy()
    pred[stretch & (truth == 8)] = 19
    pred[stretch & (truth == 19)] = 8
    return points, offsets, truth, pred, stretch


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_finger_label_gives_way_to_a_strict_fit_of_the_body_label_its_neighbour_holds(seed):
    # Marker 19's point holds label 8 for 36 frames: 1.4 cm off, it fits 8's pairs too
    # well to be doubtful, and 8 is not missing, so only the takeover mends it: marker
    # 8's point, holding 19, fits label 8 strictly and takes it; marker 19's point is
    # left unlabeled (label 19, back on no point, may then go to it by the fill).
    points, offsets, truth, pred, stretch = _thumb_beside_hand_back(np.random.default_rng(seed))
    body, fingers = np.arange(24) < 18, np.arange(24) >= 18
    out = check_labels(points, offsets, pred, 24, misfit_labels=body, relabel_from=fingers)
    np.testing.assert_array_equal(out, check_labels_naive(points, offsets, pred, 24, RigidCheck(), body, fingers))
    eight, nineteen = truth == 8, truth == 19
    assert (out[eight & stretch] == 8).mean() >= 0.5  # where the swing leaves 19's point far enough off
    # Right labels stay, but for a chance fit: in one frame of seed 1, 19's point lies
    # closer to 8's pairs than 8's own point (jittered by 1 mm), and the two change places.
    assert (out[~stretch] != pred[~stretch]).sum() <= 2
    np.testing.assert_array_equal(out[~eight & ~nineteen], pred[~eight & ~nineteen])
    assert _one_point_per_label_and_frame(out, offsets)
    # Without the rule, without relabel_from, where 8 is no target, where 19 may not yield,
    # or asked for a gain the fit does not give: the swap stays.
    for check, targets, yielding in ((RigidCheck(relabel_held=False), body, fingers),
                                     (RigidCheck(relabel_within=0.0), body, fingers),
                                     (RigidCheck(), body & (np.arange(24) != 8), fingers),
                                     (RigidCheck(), body, fingers & (np.arange(24) != 19)),
                                     (RigidCheck(), body, None)):
        got = check_labels(points, offsets, pred, 24, check, misfit_labels=targets, relabel_from=yielding)
        np.testing.assert_array_equal(got[eight & stretch], 19)
        np.testing.assert_array_equal(got, check_labels_naive(points, offsets, pred, 24, check, targets, yielding))
    strict = check_labels(points, offsets, pred, 24, RigidCheck(swap_gain=0.05), misfit_labels=body,
                          relabel_from=fingers)
    assert (strict[eight & stretch] == 8).sum() < (out[eight & stretch] == 8).sum()


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_a_missing_label_takes_its_marker_from_a_neighbour_label_learned_from_it(seed):
    # Marker 8 is hidden in 7 frames out of 10, and there marker 9's point holds label 8
    # (a wrist marker given its hidden neighbour's label): 8's pairs are learned from
    # marker 9 and fit it, while label 9, missing there, fits it strictly by the pairs of
    # its own right frames. With every label allowed to yield (label_batches' relabel_from
    # with RigidCheck.relabel_body), 9 takes its point back and 8 goes missing.
    rng = np.random.default_rng(seed)
    points, offsets, truth = _cloud(_rigid_take(rng, T=120, per_segment=6), rng, drop=0.0)
    frame = np.repeat(np.arange(120), np.diff(offsets))
    points, offsets, truth = _kept(points, offsets, truth, ~((truth == 8) & (frame % 10 < 7)))
    frame = np.repeat(np.arange(120), np.diff(offsets))
    pred = truth.copy()
    pred[(truth == 9) & (frame % 10 < 7)] = 8
    every = np.ones(24, bool)
    out = check_labels(points, offsets, pred, 24, relabel_from=every)
    np.testing.assert_array_equal(out, truth)
    np.testing.assert_array_equal(check_labels_naive(points, offsets, pred, 24, RigidCheck(), None, every), truth)
    # Where 8 may not yield, or without relabel_from: the planted labels stay.
    for yielding in (np.arange(24) != 8, None):
        got = check_labels(points, offsets, pred, 24, relabel_from=yielding)
        assert (got[(truth == 9) & (pred == 8)] == 8).all()
        np.testing.assert_array_equal(got, check_labels_naive(points, offsets, pred, 24, RigidCheck(), None, yielding))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_an_unlabeled_marker_takes_its_label_from_a_near_ghost_that_fits_it_too_well(seed):
    # In every third frame a ghost 1.2 cm off marker 8, across its segment, holds label 8
    # and marker 8's point is unlabeled: the ghost fits 8's pairs too well to be doubtful,
    # so no exchange moves it, but marker 8's point fits them strictly and takes it.
    rng = np.random.default_rng(seed)
    markers = _rigid_take(rng, T=120, per_segment=6)
    points, offsets, truth = _cloud(markers, rng, drop=0.0)
    along = markers[:, 9] - markers[:, 8]
    across = np.cross(along, markers[:, 10] - markers[:, 8])
    ghost = markers[:, 8] + 0.012 * across / np.linalg.norm(across, axis=1, keepdims=True)
    cloud, labels, counts = [], [], np.diff(offsets)
    for t in range(120):
        cloud.append(points[offsets[t]:offsets[t + 1]])
        labels.append(truth[offsets[t]:offsets[t + 1]])
        if t % 3 == 0:
            cloud.append(ghost[t][None])
            labels.append(np.array([-1], np.int32))
            counts[t] += 1
    points, truth = np.concatenate(cloud).astype(np.float32), np.concatenate(labels)
    offsets = np.r_[0, np.cumsum(counts)]
    is_ghost = np.zeros(len(truth), bool)
    is_ghost[offsets[1:][::3] - 1] = True  # each such frame's last point
    frame = np.repeat(np.arange(120), counts)
    pred = truth.copy()
    pred[is_ghost] = 8
    pred[(truth == 8) & (frame % 3 == 0)] = -1
    every = np.ones(24, bool)
    out = check_labels(points, offsets, pred, 24, relabel_from=every)
    np.testing.assert_array_equal(out, check_labels_naive(points, offsets, pred, 24, RigidCheck(), None, every))
    off = check_labels(points, offsets, pred, 24, RigidCheck(relabel_held=False), relabel_from=every)
    assert (off[is_ghost] == 8).all()  # measured: 12-29 of the 40 keep it with the rule
    assert (out[is_ghost] == 8).sum() <= 0.75 * is_ghost.sum()
    assert ((out == 8) == (truth == 8))[~is_ghost & (pred != -1)].all()  # right labels stay
    assert _one_point_per_label_and_frame(out, offsets)


def test_frame_neighbours_match_a_sort_per_frame(rng):
    # Frames of 0 to 12 points, so that some hold fewer than TAKEOVER_NEIGHBOURS + 1.
    from romo.labeling.rigid import _frame_neighbours

    counts = rng.integers(0, 13, size=40)
    offsets = np.r_[0, np.cumsum(counts)]
    points = rng.normal(scale=0.1, size=(offsets[-1], 3)).astype(np.float32)
    frame = np.repeat(np.arange(40), counts)
    got = _frame_neighbours(points, offsets, frame, TAKEOVER_NEIGHBOURS)
    assert got.shape == (len(points), min(TAKEOVER_NEIGHBOURS + 1, counts.max()))
    for p in range(len(points)):
        t = frame[p]
        mine = range(offsets[t], offsets[t + 1])
        want = sorted(mine, key=lambda q: (np.sum((points[q].astype(np.float64) - points[p]) ** 2), q))
        want = want[:TAKEOVER_NEIGHBOURS + 1]
        np.testing.assert_array_equal(got[p][got[p] >= 0], want)


def _sides(N=24):
    """Labels 0-5 the left foot's, 6-11 their mirrors on the right foot; on segment 2 a band
    across the middle (12 <-> 13 and 14 <-> 15 mirrored, 16 and 17 on the midline);
    segment 3 unsided."""
    mirror, side = np.full(N, -1), np.zeros(N, np.int64)
    for a, b in [(i, i + 6) for i in range(6)] + [(12, 13), (14, 15)]:
        mirror[a], mirror[b], side[a], side[b] = b, a, 1, -1
    return mirror, side


def test_swapped_sides_match_the_naive_loops(rng):
    mirror, side = _sides()
    for _ in range(200):
        partners = np.stack([rng.permutation(np.r_[:i, i + 1:24])[:8] for i in range(24)])
        pairs = RigidPairs(partners, np.zeros((24, 8), np.float32), rng.random((24, 8)) < 0.7)
        np.testing.assert_array_equal(swapped_sides(pairs, mirror, side), swapped_sides_naive(pairs, mirror, side))
    # The foot case by hand: 2's partners are the right foot's, 8's the left foot's.
    partners = np.stack([np.r_[:i, i + 1:24][:8] for i in range(24)])
    valid = np.zeros((24, 8), bool)
    partners[2, :5], partners[8, :5] = [6, 7, 9, 10, 11], [0, 1, 3, 4, 5]
    valid[[2, 8], :5] = True
    swap = swapped_sides(RigidPairs(partners, np.zeros((24, 8), np.float32), valid), mirror, side)
    assert set(np.nonzero(swap)[0]) == {2, 8}
    valid[8] = False  # one of the two alone is not enough
    assert not swapped_sides(RigidPairs(partners, np.zeros((24, 8), np.float32), valid), mirror, side).any()


def test_a_left_right_pair_swapped_for_the_whole_take_is_exchanged_back(rng):
    # Segments 0 and 1 are the two feet (labels 0-5 and their mirrors 6-11), segment 2 a
    # band across the middle with mirrored labels beside each other. Labels 2 and 8 are
    # swapped in every frame: their pairs, learned from those labels, fit the swap, so
    # only the sides of their partners tell.
    mirror, side = _sides()
    points, offsets, truth = _cloud(_rigid_take(rng, T=120, per_segment=6), rng, drop=0.0)
    pred = np.where(truth == 2, 8, np.where(truth == 8, 2, truth)).astype(np.int32)
    without = check_labels(points, offsets, pred, 24)
    assert (without[truth == 2] == 8).all() and (without[truth == 8] == 2).all()
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 24, mirror=mirror, side=side), truth)
    np.testing.assert_array_equal(check_labels_naive(points, offsets, pred, 24, RigidCheck(), mirror=mirror, side=side),
                                  truth)
    np.testing.assert_array_equal(check_labels(points, offsets, pred, 24, RigidCheck(side_check=False), mirror=mirror,
                                               side=side), without)
    # The right labels stay: the band's mirrored labels do not count against each other.
    np.testing.assert_array_equal(check_labels(points, offsets, truth, 24, mirror=mirror, side=side),
                                  check_labels(points, offsets, truth, 24))
    # Label 2's marker hidden throughout: label 2 has no points, so no evidence; 8 stays.
    pts, off, wrong = _kept(points, offsets, pred, truth != 2)
    np.testing.assert_array_equal(check_labels(pts, off, wrong, 24, mirror=mirror, side=side),
                                  check_labels(pts, off, wrong, 24))


def test_check_labels_mends_ghosts_misses_and_swaps(rng):
    markers = _rigid_take(rng, T=150)
    points, offsets, truth = _cloud(markers, rng, drop=0.05)
    pred = truth.copy()
    ghost_taken, missed, swapped = [], [], []
    for t in range(0, 150, 5):
        idx = np.arange(offsets[t], offsets[t + 1])
        ghost = idx[truth[idx] < 0]
        # Points whose whole segment is in the frame (the check needs partners to see).
        seen = np.bincount(truth[idx][truth[idx] >= 0] // 4, minlength=4)
        real = [p for p in idx if truth[p] >= 0 and seen[truth[p] // 4] == 4]
        if t % 15 == 0:  # a far ghost takes a marker's label, the marker is called a ghost
            pred[ghost[0]], pred[real[0]] = pred[real[0]], -1
            ghost_taken.append(ghost[0])
            missed.append(real[0])
        elif t % 15 == 5:  # a marker is missed
            pred[real[1]] = -1
            missed.append(real[1])
        else:  # two markers of different segments swap their labels
            a = real[0]
            b = next(p for p in real if truth[p] // 4 != truth[a] // 4)
            pred[a], pred[b] = pred[b], pred[a]
            swapped += [a, b]
    # A ghost 1.2 cm off a marker, away from the rest of its segment, holds its label while
    # the marker is called a ghost (too near to be rejected): the label moves to the marker.
    duplicates, held = [], []
    for t in range(2, 150, 15):
        idx = np.arange(offsets[t], offsets[t + 1])
        seen = np.bincount(truth[idx][truth[idx] >= 0] // 4, minlength=4)
        real = [p for p in idx if truth[p] >= 0 and seen[truth[p] // 4] == 4]
        ghost = idx[truth[idx] < 0][0]
        # The marker farthest from its segment's centre, moved further out.
        away = [points[p] - markers[t, truth[p] // 4 * 4:truth[p] // 4 * 4 + 4].mean(0) for p in real[2:]]
        k = int(np.argmax([np.linalg.norm(v) for v in away]))
        marker = real[2 + k]
        points[ghost] = points[marker] + 0.012 * away[k] / np.linalg.norm(away[k])
        pred[ghost], pred[marker] = truth[marker], -1
        duplicates.append(ghost)
        held.append(marker)
    before = pred.copy()
    out = check_labels(points, offsets, pred, 16, RigidCheck())
    np.testing.assert_array_equal(pred, before)  # the input stays as it was
    assert (out[duplicates] == -1).all()
    np.testing.assert_array_equal(out[held], truth[held])
    assert (check_labels(points, offsets, pred, 16, RigidCheck(swap_above=np.inf))[duplicates] >= 0).all()
    assert (out[ghost_taken] == -1).all()
    np.testing.assert_array_equal(out[missed], truth[missed])
    np.testing.assert_array_equal(out[swapped], truth[swapped])
    np.testing.assert_array_equal(out, truth)
    # Right labels stay right: nothing to mend, nothing changes.
    np.testing.assert_array_equal(check_labels(points, offsets, truth, 16), truth)
    # Off where no pair is rigid (every marker wanders), and on empty or tiny takes.
    loose = markers + rng.normal(scale=0.05, size=markers.shape).astype(np.float32)
    lp, lo, lt = _cloud(loose, rng)
    wrong = lt.copy()
    wrong[lt >= 0] = (lt[lt >= 0] + 1) % 16
    np.testing.assert_array_equal(check_labels(lp, lo, wrong, 16), wrong)
    assert check_labels(np.zeros((0, 3), np.float32), np.zeros(1, np.int64), np.zeros(0, np.int32), 16).shape == (0,)
    np.testing.assert_array_equal(check_labels(points[:10], np.array([0, 10]), truth[:10], 16), truth[:10])


def test_check_labels_does_not_depend_on_point_order(rng):
    markers = _rigid_take(rng, T=100)
    points, offsets, truth = _cloud(markers, rng)
    pred = truth.copy()
    pred[rng.random(len(pred)) < 0.05] = -1
    out = check_labels(points, offsets, pred, 16)
    order = np.concatenate([offsets[t] + rng.permutation(offsets[t + 1] - offsets[t]) for t in range(100)])
    np.testing.assert_array_equal(check_labels(points[order], offsets, pred[order], 16), out[order])


def test_check_labels_rejects_bad_input(rng):
    pts = np.zeros((4, 3), np.float32)
    off = np.array([0, 2, 4])
    lab = np.array([0, 1, 0, 1])
    with pytest.raises(ValueError, match="points"):
        check_labels(pts[:, :2], off, lab, 2)
    with pytest.raises(ValueError, match="labels"):
        check_labels(pts, off, lab[:3], 2)
    with pytest.raises(ValueError, match="offsets"):
        check_labels(pts, np.array([0, 3]), lab, 2)
    with pytest.raises(ValueError, match="offsets"):
        check_labels(pts, np.array([0, 3, 2, 4]), lab, 2)
    with pytest.raises(ValueError, match="labels must lie"):
        check_labels(pts, off, np.array([0, 1, 2, -1]), 2)
    with pytest.raises(ValueError, match="labels must lie"):
        check_labels(pts, off, np.array([0, 1, -2, -1]), 2)
    with pytest.raises(ValueError, match="votes"):
        check_labels(pts, off, lab, 2, votes=lab[:3], voted_labels=np.ones(2, bool))
    with pytest.raises(ValueError, match="votes"):
        check_labels(pts, off, lab, 2, votes=lab.astype(np.float32), voted_labels=np.ones(2, bool))
    with pytest.raises(ValueError, match="voted_labels"):
        check_labels(pts, off, lab, 2, votes=lab, voted_labels=np.ones(3, bool))
    with pytest.raises(ValueError, match="sure_votes"):
        check_labels(pts, off, lab, 2, votes=lab, voted_labels=np.ones(2, bool), sure_votes=lab[:3])
    with pytest.raises(ValueError, match="sure_votes"):
        check_labels(pts, off, lab, 2, votes=lab, voted_labels=np.ones(2, bool), sure_votes=lab.astype(np.float64))
    with pytest.raises(ValueError, match=r"misfit_labels must be \(2,\) bool"):
        check_labels(pts, off, lab, 2, misfit_labels=np.ones(3, bool))
    with pytest.raises(ValueError, match=r"relabel_from must be \(2,\) bool"):
        check_labels(pts, off, lab, 2, relabel_from=np.ones(1, bool))
    with pytest.raises(ValueError, match="give both or neither"):
        check_labels(pts, off, lab, 2, mirror=np.array([1, 0]))
    for mirror, side, what in (([1, 0, -1], [1, -1, 0], r"\(2,\) integers"), ([1.0, 0.0], [1, -1], "integers"),
                               ([1, 1], [1, -1], "two by two"), ([0, -1], [0, 0], "two by two"),
                               ([1, 0], [1, 1], "opposite"), ([-1, -1], [1, 0], "opposite"), ([1, 0], [2, -2], "opposite")):
        with pytest.raises(ValueError, match=what):
            check_labels(pts, off, lab, 2, mirror=np.array(mirror), side=np.array(side))
    for bad in (dict(partners=0), dict(max_spread=0.0), dict(max_distance=-1.0), dict(reject=0.0), dict(accept=-0.1),
                dict(margin=0.5), dict(min_frames=0), dict(sample_frames=0), dict(partners=2.5), dict(passes=0),
                dict(swap_above=-0.01), dict(swap_gain=0.0), dict(swap_gain=1.5),
                dict(max_outside=-0.1), dict(max_outside=1.5), dict(max_outside_unvoted=-0.1),
                dict(max_outside_unvoted=1.5), dict(use_votes=1), dict(fill_from_unchecked=None),
                dict(fill_partners=0), dict(fill_partners=1.5), dict(fill_from_misfits=None),
                dict(relabel_within=-0.001), dict(relabel_within=float("nan")), dict(relabel_partners=0),
                dict(relabel_partners=2.0), dict(side_check=1), dict(sure_pairs=-0.1), dict(sure_pairs=1.5),
                dict(sure_pairs=float("nan")), dict(sure_partners=0), dict(sure_partners=1.5)):
        with pytest.raises(ValueError, match="RigidCheck"):
            RigidCheck(**bad)


@pytest.mark.parametrize("name", ["KneeltoProne01", "PronetoRun01"])
def test_on_real_captures_right_labels_stay_and_wrong_ones_are_mended(shared_data, name):
    """The labeled real captures (another suit, real soft tissue, a kneeling actor): their
    own labels barely change, and most of the errors put into them are mended."""
    from romo.eval.metrics import shuffled_cloud
    from romo.io.c3d import read_c3d

    cap = read_c3d(shared_data / "c3d" / "raw" / f"{name}.c3d")
    points, offsets, truth = shuffled_cloud(cap.markers, np.random.default_rng(0))
    N = cap.markers.shape[1]
    out = check_labels(points, offsets, truth, N)
    assert (out != truth).mean() < 0.002  # measured: 0.10 % and 0.11 %
    # With every label free to yield to a strict fit (label_batches' relabel_from):
    # measured 0.10 % and 0.12 %.
    every = np.ones(N, bool)
    assert (check_labels(points, offsets, truth, N, relabel_from=every) != truth).mean() < 0.002
    # Every label voted, surely: the labels no rigid pair holds (RHAND; RAC too in one
    # capture) bend with everything on all frames as well, so the sure votes change nothing.
    with_votes = check_labels(points, offsets, truth, N, votes=truth, voted_labels=every)
    np.testing.assert_array_equal(check_labels(points, offsets, truth, N, votes=truth, voted_labels=every,
                                               sure_votes=truth), with_votes)
    # In every tenth frame two labels swapped, in every tenth another one missed.
    rng = np.random.default_rng(1)
    wrong = truth.copy()
    T = len(offsets) - 1
    for t in range(0, T, 10):
        idx = np.arange(offsets[t], offsets[t + 1])
        a, b, c = rng.choice(idx[truth[idx] >= 0], 3, replace=False)
        wrong[a], wrong[b], wrong[c] = truth[b], truth[a], -1
    out = check_labels(points, offsets, wrong, N)
    # measured: 0.34 and 0.41 of the planted errors stay (0.39 and 0.44 with fill_partners 3, the
    # eighteenth release's; 0.40 and 0.46 also without fill_from_unchecked; 0.34 and 0.44 with
    # every label free to yield to a strict fit)
    assert (out != truth).sum() < 0.5 * (wrong != truth).sum()
    assert (check_labels(points, offsets, wrong, N, relabel_from=every) != truth).sum() < 0.5 * (wrong != truth).sum()
    assert _one_point_per_label_and_frame(out, offsets)
    # The side check, with the mirrors their names give, changes none of their own labels
    # and exchanges back left/right pairs swapped for the whole take (measured: heels,
    # radius and thigh markers all, ankles 99.9 % and 98.6 %; not the head's LHD / RHD,
    # whose segment spans both sides).
    from romo.labeling.pipeline import mirror_labels

    mirror, side = mirror_labels(cap.marker_names)
    np.testing.assert_array_equal(check_labels(points, offsets, truth, N, mirror=mirror, side=side),
                                  check_labels(points, offsets, truth, N))
    for left, right in (("LHEE", "RHEE"), ("LRAD", "RRAD"), ("LTHPA", "RTHPA"), ("LANL", "RANL")):
        i, j = cap.marker_names.index(left), cap.marker_names.index(right)
        pair = (truth == i) | (truth == j)
        swapped = np.where(truth == i, j, np.where(truth == j, i, truth)).astype(np.int32)
        out = check_labels(points, offsets, swapped, N, mirror=mirror, side=side)
        assert (out[pair] == truth[pair]).mean() > 0.98


def test_a_label_given_up_to_a_free_point_leaves_no_trace(rng):
    # A ghost 10 cm off a marker holds its label (its residual over the reject threshold)
    # while the marker is free; a free duplicate sits 1 mm off the last label's marker.
    # The label moves to the marker, the ghost ends free, and nothing else changes: the
    # last label keeps its one point (the duplicate stays free).
    markers = _rigid_take(rng, T=60)
    points, offsets, truth = _cloud(markers, rng, drop=0.0)
    pred = truth.copy()
    for t in range(0, 60, 12):  # a twelfth of the frames: label 2's pairs stay rigid
        idx = np.arange(offsets[t], offsets[t + 1])
        ghosts = idx[truth[idx] < 0]
        holder, marker = ghosts[0], idx[truth[idx] == 2][0]
        pred[holder], pred[marker] = 2, -1
        points[holder] = points[marker] + np.float32([0.1, 0.0, 0.0])
        points[ghosts[1]] = points[idx[truth[idx] == 15][0]] + np.float32([0.001, 0.0, 0.0])
    out = check_labels(points, offsets, pred, 16)
    assert _one_point_per_label_and_frame(out, offsets)
    np.testing.assert_array_equal(out, truth)


def rigid_residuals_naive(points, frames, labels, markers, partners, rest, moved_labels=None, moved_points=None):
    """Point by point, partner by partner, in float64."""
    median, seen = np.full(len(points), np.nan), np.zeros(len(points), np.int64)
    for m, (x, t, l) in enumerate(zip(points.astype(np.float64), frames, labels)):
        r = []
        for j, d in zip(partners[l], rest[l]):
            if j < 0:
                continue
            p = moved_points[m] if moved_labels is not None and moved_labels[m] == j else markers[t, j]
            if not np.isnan(p[0]):
                r.append(abs(np.linalg.norm(x - p) - d))
        seen[m] = len(r)
        median[m] = np.median(r) if r else np.nan
    return median, seen


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_rigid_residuals_kernel_matches_the_naive_loops(rng, dtype):
    from romo import kernels

    T, N, K, M = 7, 9, 4, 300
    markers = rng.normal(size=(T, N, 3)).astype(dtype)
    markers[rng.random((T, N)) < 0.3] = np.nan
    partners = rng.integers(-1, N, size=(N, K))
    rest = rng.uniform(0.05, 1.0, size=(N, K)).astype(dtype)
    points = rng.normal(size=(M, 3)).astype(dtype)
    frames, labels = rng.integers(0, T, M), rng.integers(0, N, M)
    moved_labels, moved_points = rng.integers(-1, N, M), rng.normal(size=(M, 3)).astype(dtype)
    tol = 1e-5 if dtype == np.float32 else 1e-12
    for moved in ((None, None), (moved_labels, moved_points)):
        got, seen = kernels.rigid_residuals(points, frames, labels, markers, partners, rest, *moved)
        want, want_seen = rigid_residuals_naive(points, frames, labels, markers, partners, rest, *moved)
        assert got.dtype == dtype and seen.dtype == np.int64
        np.testing.assert_array_equal(seen, want_seen)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_allclose(got, want, atol=tol)
    assert (seen == 0).any() and (seen >= 2).any()  # both cases occur
    bad = dict(points=points, frames=frames, labels=labels, markers=markers, partners=partners, rest=rest)
    for key, value, message in (("frames", frames + T, "frames"), ("labels", labels - N - 1, "labels"),
                                ("partners", partners + N, "partners"), ("points", points[:, :2], "points"),
                                ("rest", rest[:, :2], "rest"), ("markers", markers.astype(np.float16), "markers")):
        with pytest.raises(ValueError, match=message):
            kernels.rigid_residuals(**{**bad, key: value})
    loose = rest.copy()
    loose[partners < 0] = np.nan  # no partner there: not read
    np.testing.assert_array_equal(kernels.rigid_residuals(**{**bad, "rest": loose})[0],
                                  kernels.rigid_residuals(**bad)[0])
    loose[partners >= 0] = np.nan
    with pytest.raises(ValueError, match="rest"):
        kernels.rigid_residuals(**{**bad, "rest": loose})
    with pytest.raises(ValueError, match="both or neither"):
        kernels.rigid_residuals(**bad, moved_labels=moved_labels)
    with pytest.raises(ValueError, match="points"):
        kernels.rigid_residuals(**{**bad, "points": np.where(points > 2, np.nan, points)})
