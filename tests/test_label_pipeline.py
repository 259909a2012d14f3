import numpy as np
import pytest
import torch

from romo.bodies import default_template
from romo.label.pipeline import LabelConfig, label_take
from romo.nets.labeler import LabelerNet
from romo.synth.motion import Motion
from romo.synth.takes import make_take
from romo.takes import RawTake


class OracleNet(torch.nn.Module):
    """Scores that know the truth (for testing the pipeline around the network): a point's
    true label scores high, a ghost scores low everywhere."""

    def __init__(self, truth_of_points, n_labels):
        super().__init__()
        self.truth = truth_of_points  # dict: rounded position -> label
        self.n = n_labels
        self.dustbin = torch.tensor(0.0)

    def scores(self, points, mask):
        B, n, _ = points.shape
        s = torch.full((B, n, self.n), -4.0)
        for b in range(B):
            for i in range(int(mask[b].sum())):
                lab = self.truth[b][i]
                if lab >= 0:
                    s[b, i, lab] = 6.0
        return torch.zeros(B, n, 4), s


def still_take(frames=40, profile="clean", **kw):
    t = default_template()
    motion = Motion(np.tile(np.eye(3, dtype=np.float32), (frames, 52, 1, 1)), np.zeros((frames, 3), np.float32), 120.0)
    return t, make_take(t, motion, profile, seed=0, sample_actor=False, **kw)


def padded_truth(take, batch):
    out = []
    for t in range(0, take.n_frames, batch):
        for f in range(t, min(take.n_frames, t + batch)):
            out.append(take.labels[take.offsets[f]:take.offsets[f + 1]].tolist())
    return out


def test_pipeline_with_an_oracle_recovers_the_truth():
    t, take = still_take()
    raw = RawTake(take.points, take.offsets, take.rate)
    cfg = LabelConfig(batch_frames=16, use_features=False)
    net = OracleNet(padded_truth(take, 16), 73)
    # the oracle indexes frames globally: shift its table per batch
    net_batches = iter(range(0, take.n_frames, 16))
    orig = net.scores

    def scores(points, mask):
        start = next(net_batches)
        table, net.truth = net.truth, net.truth[start:]
        try:
            return orig(points, mask)
        finally:
            net.truth = table

    net.scores = scores
    out = label_take(raw, net, t.layout.names, cfg)
    np.testing.assert_array_equal(out.point_labels, take.labels)
    np.testing.assert_allclose(out.markers, take.labeled, atol=1e-6)
    assert (out.point_confidence > 0.5).all()


def test_pipeline_shapes_and_constraints_with_an_untrained_net(rng):
    t, take = still_take(frames=30)
    raw = RawTake(take.points, take.offsets, take.rate)
    torch.manual_seed(0)
    net = LabelerNet(73, width=16, depth=1, k=4)
    with torch.no_grad():
        net.labels.mul_(50.0)  # peaked scores: the untrained net commits to (wrong) labels
    for cfg in (LabelConfig(batch_frames=7), LabelConfig(batch_frames=7, use_tracklets=False)):
        out = label_take(raw, net, t.layout.names, cfg)
        assert out.markers.shape == (30, 73, 3) and out.point_labels.shape == (len(raw.points),)
        frame = np.repeat(np.arange(30), np.diff(raw.offsets))
        real = out.point_labels >= 0
        pairs = list(zip(frame[real], out.point_labels[real]))
        assert len(pairs) == len(set(pairs)) and real.any()  # no label twice in a frame
        assert np.isfinite(out.point_confidence).all()
    with pytest.raises(ValueError, match="labels"):
        label_take(raw, net, t.layout.names[:5])
    with pytest.raises(ValueError, match="offsets"):
        RawTake(raw.points, raw.offsets[:-1], 120.0)


@pytest.fixture
def tiny_checkpoint(tmp_path):
    import dataclasses

    from romo.train.loop import LabelerTrainConfig

    cfg = LabelerTrainConfig(width=16, depth=1, k=4, sinkhorn_iters=5)
    torch.manual_seed(0)
    net = LabelerNet(73, 16, 1, 4, 5)
    path = tmp_path / "tiny.pt"
    torch.save({"model": net.state_dict(), "config": dataclasses.asdict(cfg), "step": 0, "metrics": {}}, path)
    return path


@pytest.mark.shared_data
def test_romo_label_runs_on_the_raw_captures(shared_data, tiny_checkpoint, tmp_path, capsys):
    import os

    from romo.cli import main
    from romo.io.c3d import read_c3d

    for name in ("S01_Pronetokneel01_mksrem.c3d", "S09_KneeltoRun02.c3d"):
        src = shared_data / "c3d" / "raw" / name
        before = os.stat(src).st_mtime_ns
        out = tmp_path / name
        assert main(["label", str(src), "-o", str(out), "--model", str(tiny_checkpoint)]) == 0
        cap = read_c3d(out)
        assert len(cap.marker_names) == 73 and cap.n_frames == read_c3d(src).n_frames
        assert os.stat(src).st_mtime_ns == before
    assert main(["label", str(src), "-o", str(src), "--model", str(tiny_checkpoint)]) == 1
    assert main(["label", str(src), "-o", str(tmp_path / "x.c3d")]) == 1
    assert "no trained default model" in capsys.readouterr().err


@pytest.mark.shared_data
def test_romo_eval_label_prints_the_tables(shared_data, tiny_checkpoint, capsys):
    from romo.cli import main

    assert main(["eval", "label", "--model", str(tiny_checkpoint), "--data", str(shared_data), "--profiles", "production",
                 "--takes", "1", "--frames", "40"]) == 0
    out = capsys.readouterr().out
    for row in ("full (tracklets", "without tracklets", "lambda=0", "q=0", "q=2"):
        assert row in out
    assert "body F1" in out and "hand F1" in out


def test_load_labeler_errors(tmp_path):
    from romo.label.model import load_labeler

    (tmp_path / "x.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="cannot read"):
        load_labeler(tmp_path / "x.pt")
    torch.save({"a": 1}, tmp_path / "y.pt")
    with pytest.raises(ValueError, match="not a romo labeler"):
        load_labeler(tmp_path / "y.pt")
