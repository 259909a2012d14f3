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
    assert any("train val_accuracy" in line for line in logs)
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
    # A checkpoint saved before a configuration field existed resumes with its default.
    state = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    del state["config"]["body_finger_share"]
    state["step"] = 3
    torch.save(state, tmp_path / "b" / "checkpoint.pt")
    logs.clear()
    train_labeler(TINY, shared_data, tmp_path / "b", max_bodies=2, log=logs.append)
    assert any("resumed from step 3" in line for line in logs)


@pytest.mark.parametrize("field", ["body_finger_share", "hand_wrist_share", "hand_ghost_share", "procedural_fingers",
                                   "finger_mix"])
@pytest.mark.parametrize("share", [-0.1, 1.5, float("nan")])
def test_shares_are_shares(field, share):
    with pytest.raises(ValueError, match=field):
        LabelerTrainConfig(**{field: share})


@pytest.mark.shared_data
def test_every_task_trains_and_bundles_into_a_model(shared_data, tmp_path):
    import numpy as np

    from romo.cli import main
    from romo.labeling.model import LabelingModel, load_model
    from romo.labeling.pipeline import label_take
    from romo.takes import RawTake
    from tests_helpers import still_take

    for task in ("aligner", "segmenter", "body", "hand", "hand_aligner", "labeler"):
        own = {"hand_frame": "own"} if task == "hand" else {}
        metrics = train_labeler(dataclasses.replace(TINY, task=task, steps=2, **own), shared_data, tmp_path / task,
                                max_bodies=2, log=lambda s: None)
        key = "val_angle_deg" if "aligner" in task else "val_accuracy"
        assert 0 <= metrics[key] <= (180 if "aligner" in task else 1)
    ck = {n: str(tmp_path / n / "checkpoint.pt") for n in ("aligner", "segmenter", "body", "hand", "hand_aligner")}
    out = tmp_path / "model.pt"
    assert main(["bundle", *(f"--{n.replace('_', '-')}={p}" for n, p in ck.items()), "--info", '{"command": "test"}',
                 "-o", str(out)]) == 0
    model = load_model(out)
    assert model.staged and model.info == {"command": "test"} and model.configs["hand"]["trained_steps"] == 2
    assert model.hand_aligner is not None and model.hand_aligner.axes == (0, 1) and model.hand_frame == "own"
    take = still_take(frames=20)
    labeled = label_take(RawTake(take.points, take.offsets, take.rate), model)
    assert labeled.markers.shape == (20, 73, 3) and np.isfinite(labeled.point_confidence).all()
    with pytest.raises(ValueError, match="'segmenter' checkpoint where a 'body' one"):
        LabelingModel.from_checkpoints(body=ck["segmenter"])
    assert main(["bundle", "--whole", str(tmp_path / "labeler" / "checkpoint.pt"), "-o", str(tmp_path / "w.pt")]) == 0
    assert not load_model(tmp_path / "w.pt").staged


@pytest.mark.shared_data
def test_a_run_can_start_from_another_runs_weights(shared_data, tmp_path):
    logs = []
    train_labeler(TINY, shared_data, tmp_path / "a", max_bodies=2, log=logs.append)
    first = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["model"]
    init = str(tmp_path / "a" / "checkpoint.pt")
    cfg = dataclasses.replace(TINY, steps=1, init_from=init, lr=1e-12)
    train_labeler(cfg, shared_data, tmp_path / "b", max_bodies=2, log=logs.append)
    assert any(f"initialised from {init} (step 4)" in line for line in logs)
    tuned = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["model"]
    for k, v in first.items():  # one step at a vanishing learning rate: still the first run's weights
        torch.testing.assert_close(tuned[k], v, rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError, match="not a 'segmenter' checkpoint"):
        train_labeler(dataclasses.replace(cfg, task="segmenter"), shared_data, tmp_path / "c", max_bodies=2)
    with pytest.raises(ValueError, match="do not fit"):
        train_labeler(dataclasses.replace(cfg, width=8), shared_data, tmp_path / "d", max_bodies=2)


