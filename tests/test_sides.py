import numpy as np
import pytest

from romo.bodies import default_template
from romo.labeling.sides import most_confident_points, resolve_sides, side_pairs


def resolve_sides_naive(conf, points, frame, n_frames, pairs, min_reference=0.3, min_mass=0.2, scale=0.01):
    """Frame by frame, pair by pair, as resolve_sides' docstring states it."""
    out = conf.astype(np.float64).copy()
    for f in range(n_frames):
        rows = np.nonzero(frame == f)[0]
        for inner, outer, ref_in, ref_out in pairs:
            refs = []
            for r in (ref_in, ref_out):
                c = conf[rows, r]
                refs.append(points[rows[c.argmax()]] if len(rows) and c.max() >= min_reference else None)
            if refs[0] is None or refs[1] is None:
                continue
            mass = conf[rows, inner] + conf[rows, outer]
            cand = [rows[i] for i in np.argsort(-mass, kind="stable") if mass[i] >= min_mass][:2]
            if not cand:
                continue
            m = [np.linalg.norm(points[x] - refs[1]) - np.linalg.norm(points[x] - refs[0]) for x in cand]
            w = 1 / (1 + np.exp(-(m[0] - (m[1] if len(cand) > 1 else 0.0)) / scale))
            for x, share in zip(cand, (w, 1 - w)):
                total = conf[x, inner] + conf[x, outer]
                out[x, inner], out[x, outer] = total * share, total * (1 - share)
    return out


def _random_case(rng, n_frames=40, per_frame=12, n_labels=20):
    counts = rng.integers(0, per_frame, n_frames)
    frame = np.repeat(np.arange(n_frames), counts)
    conf = rng.dirichlet(np.full(n_labels + 1, 0.3), len(frame))
    # Most frames get each reference finger (labels 2, 3, 6) on a point, and mass on the pairs.
    for label in (2, 3, 6, 0, 1, 4, 5):
        sure = rng.random(len(frame)) < 0.25
        conf[sure, label] += rng.uniform(0.3, 1.0, sure.sum())
    conf = (conf / conf.sum(1, keepdims=True)).astype(np.float32)
    points = rng.normal(0, 0.05, (len(frame), 3)).astype(np.float32)
    pairs = np.array([[0, 1, 2, 3], [4, 5, 6, 3]])
    return conf, points, frame, n_frames, pairs


def test_resolve_sides_matches_the_naive_reference():
    rng = np.random.default_rng(11)
    for _ in range(5):
        conf, points, frame, T, pairs = _random_case(rng)
        got = resolve_sides(conf, points, frame, T, pairs)
        assert (np.abs(got - conf) > 1e-3).any(1).sum() > 10  # the case moves mass
        np.testing.assert_allclose(got, resolve_sides_naive(conf, points, frame, T, pairs), rtol=1e-5, atol=1e-6)
        assert got.dtype == np.float32


