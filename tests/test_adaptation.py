"""The hand net adapted to a take (romo.labeling.adaptation) and the second pass it feeds."""
import dataclasses

import numpy as np
import pytest
import torch

from romo.labeling.adaptation import HandAdaptation, HandClouds, adapted_hand_net, adapted_model, hand_targets
from romo.labeling.model import LabelingModel
from romo.labeling.networks import BodyStages, network_confidences
from romo.labeling.pipeline import LabelConfig, label_take
from romo.nets.labeler import LabelerNet, assignment_loss
from romo.takes import RawTake
from tests_helpers import still_take

N_BODY, N_FINGER = 53, 10
WRIST = ((15, 16, 17, 18), (25, 26, 27, 28))  # the default layout's L/R IWR, OWR, IHAND, OHAND


def _hand_targets_naive(labels, point_ids, side, first, n_finger, wrist):
    out = np.full(point_ids.shape, -1, np.int64)
    for c in range(point_ids.shape[0]):
        for i in range(point_ids.shape[1]):
            if point_ids[c, i] < 0:
                continue
            label = labels[point_ids[c, i]]
            if first[side[c]] <= label < first[side[c]] + n_finger:
                out[c, i] = label - first[side[c]]
            elif wrist is not None and label in wrist[side[c]]:
                out[c, i] = n_finger + list(wrist[side[c]]).index(label)
    return out


@pytest.mark.parametrize("wrist", [WRIST, None])
def test_hand_targets_match_a_plain_loop(rng, wrist):
    labels = rng.integers(-1, N_BODY + 2 * N_FINGER, 500)
    ids = rng.integers(0, 500, (40, 18))
    ids[rng.random(ids.shape) < 0.2] = -1
    side = rng.integers(0, 2, 40)
    first = (N_BODY, N_BODY + N_FINGER)
    got = hand_targets(labels, ids, side, first, N_FINGER, wrist)
    np.testing.assert_array_equal(got, _hand_targets_naive(labels, ids, side, first, N_FINGER, wrist))
    # Each kind of target turns up, so the comparison covers them all.
    assert (got == -1).any() and (got[got >= 0] < N_FINGER).any()
    assert (wrist is None) == (got < N_FINGER).all()


def _batch(frames, n, rng, empty=()):
    C = 2 * len(frames)
    mask = np.arange(n)[None] < rng.integers(1, n + 1, C)[:, None]
    mask[list(empty)] = False
    ids = np.where(mask, rng.integers(0, 1000, (C, n)), -1)
    return (np.tile(frames, 2), rng.normal(size=(C, n, 3)).astype(np.float32), mask, ids,
            np.repeat([0, 1], len(frames)))


def test_hand_clouds_keep_every_stride_th_frame_in_frame_order(rng):
    clouds = HandClouds(n_frames=10, max_frames=4)  # stride 3: frames 0, 3, 6, 9
    assert clouds.stride == 3
    late, early = _batch(np.arange(5, 10), 4, rng), _batch(np.arange(0, 5), 6, rng, empty=[5])  # frame 0's right hand
    clouds.add(*late)
    clouds.add(*early)  # batches may come in any order (threads)
    points, mask, ids, side = clouds.arrays()
    assert points.shape == (7, 6, 3) and len(clouds) == 7
    want = [(0, 0), (3, 0), (3, 1), (6, 0), (6, 1), (9, 0), (9, 1)]  # (frame, side); frame 0's right hand had no point
    sources = {(f, s): (b, c) for b in (early, late) for c, (f, s) in enumerate(zip(b[0], b[4]))}
    for k, key in enumerate(want):
        b, c = sources[key]
        n = b[2].shape[1]
        assert side[k] == key[1]
        np.testing.assert_array_equal(mask[k, :n], b[2][c])
        np.testing.assert_array_equal(points[k, :n], b[1][c])
        np.testing.assert_array_equal(ids[k, :n], b[3][c])
        assert not mask[k, n:].any() and (ids[k, n:] == -1).all()


def test_hand_clouds_stay_bounded_on_a_long_take(rng):
    clouds = HandClouds(n_frames=20000, max_frames=300)
    for t0 in range(0, 20000, 256):
        frames = np.arange(t0, min(20000, t0 + 256))
        clouds.add(*_batch(frames, 3, rng))
    assert len(clouds) <= 2 * 300
    assert len(clouds) >= 2 * 290
    assert HandClouds(n_frames=5, max_frames=300).stride == 1