@pytest.mark.shared_data
def test_a_hand_run_with_wrist_labels_starts_from_one_without(shared_data, tmp_path):
    hand = dataclasses.replace(TINY, task="hand", hand_frame="own", hand_wrist_share=1.0, steps=2)
    train_labeler(hand, shared_data, tmp_path / "a", max_bodies=2, log=lambda _: None)
    first = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["model"]
    assert first["labels"].shape[0] == 10
    cfg = dataclasses.replace(hand, steps=1, lr=1e-12, hand_wrist_labels=True, init_from=str(tmp_path / "a" / "checkpoint.pt"))
    train_labeler(cfg, shared_data, tmp_path / "b", max_bodies=2, log=lambda _: None)
    grown = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["model"]
    assert grown["labels"].shape[0] == 14
    torch.testing.assert_close(grown["labels"][:10], first["labels"], rtol=1e-4, atol=1e-6)
    for k, v in first.items():
        if k != "labels":
            torch.testing.assert_close(grown[k], v, rtol=1e-4, atol=1e-6)


@pytest.mark.shared_data
def test_a_deeper_run_starts_as_the_shallower_net(shared_data, tmp_path):
    from romo.train.loop import build_model

    train_labeler(TINY, shared_data, tmp_path / "a", max_bodies=2, log=lambda _: None)
    init = str(tmp_path / "a" / "checkpoint.pt")
    first = torch.load(init, weights_only=False)["model"]
    deeper = dataclasses.replace(TINY, steps=1, lr=1e-12, depth=2, init_from=init)
    train_labeler(deeper, shared_data, tmp_path / "b", max_bodies=2, log=lambda _: None)
    grown = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["model"]
    assert set(first) < set(grown)
    for k, v in first.items():
        torch.testing.assert_close(grown[k], v, rtol=1e-4, atol=1e-6)
    # the added blocks add nothing yet: the same scores as the shallower net on a cloud
    torch.manual_seed(0)
    shallow, deep = build_model(TINY), build_model(deeper)
    shallow.load_state_dict(first)
    deep.load_state_dict(grown)
    pts = torch.randn(3, 20, 3) * 0.3
    mask = torch.arange(20)[None] < torch.tensor([[20], [12], [5]])
    with torch.no_grad():
        (fa, sa), (fb, sb) = shallow.scores(pts, mask), deep.scores(pts, mask)
    torch.testing.assert_close(sb, sa, rtol=1e-4, atol=1e-4)
    assert any(grown[k].abs().sum() > 0 for k in grown if k.startswith("encoder.blocks.2."))  # not all zeroed


def test_hand_takes_must_be_positive():
    with pytest.raises(ValueError, match="hand_takes"):
        LabelerTrainConfig(hand_takes=0)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf")])
def test_weight_decay_is_checked(bad):
    with pytest.raises(ValueError, match="weight_decay"):
        LabelerTrainConfig(weight_decay=bad)


def test_weight_decay_shrinks_the_weight_matrices_alone():
    from romo.train.loop import build_model, optimizer

    cfg = LabelerTrainConfig(task="hand", width=8, depth=1, k=4, hand_wrist_labels=True)
    torch.manual_seed(0)
    model = build_model(cfg)
    assert type(optimizer(model, cfg)) is torch.optim.Adam  # 0: Adam, as the releases were trained (AdamW is a subclass)
    opt = optimizer(model, dataclasses.replace(cfg, weight_decay=0.1, lr=0.5))
    assert type(opt) is torch.optim.AdamW
    before = {n: q.detach().clone() for n, q in model.named_parameters()}
    for q in model.parameters():
        q.grad = torch.zeros_like(q)  # no gradient: only the decay moves a weight
    opt.step()
    for name, q in model.named_parameters():
        expected = before[name] * (1 - 0.5 * 0.1) if q.ndim >= 2 else before[name]
        torch.testing.assert_close(q.detach(), expected, msg=name)
    assert any(q.ndim < 2 for q in model.parameters()) and any(q.ndim >= 2 for q in model.parameters())


@pytest.mark.parametrize("bad", [-0.1, 1.0, float("nan")])
def test_dropout_is_checked(bad):
    with pytest.raises(ValueError, match="dropout"):
        LabelerTrainConfig(dropout=bad)


