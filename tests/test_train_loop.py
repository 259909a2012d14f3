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
    assert any("held-out accuracy" in line for line in logs)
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