def _net_and_clouds(rng, C=48, n=12):
    torch.manual_seed(3)
    net = LabelerNet(N_FINGER, width=16, depth=1, k=4, iters=10).eval()
    mask = np.arange(n)[None] < rng.integers(4, n + 1, C)[:, None]
    points = np.where(mask[..., None], rng.normal(scale=0.03, size=(C, n, 3)), 0).astype(np.float32)
    targets = np.where(mask, rng.integers(-1, N_FINGER, (C, n)), -1)
    return net, points, mask, targets


def _loss(net, points, mask, targets):
    with torch.no_grad():
        _, log_p = net(torch.from_numpy(points), torch.from_numpy(mask))
        return float(assignment_loss(log_p, torch.from_numpy(targets), torch.from_numpy(mask)))


def test_the_adapted_hand_net_fits_its_targets_and_leaves_the_net_alone(rng):
    net, points, mask, targets = _net_and_clouds(rng)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    adaptation = HandAdaptation(steps=60, lr=3e-3, batch=16)
    adapted = adapted_hand_net(net, points, mask, targets, adaptation)
    assert not adapted.training and adapted is not net
    for k, v in net.state_dict().items():
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
    assert _loss(adapted, points, mask, targets) < 0.8 * _loss(net, points, mask, targets)
    # The same seed gives the same weights; another seed other ones.
    again = adapted_hand_net(net, points, mask, targets, adaptation)
    other = adapted_hand_net(net, points, mask, targets, dataclasses.replace(adaptation, seed=1))
    for k, v in adapted.state_dict().items():
        torch.testing.assert_close(again.state_dict()[k], v, rtol=0, atol=0)
    assert any(not torch.equal(other.state_dict()[k], v) for k, v in adapted.state_dict().items())
    # No step: the net's own weights.
    still = adapted_hand_net(net, points, mask, targets, dataclasses.replace(adaptation, steps=0))
    for k, v in net.state_dict().items():
        torch.testing.assert_close(still.state_dict()[k], v, rtol=0, atol=0)


def test_adaptation_settings_are_checked():
    for bad in ({"steps": -1}, {"steps": 2.5}, {"steps": True}, {"lr": 0.0}, {"lr": float("nan")}, {"batch": 0},
                {"max_frames": 0}, {"null_weight": 0.0}, {"null_weight": 1.5}, {"seed": -1}, {"reuse_frames": -1},
                {"reuse_frames": 1.5}, {"rounds": 0}, {"rounds": 1.0}, {"rounds": True}):
        with pytest.raises(ValueError, match=f"HandAdaptation.{next(iter(bad))}: expected"):
            HandAdaptation(**bad)
    with pytest.raises(ValueError, match="LabelConfig.hand_adaptation: expected a HandAdaptation or None"):
        LabelConfig(hand_adaptation={"steps": 10})


def _tiny(frames=24):
    take = still_take(frames=frames)
    model = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=True,
                                    hand_wrist_labels=True)
    return take, RawTake(take.points, take.offsets, take.rate), model


def test_the_first_pass_keeps_the_clouds_the_hand_net_saw():
    # Each kept cloud holds the take's points it names, moved rigidly (and mirrored for
    # the left hand) into its hand frame: the same distances between them.
    take, raw, model = _tiny(frames=30)
    clouds = HandClouds(raw.n_frames, max_frames=10)  # every third frame
    network_confidences(model, raw, LabelConfig(batch_frames=7, hand_adaptation=None), clouds)
    points, mask, ids, side = clouds.arrays()
    assert 0 < len(points) <= 2 * 10
    for c in range(len(points)):
        own = ids[c][mask[c]]
        assert len(np.unique(own)) == len(own) and (ids[c][~mask[c]] == -1).all()
        cloud, there = points[c][mask[c]], raw.points[own]
        np.testing.assert_allclose(np.linalg.norm(cloud[:, None] - cloud[None], axis=-1),
                                   np.linalg.norm(there[:, None] - there[None], axis=-1), rtol=0, atol=2e-6)
    assert set(side) == {0, 1}