@pytest.mark.parametrize("task", ["hand", "segmenter", "hand_aligner"])
def test_dropout_acts_in_training_alone(task):
    """A net with dropout: two training-mode passes differ, eval mode is the same net as
    without dropout (same parameters, same outputs): a model bundled from such a run
    labels as that net would without it (romo.labeling.model puts its nets in eval mode)."""
    from romo.train.loop import build_model

    cfg = LabelerTrainConfig(task=task, width=16, depth=1, k=4)
    torch.manual_seed(0)
    plain = build_model(cfg)
    torch.manual_seed(0)
    dropped = build_model(dataclasses.replace(cfg, dropout=0.3))
    assert plain.state_dict().keys() == dropped.state_dict().keys()
    for a, b in zip(plain.state_dict().values(), dropped.state_dict().values()):
        torch.testing.assert_close(a, b)
    g = torch.Generator().manual_seed(1)
    points = torch.randn(3, 20, 3, generator=g) * 0.1
    mask = torch.ones(3, 20, dtype=torch.bool)
    mask[1, 15:] = False

    def out(net):
        """The net's output: the hand net's log assignment, the segmenter's logits, the hand aligner's M."""
        if task == "hand_aligner":
            return net.predict(points, mask)[0]
        return net(points, mask)[-1] if task == "hand" else net(points, mask)

    with torch.no_grad():
        dropped.train()
        first, second = out(dropped), out(dropped)
        assert not torch.allclose(first, second)
        dropped.eval(), plain.eval()
        torch.testing.assert_close(out(dropped), out(plain))


@pytest.mark.shared_data
def test_a_run_can_start_from_a_shipped_models_net(shared_data, tmp_path):
    from romo.labeling.model import DEFAULT_MODEL, LabelingModel, load_model

    shipped = load_model()
    size = {k: shipped.configs["hand"][k] for k in ("width", "depth", "hand_frame", "hand_wrist_labels")}
    logs = []
    cfg = dataclasses.replace(TINY, task="hand", k=16, sinkhorn_iters=20, steps=1, lr=1e-12, init_from=str(DEFAULT_MODEL), **size)
    train_labeler(cfg, shared_data, tmp_path / "h", max_bodies=2, log=logs.append)
    assert any(f"initialised from {DEFAULT_MODEL} (step {shipped.configs['hand']['trained_steps']})" in s for s in logs)
    tuned = torch.load(tmp_path / "h" / "checkpoint.pt", weights_only=False)["model"]
    for k, v in shipped.hand.state_dict().items():
        torch.testing.assert_close(tuned[k], v, rtol=1e-4, atol=1e-6)
    # and a release's nets bundle again into the same model, configurations included
    again = LabelingModel.from_checkpoints(**{n: DEFAULT_MODEL for n in ("aligner", "segmenter", "body", "hand", "hand_aligner")})
    for name in ("aligner", "segmenter", "body", "hand", "hand_aligner"):
        assert again.configs[name] == shipped.configs[name]
        for k, v in getattr(shipped, name).state_dict().items():
            assert torch.equal(getattr(again, name).state_dict()[k], v)
    with pytest.raises(ValueError, match="without a 'whole' net"):
        LabelingModel.from_checkpoints(whole=DEFAULT_MODEL)


@pytest.mark.shared_data
def test_takes_with_procedural_fingers_and_more_hand_takes(shared_data):
    import numpy as np

    from romo.synth.motion import finger_joint_indices, random_full_body_motion
    from romo.train.loop import TakeSource

    four = TakeSource(shared_data, held_out=False, max_bodies=2)
    six = TakeSource(shared_data, held_out=False, max_bodies=2, hand_takes=6)
    assert [len(four.hands[s]) for s in ("left", "right")] == [4, 4]
    assert [len(six.hands[s]) for s in ("left", "right")] == [6, 6]
    # procedural_fingers 0 draws the takes as before; 1 moves every hand procedurally
    same = TakeSource(shared_data, held_out=False, max_bodies=2, procedural_fingers=0.0)
    assert np.array_equal(four.take(5, "production", 60).points, same.take(5, "production", 60).points)
    sk = four.template.skeleton
    fingers = np.r_[finger_joint_indices(sk, "left"), finger_joint_indices(sk, "right")]
    body = np.setdiff1d(np.arange(sk.n_joints), fingers)
    for seed in range(3):
        manip = random_full_body_motion(sk, four.bodies, four.hands, np.random.default_rng(seed))
        proc = random_full_body_motion(sk, four.bodies, four.hands, np.random.default_rng(seed), procedural_share=1.0)
        none = random_full_body_motion(sk, four.bodies, {}, np.random.default_rng(seed))
        assert manip.n_frames == proc.n_frames
        assert not np.allclose(manip.local_rot[:, fingers], proc.local_rot[:, fingers], atol=1e-3)
        # the body is the same motion either way (its draws come first)
        np.testing.assert_allclose(proc.local_rot[:, body], manip.local_rot[:, body], atol=1e-6)
        assert none.n_frames == proc.n_frames
    with pytest.raises(ValueError, match="procedural_fingers"):
        TakeSource(shared_data, held_out=False, max_bodies=1, procedural_fingers=1.5)
    with pytest.raises(ValueError, match="hand_takes"):
        TakeSource(shared_data, held_out=False, max_bodies=1, hand_takes=0)