def test_resolve_sides_only_moves_mass_within_a_pair():
    rng = np.random.default_rng(12)
    conf, points, frame, T, pairs = _random_case(rng)
    got = resolve_sides(conf, points, frame, T, pairs)
    np.testing.assert_allclose(got[:, 0] + got[:, 1], conf[:, 0] + conf[:, 1], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(got[:, 4] + got[:, 5], conf[:, 4] + conf[:, 5], rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(got[:, 6:], conf[:, 6:])
    np.testing.assert_array_equal(got[:, 2:4], conf[:, 2:4])
    assert not np.shares_memory(got, conf) and (got != conf).any()


def test_resolve_sides_does_not_depend_on_point_order():
    rng = np.random.default_rng(13)
    conf, points, frame, T, pairs = _random_case(rng)
    # no ties in mass or in reference confidence (ties would pick by order)
    perm = rng.permutation(len(frame))
    got = resolve_sides(conf, points, frame, T, pairs)
    np.testing.assert_allclose(resolve_sides(conf[perm], points[perm], frame[perm], T, pairs), got[perm], rtol=1e-6)


def test_swapped_hand_back_markers_are_put_right_by_the_fingers():
    # A right hand at rest: the net has RIHAND and ROHAND swapped (0.8 on the wrong one).
    lay = default_template().layout
    names = list(lay.names)
    pairs = side_pairs(names)
    use = [names.index(n) for n in ("RIHAND", "ROHAND", "RIDX3", "RPNK3", "RIWR", "ROWR", "RTHM3")]
    points = lay.rest_positions[use].astype(np.float32)
    conf = np.zeros((len(use), len(names) + 1), np.float32)
    wrong = {0: "ROHAND", 1: "RIHAND", 4: "ROWR", 5: "RIWR"}
    for row, name in enumerate(("RIHAND", "ROHAND", "RIDX3", "RPNK3", "RIWR", "ROWR", "RTHM3")):
        conf[row, names.index(wrong.get(row, name))] = 0.8
        conf[row, names.index(name)] += 0.1
    got = resolve_sides(conf, points, np.zeros(len(use), np.int64), 1, pairs)
    for row, name in enumerate(("RIHAND", "ROHAND", "RIDX3", "RPNK3", "RIWR", "ROWR", "RTHM3")):
        assert names[got[row, :-1].argmax()] == name
    # Without the little finger the references are incomplete: nothing changes.
    conf[3] = 0
    np.testing.assert_array_equal(resolve_sides(conf, points, np.zeros(len(use), np.int64), 1, pairs), conf)


def test_side_pairs_follow_the_marker_set():
    names = default_template().layout.names
    pairs = side_pairs(names)
    assert pairs.shape == (4, 4)
    assert [names[i] for i in pairs[0]] == ["LIHAND", "LOHAND", "LIDX3", "LPNK3"]
    assert side_pairs([n for n in names if not n.endswith("PNK3")]).shape == (0, 4)
    conf = np.ones((3, 5), np.float32)
    np.testing.assert_array_equal(resolve_sides(conf, np.zeros((3, 3), np.float32), np.zeros(3, np.int64), 1,
                                                side_pairs(["A", "B"])), conf)


@pytest.mark.parametrize("n_points", [0, 1])
def test_resolve_sides_on_tiny_batches(n_points):
    conf = np.full((n_points, 8), 0.5, np.float32)
    got = resolve_sides(conf, np.zeros((n_points, 3), np.float32), np.zeros(n_points, np.int64), 1, np.array([[0, 1, 2, 3]]))
    np.testing.assert_array_equal(got, conf)


def _most_confident_points_naive(conf, frame, points, labels, n_frames, min_confidence):
    """One label and one frame at a time."""
    out = np.full((n_frames, len(labels), 3), np.nan, np.float32)
    for j, m in enumerate(labels):
        for f in range(n_frames):
            rows = np.nonzero(frame == f)[0]
            if len(rows) == 0:
                continue
            c = conf[rows, m]
            top = rows[c == c.max()][-1]  # of tied points, the last
            if conf[top, m] >= min_confidence:
                out[f, j] = points[top]
    return out


@pytest.mark.parametrize("sorted_frames", [True, False])
def test_most_confident_points_match_naive(rng, sorted_frames):
    V, F = 400, 30
    frame = rng.integers(0, F + 5, V)  # some frames without points
    frame = np.sort(frame) if sorted_frames else frame
    conf = rng.random((V, 12)).astype(np.float32)
    conf[rng.random((V, 12)) < 0.3] = 0.5  # ties
    points = rng.normal(size=(V, 3)).astype(np.float32)
    got = most_confident_points(conf, frame, points, [0, 3, 5, 11], F + 5, 0.4)
    np.testing.assert_array_equal(got, _most_confident_points_naive(conf, frame, points, [0, 3, 5, 11], F + 5, 0.4))
    assert most_confident_points(conf, frame, points, [], F, 0.4).shape == (F, 0, 3)