def test_no_step_labels_as_one_pass_and_the_model_is_left_alone():
    _, raw, model = _tiny()
    one = label_take(raw, model, LabelConfig(batch_frames=8, hand_adaptation=None))
    none = label_take(raw, model, LabelConfig(batch_frames=8, hand_adaptation=HandAdaptation(steps=0)))
    np.testing.assert_array_equal(none.point_labels, one.point_labels)
    np.testing.assert_array_equal(none.point_confidence, one.point_confidence)
    before = {k: v.clone() for k, v in model.hand.state_dict().items()}
    adapted = label_take(raw, model, LabelConfig(batch_frames=8, workers=1))
    for k, v in model.hand.state_dict().items():
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
    # The threads the batches run on do not change the labels.
    side_by_side = label_take(raw, model, LabelConfig(batch_frames=8, workers=2))
    np.testing.assert_array_equal(side_by_side.point_labels, adapted.point_labels)
    np.testing.assert_allclose(side_by_side.point_confidence, adapted.point_confidence, rtol=0, atol=1e-5)


def test_the_second_pass_labels_with_the_adapted_net(monkeypatch):
    # label_take adapts on the first pass's labels and clouds and labels again with the copy.
    from romo.labeling import pipeline

    _, raw, model = _tiny()
    seen = []
    real = pipeline.adapted_model

    def spy(m, clouds, labels, adaptation):
        out = real(m, clouds, labels, adaptation)
        seen.append((len(clouds), labels.copy(), out))
        return out

    monkeypatch.setattr(pipeline, "adapted_model", spy)
    config = LabelConfig(batch_frames=8, hand_adaptation=HandAdaptation(steps=20, lr=1e-2, max_frames=12, rounds=1))
    out = label_take(raw, model, config)
    (kept, first_labels, adapted), = seen
    assert 0 < kept <= 2 * 12
    one_pass = dataclasses.replace(config, hand_adaptation=None)
    np.testing.assert_array_equal(first_labels, label_take(raw, model, one_pass).point_labels)
    assert adapted.hand is not model.hand
    assert any(not torch.equal(v, model.hand.state_dict()[k]) for k, v in adapted.hand.state_dict().items())
    np.testing.assert_array_equal(out.point_labels, label_take(raw, adapted, one_pass).point_labels)


@pytest.mark.parametrize("rounds", [2, 3])
def test_each_round_adapts_the_last_net_on_the_last_pass_labels(monkeypatch, rounds):
    # Round r adapts round r - 1's net on the first pass's clouds with the labels of the
    # pass that net gave; the take's labels are those of the last round's net, and the
    # body stage is worked out once for all the passes.
    from romo.labeling import networks, pipeline

    _, raw, model = _tiny()
    seen, body_calls = [], []
    real, body_stage = pipeline.adapted_model, networks._body_stage

    def spy(m, clouds, labels, adaptation):
        out = real(m, clouds, labels, adaptation)
        seen.append((m, clouds, labels.copy(), out))
        return out

    monkeypatch.setattr(pipeline, "adapted_model", spy)
    monkeypatch.setattr(networks, "_body_stage", lambda *a, **k: body_calls.append(1) or body_stage(*a, **k))
    adaptation = HandAdaptation(steps=20, lr=1e-2, max_frames=12, rounds=rounds)
    config = LabelConfig(batch_frames=8, workers=1, hand_adaptation=adaptation)
    out = label_take(raw, model, config)
    assert len(seen) == rounds and len(body_calls) == 3  # 24 frames, batches of 8, one pass's worth
    one_pass = dataclasses.replace(config, hand_adaptation=None)
    assert seen[0][0] is model
    np.testing.assert_array_equal(seen[0][2], label_take(raw, model, one_pass).point_labels)
    for before, after in zip(seen, seen[1:]):
        assert after[0] is before[3] and after[1] is seen[0][1]  # the last net, the first pass's clouds
        np.testing.assert_array_equal(after[2], label_take(raw, before[3], one_pass).point_labels)
    last = seen[-1][3]
    assert any(not torch.equal(v, seen[-2][3].hand.state_dict()[k]) for k, v in last.hand.state_dict().items())
    np.testing.assert_array_equal(out.point_labels, label_take(raw, last, one_pass).point_labels)
    # One round more than a run of `rounds - 1` rounds: adapting once more on its labels.
    shorter = label_take(raw, model, dataclasses.replace(config, hand_adaptation=dataclasses.replace(
        adaptation, rounds=rounds - 1)))
    np.testing.assert_array_equal(shorter.point_labels, seen[-1][2])