@pytest.mark.shared_data
def test_takes_with_mirrored_and_mixed_fingers(shared_data):
    import numpy as np

    from romo.synth.motion import finger_joint_indices, mirror, random_full_body_motion
    from romo.train.loop import TakeSource

    plain = TakeSource(shared_data, held_out=False, max_bodies=2, hand_takes=2)
    wide = TakeSource(shared_data, held_out=False, max_bodies=2, hand_takes=2, hand_mirror=True, finger_mix=1.0)
    sk = plain.template.skeleton
    # each side draws from its own takes, then from the other side's mirrored
    assert [len(wide.hands[s]) for s in ("left", "right")] == [4, 4]
    right_as_left = mirror(plain.hands["right"][0], sk)
    np.testing.assert_array_equal(wide.hands["left"][2].local_rot, right_as_left.local_rot)
    left, right = finger_joint_indices(sk, "left"), finger_joint_indices(sk, "right")
    assert not np.allclose(right_as_left.local_rot[:, left], np.eye(3), atol=1e-3)
    np.testing.assert_allclose(right_as_left.local_rot[:, right], np.broadcast_to(np.eye(3), (len(right_as_left.local_rot), 15, 3, 3)), atol=1e-6)
    # finger_mix 0 leaves every draw as it was; 1 changes the fingers and nothing else
    same = TakeSource(shared_data, held_out=False, max_bodies=2, hand_takes=2, finger_mix=0.0)
    assert np.array_equal(plain.take(5, "production", 60).points, same.take(5, "production", 60).points)
    body = np.setdiff1d(np.arange(sk.n_joints), np.r_[left, right])
    for seed in range(3):
        a = random_full_body_motion(sk, plain.bodies, plain.hands, np.random.default_rng(seed))
        b = random_full_body_motion(sk, plain.bodies, plain.hands, np.random.default_rng(seed), finger_mix=1.0)
        np.testing.assert_array_equal(a.local_rot[:, body], b.local_rot[:, body])
        assert not np.allclose(a.local_rot[:, left], b.local_rot[:, left], atol=1e-3)
    with pytest.raises(ValueError, match="finger_mix"):
        TakeSource(shared_data, held_out=False, max_bodies=1, finger_mix=2.0)
    # finger_flex_deg the same way: 0 as before; above 0 the fingers of hands moved by takes
    same = TakeSource(shared_data, held_out=False, max_bodies=2, hand_takes=2, finger_flex_deg=0.0)
    assert np.array_equal(plain.take(5, "production", 60).points, same.take(5, "production", 60).points)
    for seed in range(3):
        a = random_full_body_motion(sk, plain.bodies, plain.hands, np.random.default_rng(seed))
        b = random_full_body_motion(sk, plain.bodies, plain.hands, np.random.default_rng(seed), finger_flex_deg=15.0)
        np.testing.assert_array_equal(a.local_rot[:, body], b.local_rot[:, body])
        assert not np.allclose(a.local_rot[:, left], b.local_rot[:, left], atol=1e-3)
        c = random_full_body_motion(sk, plain.bodies, {}, np.random.default_rng(seed), finger_flex_deg=15.0)
        d = random_full_body_motion(sk, plain.bodies, {}, np.random.default_rng(seed))
        np.testing.assert_array_equal(c.local_rot, d.local_rot)  # procedural hands are not flexed
    with pytest.raises(ValueError, match="finger_flex_deg"):
        TakeSource(shared_data, held_out=False, max_bodies=1, finger_flex_deg=-1.0)
    for bad in (float("nan"), float("inf"), -2.0):
        with pytest.raises(ValueError, match="finger_flex_deg"):
            LabelerTrainConfig(finger_flex_deg=bad)
    with pytest.raises(ValueError, match="hand_noise_deg"):
        LabelerTrainConfig(hand_noise_deg=float("inf"))


