import numpy as np
import pytest

from reference import nearest_fitted_naive, random_rotations
from romo.bodies import default_template
from romo.labeling.hand_refit import HandRefit, refit_hand_frames
from romo.labeling.hands import HandRig, nearest_fitted
from romo.labeling.sides import most_confident_points


@pytest.fixture(scope="module")
def rig():
    return HandRig.from_layout(default_template().layout)


def test_nearest_fitted_matches_a_plain_loop(rng):
    for _ in range(20):
        fitted = rng.random(int(rng.integers(1, 30))) < rng.random()
        reach = int(rng.integers(0, 4))
        got = nearest_fitted(fitted, reach)
        want = nearest_fitted_naive(fitted, reach)
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_array_equal(got[0][got[1]], want[0][want[1]])


def _hand_batch(rig, rng, B=40, n=12):
    """Frames whose first four points are the rest wrist markers turned by random hand
    frames (plus 0.2 mm of noise), the others clutter; confidences sure of the four."""
    R = random_rotations((B,), rng).astype(np.float32)
    pts = rng.normal(0, 0.1, (B, n, 3)).astype(np.float32)
    pts[:, :4] = np.einsum("bij,mj->bmi", R, rig.wrist) + rng.normal(0, 0.0002, (B, 4, 3)) + rng.normal(0, 0.2, (B, 1, 3))
    conf = np.zeros((B, n, 4), np.float32)
    conf[:, np.arange(4), np.arange(4)] = 0.9
    conf[:, 4:] = rng.random((B, n - 4, 4)) * 0.3
    return pts, conf, R


def _refit(pts, conf, fallback, rig, refit, rate, steady_s, steady_deg):
    """refit_hand_frames on the markers found as the pipeline finds them."""
    B, n, _ = pts.shape
    found = most_confident_points(conf.reshape(B * n, 4), np.repeat(np.arange(B), n), pts.reshape(B * n, 3),
                                  np.arange(4), B, refit.min_confidence)
    return refit_hand_frames(found, fallback, rig, refit, rate, steady_s, steady_deg)


def _angles(A, B):
    return np.degrees(np.arccos(np.clip((np.einsum("bij,bij->b", A, B) - 1) / 2, -1, 1)))


def test_refit_recovers_the_hand_frames_of_the_markers_found(rig, rng):
    pts, conf, R = _hand_batch(rig, rng)
    fallback = np.broadcast_to(np.eye(3, dtype=np.float32), R.shape)
    # Steady filter off: the frames are random, not a turning hand.
    got, refitted = _refit(pts, conf, fallback, rig, HandRefit(), 120.0, 0.0, 40.0)
    assert refitted.all() and got.dtype == np.float32
    assert _angles(got, R).max() < 2.0  # 0.2 mm of noise on markers 3-9 cm apart


def test_frames_without_a_sure_fit_borrow_a_neighbours_or_keep_the_fallback(rig, rng):
    pts, conf, R = _hand_batch(rig, rng)
    R[:] = R[0]  # a still hand
    pts[:, :4] = np.einsum("ij,mj->mi", R[0], rig.wrist)[None] + rng.normal(0, 0.0002, (len(R), 4, 3))
    fallback = random_rotations((len(R),), rng).astype(np.float32)
    conf[5:7, :4] *= 0.1  # unsure: within fill_s (6 frames at 120 Hz) of fitted frames
    conf[20:36, [0, 1, 2], [0, 1, 2]] = 0  # only one marker found in 16 frames: beyond reach in the middle
    pts[12, 2] += 0.1  # a wrong pick: the fit's residual is over max_rms
    got, refitted = _refit(pts, conf, fallback, rig, HandRefit(), 120.0, 0.0, 40.0)
    assert refitted[[5, 6, 12, 20, 25, 30, 35]].all()
    assert not refitted[26:30].any()
    np.testing.assert_array_equal(got[26:30], fallback[26:30])
    assert _angles(got[refitted], R[refitted]).max() < 2.0
    # Without the fill, only the frames with a fit of their own.
    got, refitted = _refit(pts, conf, fallback, rig, HandRefit(fill_s=0.0), 120.0, 0.0, 40.0)
    assert not refitted[[5, 6, 12, 20, 35]].any() and refitted[[4, 7, 11, 13, 19, 36]].all()
    np.testing.assert_array_equal(got[~refitted], fallback[~refitted])


def test_the_steady_filter_mends_a_fit_to_swapped_markers(rig, rng):
    pts, conf, R = _hand_batch(rig, rng)
    R[:] = R[0]
    pts[:, :4] = np.einsum("ij,mj->mi", R[0], rig.wrist)[None] + rng.normal(0, 0.0002, (len(R), 4, 3))
    pts[9, [2, 3]] = pts[9, [3, 2]]  # IHAND and OHAND taken for each other: a fit rolled, its residual in reach
    fallback = np.broadcast_to(np.eye(3, dtype=np.float32), R.shape)
    loose = HandRefit(max_rms=0.5)
    got, _ = _refit(pts, conf, fallback, rig, loose, 120.0, 0.0, 40.0)
    assert _angles(got[9:10], R[9:10])[0] > 40.0
    got, _ = _refit(pts, conf, fallback, rig, loose, 120.0, 0.125, 40.0)
    assert _angles(got, R).max() < 2.0


@pytest.mark.parametrize("field, value", [("min_confidence", 1.5), ("min_confidence", -0.1), ("max_rms", 0.0),
                                          ("max_rms", np.inf), ("fill_s", -1.0), ("fill_s", np.nan), ("passes", 0),
                                          ("passes", 1.5), ("passes", True)])
def test_hand_refit_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=f"HandRefit.{field}"):
        HandRefit(**{field: value})