def test_the_eval_adapts_as_many_rounds_as_label_take(monkeypatch):
    # The eval's confidences are those of the last round's net, and its labels label_take's.
    from romo.bodies import default_template
    from romo.eval import label_eval

    take, raw, model = _tiny()
    parts = default_template().layout.parts
    seen = []
    real = label_eval.adapted_model
    monkeypatch.setattr(label_eval, "adapted_model", lambda *a: seen.append(real(*a)) or seen[-1])
    config = LabelConfig(batch_frames=8, hand_adaptation=HandAdaptation(steps=20, lr=1e-2, batch=4, rounds=2))
    conf, feats = label_eval._network_run(model, raw, config, parts, {})
    assert len(seen) == 2 and seen[1].hand is not seen[0].hand
    one_pass = dataclasses.replace(config, hand_adaptation=None)
    for a, b in zip((conf, feats), network_confidences(seen[1], raw, one_pass)):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(conf, network_confidences(seen[0], raw, one_pass)[0])
    got = label_eval.take_labels(model, take, parts, {"row": config})["row"]
    np.testing.assert_array_equal(got, label_take(raw, model, config).point_labels)


def test_a_hand_net_without_weights_or_a_take_without_hands_is_not_adapted():
    _, _, model = _tiny()
    assert adapted_model(model, HandClouds(10, 10), np.zeros(0, np.int64), HandAdaptation()) is model
    frozen = dataclasses.replace(model, hand=model.hand.requires_grad_(False))
    clouds = HandClouds(1, 1)
    clouds.add(np.array([0, 0]), np.zeros((2, 2, 3), np.float32), np.ones((2, 2), bool), np.zeros((2, 2), np.int64),
               np.array([0, 1]))
    assert adapted_model(frozen, clouds, np.zeros(1, np.int64), HandAdaptation()) is frozen
    whole = LabelingModel.untrained(staged=False, sizes={"whole": (8, 1), "aligner": (8, 1)})
    assert adapted_model(whole, clouds, np.zeros(1, np.int64), HandAdaptation()) is whole


def test_the_seed_scores_are_the_full_rows_under_each_draw():
    # adaptation_seed_scores under the config's own seed is evaluate's row for that config;
    # each other seed is that row with the steps' clouds drawn by it.
    from romo.bodies import default_template
    from romo.eval import label_eval

    take, _, model = _tiny()
    parts = default_template().layout.parts
    config = LabelConfig(batch_frames=8, hand_adaptation=HandAdaptation(steps=20, lr=1e-2, batch=4, seed=3))
    out = label_eval.adaptation_seed_scores(model, [take, take], parts, [3, 5], config)
    assert list(out) == [3, 5]
    for seed in (3, 5):
        row = label_eval.evaluate(model, [take, take], parts,
                                  {"row": dataclasses.replace(config, hand_adaptation=dataclasses.replace(
                                      config.hand_adaptation, seed=seed))})["row"]
        for part in ("body", "hands", "all"):
            assert out[seed][part] == row[part]
    lines = label_eval.format_seed_scores(out).splitlines()
    assert lines[0].startswith("full row over adaptation seeds 3 5, body F1: ") and "(mean " in lines[0]
    assert lines[1].startswith("full row over adaptation seeds 3 5, hand F1: ")
    assert len(lines[1].split(": ")[1].split()) == 4  # two seeds, "(mean", its value


def test_the_seed_scores_refuse_what_they_cannot_draw():
    from romo.bodies import default_template
    from romo.eval import label_eval

    take, _, model = _tiny()
    parts = default_template().layout.parts
    with pytest.raises(ValueError, match="at least one seed"):
        label_eval.adaptation_seed_scores(model, [take], parts, [])
    with pytest.raises(ValueError, match="hand_adaptation"):
        label_eval.adaptation_seed_scores(model, [take], parts, [0], LabelConfig(hand_adaptation=None))
    whole = LabelingModel.untrained(staged=False, sizes={"whole": (8, 1), "aligner": (8, 1)})
    with pytest.raises(ValueError, match="staged"):
        label_eval.adaptation_seed_scores(whole, [take], parts, [0])
    with pytest.raises(ValueError, match="HandAdaptation.seed"):
        label_eval.adaptation_seed_scores(model, [take], parts, [-1])