@pytest.mark.shared_data
def test_the_validation_split_leaves_the_weights_alone(shared_data, tmp_path):
    logs = []
    train_labeler(TINY, shared_data, tmp_path / "train", max_bodies=2, log=logs.append)
    held = dataclasses.replace(TINY, val_split="held-out")
    train_labeler(held, shared_data, tmp_path / "held", max_bodies=2, log=logs.append)
    assert any("train val_accuracy" in line for line in logs) and any("held-out val_accuracy" in line for line in logs)
    a = torch.load(tmp_path / "train" / "checkpoint.pt", weights_only=False)
    b = torch.load(tmp_path / "held" / "checkpoint.pt", weights_only=False)
    for k, v in a["model"].items():
        assert torch.equal(b["model"][k], v), k
    # the two validations see other points, so the check above could fail
    from romo.train.loop import _validation_batch, validation_source

    ours = _validation_batch(validation_source(shared_data, TINY, max_bodies=2), TINY)[0]
    theirs = _validation_batch(validation_source(shared_data, held, max_bodies=2), held)[0]
    assert ours.shape != theirs.shape or not torch.equal(ours, theirs)
    # a run stopped under one validation resumes under another, to the same weights
    train_labeler(held, shared_data, tmp_path / "c", max_bodies=2, log=logs.append, stop_at=3)
    logs.clear()
    train_labeler(dataclasses.replace(TINY, val_split="unused-grasps"), shared_data, tmp_path / "c", max_bodies=2,
                  log=logs.append)
    assert any("resumed from step 3" in line for line in logs)
    assert any("unused-grasps val_accuracy" in line for line in logs)
    c = torch.load(tmp_path / "c" / "checkpoint.pt", weights_only=False)
    for k, v in a["model"].items():
        torch.testing.assert_close(c["model"][k], v, rtol=1e-5, atol=1e-6)


@pytest.mark.shared_data
def test_validation_sources_keep_to_their_split(shared_data):
    import numpy as np

    from romo.train.loop import TakeSource, validation_source

    train = TakeSource(shared_data, held_out=False, max_bodies=2, hand_takes=6)
    held = TakeSource(shared_data, held_out=True, max_bodies=2)
    cfg = dataclasses.replace(TINY, hand_takes=4)
    own = validation_source(shared_data, cfg, max_bodies=2)
    for a, b in zip(own.bodies, train.bodies, strict=True):
        np.testing.assert_array_equal(a.local_rot, b.local_rot)
    for side in ("left", "right"):
        assert len(own.hands[side]) == 4
        for a, b in zip(own.hands[side], train.hands[side][:4]):
            np.testing.assert_array_equal(a.local_rot, b.local_rot)
    unused = validation_source(shared_data, dataclasses.replace(cfg, val_split="unused-grasps"), max_bodies=2)
    for side in ("left", "right"):  # the training split's fifth and sixth takes, which the run never draws
        assert len(unused.hands[side]) == 2
        for a, b in zip(unused.hands[side], train.hands[side][4:], strict=True):
            np.testing.assert_array_equal(a.local_rot, b.local_rot)
    assert unused.procedural_fingers == 0
    out = validation_source(shared_data, dataclasses.replace(cfg, val_split="held-out"), max_bodies=2)
    for a, b in zip(out.bodies, held.bodies, strict=True):
        np.testing.assert_array_equal(a.local_rot, b.local_rot)
    assert not np.array_equal(out.bodies[0].local_rot[:10], own.bodies[0].local_rot[:10])


@pytest.mark.parametrize("bad, match", [(dict(val_split="test"), "val_split"),
                                        (dict(val_split="unused-grasps", hand_takes=6), "hand_takes below 6")])
def test_validation_split_is_checked(bad, match):
    with pytest.raises(ValueError, match=match):
        LabelerTrainConfig(**bad)


@pytest.mark.shared_data
def test_take_source_hand_take_ranges(shared_data):
    import numpy as np

    from romo.train.loop import TakeSource

    six = TakeSource(shared_data, held_out=False, max_bodies=1, hand_takes=6)
    middle = TakeSource(shared_data, held_out=False, max_bodies=1, hand_takes=(2, 5))
    for side in ("left", "right"):
        assert len(middle.hands[side]) == 3
        for a, b in zip(middle.hands[side], six.hands[side][2:5], strict=True):
            np.testing.assert_array_equal(a.local_rot, b.local_rot)
    for bad in ((3, 3), (-1, 2), (2,)):
        with pytest.raises(ValueError, match="hand_takes expected"):
            TakeSource(shared_data, held_out=False, max_bodies=1, hand_takes=bad)
    with pytest.raises(ValueError, match="starts past the split's 2 ManipNet takes"):
        TakeSource(shared_data, held_out=True, max_bodies=1, hand_takes=(2, 4))
