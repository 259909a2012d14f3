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
    # Interrupted after 3 steps, then resumed to 4: the same weights.
    train_labeler(TINY, shared_data, tmp_path / "b", max_bodies=2, log=logs.append, stop_at=3)
    assert torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["step"] == 3
    train_labeler(TINY, shared_data, tmp_path / "b", max_bodies=2, log=logs.append)
    resumed = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert any("resumed from step 3" in line for line in logs)
    for k, v in full["model"].items():
        torch.testing.assert_close(resumed["model"][k], v, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="another configuration"):
        train_labeler(dataclasses.replace(TINY, lr=0.5), shared_data, tmp_path / "b", max_bodies=2)


@pytest.mark.shared_data
def test_every_task_trains_and_bundles_into_a_model(shared_data, tmp_path):
    import numpy as np

    from romo.cli import main
    from romo.labeling.model import LabelingModel, load_model
    from romo.labeling.pipeline import label_take
    from romo.takes import RawTake
    from tests_helpers import still_take

    for task in ("aligner", "segmenter", "body", "hand", "labeler"):
        metrics = train_labeler(dataclasses.replace(TINY, task=task, steps=2), shared_data, tmp_path / task, max_bodies=2,
                                log=lambda s: None)
        key = "val_angle_deg" if task == "aligner" else "val_accuracy"
        assert 0 <= metrics[key] <= (180 if task == "aligner" else 1)
    ck = {n: str(tmp_path / n / "checkpoint.pt") for n in ("aligner", "segmenter", "body", "hand")}
    out = tmp_path / "model.pt"
    assert main(["bundle", *(f"--{n}={p}" for n, p in ck.items()), "--info", '{"command": "test"}', "-o", str(out)]) == 0
    model = load_model(out)
    assert model.staged and model.info == {"command": "test"} and model.configs["hand"]["trained_steps"] == 2
    take = still_take(frames=20)
    labeled = label_take(RawTake(take.points, take.offsets, take.rate), model)
    assert labeled.markers.shape == (20, 73, 3) and np.isfinite(labeled.point_confidence).all()
    with pytest.raises(ValueError, match="'segmenter' checkpoint where a 'body' one"):
        LabelingModel.from_checkpoints(body=ck["segmenter"])
    assert main(["bundle", "--whole", str(tmp_path / "labeler" / "checkpoint.pt"), "-o", str(tmp_path / "w.pt")]) == 0
    assert not load_model(tmp_path / "w.pt").staged
