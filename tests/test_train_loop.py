import dataclasses

import pytest
import torch

from romo.train.loop import LabelerTrainConfig, train_labeler

TINY = LabelerTrainConfig(steps=4, batch_frames=4, width=16, depth=1, k=4, sinkhorn_iters=5, frames_per_take=60,
                          batches_per_take=2, val_every=2, val_frames=8, checkpoint_every=2, seed=3)


@pytest.mark.shared_data
def test_training_resumes_to_the_same_weights(shared_data, tmp_path):
    logs = []
    train_labeler(TINY, shared_data, tmp_path / "a", max_bodies=2, log=logs.append)
    assert any("held-out val_accuracy" in line for line in logs)
    full = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    assert full["step"] == 4 and 0 <= full["metrics"]["val_accuracy"] <= 1
    # Interrupted after 2 steps, then resumed to 4: the same weights.
    train_labeler(dataclasses.replace(TINY, steps=2), shared_data, tmp_path / "b", max_bodies=2, log=logs.append)
    ck = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    ck["config"] = dataclasses.asdict(TINY)  # continue the same run to 4 steps
    torch.save(ck, tmp_path / "b" / "checkpoint.pt")
    train_labeler(TINY, shared_data, tmp_path / "b", max_bodies=2, log=logs.append)
    resumed = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert any("resumed from step 2" in line for line in logs)
    for k, v in full["model"].items():
        torch.testing.assert_close(resumed["model"][k], v, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="another configuration"):
        train_labeler(dataclasses.replace(TINY, lr=0.5), shared_data, tmp_path / "b", max_bodies=2)


@pytest.mark.shared_data
def test_aligner_trains_and_aligns_in_the_pipeline(shared_data, tmp_path):
    import numpy as np

    from romo.bodies import default_template
    from romo.label.model import load_aligner, load_labeler
    from romo.label.pipeline import label_take
    from romo.synth.motion import Motion
    from romo.synth.takes import make_take
    from romo.takes import RawTake

    cfg = dataclasses.replace(TINY, task="aligner", steps=2)
    metrics = train_labeler(cfg, shared_data, tmp_path / "al", max_bodies=2, log=lambda s: None)
    assert 0 <= metrics["val_angle_deg"] <= 180
    aligner = load_aligner(tmp_path / "al" / "checkpoint.pt")
    train_labeler(dataclasses.replace(TINY, steps=1), shared_data, tmp_path / "lab", max_bodies=2, log=lambda s: None)
    net, names = load_labeler(tmp_path / "lab" / "checkpoint.pt")
    with pytest.raises(ValueError, match="not a labeler"):
        load_labeler(tmp_path / "al" / "checkpoint.pt")
    with pytest.raises(ValueError, match="not an aligner"):
        load_aligner(tmp_path / "lab" / "checkpoint.pt")
    t = default_template()
    take = make_take(t, Motion(np.tile(np.eye(3, dtype=np.float32), (20, 52, 1, 1)), np.zeros((20, 3), np.float32), 120.0),
                     "clean", seed=0, sample_actor=False)
    out = label_take(RawTake(take.points, take.offsets, take.rate), net, names, aligner=aligner)
    assert out.markers.shape == (20, 73, 3)