def _hand_only(model, seed=7):
    """The model with another hand net (as the adaptation gives it): the same body stages."""
    other = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=model.hand_aligner
                                    is not None, hand_wrist_labels=model.hand_wrist_labels, seed=seed)
    return dataclasses.replace(model, hand=other.hand)


@pytest.mark.parametrize("hand_aligner", [True, False])
@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("reuse_frames", [0, 10, 100])
def test_a_second_pass_on_kept_body_stages_gives_the_same_answers(hand_aligner, workers, reuse_frames):
    # A pass with another hand net on the first pass's BodyStages (all batches, one of the
    # three, or the rotations only) equals that pass run from scratch, to the bit.
    take = still_take(frames=24)
    raw = RawTake(take.points, take.offsets, take.rate)
    model = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=hand_aligner,
                                    hand_wrist_labels=True)
    config = LabelConfig(batch_frames=8, workers=workers)
    stages = BodyStages(reuse_frames)
    first = network_confidences(model, raw, config, None, stages)
    assert len(stages) == min(24, 8 * (reuse_frames // 8)) and stages.rotations.shape == (24, 3, 3)
    for a, b in zip(first, network_confidences(model, raw, config)):
        np.testing.assert_array_equal(a, b)
    other = _hand_only(model)
    fresh = network_confidences(other, raw, config)
    for a, b in zip(network_confidences(other, raw, config, None, stages), fresh):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(fresh[0], first[0])  # the hand net's answers did change


def test_a_second_pass_runs_the_hand_net_alone_on_the_kept_batches(monkeypatch):
    from romo.labeling import networks

    _, raw, model = _tiny()  # 24 frames
    calls = {"body": 0, "rotations": 0}
    body_stage, rotations = networks._body_stage, networks.body_rotations

    def count(name, f):
        def counted(*args, **kwargs):
            calls[name] += 1
            return f(*args, **kwargs)
        return counted

    monkeypatch.setattr(networks, "_body_stage", count("body", body_stage))
    monkeypatch.setattr(networks, "body_rotations", count("rotations", rotations))
    config = LabelConfig(batch_frames=8, workers=1)
    stages = BodyStages(16)  # two of the three batches
    network_confidences(model, raw, config, None, stages)
    assert calls == {"body": 3, "rotations": 1} and len(stages) == 16
    network_confidences(_hand_only(model), raw, config, None, stages)
    assert calls == {"body": 4, "rotations": 1} and len(stages) == 16
    # label_take's later passes take them from its first.
    for rounds in (1, 2):
        calls.update(body=0, rotations=0)
        label_take(raw, model, dataclasses.replace(config, hand_adaptation=HandAdaptation(steps=2, reuse_frames=16,
                                                                                          rounds=rounds)))
        assert calls == {"body": 3 + rounds, "rotations": 1}
        calls.update(body=0, rotations=0)
        label_take(raw, model, dataclasses.replace(config, hand_adaptation=HandAdaptation(steps=2, reuse_frames=0,
                                                                                          rounds=rounds)))
        assert calls == {"body": 3 + 3 * rounds, "rotations": 1}


def test_body_stages_refuse_another_take_config_or_body():
    take, raw, model = _tiny()
    config = LabelConfig(batch_frames=8, workers=1)
    stages = BodyStages(100)
    network_confidences(model, raw, config, None, stages)
    # The hand net, the adaptation and the threads may change.
    network_confidences(_hand_only(model), raw, dataclasses.replace(config, hand_adaptation=None, workers=2), None,
                        stages)
    twin = RawTake(take.points.copy(), take.offsets, take.rate)
    retrained = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=True,
                                        hand_wrist_labels=True, seed=3)
    for m, r, c in ((model, twin, config), (model, raw, dataclasses.replace(config, route_threshold=0.3)),
                    (dataclasses.replace(model, body=retrained.body), raw, config),
                    (dataclasses.replace(model, segmenter=retrained.segmenter), raw, config)):
        with pytest.raises(ValueError, match="BodyStages: kept for another take, config or model's body stages"):
            network_confidences(m, r, c, None, stages)
    for bad in (-1, 2.5, True, None):
        with pytest.raises(ValueError, match="BodyStages: max_frames expected an int >= 0"):
            BodyStages(bad)
