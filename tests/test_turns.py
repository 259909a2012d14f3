import numpy as np
import pytest

from romo.labeling.turns import TurnGuard, contested_frames, geodesic_deg, prefer_reference, rotation_jumps
from romo.synth.rotations import axis_angle_to_matrix

HALF_TURN = np.diag([-1.0, -1.0, 1.0])  # about the root's own up axis: back taken for front


def _turning(frames: int, deg_per_frame: float) -> np.ndarray:
    """(T, 3, 3) float64 a body turning steadily about the vertical."""
    angle = np.radians(deg_per_frame) * np.arange(frames)
    return axis_angle_to_matrix(np.c_[np.zeros((frames, 2)), angle]).astype(np.float64)


def _prefer_reference_naive(frames, gain, half_width, windows):
    return np.array([gain[(np.abs(frames - f) <= half_width) & (windows == w)].sum() > 0
                     for f, w in zip(frames, windows)], bool)


def test_geodesic_angles_small_and_half_turns():
    R = _turning(4, 30.0)
    np.testing.assert_allclose(geodesic_deg(R[0], R), [0, 30, 60, 90], atol=1e-6)
    assert geodesic_deg(R[2], R[2] @ HALF_TURN) == pytest.approx(180.0)
    tiny = axis_angle_to_matrix(np.array([[1e-4, 0, 0]])).astype(np.float32)[0]
    assert geodesic_deg(np.eye(3, dtype=np.float32), tiny) < 0.02  # no NaN where the cosine rounds past 1


def test_jumps_pair_consecutive_valid_frames_only():
    R = _turning(10, 1.0)
    R[6:] = R[6:] @ HALF_TURN
    valid = np.ones(10, bool)
    np.testing.assert_array_equal(rotation_jumps(R, valid, 60.0), [[5, 6]])
    valid[5] = False  # the jump is then between frames 4 and 6
    np.testing.assert_array_equal(rotation_jumps(R, valid, 60.0), [[4, 6]])
    assert rotation_jumps(R, valid, 180.0).shape == (0, 2)
    assert rotation_jumps(R[:1], valid[:1], 60.0).shape == (0, 2)


def test_a_turned_stretch_is_contested_against_the_frames_around_it():
    R = _turning(100, 1.0)
    R[30:60] = R[30:60] @ HALF_TURN  # the aligner holds the back for the front in frames 30-59
    frames, refs, windows = contested_frames(R, np.ones(100, bool), TurnGuard(window_s=12 / 120), 120.0)
    # 12 frames on either side of each jump. Jump (29, 30): backward 18-29 against R[30],
    # forward 30-41 against R[29]. Jump (59, 60): backward 48-59 against R[60], forward
    # 60-71 against R[59]. Frames 42-47 lie beyond both windows.
    expected = {**{f: R[30] for f in range(18, 30)}, **{f: R[29] for f in range(30, 42)},
                **{f: R[60] for f in range(48, 60)}, **{f: R[59] for f in range(60, 72)}}
    np.testing.assert_array_equal(frames, sorted(expected))
    np.testing.assert_allclose(refs, np.stack([expected[f] for f in frames]))
    assert refs.dtype == R.dtype
    np.testing.assert_array_equal(windows, np.repeat([0, 1, 2, 3], 12))  # 2 x jump + forward
    # With a longer window the forward side of the first jump ends at frame 60, 31 deg from
    # R[29]; the second jump's backward side finds 30-59 contested already (first kept).
    frames, refs, windows = contested_frames(R, np.ones(100, bool), TurnGuard(window_s=12 / 120 * 5), 120.0)
    expected = {**{f: R[30] for f in range(0, 30)}, **{f: R[29] for f in range(30, 60)},
                **{f: R[59] for f in range(60, 100)}}
    np.testing.assert_array_equal(frames, sorted(expected))
    np.testing.assert_allclose(refs, np.stack([expected[f] for f in frames]))
    np.testing.assert_array_equal(windows, np.repeat([0, 1, 3], [30, 30, 40]))


def test_contested_frames_skip_frames_without_points_and_stop_at_agreement():
    R = _turning(40, 1.0)
    R[10:20] = R[10:20] @ HALF_TURN
    valid = np.ones(40, bool)
    valid[[12, 25]] = False
    frames, _, _ = contested_frames(R, valid, TurnGuard(window_s=1.0, hold_s=0), 120.0)
    # Backward from (9, 10): 9 down to 0 (all 170+ deg from R[10]); forward 10-19 (12 has no
    # points); from (19, 20): forward 20 on, against R[19]: every later frame disagrees, up
    # to the end of the take (25 has no points).
    np.testing.assert_array_equal(frames, [f for f in range(40) if f not in (12, 25)])
    smooth = _turning(40, 2.0)
    assert len(contested_frames(smooth, valid, TurnGuard(), 120.0)[0]) == 0  # no jump, nothing contested


