import numpy as np
import pytest

from romo.eval.metrics import label_scores, shuffled_cloud, tracklet_purity


def test_label_scores_by_hand():
    true = np.array([0, 1, 2, -1, -1, 3])
    pred = np.array([0, 2, -1, -1, 1, 3])
    s = label_scores(pred, true)
    # TP: points 0, 5; FP: point 1 (wrong label), point 4 (ghost given a label); FN: points 1, 2.
    assert s["precision"] == pytest.approx(2 / 4) and s["recall"] == pytest.approx(2 / 4)
    assert s["f1"] == pytest.approx(0.5) and s["accuracy"] == pytest.approx(3 / 6)
    # Per label: 0 and 3 perfect; 1: FP (point 4) and FN (point 1) -> 0; 2: FP (point 1), FN (point 2) -> 0.
    assert s["macro_f1"] == pytest.approx(0.5)
    hands = label_scores(pred, true, labels_in_part=np.array([2, 3]))
    # In scope: true 2 or 3 (points 2, 5), predicted 2 or 3 (points 1, 5). TP 1 (point 5), FP 1, FN 1.
    assert hands["f1"] == pytest.approx(0.5) and hands["points"] == 3
    assert label_scores(true, true)["f1"] == 1.0
    with pytest.raises(ValueError, match="same shape"):
        label_scores(pred[:2], true)


def test_tracklet_purity_by_hand():
    ids = np.array([0, 0, 0, 1, 1, 2, -1])
    true = np.array([5, 5, 6, 7, 7, 8, 9])
    r = tracklet_purity(ids, true)
    assert r["purity"] == pytest.approx(5 / 6) and r["mean_length"] == pytest.approx(2.0) and r["tracklets"] == 3


def test_shuffled_cloud(rng):
    m = rng.normal(size=(4, 5, 3))
    m[1, 2] = np.nan
    pts, off, lab = shuffled_cloud(m, rng)
    assert off.tolist() == [0, 5, 9, 14, 19]
    np.testing.assert_allclose(pts[off[1]:off[2]][np.argsort(lab[off[1]:off[2]])], m[1, [0, 1, 3, 4]], rtol=1e-6)


def test_tracklet_config_scales_with_rate():
    from romo.labeling.tracklets import TrackletConfig

    cfg = TrackletConfig(window_s=1 / 60)
    assert cfg.window(240) == 4 and cfg.window(120) == 2 and cfg.window(30) == 1
    with pytest.raises(ValueError, match="rate"):
        cfg.window(0)
    with pytest.raises(ValueError, match="TrackletConfig"):
        TrackletConfig(th_pos=0)


@pytest.mark.shared_data
def test_real_capture_tracklets_are_pure(shared_data, capsys):
    from romo.cli import main

    path = shared_data / "c3d" / "raw" / "KneeltoProne01.c3d"
    assert main(["eval", "tracklets", str(path)]) == 0
    out = capsys.readouterr().out
    purity = float(out.split("purity ")[1].split("%")[0])
    length = float(out.split("mean tracklet length ")[1].split(" ")[0])
    assert purity > 99.0 and length > 100  # measured 99.77 %, 418.7 frames (positions only)