def test_a_blip_that_jumps_back_is_no_reference():
    R = _turning(100, 0.5)
    R[50:53] = R[50:53] @ HALF_TURN  # three frames turned round, then back
    guard = TurnGuard(hold_s=0.1)  # 12 frames at 120 Hz
    frames, refs, windows = contested_frames(R, np.ones(100, bool), guard, 120.0)
    # R[49] and R[53] hold (12 agreeing frames beyond them); R[50] and R[52] do not. So
    # only the blip is contested, against R[49] (the first jump's forward side).
    np.testing.assert_array_equal(frames, [50, 51, 52])
    np.testing.assert_allclose(refs, np.stack([R[49]] * 3))
    np.testing.assert_array_equal(windows, [1, 1, 1])
    # Without the hold, the blip's rotation would contest a whole window before it.
    assert len(contested_frames(R, np.ones(100, bool), TurnGuard(hold_s=0), 120.0)[0]) == 100
    # Near the take's end a side has too few frames to hold.
    R = _turning(40, 0.5)
    R[35:] = R[35:] @ HALF_TURN
    frames, refs, _ = contested_frames(R, np.ones(40, bool), guard, 120.0)
    np.testing.assert_array_equal(frames, np.arange(35, 40))  # forward only, against R[34]
    np.testing.assert_allclose(refs, np.stack([R[34]] * 5))


def test_prefer_reference_sums_the_gain_over_neighbouring_contested_frames(rng):
    for half_width in (0, 1, 6):
        frames = np.sort(rng.choice(200, 80, replace=False))
        gain = rng.normal(0, 1, 80)
        windows = np.sort(rng.integers(0, 4, 80))
        np.testing.assert_array_equal(prefer_reference(frames, gain, half_width, windows),
                                      _prefer_reference_naive(frames, gain, half_width, windows))
        np.testing.assert_array_equal(prefer_reference(frames, gain, half_width),
                                      _prefer_reference_naive(frames, gain, half_width, np.zeros(80)))
    # Two sides of a jump: the first frame of the forward side is not outvoted by the backward side.
    np.testing.assert_array_equal(prefer_reference(np.arange(4), [-5, -5, 1, 1], 2, [0, 0, 1, 1]),
                                  [False, False, True, True])
    # One noisy frame among sure ones follows its neighbours; a tie keeps the frame's own rotation.
    np.testing.assert_array_equal(prefer_reference(np.arange(5), [3, 3, -1, 3, 3], 1), [True] * 5)
    np.testing.assert_array_equal(prefer_reference(np.arange(3), [0.0, 0.0, 0.0], 1), [False] * 3)
    assert prefer_reference(np.zeros(0, np.int64), np.zeros(0), 3).shape == (0,)


@pytest.mark.parametrize("kwargs", [dict(jump_deg=0), dict(jump_deg=200), dict(agree_deg=-1), dict(agree_deg=180),
                                    dict(window_s=0), dict(window_s=np.inf), dict(smooth_s=-0.1)])
def test_turn_guard_rejects_bad_values(kwargs):
    with pytest.raises(ValueError, match="TurnGuard"):
        TurnGuard(**kwargs)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match=r"R \(T, 3, 3\)"):
        contested_frames(np.zeros((5, 3)), np.ones(5, bool), TurnGuard(), 120.0)
    with pytest.raises(ValueError, match="valid"):
        contested_frames(np.tile(np.eye(3), (5, 1, 1)), np.ones(4, bool), TurnGuard(), 120.0)
    with pytest.raises(ValueError, match="one shape"):
        prefer_reference(np.arange(3), np.zeros(4), 1)
    with pytest.raises(ValueError, match="one shape"):
        prefer_reference(np.arange(3), np.zeros(3), 1, np.zeros(2))
    with pytest.raises(ValueError, match="half_width"):
        prefer_reference(np.arange(3), np.zeros(3), -1)


def test_windows_scale_with_the_frame_rate():
    guard = TurnGuard(window_s=3.0, smooth_s=0.05)
    assert guard.window_frames(120.0) == 360 and guard.window_frames(30.0) == 90
    assert guard.smooth_frames(120.0) == 6 and guard.smooth_frames(10.0) == 0
    assert TurnGuard(hold_s=0.1).hold_frames(120.0) == 12 and TurnGuard(hold_s=0).hold_frames(240.0) == 0
