import dataclasses

import numpy as np
import pytest
import torch

from romo.bodies import default_template
from romo.labeling.hands import HandRig
from romo.labeling.model import LabelingModel, load_model
from romo.labeling.pipeline import TOP_K, LabelConfig, label_take, labeling_doubt, own_votes
from romo.takes import RawTake
from tests_helpers import assert_same_points_per_frame, still_take, unlabeled_c3d

class _Lookup(torch.nn.Module):
    """Finds each input point in a table of known positions (within 0.1 mm) and answers
    with its true label; -1 where the point is not in the table."""

    def __init__(self, table_points, table_labels):
        super().__init__()
        self.table = torch.from_numpy(np.asarray(table_points, np.float32))
        self.table_labels = torch.from_numpy(np.asarray(table_labels, np.int64))
        self.dustbin = torch.tensor(0.0)
        self.width = 4

    def lookup(self, points):
        d = torch.cdist(points.reshape(-1, 3), self.table, compute_mode="donot_use_mm_for_euclid_dist")
        dist, idx = d.min(1)
        return torch.where(dist < 1e-4, self.table_labels[idx], torch.full_like(idx, -1)).view(points.shape[:2])


class OracleSegmenter(_Lookup):
    def __init__(self, table_points, table_labels, parts):
        super().__init__(table_points, table_labels)
        self.parts = torch.from_numpy(np.asarray(parts, np.int64))

    def forward(self, points, mask):
        lab = self.lookup(points)
        part = torch.where(lab >= 0, self.parts[lab.clamp(min=0)], torch.full_like(lab, 3))
        return torch.nn.functional.one_hot(part, 4).float() * 10


class OracleLabeler(_Lookup):
    """Scores 12 for the true label (table), -4 elsewhere (sure enough to beat the dustbin)."""

    def __init__(self, table_points, table_labels, n_labels):
        super().__init__(table_points, table_labels)
        self.n = n_labels

    def scores(self, points, mask):
        lab = self.lookup(points)
        s = torch.full(points.shape[:2] + (self.n,), -4.0)
        real = (lab >= 0) & (lab < self.n)
        s[real] = torch.where(torch.nn.functional.one_hot(lab[real], self.n) > 0, 12.0, -4.0)
        return torch.zeros(points.shape[:2] + (self.width,)), s


def oracle_model(take):
    """Oracle nets for the staged pipeline on a still take (turned about the vertical). The segmenter and the
    body net know the centred frames' points; the hand net knows only the rest fingers in
    the hand frame, so it labels right only if hand frames and mirroring are right."""
    lay = default_template().layout
    rig = HandRig.from_layout(lay)
    centred, labels = [], []
    for f in range(take.n_frames):
        pts = take.points[take.offsets[f]:take.offsets[f + 1]]
        centred.append(pts - pts.mean(0, dtype=np.float32))
        labels.append(take.labels[take.offsets[f]:take.offsets[f + 1]])
    centred, labels = np.concatenate(centred), np.concatenate(labels)
    fingers = lay.rest_positions[rig.finger_index["right"]] - rig.centre
    return LabelingModel(lay.names, segmenter=OracleSegmenter(centred, labels, lay.parts),
                         body=OracleLabeler(centred, np.where(labels < 53, labels, -1), 53),
                         hand=OracleLabeler(fingers, np.arange(10), 10))


@pytest.mark.parametrize("batch_frames", [16, 256])
def test_staged_pipeline_with_oracle_nets_recovers_the_truth(batch_frames):
    take = still_take()
    assert (take.labels < 0).any() and (take.labels >= 53).any()
    assert abs(np.arctan2(take.local_rot[0, 0, 1, 0], take.local_rot[0, 0, 0, 0])) > 0.5  # turned: hand frames matter
    out = label_take(RawTake(take.points, take.offsets, take.rate), oracle_model(take),
                     LabelConfig(batch_frames=batch_frames, use_features=False, refine_alignment=False))
    np.testing.assert_array_equal(out.point_labels, take.labels)
    np.testing.assert_allclose(out.markers, take.labeled, atol=1e-6)
    assert (out.point_confidence > 0.5).all()


class OracleHandAligner(torch.nn.Module):
    """Answers the true hand rotation of a still take: the pipeline asks for the left
    (mirrored) hand, then the right, in every batch."""

    def __init__(self, R_left, R_right):
        super().__init__()
        self.R = [torch.from_numpy(R_left), torch.from_numpy(R_right)]
        self.calls = 0

    def forward(self, points, mask):
        self.calls += 1
        return self.R[(self.calls - 1) % 2].expand(len(points), 3, 3)


def _true_hand_rotations(take, rig) -> dict:
    """{"left", "right"}: each hand frame's rotation (3, 3) in the still take's first frame,
    centred (the left hand mirrored), fitted to its true wrist and hand-back markers."""
    from romo.labeling.hands import MIRROR, fit_hand_frames

    first = take.points[take.offsets[0]:take.offsets[1]] - take.points[take.offsets[0]:take.offsets[1]].mean(0)
    lab = take.labels[take.offsets[0]:take.offsets[1]]
    R = {}
    for side in ("left", "right"):
        pts = first @ MIRROR.T if side == "left" else first
        R[side] = fit_hand_frames(np.stack([pts[lab == m][0] for m in rig.wrist_index[side]])[None], rig)[0][0]
    return R


def test_staged_pipeline_with_a_hand_aligner_recovers_the_truth():
    # Hand frames from a (oracle) hand aligner about the segmented hand's own centre:
    # the hand net's table holds the rest fingers about their centroid (no finger is
    # occluded in the still take), so only right rotations, centres and mirroring label them.
    import dataclasses

    take = still_take(frames=20)
    model = oracle_model(take)
    R = _true_hand_rotations(take, model.rig)
    configs = {"hand": {"hand_frame": "own"}}
    model = dataclasses.replace(model, hand_aligner=OracleHandAligner(R["left"], R["right"]), configs=configs)
    out = label_take(RawTake(take.points, take.offsets, take.rate), model, LabelConfig(batch_frames=8, use_features=False))
    assert model.hand_aligner.calls == 2 * 3
    np.testing.assert_array_equal(out.point_labels, take.labels)
    # A wrong hand rotation (the left hand's for the right) loses the right fingers
    # (unless the frames are fitted again: test_refitted_hand_frames_mend_...).
    model = dataclasses.replace(model, hand_aligner=OracleHandAligner(R["left"], R["left"]))
    out = label_take(RawTake(take.points, take.offsets, take.rate), model, LabelConfig(use_tracklets=False, hand_refit=None))
    right = (take.labels >= 63)
    assert (out.point_labels[right] != take.labels[right]).mean() > 0.5


class RollingHandAligner(OracleHandAligner):
    """The oracle, but the right hand seen rolled by 180 deg (about the hand's x axis) in
    the given frames of each batch."""

    def __init__(self, R_left, R_right, rolled_frames):
        super().__init__(R_left, R_right)
        self.rolled = list(rolled_frames)

    def forward(self, points, mask):
        R = super().forward(points, mask).clone()
        if self.calls % 2 == 0:  # the right hand
            R[self.rolled] = R[self.rolled] @ torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=R.dtype))
        return R


def test_steady_hand_rotations_mend_frames_the_hand_aligner_sees_rolled():
    import dataclasses

    take = still_take(frames=20)
    assert take.rate * LabelConfig().hand_steady_s >= 10  # the window spans the wrong frames' neighbours
    model = oracle_model(take)
    R = _true_hand_rotations(take, model.rig)
    model = dataclasses.replace(model, hand_aligner=RollingHandAligner(R["left"], R["right"], [5, 12]),
                                configs={"hand": {"hand_frame": "own"}})
    raw = RawTake(take.points, take.offsets, take.rate)
    frame = np.repeat(np.arange(take.n_frames), np.diff(take.offsets))
    rolled_right = (take.labels >= 63) & np.isin(frame, [5, 12])
    steady = label_take(raw, model, LabelConfig(batch_frames=20, use_tracklets=False, hand_refit=None))
    np.testing.assert_array_equal(steady.point_labels, take.labels)
    unsteady = label_take(raw, model, LabelConfig(batch_frames=20, use_tracklets=False, hand_steady_s=0.0, hand_refit=None))
    assert (unsteady.point_labels[rolled_right] != take.labels[rolled_right]).mean() > 0.5
    np.testing.assert_array_equal(unsteady.point_labels[~rolled_right & (take.labels >= 63)],
                                  take.labels[~rolled_right & (take.labels >= 63)])


def test_refitted_hand_frames_mend_a_hand_aligner_wrong_throughout():
    # The hand aligner gives the left hand's rotation for the right one in every frame:
    # alone that loses the right fingers. Fitted to the wrist and hand-back markers the
    # body net found (LabelConfig.hand_refit), the frames label them all.
    take = still_take(frames=20)
    model = oracle_model(take)
    R = _true_hand_rotations(take, model.rig)
    model = dataclasses.replace(model, hand_aligner=OracleHandAligner(R["left"], R["left"]),
                                configs={"hand": {"hand_frame": "own"}})
    raw = RawTake(take.points, take.offsets, take.rate)
    right = take.labels >= 63
    alone = label_take(raw, model, LabelConfig(use_tracklets=False, hand_refit=None))
    assert (alone.point_labels[right] != take.labels[right]).mean() > 0.5
    refitted = label_take(raw, model, LabelConfig(use_tracklets=False))
    np.testing.assert_array_equal(refitted.point_labels, take.labels)


def test_a_wrong_refit_leaves_the_hand_aligners_frames(monkeypatch):
    # Refitted frames rolled by 180 deg (as from wrong picks): the hand net is surer in the
    # hand aligner's (right) frames, and each hand keeps those.
    from romo.labeling import networks

    take = still_take(frames=20)
    model = oracle_model(take)
    R = _true_hand_rotations(take, model.rig)
    model = dataclasses.replace(model, hand_aligner=OracleHandAligner(R["left"], R["right"]),
                                configs={"hand": {"hand_frame": "own"}})
    calls = []

    def rolled(found, fallback, *args):
        calls.append(len(found))
        return (fallback @ np.diag([1.0, -1.0, -1.0]).astype(np.float32)), np.ones(len(found), bool)

    monkeypatch.setattr(networks, "refit_hand_frames", rolled)
    # One batch at a time: the oracle aligner answers by the order of its calls.
    out = label_take(RawTake(take.points, take.offsets, take.rate), model,
                     LabelConfig(batch_frames=10, use_tracklets=False, workers=1))
    # Both hands of both batches were fitted in every pass.
    assert calls == [10, 10] * LabelConfig().hand_refit.passes + [10, 10] * LabelConfig().hand_refit.passes
    np.testing.assert_array_equal(out.point_labels, take.labels)


def test_a_hand_aligner_needs_a_hand_net_in_its_frames():
    model = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=True)
    import dataclasses

    with pytest.raises(ValueError, match="hand aligner"):
        dataclasses.replace(model, hand_aligner=None)
    with pytest.raises(ValueError, match="hand aligner"):
        dataclasses.replace(model, configs={**model.configs, "hand": {**model.configs["hand"], "hand_frame": "wrist"}})


def test_hand_labels_need_the_hand_frames():
    # The same oracle without the body net's wrist markers (all scored as ghosts): every
    # hand frame is missing, the turned clouds are only centred, and the fingers are not found.
    take = still_take(frames=5)
    model = oracle_model(take)
    model.body.table_labels = torch.where(torch.isin(model.body.table_labels, torch.tensor([25, 26, 27, 28, 16, 15, 17, 18])),
                                          -1, model.body.table_labels)
    out = label_take(RawTake(take.points, take.offsets, take.rate), model, LabelConfig(use_tracklets=False, refine_alignment=False))
    hands = take.labels >= 53
    assert (out.point_labels[hands] != take.labels[hands]).mean() > 0.5


@pytest.mark.parametrize("staged, wrist_labels", [(True, False), (True, True), (False, False)])
def test_untrained_models_keep_the_output_contract(staged, wrist_labels, tmp_path):
    take = still_take(frames=30)
    raw = RawTake(take.points, take.offsets, take.rate)
    model = LabelingModel.untrained(staged=staged, sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=staged,
                                    hand_wrist_labels=wrist_labels)
    assert model.hand_wrist_labels == wrist_labels
    nets = [getattr(model, n) for n in ("body", "hand", "whole") if getattr(model, n) is not None]
    with torch.no_grad():
        for net in nets:
            net.labels.mul_(50.0)  # peaked scores and a poor dustbin: the untrained
            net.dustbin.fill_(-20.0)  # nets commit to (wrong) labels
    for cfg in (LabelConfig(batch_frames=7), LabelConfig(batch_frames=7, use_tracklets=False)):
        out = label_take(raw, model, cfg)
        assert out.markers.shape == (30, 73, 3) and out.point_labels.shape == (len(raw.points),)
        frame = np.repeat(np.arange(30), np.diff(raw.offsets))
        real = out.point_labels >= 0
        pairs = list(zip(frame[real], out.point_labels[real]))
        assert len(pairs) == len(set(pairs)) and real.any()  # no label twice in a frame
        assert np.isfinite(out.point_confidence).all()
    model.save(tmp_path / "m.pt")
    assert load_model(tmp_path / "m.pt").hand_wrist_labels == wrist_labels
    again = label_take(raw, load_model(tmp_path / "m.pt"), LabelConfig(batch_frames=7))
    np.testing.assert_array_equal(again.point_labels, label_take(raw, model, LabelConfig(batch_frames=7)).point_labels)


def _still_raw_and_tiny_model(frames):
    """A still take's raw cloud and an untrained staged model with a hand aligner, 16 x 1 nets."""
    take = still_take(frames=frames)
    model = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}, hand_aligner=True)
    return RawTake(take.points, take.offsets, take.rate), model


def test_batches_side_by_side_give_the_labels_of_one_at_a_time():
    raw, model = _still_raw_and_tiny_model(40)
    before = torch.get_num_threads()
    one = label_take(raw, model, LabelConfig(batch_frames=6, workers=1))
    for workers in (2, 3):
        out = label_take(raw, model, LabelConfig(batch_frames=6, workers=workers))
        np.testing.assert_array_equal(out.point_labels, one.point_labels)
        np.testing.assert_allclose(out.point_confidence, one.point_confidence, rtol=0, atol=1e-5)
        assert torch.get_num_threads() == before


def test_takes_labeled_at_once_from_several_threads_restore_torch_threads():
    import concurrent.futures

    raw, model = _still_raw_and_tiny_model(40)
    before = torch.get_num_threads()
    one = label_take(raw, model, LabelConfig(batch_frames=5, workers=1)).point_labels
    with concurrent.futures.ThreadPoolExecutor(3) as pool:
        outs = list(pool.map(lambda _: label_take(raw, model, LabelConfig(batch_frames=5, workers=2)).point_labels,
                             range(4)))
    assert torch.get_num_threads() == before
    for out in outs:
        np.testing.assert_array_equal(out, one)
    # The order that a save-and-restore per call gets wrong: A starts, B starts, A ends, B ends.
    from romo.labeling.networks import network_batches

    cfg = LabelConfig(batch_frames=5, workers=2)
    a = network_batches(model, raw, cfg)
    next(a)
    b = network_batches(model, raw, cfg)
    next(b)
    assert torch.get_num_threads() == 1
    list(a)
    assert torch.get_num_threads() == 1  # B still runs
    list(b)
    assert torch.get_num_threads() == before


def test_threaded_network_batches_come_in_order_and_clean_up():
    from romo.labeling.networks import network_batches

    raw, model = _still_raw_and_tiny_model(30)
    before = torch.get_num_threads()
    serial = list(network_batches(model, raw, LabelConfig(batch_frames=4, workers=1)))
    threaded = list(network_batches(model, raw, LabelConfig(batch_frames=4, workers=2)))
    assert torch.get_num_threads() == before and len(threaded) == len(serial) == 8
    for (t0, t1, c, f), (u0, u1, d, g) in zip(serial, threaded):
        assert (t0, t1) == (u0, u1)
        np.testing.assert_allclose(c, d, rtol=0, atol=1e-5)
        np.testing.assert_allclose(f, g, rtol=0, atol=1e-4)
    # A consumer that stops early: the generator's clean-up restores torch's threads.
    partial = network_batches(model, raw, LabelConfig(batch_frames=4, workers=2))
    next(partial)
    assert torch.get_num_threads() == 1
    partial.close()
    assert torch.get_num_threads() == before
    # A batch that fails: its error reaches the consumer, and the threads come back.
    class Broken(torch.nn.Module):
        def forward(self, points, mask):
            raise RuntimeError("broken segmenter")

    broken = dataclasses.replace(model, segmenter=Broken())
    with pytest.raises(RuntimeError, match="broken segmenter"):
        list(network_batches(broken, raw, LabelConfig(batch_frames=4, workers=2)))
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError, match="broken segmenter"):
        label_take(raw, broken, LabelConfig(batch_frames=4, workers=2))
    assert torch.get_num_threads() == before


def test_raw_takes_reject_what_is_not_a_cloud():
    pts, off = np.zeros((4, 3), np.float32), np.array([0, 2, 4])
    for points, offsets, rate, message in ((np.zeros((4, 2)), off, 120.0, r"points must be \(P, 3\)"),
                                           (pts, np.array([0, 3, 2, 4]), 120.0, "offsets must be"),
                                           (pts, np.array([0, 2, 5]), 120.0, "offsets must be"),
                                           (pts, off, 0.0, "rate must be > 0"),
                                           (np.where(np.arange(4)[:, None] == 2, np.nan, pts), off, 120.0,
                                            "point 2 is .*nan"),
                                           (np.where(np.arange(4)[:, None] == 1, np.inf, pts), off, 120.0,
                                            "points must be finite")):
        with pytest.raises(ValueError, match=message):
            RawTake(points, offsets, rate)


def test_raw_takes_from_padded_arrays_and_frame_lists():
    rng = np.random.default_rng(4)
    padded = rng.normal(size=(5, 4, 3))
    padded[rng.random((5, 4)) < 0.4] = np.nan
    padded[1] = np.nan  # an empty frame
    padded[3, 2, 1] = np.nan  # one NaN coordinate: the point is not seen
    raw = RawTake.from_padded(padded, 120.0)
    # Reference: the seen rows of each frame in slot order, one by one.
    expected = [[p for p in frame if np.isfinite(p).all()] for frame in padded]
    assert raw.points.dtype == np.float32 and raw.n_frames == 5 and raw.rate == 120.0
    assert np.diff(raw.offsets).tolist() == [len(e) for e in expected]
    for t, e in enumerate(expected):
        np.testing.assert_array_equal(raw.frame(t), np.asarray(e, np.float32).reshape(-1, 3))
    np.testing.assert_array_equal(raw.frame(-1), raw.frame(4))
    again = RawTake.from_frames([raw.frame(t) for t in range(raw.n_frames)], raw.rate)
    np.testing.assert_array_equal(again.points, raw.points)
    np.testing.assert_array_equal(again.offsets, raw.offsets)
    assert RawTake.from_frames([[], np.zeros((2, 3))], 60.0).offsets.tolist() == [0, 0, 2]
    assert RawTake.from_frames([], 60.0).n_frames == 0
    for bad, message in ((np.zeros((5, 3)), r"padded array \(T, M, 3\)"), (np.zeros((2, 3, 2)), r"\(T, M, 3\)"),
                         (np.zeros((2, 3, 3), int), "expected floats"),
                         (np.where(np.arange(3)[None, :, None] == 1, np.inf, np.zeros((2, 3, 3))), "frame 0, slot 1")):
        with pytest.raises(ValueError, match=message):
            RawTake.from_padded(bad, 120.0)
    with pytest.raises(ValueError, match="rate must be > 0"):
        RawTake.from_padded(padded, 0.0)
    with pytest.raises(ValueError, match=r"frames\[1\]: expected an \(n, 3\) array"):
        RawTake.from_frames([np.zeros((2, 3)), np.zeros((2, 2))], 120.0)
    with pytest.raises(ValueError, match="point 1 is .*nan"):
        RawTake.from_frames([np.array([[0, 0, 0], [np.nan, 0, 0]])], 120.0)
    with pytest.raises(ValueError, match="frame 5: expected an index into the take's 5 frames"):
        raw.frame(5)
    with pytest.raises(TypeError):
        raw.frame(1.5)


def test_points_not_in_metres_are_refused():
    take = still_take(frames=10)
    model = LabelingModel.untrained(sizes={n: (8, 1) for n in LabelingModel.NETS})
    with pytest.raises(ValueError, match="romo expects metres"):
        label_take(RawTake(take.points * 1000.0, take.offsets, take.rate), model)  # millimetres
    # A ghost 80 m away in a few frames is not a change of units: the median frame decides.
    far = take.points.copy()
    far[take.offsets[:3]] = [80.0, 0.0, 0.0]
    out = label_take(RawTake(far, take.offsets, take.rate), model, LabelConfig(batch_frames=4))
    assert out.point_labels.shape == (len(far),)


def test_the_labels_do_not_depend_on_the_captures_axes():
    """The default model on a take turned to Y up, and tilted and moved: every stage sees
    only rotation-invariant descriptors, aligned frames or distances, so a capture
    needs no up axis (identical labels on this take; floats may flip a near tie)."""
    from romo.demo import procedural_motion
    from romo.io.axes import Y_UP_TO_Z_UP
    from romo.synth.corrupt import CorruptionProfile
    from romo.synth.takes import make_take

    take = make_take(default_template(), procedural_motion(240, seed=1),
                     CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0), seed=1)
    model = load_model()
    upright = label_take(RawTake(take.points, take.offsets, take.rate), model)
    assert (upright.point_labels == take.labels).mean() > 0.99  # the default model labels this take
    assert upright.mean_confidence > 0.9 and labeling_doubt(upright) is None
    a = np.deg2rad(35.0)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    for turn, shift in ((Y_UP_TO_Z_UP.T, 0.0), (tilt, np.array([2.0, -1.0, 0.5]))):
        points = (take.points.astype(np.float64) @ turn.T + shift).astype(np.float32)
        turned = label_take(RawTake(points, take.offsets, take.rate), model)
        assert (turned.point_labels == upright.point_labels).mean() > 0.999
        # The markers stay in the input's axes: where a label holds the same point in both.
        same = (turned.point_labels == upright.point_labels) & (upright.point_labels >= 0)
        frame = np.repeat(np.arange(take.n_frames), np.diff(take.offsets))[same]
        label = upright.point_labels[same]
        np.testing.assert_allclose(turned.markers[frame, label],
                                   upright.markers[frame, label].astype(np.float64) @ turn.T + shift, atol=1e-5)


def test_labels_in_doubt_are_flagged(tmp_path, tiny_model_file, capsys):
    """Mean confidence of the labeled points, and the warnings of labeling_doubt that
    romo.label and romo label give."""
    import romo
    from romo.cli import main
    from romo.takes import LabeledTake

    def labeled(labels, confidence):
        return LabeledTake(np.full((1, 73, 3), np.nan, np.float32), np.array(labels, np.int32),
                           np.array(confidence, np.float32), tuple(f"M{i}" for i in range(73)), 120.0)

    sure = labeled([0, 1, -1], [0.9, 0.8, 0.1])  # the ghost's dustbin confidence does not count
    assert sure.mean_confidence == pytest.approx(0.85) and labeling_doubt(sure) is None
    unsure = labeled([0, 1, -1], [0.5, 0.4, 0.99])
    assert "mean confidence is 0.45, under 0.65" in labeling_doubt(unsure)
    assert labeling_doubt(unsure, threshold=0.4) is None and labeling_doubt(sure, threshold=0.9) is not None
    nothing = labeled([-1, -1], [0.2, 0.3])
    assert np.isnan(nothing.mean_confidence) and "none of the 2 points was labeled" in labeling_doubt(nothing)
    assert "no point in its 1 frames" in labeling_doubt(labeled([], []))  # a file whose markers are all invalid
    # An untrained model takes every point for a ghost: romo.label warns, romo label says so on stderr.
    cloud = unlabeled_c3d(tmp_path / "a.c3d", frames=12)
    with pytest.warns(UserWarning, match="none of the .* points was labeled"):
        romo.label(RawTake.from_padded(cloud, 120.0), model=tiny_model_file)
    capsys.readouterr()
    assert main(["label", str(tmp_path / "a.c3d"), "-o", str(tmp_path / "a.trc"), "--model", str(tiny_model_file)]) == 0
    captured = capsys.readouterr()
    assert "0.0% labeled" in captured.out and "mean confidence" not in captured.out
    assert "warning" in captured.err and "a.c3d" in captured.err and (tmp_path / "a.trc").exists()


@pytest.mark.shared_data
def test_a_capture_of_another_marker_set_is_in_doubt(shared_data):
    """The default model on a Vicon Plug-in Gait capture (not its suit): mean confidence
    0.32 over the file's 580 frames (docs/labeling.md); its first 120 frames here."""
    import romo
    from romo.io.c3d import read_c3d

    raw = read_c3d(shared_data / "c3d" / "formats" / "Vicon.c3d").raw_take()
    first = RawTake(raw.points[:raw.offsets[120]], raw.offsets[:121], raw.rate)
    with pytest.warns(UserWarning, match="mean confidence is 0.[0-5]"):
        out = romo.label(first)
    assert out.mean_confidence < 0.6


@pytest.mark.shared_data
def test_romo_label_keeps_what_it_can_of_a_capture(shared_data, tiny_model_file, tmp_path, capsys):
    """A capture ezc3d copies keeps its analogs in the labeled C3D; one that only py-c3d
    reads (a big-endian SGI file) gets the labeled markers and unlabeled points, and a note."""
    ezc3d = pytest.importorskip("ezc3d")
    from romo.cli import main
    from romo.io.c3d import read_c3d

    formats = shared_data / "c3d" / "formats"
    walk, sgi = formats / "others__FunctionalWalk.c3d", formats / "c3d.org__sample02__sgi_real.c3d"
    assert main(["label", str(walk), str(sgi), "-o", str(tmp_path), "--model", str(tiny_model_file)]) == 0
    err = capsys.readouterr().err
    assert "note:" in err and "sgi_real.c3d holds the labeled markers and unlabeled points alone" in err
    assert "ezc3d cannot read" in err and "FunctionalWalk" not in err.split("note:")[1].split("\n")[0]
    old, new = ezc3d.c3d(str(walk)), ezc3d.c3d(str(tmp_path / "others__FunctionalWalk.c3d"))
    np.testing.assert_array_equal(new["data"]["analogs"], old["data"]["analogs"])
    assert new["header"]["points"]["first_frame"] == 479
    for path in (walk, sgi):
        source = read_c3d(path).raw_cloud()
        written = read_c3d(tmp_path / path.name).raw_cloud()
        np.testing.assert_array_equal(written[1], source[1])
        assert len(written[0]) == len(source[0])


def test_empty_frames_and_an_empty_take():
    model = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS})
    take = still_take(frames=6)
    off = take.offsets.copy()
    # frames 2 and 3 emptied
    keep = np.ones(len(take.points), bool)
    keep[off[2]:off[4]] = False
    counts = np.diff(off)
    counts[2:4] = 0
    raw = RawTake(take.points[keep], np.r_[0, np.cumsum(counts)], take.rate)
    out = label_take(raw, model, LabelConfig(batch_frames=2))
    assert np.isnan(out.markers[2:4]).all() and out.point_labels.shape == (keep.sum(),)
    empty = label_take(RawTake(np.zeros((0, 3), np.float32), np.zeros(4, np.int64), 120.0), model)
    assert empty.markers.shape == (3, 73, 3) and len(empty.point_labels) == 0


def test_model_files_fail_clearly(tmp_path):
    (tmp_path / "x.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="cannot read"):
        load_model(tmp_path / "x.pt")
    torch.save({"a": 1}, tmp_path / "y.pt")
    with pytest.raises(ValueError, match="not a romo labeling model"):
        load_model(tmp_path / "y.pt")
    with pytest.raises(ValueError, match="no such labeling model"):
        load_model(tmp_path / "none.pt")
    with pytest.raises(ValueError, match="needs segmenter, body and hand"):
        LabelingModel(default_template().layout.names, body=torch.nn.Linear(1, 1))


@pytest.fixture
def tiny_model_file(tmp_path):
    path = tmp_path / "tiny.pt"
    LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}).save(path)
    return path


def test_romo_label_writes_c3d_trc_or_npz_for_one_file_or_many(tiny_model_file, tmp_path, capsys):
    from romo.cli import main
    from romo.io.c3d import read_c3d
    from romo.io.labeled_npz import read_labeled_npz, write_labeled_npz

    (tmp_path / "in").mkdir()
    a, b = tmp_path / "in" / "a.c3d", tmp_path / "in" / "b.c3d"
    unlabeled_c3d(a, seed=1)
    unlabeled_c3d(b, frames=12, seed=2)
    before = a.read_bytes(), b.read_bytes()
    model = ["--model", str(tiny_model_file)]
    # One input: the output's extension says the format.
    assert main(["label", str(a), "-o", str(tmp_path / "a.npz")] + model) == 0
    raw, labeled = read_labeled_npz(tmp_path / "a.npz")
    capture = read_c3d(a)
    np.testing.assert_array_equal(raw.points, capture.raw_cloud()[0])
    assert labeled.markers.shape == (20, 73, 3) and labeled.point_labels.shape == (len(raw.points),)
    assert ((labeled.point_labels >= -1) & (labeled.point_labels < 73)).all()
    assert main(["label", str(a), "-o", str(tmp_path / "a.trc")] + model) == 0
    assert (tmp_path / "a.trc").read_text().splitlines()[2].split("\t")[2:4] == ["20", "73"]
    # Several inputs: a folder, made if missing, one file per input in --format.
    for fmt, ext in ((None, ".c3d"), ("npz", ".npz"), ("trc", ".trc")):
        out = tmp_path / f"out_{fmt}"
        assert main(["label", str(a), str(b), "-o", str(out)] + model + (["--format", fmt] if fmt else [])) == 0
        assert sorted(p.name for p in out.iterdir()) == ["a" + ext, "b" + ext]
    assert read_c3d(tmp_path / "out_None" / "b.c3d").n_frames == 12
    # A C3D output holds every point of its input: the labeled markers, and the points no
    # label took in the trajectories they came from (this untrained model labels few).
    written = read_c3d(tmp_path / "out_None" / "a.c3d")
    assert written.marker_names == tuple(load_model(tiny_model_file).marker_names)
    assert_same_points_per_frame(written.raw_cloud(), capture.raw_cloud())
    assert written.unlabeled.shape[1] > 0
    # --markers-only: the labeled markers alone.
    assert main(["label", str(a), "-o", str(tmp_path / "only.c3d"), "--markers-only"] + model) == 0
    only = read_c3d(tmp_path / "only.c3d")
    assert len(only.marker_names) == 73 and only.unlabeled.shape[1] == 0
    np.testing.assert_array_equal(only.markers, written.markers)
    assert (a.read_bytes(), b.read_bytes()) == before
    capsys.readouterr()
    # Bad outputs are refused before anything is labeled.
    (tmp_path / "other").mkdir()
    twin = tmp_path / "other" / "a.c3d"
    twin.write_bytes(a.read_bytes())
    for argv, message in (([str(a), str(b), "-o", str(tmp_path / "a.npz")], "need an output folder"),
                          ([str(a), str(twin), "-o", str(tmp_path / "twins")], "would both be written"),
                          ([str(a), "-o", str(a)], "must not overwrite an input"),
                          ([str(a), str(b), "-o", str(tmp_path / "in")], "must not overwrite an input"),
                          ([str(a), "-o", str(tmp_path / "a.bvh")], r"ending in .c3d, .trc or .npz"),
                          ([str(a), "-o", str(tmp_path / "x.c3d"), "--format", "npz"], "--format npz but"),
                          ([str(a), str(b), "-o", str(tmp_path / "f"), "--format", "bvh"], "--format: expected"),
                          ([str(a), "-o", str(tmp_path / "nowhere" / "a.c3d")], "nowhere does not exist")):
        assert main(["label"] + argv + model) == 1
        assert message in capsys.readouterr().err
    assert not (tmp_path / "twins").exists() and not (tmp_path / "x.c3d").exists() and not (tmp_path / "nowhere").exists()
    # A broken input among several: the others are written, it is reported, the status is 1.
    broken = tmp_path / "in" / "broken.c3d"
    broken.write_bytes(a.read_bytes()[:600])
    out = tmp_path / "mixed"
    assert main(["label", str(a), str(broken), "-o", str(out)] + model) == 1
    err = capsys.readouterr().err
    assert "broken.c3d" in err and "nothing written" in err and "1 of 2 inputs failed" in err
    assert sorted(p.name for p in out.iterdir()) == ["a.c3d"]
    # The npz reader refuses what is not one of its files, and the writer mismatched takes.
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    np.save(tmp_path / "array.npy", np.zeros(3))
    np.savez(tmp_path / "partial.npz", kind="romo.labeled_take", format_version=1, markers=labeled.markers)
    np.savez(tmp_path / "future.npz", kind="romo.labeled_take", format_version=2)
    (tmp_path / "text.npz").write_text("not a zip")
    for path, message in ((tmp_path / "plain.npz", "not a labeled take of romo"),
                          (tmp_path / "array.npy", "not a labeled take of romo"),
                          (tmp_path / "partial.npz", "without marker_names, offsets, point_confidence"),
                          (tmp_path / "future.npz", "labeled take format 2, expected 1"),
                          (tmp_path / "text.npz", "cannot read this .npz file"), (tmp_path / "none.npz", "no such file")):
        with pytest.raises(ValueError, match=message):
            read_labeled_npz(path)
    with pytest.raises(ValueError, match="expected the same"):
        write_labeled_npz(tmp_path / "bad.npz", RawTake(raw.points[:5], np.array([0, 5]), 120.0), labeled)
    with pytest.raises(ValueError, match="ending in .npz"):
        write_labeled_npz(tmp_path / "bad.c3d", raw, labeled)


@pytest.mark.shared_data
def test_romo_label_runs_on_the_raw_captures(shared_data, tiny_model_file, tmp_path, capsys):
    import os

    from romo.cli import main
    from romo.io.c3d import read_c3d

    for name in ("S01_Pronetokneel01_mksrem.c3d", "S09_KneeltoRun02.c3d"):
        src = shared_data / "c3d" / "raw" / name
        before = os.stat(src).st_mtime_ns
        out = tmp_path / name
        assert main(["label", str(src), "-o", str(out), "--model", str(tiny_model_file)]) == 0
        cap = read_c3d(out)
        assert len(cap.marker_names) == 73 and cap.n_frames == read_c3d(src).n_frames
        assert os.stat(src).st_mtime_ns == before
    assert main(["label", str(src), "-o", str(src), "--model", str(tiny_model_file)]) == 1
    assert main(["label", str(src), "-o", str(tmp_path / "x.c3d"), "--model", str(tmp_path / "none.pt")]) == 1
    assert "no such labeling model" in capsys.readouterr().err
    # the ablations' options
    for options in (["--single-frame"], ["--no-features", "--q", "1", "--no-follow", "--batch-frames", "64", "--no-rigid"],
                    ["--workers", "1", "--no-turn-guard", "--no-hand-adaptation"]):
        out = tmp_path / "ablation.c3d"
        assert main(["label", str(src), "-o", str(out), "--model", str(tiny_model_file)] + options) == 0
        assert read_c3d(out).n_frames == read_c3d(src).n_frames
    from romo.cli import _label_config, build_parser

    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d", "--no-rigid"])).rigid is None
    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d"])).rigid is not None
    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d"])).turn_guard is not None
    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d", "--no-turn-guard"])).turn_guard is None
    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d"])).hand_adaptation is not None
    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d",
                                                    "--no-hand-adaptation"])).hand_adaptation is None
    assert _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d", "--workers", "3"])).workers == 3
    rounds = _label_config(build_parser().parse_args(["label", "x.c3d", "-o", "y.c3d", "--adaptation-rounds", "3"]))
    assert rounds.hand_adaptation == dataclasses.replace(LabelConfig().hand_adaptation, rounds=3)
    for bad, message in ((["--q", "-1"], "q >= 0"), (["--batch-frames", "0"], "batch_frames"),
                         (["--workers", "0"], "LabelConfig.workers"), (["--adaptation-rounds", "0"], "HandAdaptation.rounds"),
                         (["--adaptation-rounds", "2", "--no-hand-adaptation"], "exclude each other")):
        assert main(["label", str(src), "-o", str(tmp_path / "y.c3d"), "--model", str(tiny_model_file)] + bad) == 1
        assert message in capsys.readouterr().err and not (tmp_path / "y.c3d").exists()


@pytest.mark.shared_data
def test_romo_eval_label_prints_the_tables(shared_data, tiny_model_file, tmp_path, capsys):
    from romo.cli import main

    whole = tmp_path / "whole.pt"
    LabelingModel.untrained(staged=False, aligner=False, sizes={"whole": (16, 1)}).save(whole)
    assert main(["eval", "label", "--model", str(tiny_model_file), "--baseline", str(whole), "--data", str(shared_data),
                 "--profiles", "production", "--takes", "1", "--frames", "40"]) == 0
    out = capsys.readouterr().out
    for row in ("full (tracklets", "without tracklets", "lambda=0", "q=1", "q=2", "world positions", "thumb-side",
                "steady rotations", "SOMA-like"):
        assert row in out
    assert "body F1" in out and "hand F1" in out
    assert "per take, full (tracklets, features, q=0), body F1: " in out
    assert "per take, full (tracklets, features, q=0), hand F1: " in out
    assert main(["eval", "label", "--model", str(tiny_model_file), "--data", str(shared_data), "--profiles", "grab",
                 "--takes", "1", "--frames", "40", "--procedural-fingers", "1", "--adaptation-seeds", "0", "1"]) == 0
    out = capsys.readouterr().out
    assert "procedural fingers with probability 1" in out
    assert "full row over adaptation seeds 0 1, body F1: " in out and "full row over adaptation seeds 0 1, hand F1: " in out
    assert main(["eval", "label", "--model", str(tiny_model_file), "--data", str(shared_data), "--takes", "1",
                 "--procedural-fingers", "2"]) == 1
    assert "procedural_fingers expected a probability" in capsys.readouterr().err


@pytest.mark.shared_data
def test_held_out_takes_with_procedural_fingers(shared_data):
    from romo.eval.label_eval import held_out_takes

    template, grasps = held_out_takes(shared_data, ["production"], 2, 30)
    _, procedural = held_out_takes(shared_data, ["production"], 2, 30, procedural_fingers=1.0)
    fingers = np.nonzero(template.layout.parts > 0)[0]
    for a, b in zip(grasps["production"], procedural["production"]):
        assert a.n_frames == b.n_frames == 30
        # the finger markers about their centroid: other poses (the motion-level test in
        # test_train_loop checks that the bodies are the same motions)
        rel = lambda t: t.markers[:, fingers] - t.markers[:, fingers].mean(1, keepdims=True)  # noqa: E731
        assert np.abs(rel(a) - rel(b)).max() > 0.01


def test_eval_runs_the_networks_once_per_network_configuration(monkeypatch):
    import dataclasses

    from romo.eval import label_eval

    full = LabelConfig()
    later_stages = [dataclasses.replace(full, use_tracklets=False), dataclasses.replace(full, resolve_sides=True),
                    dataclasses.replace(full, tracklets=dataclasses.replace(full.tracklets, q=1.0)),
                    dataclasses.replace(full, tracklets=dataclasses.replace(full.tracklets, split_conflicts=False))]
    assert all(c.network_stages() == full.network_stages() for c in later_stages)
    for change in ({"hand_steady_s": 0.0}, {"hand_steady_deg": 10.0}, {"body_steady_s": 0.0},
                   {"body_steady_deg": 10.0}, {"route_threshold": 0.5}, {"batch_frames": 7},
                   {"refine_alignment": True}, {"sinkhorn_iters": 5}, {"hand_drop_sure_other": False},
                   {"hand_wrist_weight": 0.0}, {"turn_guard": None}, {"hand_refit": None},
                   {"body_align_step_s": 0.1}):
        assert dataclasses.replace(full, **change).network_stages() != full.network_stages()
    take = still_take()
    model = LabelingModel.untrained(staged=True, hand_aligner=True, sizes={"body": (8, 1), "hand": (8, 1), "segmenter": (8, 1)})
    passes = []
    real = label_eval.network_confidences
    monkeypatch.setattr(label_eval, "network_confidences",
                        lambda m, raw, cfg, clouds=None, stages=None: passes.append((cfg, clouds, m, stages))
                        or real(m, raw, cfg, clouds, stages))
    out = label_eval.evaluate(model, [take, take], default_template().layout.parts, per_take=True)
    assert set(out) == set(label_eval.ABLATIONS)
    # Every row's name fits the table's first column.
    assert max(len(name) for name in label_eval.ABLATIONS) <= 52
    # Per take: the same take twice scores as the two pooled.
    for r in out.values():
        assert len(r["takes"]) == 2
        for one in r["takes"]:
            for part in ("body", "hands"):
                assert one[part]["f1"] == pytest.approx(r[part]["f1"])
                assert one[part]["accuracy"] == pytest.approx(r[part]["accuracy"])
    lines = label_eval.format_per_take(out, "q=1").splitlines()
    assert len(lines) == 2 and lines[0].startswith("per take, q=1, body F1: ")
    assert len(lines[1].split(": ")[1].split()) == 2
    # Six network configurations, two takes; each configuration's first pass keeps the
    # hand clouds and labels without the adaptation, each of its HandAdaptation.rounds
    # passes after it runs the hand net adapted once more (the row without the adaptation
    # is the full row's first pass).
    seen = [(c.hand_steady_s, c.body_steady_s, c.turn_guard, c.hand_drop_sure_other, c.hand_wrist_weight, c.hand_refit)
            for c, _, _, _ in passes]
    h, b, g, w, r = full.hand_steady_s, full.body_steady_s, full.turn_guard, full.hand_wrist_weight, full.hand_refit
    configs = [(h, b, g, True, w, r), (0.0, 0.0, g, True, w, r), (h, b, None, True, w, r), (h, b, g, False, w, r),
               (h, b, g, True, 0.0, r), (h, b, g, True, w, None)]
    per_config = 1 + full.hand_adaptation.rounds
    assert per_config >= 2 and seen == [c for c in configs for _ in range(per_config)] * 2
    for k, (cfg, clouds, m, stages) in enumerate(passes):
        start = k - k % per_config  # the configuration's first pass
        first = k == start
        assert (cfg.hand_adaptation is None) == first and (clouds is not None) == first
        assert (m is model) == first and (m.hand is model.hand) == first
        assert first or m.hand is not passes[k - 1][2].hand  # adapted again each round
        # the later passes take their body stages from their own first pass, as label_take does
        assert stages is not None and (first or stages is passes[start][3])
        assert first or all(s is not stages for _, _, _, s in passes[:start])


def test_label_config_rejects_bad_values():
    for bad in ({"batch_frames": 0}, {"batch_frames": 2.5}, {"sinkhorn_iters": 0}, {"route_threshold": 1.0},
                {"route_threshold": float("nan")}, {"hand_min_confidence": -0.1}, {"hand_max_rms": 0.0},
                {"hand_steady_s": -0.1}, {"hand_steady_s": float("inf")}, {"hand_steady_deg": 181.0},
                {"body_steady_s": -1.0}, {"body_steady_deg": -1.0}, {"dustbin_weight": 0.0},
                {"dustbin_weight": float("nan")}, {"hand_wrist_weight": 1.5}, {"hand_wrist_weight": float("nan")},
                {"refine_min_confidence": 2.0}, {"workers": 0}, {"workers": 1.5}, {"workers": True},
                {"turn_guard": 60.0}, {"hand_refit": 0.2}, {"body_align_step_s": -0.01},
                {"body_align_step_s": float("nan")}, {"body_align_step_s": float("inf")}):
        with pytest.raises(ValueError, match=f"LabelConfig.{next(iter(bad))}: expected"):
            LabelConfig(**bad)


def test_root_fit_recovers_the_residual_rotation_from_the_waist_markers(rng):
    from romo.labeling.networks import _root_fit
    from romo.synth.rotations import axis_angle_to_matrix

    model = LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS})
    W = len(model.waist_index)
    assert W == 6
    B = 4
    R = axis_angle_to_matrix(rng.normal(0, 0.3, (B, 3))).astype(np.float32)
    pts = np.einsum("bij,mj->bmi", R, model.waist_rest - model.waist_rest.mean(0)) + 0.1  # (B, W, 3)
    rows = np.zeros((B * W, 54), np.float32)
    rows[np.arange(B * W), np.tile(model.waist_index, B)] = 0.9
    rows[3, model.waist_index[3]] = 0.1  # one marker unsure: left out, the other 5 suffice
    slots = np.arange(B * W)
    frame = np.repeat(np.arange(B), W)
    R_fit, ok = _root_fit(model, rows, slots, frame, pts.reshape(-1, 3), B, LabelConfig())
    assert ok.all()
    np.testing.assert_allclose(R_fit, R, atol=1e-4)
    rows[:W] = 0  # frame 0: nothing found
    R_fit, ok = _root_fit(model, rows, slots, frame, pts.reshape(-1, 3), B, LabelConfig())
    assert not ok[0] and ok[1:].all() and (R_fit[0] == np.eye(3)).all()


def _random_batches(raw, n_labels, batch, seed=0):
    """(t0, t1, confidences, features) batches of peaked random confidences, made on the fly."""
    rng = np.random.default_rng(seed)
    for t0 in range(0, raw.n_frames, batch):
        t1 = min(raw.n_frames, t0 + batch)
        n = raw.offsets[t1] - raw.offsets[t0]
        yield t0, t1, rng.dirichlet(np.full(n_labels + 1, 0.2), n).astype(np.float32), rng.normal(size=(n, 8)).astype(np.float32)


def test_labeling_memory_stays_bounded_on_a_long_take():
    # 20,000 frames of 40 points: the whole take's confidences would take 59 MB; labeling
    # it batch by batch must never hold them (numpy allocations, traced).
    import tracemalloc

    from romo.labeling.pipeline import label_batches
    from romo.bodies import default_template

    names = default_template().layout.names
    T, n = 20000, 40
    rng = np.random.default_rng(1)
    walk = np.cumsum(rng.normal(0, 0.002, (T, n, 3)), 0).astype(np.float32) + rng.uniform(-1, 1, (1, n, 3)).astype(np.float32)
    raw = RawTake(walk.reshape(-1, 3), np.arange(T + 1, dtype=np.int64) * n, 120.0)
    whole_bytes = T * n * (len(names) + 1) * 4
    tracemalloc.start()
    out = label_batches(raw, _random_batches(raw, len(names), 256), names, LabelConfig(batch_frames=256, use_features=False))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert out.point_labels.shape == (T * n,) and (out.point_labels >= 0).mean() > 0.5
    # Kept per point: labels, ids, top-K labels and confidences, markers out: about 90 bytes.
    assert peak < 0.6 * whole_bytes, (peak, whole_bytes)


@pytest.mark.parametrize("use_tracklets", [True, False])
def test_dustbin_weight_decides_between_a_label_and_the_dustbin(use_tracklets):
    from romo.labeling.pipeline import labels_from_confidences

    # One point per frame standing still (one tracklet), label 2 at 0.3 against a dustbin of 0.5.
    names = ("A", "B", "C", "D")
    T = 6
    raw = RawTake(np.zeros((T, 3), np.float32), np.arange(T + 1, dtype=np.int64), 120.0)
    conf = np.tile(np.array([[0.1, 0.05, 0.3, 0.05, 0.5]], np.float32), (T, 1))
    given = conf.copy()
    feats = np.zeros((T, 1), np.float32)
    for weight, label, confidence in ((1.0, -1, 0.5), (0.7, -1, 0.5), (0.5, 2, 0.3), (0.1, 2, 0.3)):
        cfg = LabelConfig(dustbin_weight=weight, use_tracklets=use_tracklets, use_features=False)
        out = labels_from_confidences(raw, conf, feats, names, cfg)
        assert (out.point_labels == label).all(), weight
        np.testing.assert_allclose(out.point_confidence, confidence)  # a ghost reports its own dustbin confidence
    np.testing.assert_array_equal(conf, given)  # the caller's confidences are not touched


@pytest.mark.parametrize("q", [0.0, 1.0, 2.0])
def test_single_frame_conflicts_go_by_confidence_for_every_q(q):
    import dataclasses

    from romo.labeling.pipeline import labels_from_confidences

    # Two points of one frame both want label 0; the surer one (listed second) gets it,
    # the other its next label.
    raw = RawTake(np.array([[0, 0, 0], [1, 0, 0]], np.float32), np.array([0, 2]), 120.0)
    conf = np.array([[0.6, 0.3, 0.1], [0.9, 0.05, 0.05]], np.float32)
    cfg = LabelConfig(use_tracklets=False, dustbin_weight=1.0)
    cfg = dataclasses.replace(cfg, tracklets=dataclasses.replace(cfg.tracklets, q=q))
    out = labels_from_confidences(raw, conf, np.zeros((2, 1), np.float32), ("A", "B"), cfg)
    np.testing.assert_array_equal(out.point_labels, [1, 0])


def test_point_confidence_is_that_of_the_final_label():
    from romo.labeling.pipeline import TOP_K, labels_from_confidences
    from romo.labeling.sides import resolve_sides, side_pairs

    take = still_take(frames=12)
    raw = RawTake(take.points, take.offsets, take.rate)
    N = 73
    rng = np.random.default_rng(3)
    conf = rng.dirichlet(np.full(N + 1, 0.05), len(raw.points)).astype(np.float32)
    feats = np.zeros((len(raw.points), 1), np.float32)
    names = default_template().layout.names
    frame = np.repeat(np.arange(raw.n_frames), np.diff(raw.offsets))
    # the thumb-side test works frame by frame: the confidences it leaves are those reported
    sided = resolve_sides(conf, raw.points, frame, raw.n_frames, side_pairs(names))
    assert (sided != conf).any()
    for cfg, given in ((LabelConfig(batch_frames=5, use_tracklets=False, resolve_sides=False), conf),
                       (LabelConfig(batch_frames=5, use_features=False, resolve_sides=False), conf),
                       (LabelConfig(batch_frames=5, use_features=False, resolve_sides=True), sided)):
        out = labels_from_confidences(raw, conf, feats, names, cfg)
        real = out.point_labels >= 0
        exact = given[np.arange(len(conf)), np.where(real, out.point_labels, N)]
        rank = (given[:, :N] > exact[:, None]).sum(1)
        inside = ~real | (rank < TOP_K)
        np.testing.assert_array_equal(out.point_confidence[inside], exact[inside])
        assert (out.point_confidence[~inside] == 0).all() and (exact[~inside] <= 1 / (TOP_K + 1)).all()
        assert real.sum() > 100


def test_label_batches_rejects_batches_that_do_not_fit():
    from romo.labeling.pipeline import label_batches

    take = still_take(frames=4)
    raw = RawTake(take.points, take.offsets, take.rate)
    names = default_template().layout.names
    n = raw.offsets[2]
    good = np.full((n, 74), 1 / 74, np.float32)
    with pytest.raises(ValueError, match="expected frames from 0"):
        label_batches(raw, iter([(1, 2, good, None)]), names, LabelConfig())
    with pytest.raises(ValueError, match="confidences of shape"):
        label_batches(raw, iter([(0, 2, good[:, :10], None)]), names, LabelConfig())
    with pytest.raises(ValueError, match="ended at frame 2 of 4"):
        label_batches(raw, iter([(0, 2, good, None)]), names, LabelConfig())


def test_hand_aligner_input_leaves_out_what_the_body_net_is_sure_of():
    from romo.labeling.networks import _sure_other

    rows = np.zeros((3, 54), np.float32)
    rows[0, 25], rows[1, 3], rows[2, 3] = 0.9, 0.9, 0.9  # a wrist marker, then another marker twice
    mask = np.array([[True, True, True, True, False]])
    slot = np.array([[0, 1, 2, 3, -1]])
    sure = _sure_other(rows, np.array([0, 1, 2]), np.array([1.0, 1.0, 0.3]), np.array([25, 26, 27, 28]), slot, mask)
    # the wrist marker stays, the sure other marker goes, the unsure one (P(body) 0.3) and a
    # point the body net never saw stay; padding is never "sure".
    assert sure.tolist() == [[False, True, False, False, False]]


def test_finger_points_are_tracked_with_their_own_threshold():
    # Finger marker 53 vanishes after frame 4; marker 54, 2 cm away, shows from frame 5.
    # Under the body's 6 cm they join one tracklet and 54 takes 53's label; with the
    # labels' parts known, finger points are held to th_pos_hand and both come out right.
    from romo.labeling.pipeline import labels_from_confidences
    from romo.labeling.tracklets import TrackletConfig

    names = default_template().layout.names
    parts = np.asarray(default_template().layout.parts)
    pts = np.array([[0.0, 0, 1]] * 5 + [[0.02, 0, 1]] * 5, np.float32)
    raw = RawTake(pts, np.arange(11, dtype=np.int64), 120.0)
    conf = np.full((10, 74), 0.001, np.float32)
    conf[:5, 53], conf[5:, 54], conf[5:, 53] = 0.9, 0.5, 0.3
    feats = np.ones((10, 4), np.float32)
    cfg = LabelConfig(batch_frames=4, tracklets=TrackletConfig(follow_hands=False))
    assert labels_from_confidences(raw, conf, feats, names, cfg).point_labels.tolist() == [53] * 10
    assert labels_from_confidences(raw, conf, feats, names, cfg, parts).point_labels.tolist() == [53] * 5 + [54] * 5
    with pytest.raises(ValueError, match="parts"):
        labels_from_confidences(raw, conf, feats, names, cfg, parts[:5])
    # Following the hand: the one label that jumps 2 cm is outvoted by three still
    # markers of the same hand (labels 56-58), so the hand does not seem to move.
    still = np.array([[0.05, 0, 1], [0.08, 0, 1], [0.11, 0, 1]], np.float32)
    pts4 = np.concatenate([np.concatenate([pts[t:t + 1], still]) for t in range(10)])
    conf4 = np.full((40, 74), 0.001, np.float32)
    for t in range(10):
        conf4[4 * t] = conf[t]
        conf4[4 * t + 1:4 * t + 4][np.arange(3), [56, 57, 58]] = 0.9
    raw4 = RawTake(pts4, np.arange(0, 41, 4, dtype=np.int64), 120.0)
    out = labels_from_confidences(raw4, conf4, np.ones((40, 4), np.float32), names, LabelConfig(batch_frames=4), parts)
    assert out.point_labels[::4].tolist() == [53] * 5 + [54] * 5
    assert (out.point_labels.reshape(10, 4)[:, 1:] == [56, 57, 58]).all()


def test_a_point_wavering_between_body_and_hand_keeps_one_tracklet_and_label():
    # The thumb's marker 53 (LTHM3) sits still by three still markers of its hand (56-58);
    # the nets split its mass about evenly between it and the hand-back marker 17 (LIHAND),
    # with 53 ahead in 12 of the 20 frames (the first among them). Tracked with its own
    # part in each frame it changes stream whenever the lead changes, and the tracklets
    # of the body's stream vote 17; kept along its chain it stays one tracklet, labeled 53.
    from romo.labeling.pipeline import labels_from_confidences
    from romo.labeling.tracklets import TrackletConfig

    names = default_template().layout.names
    parts = np.asarray(default_template().layout.parts)
    assert names[53] == "LTHM3" and names[17] == "LIHAND"
    still = np.array([[0.05, 0, 1], [0.08, 0, 1], [0.11, 0, 1]], np.float32)
    hand_ahead = np.random.default_rng(5).permutation([True] * 11 + [False] * 8)
    hand_ahead = np.r_[True, hand_ahead]
    pts = np.concatenate([np.concatenate([[[0.0, 0, 1]], still]) for _ in range(20)]).astype(np.float32)
    conf = np.full((80, 74), 0.001, np.float32)
    for t in range(20):
        conf[4 * t] = 0.0
        conf[4 * t, 53], conf[4 * t, 17] = (0.5, 0.45) if hand_ahead[t] else (0.45, 0.5)
        conf[4 * t + 1:4 * t + 4][np.arange(3), [56, 57, 58]] = 0.9
    raw = RawTake(pts, np.arange(0, 81, 4, dtype=np.int64), 120.0)
    feats = np.ones((80, 4), np.float32)
    thumb = np.arange(0, 80, 4)
    labels = {}
    for speed in (None, 3.6):  # each point its own part, then parts kept
        cfg = LabelConfig(batch_frames=8, tracklets=TrackletConfig(part_keep_speed=speed))
        labels[speed] = labels_from_confidences(raw, conf, feats, names, cfg, parts).point_labels
        assert (labels[speed].reshape(20, 4)[:, 1:] == [56, 57, 58]).all()
    assert labels[3.6][thumb].tolist() == [53] * 20
    assert (labels[None][thumb] == 17).sum() >= 4  # the body stream's pieces take the hand-back label


def test_parts_without_hand_labels_track_every_point_as_body():
    from romo.labeling.pipeline import labels_from_confidences

    names = tuple(f"M{i}" for i in range(4))
    rng = np.random.default_rng(3)
    pts = (np.tile(rng.uniform(-0.5, 0.5, (4, 3)), (10, 1)) + rng.normal(0, 0.001, (40, 3))).astype(np.float32)
    raw = RawTake(pts, np.arange(0, 41, 4, dtype=np.int64), 120.0)
    conf = np.full((40, 5), 0.01, np.float32)
    conf[np.arange(40), np.tile(np.arange(4), 10)] = 0.9
    out = labels_from_confidences(raw, conf, np.ones((40, 2), np.float32), names, LabelConfig(batch_frames=3),
                                  np.zeros(4, np.int64))
    assert out.point_labels.tolist() == list(range(4)) * 10


def test_a_finger_hidden_for_two_frames_keeps_its_tracklet_and_label():
    # Finger marker 53 is seen in frames 0-9, hidden in 10-11 and back in 12-14, where
    # the net votes 54 for it; three still markers of the same hand (56-58) give the
    # hand's motion. With the fingers' window (1/30 s: 4 frames at 120 Hz) the marker
    # stays one tracklet and its ten right votes carry it; in the body's window (2
    # frames) its return starts a tracklet of its own, labeled 54.
    from romo.labeling.pipeline import labels_from_confidences
    from romo.labeling.tracklets import TrackletConfig

    names = default_template().layout.names
    parts = np.asarray(default_template().layout.parts)
    still = np.array([[0.05, 0, 1], [0.08, 0, 1], [0.11, 0, 1]], np.float32)
    frames, rows = [], []
    for t in range(15):
        seen = t not in (10, 11)
        frames.append(np.concatenate([[[0.0, 0, 1]], still]) if seen else still)
        c = np.full((len(frames[-1]), 74), 0.001, np.float32)
        c[-3:][np.arange(3), [56, 57, 58]] = 0.9
        if seen:
            c[0, 53], c[0, 54] = (0.9, 0.001) if t < 10 else (0.3, 0.5)
        rows.append(c)
    pts, conf = np.concatenate(frames), np.concatenate(rows)
    raw = RawTake(pts, np.r_[0, np.cumsum([len(f) for f in frames])].astype(np.int64), 120.0)
    feats = np.ones((len(pts), 4), np.float32)
    finger = np.all(pts == [0.0, 0, 1], axis=1)
    for hand_window_s, returned in ((1 / 30, 53), (None, 54)):
        cfg = LabelConfig(batch_frames=8, tracklets=TrackletConfig(hand_window_s=hand_window_s))
        out = labels_from_confidences(raw, conf, feats, names, cfg, parts).point_labels
        assert out[finger].tolist() == [53] * 10 + [returned] * 3
        assert (out[~finger].reshape(15, 3) == [56, 57, 58]).all()


def test_a_finger_tracklet_is_cut_where_positions_contradict_its_link():
    # Finger marker 53 is seen in frames 0-9 (votes 53). From frame 10 it is gone and two
    # points stay: one 2 mm from its place (features unlike its own, votes 55) and one
    # 10 mm away (its features, votes 54). The features carry the tracklet on to the far
    # point, whose 15 votes would then outweigh the marker's 10; the cut at that link
    # (TrackletConfig.hand_split_ratio) leaves the marker its own label.
    from romo.labeling.pipeline import labels_from_confidences
    from romo.labeling.tracklets import TrackletConfig

    names = default_template().layout.names
    parts = np.asarray(default_template().layout.parts)
    still = np.array([[0.05, 0, 1], [0.08, 0, 1], [0.11, 0, 1]], np.float32)
    f1, f2 = np.eye(4, dtype=np.float32)[:2]
    frames, rows, feats = [], [], []
    for t in range(25):
        moving = [[0.0, 0, 1]] if t < 10 else [[0.002, 0, 1], [0.0, 0.010, 1]]
        frames.append(np.concatenate([np.array(moving, np.float32), still]))
        c = np.full((len(frames[-1]), 74), 0.001, np.float32)
        c[-3:][np.arange(3), [56, 57, 58]] = 0.9
        if t < 10:
            c[0, 53] = 0.9
        else:
            c[0, 55], c[1, 54] = 0.9, 0.9
        rows.append(c)
        feats.append(np.stack([f1] if t < 10 else [f2, f1]))
        feats[-1] = np.concatenate([feats[-1], np.tile(f1, (3, 1))])
    pts, conf, feats = np.concatenate(frames), np.concatenate(rows), np.concatenate(feats)
    raw = RawTake(pts, np.r_[0, np.cumsum([len(f) for f in frames])].astype(np.int64), 120.0)
    marker = np.all(pts == [0.0, 0, 1], axis=1)
    near, far = np.all(pts == [0.002, 0, 1], axis=1), np.all(pts == [0.0, 0.010, 1], axis=1)
    for ratio, first in ((0.5, 53), (None, 54)):
        cfg = LabelConfig(batch_frames=8, tracklets=TrackletConfig(hand_split_ratio=ratio))
        out = labels_from_confidences(raw, conf, feats, names, cfg, parts).point_labels
        assert out[marker].tolist() == [first] * 10
        assert (out[far] == 54).all() and (out[near] == 55).all()


class _CountingLabeler(OracleLabeler):
    """An OracleLabeler that records how many valid points each call got."""

    def scores(self, points, mask):
        self.seen = getattr(self, "seen", 0) + int(mask.sum())
        return super().scores(points, mask)


class _MisroutingSegmenter(OracleSegmenter):
    """The oracle segmenter, but sure that the right wrist and hand-back markers
    (RIWR, ROWR, RIHAND, ROHAND) are right-hand points: the routing error at the wrist."""

    def forward(self, points, mask):
        out = super().forward(points, mask)
        wrist = torch.isin(self.lookup(points), torch.tensor([25, 26, 27, 28]))
        out[wrist] = torch.tensor([0.0, 0.0, 10.0, 0.0])
        return out


def test_a_body_net_trained_on_whole_clouds_sees_every_point_and_mends_wrist_routing():
    import dataclasses

    take = still_take(frames=6)
    raw = RawTake(take.points, take.offsets, take.rate)
    base = oracle_model(take)
    seg = _MisroutingSegmenter(base.segmenter.table.numpy(), base.segmenter.table_labels.numpy(), default_template().layout.parts)
    wrist = np.isin(take.labels, [25, 26, 27, 28])
    assert wrist.sum() >= 4 * 6 - 2  # the still take sees (nearly) all of them
    cfg = LabelConfig(use_tracklets=False, use_features=False)
    for sees_all in (False, True):
        body = _CountingLabeler(base.body.table.numpy(), base.body.table_labels.numpy(), 53)
        configs = {"body": {"body_finger_share": 1.0 if sees_all else 0.02}}
        model = dataclasses.replace(base, segmenter=seg, body=body, configs=configs)
        assert model.body_sees_fingers == sees_all
        out = label_take(raw, model, cfg)
        if sees_all:  # every point, fingers too; the body net's confidence stands alone
            assert body.seen == len(raw.points)
            np.testing.assert_array_equal(out.point_labels, take.labels)
        else:  # the segmenter kept the wrist markers from the body net: they are lost, and
            # with them the right hand's frame (fitted to them), so its fingers too
            assert body.seen < len(raw.points) - wrist.sum() + 1
            assert (out.point_labels[wrist] != take.labels[wrist]).all()
            rest = ~wrist & (take.labels < 63)
            np.testing.assert_array_equal(out.point_labels[rest], take.labels[rest])


def test_body_routed_weights_share_out_the_body_dustbin():
    from romo.labeling.networks import _body_routed_weights

    rng = np.random.default_rng(3)
    mask = np.array([[True, True, True, False], [True, False, False, False]])
    prob = rng.dirichlet(np.ones(4), size=mask.shape).astype(np.float32)
    weight = {"body": prob[..., 0] + prob[..., 3], "left": prob[..., 1], "right": prob[..., 2], "ghost": prob[..., 3]}
    rows = rng.dirichlet(np.ones(54), size=4).astype(np.float32)
    slot = np.array([[0, 1, 2, -1], [3, -1, -1, -1]])
    out = _body_routed_weights(weight, rows, np.arange(4), slot, mask)
    total = out["left"] + out["right"] + out["ghost"]
    np.testing.assert_allclose(total[mask], rows[:, -1], rtol=1e-5)  # the dustbin, all of it, no more
    np.testing.assert_allclose(out["left"][mask] / out["ghost"][mask], prob[..., 1][mask] / prob[..., 3][mask], rtol=1e-5)
    assert (total[~mask] == 0).all()
    # A point the segmenter puts all on the body: no share to give, nothing comes out (no NaN).
    weight = {k: np.where(np.arange(4) == 0, 0.0, v).astype(np.float32) if k != "body" else v for k, v in weight.items()}
    out = _body_routed_weights(weight, rows, np.arange(4), slot, mask)
    assert np.isfinite(out["left"]).all() and out["left"][0, 0] == 0


def test_hand_centre_is_the_fingers_not_the_far_points_given_a_little_weight():
    from romo.labeling.networks import _hand_centres, _weighted_median

    rng = np.random.default_rng(5)
    fingers = rng.normal(0, 0.03, (2, 16, 3)).astype(np.float32) + np.float32([0.4, 0.1, 0.2])
    far = rng.uniform(-0.8, 0.8, (2, 6, 3)).astype(np.float32)  # body points given P(hand) 0.2
    src = np.concatenate([fingers, far, np.zeros((2, 2, 3), np.float32)], 1)
    weight = np.concatenate([np.full((2, 16), 0.9), np.full((2, 6), 0.2), np.ones((2, 2))], 1)
    mask = np.ones((2, 24), bool)
    mask[:, 22:] = False  # padding, weight or not, counts for nothing
    mask[1] = False  # no point: no centre
    centre, has = _hand_centres(src, mask, weight)
    assert has.tolist() == [True, False]
    truth = fingers[0].mean(0)
    w = weight[0, :22, None]
    assert np.linalg.norm((w * src[0, :22]).sum(0) / w.sum() - truth) > 0.02  # what the plain weighted mean gives
    assert np.linalg.norm(centre[0] - truth) < 0.01
    # The weighted median against a direct one: the smallest value whose cumulative weight reaches half.
    x = rng.normal(size=(3, 9, 3)).astype(np.float32)
    wm = rng.uniform(0, 1, (3, 9)).astype(np.float32)
    wm[0, :4] = 0
    got = _weighted_median(x, wm)
    for b in range(3):
        for a in range(3):
            order = np.argsort(x[b, :, a])
            cw = np.cumsum(wm[b, order])
            assert got[b, a] == x[b, order[np.searchsorted(cw, 0.5 * wm[b].sum())], a]


def test_a_hand_nets_dustbin_share_goes_back_to_the_body_nets_answer():
    from romo.labeling.networks import _mix_hand_part

    rng = np.random.default_rng(8)
    body_rows = rng.dirichlet(np.ones(54), 5).astype(np.float32)
    hand_rows = rng.dirichlet(np.ones(11), 3).astype(np.float32)
    idx, w = np.array([0, 2, 3]), np.array([0.6, 0.2, 1.0], np.float32)
    conf = np.zeros((5, 74), np.float32)
    conf[:, :53], conf[:, 73] = 0.5 * body_rows[:, :-1], 0.5 * body_rows[:, -1]  # P(body) 0.5
    before = conf.copy()
    _mix_hand_part(conf, idx, w, hand_rows, body_rows, first=63, n_finger=10)
    for j, i in enumerate(idx):
        np.testing.assert_allclose(conf[i, 63:73], w[j] * hand_rows[j, :-1], rtol=1e-6)
        back = w[j] * hand_rows[j, -1]
        np.testing.assert_allclose(conf[i, :53], (0.5 + back) * body_rows[i, :-1], rtol=1e-5)
        np.testing.assert_allclose(conf[i, 73], (0.5 + back) * body_rows[i, -1], rtol=1e-5)
        np.testing.assert_allclose(conf[i].sum(), 0.5 + w[j], rtol=1e-5)  # no mass made or lost
    np.testing.assert_array_equal(conf[[1, 4]], before[[1, 4]])
    # Without the body net's own answer (it saw every point): the share is dropped.
    conf = before.copy()
    _mix_hand_part(conf, idx, w, hand_rows, None, first=53, n_finger=10)
    np.testing.assert_array_equal(conf[:, :53], before[:, :53])
    np.testing.assert_allclose(conf[idx, 53:63], w[:, None] * hand_rows[:, :-1], rtol=1e-6)
    # A hand net with the wrist labels (10 fingers, IWR, OWR, IHAND, OHAND, dustbin): its
    # wrist-marker confidences add to those body columns, the rest as before.
    wrist_rows = rng.dirichlet(np.ones(15), 3).astype(np.float32)
    wrist_cols = np.array([20, 21, 22, 23])
    conf = before.copy()
    _mix_hand_part(conf, idx, w, wrist_rows, body_rows, first=63, n_finger=10, wrist_columns=wrist_cols)
    for j, i in enumerate(idx):
        back = w[j] * wrist_rows[j, -1]
        np.testing.assert_allclose(conf[i, 63:73], w[j] * wrist_rows[j, :10], rtol=1e-6)
        want = (0.5 + back) * body_rows[i, :-1]
        want[wrist_cols] += w[j] * wrist_rows[j, 10:14]
        np.testing.assert_allclose(conf[i, :53], want, rtol=1e-5)
        np.testing.assert_allclose(conf[i].sum(), 0.5 + w[j], rtol=1e-5)


def test_wrist_routing_sends_the_body_nets_wrist_markers_near_a_hand_to_it():
    from romo.labeling.networks import HAND_RADIUS, _wrist_routing

    # One frame of 4 points: a routed finger, a wrist marker near the hand (body net:
    # 0.7 on the wrist columns), the same far from the hand, and a near point the body
    # net gives elsewhere.
    mask = np.ones((1, 4), bool)
    slot = np.arange(4)[None]
    local = np.array([[[0.02, 0, 0], [0.08, 0, 0], [HAND_RADIUS + 0.05, 0, 0], [0.05, 0, 0]]], np.float32)
    rows = np.zeros((4, 54), np.float32)
    wrist = np.array([25, 26, 27, 28])
    rows[1, 25], rows[1, 27] = 0.4, 0.3
    rows[2, 26] = 0.9
    rows[3, 3], rows[3, 25] = 0.8, 0.1
    keep = np.array([[True, False, False, False]])
    weight = np.array([[0.9, 0.1, 0.0, 0.05]], np.float32)
    k, w = _wrist_routing(keep, weight, local, np.array([True]), rows, np.arange(4), slot, mask, wrist, 0.8)
    assert k.tolist() == [[True, True, False, False]]
    np.testing.assert_allclose(w, [[0.9, 0.8, 0.0, 0.05]])
    # A frame without a hand centre routes nothing more.
    k, _ = _wrist_routing(keep, weight, local, np.array([False]), rows, np.arange(4), slot, mask, wrist, 0.8)
    assert k.tolist() == keep.tolist()


def test_body_points_are_tracked_in_a_frame_that_follows_the_body():
    # Five body markers 50 cm apart cross 8 cm per frame, more than th_pos (5 cm): in world
    # positions no tracklet passes a frame. In 1 frame of 4 each marker's dustbin wins;
    # followed, each marker is one tracklet whose vote labels those frames too (the
    # continuity check, which would fill those frames from the paths, is off).
    from romo.labeling.pipeline import labels_from_confidences
    from romo.labeling.tracklets import TrackletConfig

    names = default_template().layout.names
    parts = np.asarray(default_template().layout.parts)
    T = 24
    shape = np.array([[0.5 * i, 0.0, 1.0] for i in range(5)])
    pts = np.concatenate([shape + [0.08 * t, 0.0, 0.0] for t in range(T)]).astype(np.float32)
    raw = RawTake(pts, np.arange(0, 5 * T + 1, 5, dtype=np.int64), 120.0)
    conf = np.full((5 * T, 74), 0.001, np.float32)
    marker = np.tile(np.arange(5), T)
    frame = np.repeat(np.arange(T), 5)
    conf[np.arange(5 * T), marker] = 0.9
    hidden = (frame + marker) % 4 == 0
    conf[hidden, marker[hidden]], conf[hidden, -1] = 0.2, 0.7
    feats = np.ones((5 * T, 4), np.float32)
    for follow, expected in ((False, np.where(hidden, -1, marker)), (True, marker)):
        cfg = LabelConfig(batch_frames=5, tracklets=TrackletConfig(follow_body=follow), continuity=None)
        out = labels_from_confidences(raw, conf, feats, names, cfg, parts)
        np.testing.assert_array_equal(out.point_labels, expected)


def _leaning_confidences(labels, n_labels, rng):
    """(P, n_labels + 1) noisy confidences that lean to the true labels (dustbin for ghosts)."""
    truth = np.where(labels >= 0, labels, n_labels)
    conf = rng.random((len(truth), n_labels + 1)).astype(np.float32) ** 4
    conf[np.arange(len(truth)), truth] += 0.6
    return conf / conf.sum(1, keepdims=True)


def test_the_rigid_check_is_told_which_labels_yield_to_strict_fits(rng, monkeypatch):
    """label_batches gives check_labels the body's labels as the targets of strict fits
    (misfit_labels) and every label as those whose points may yield (relabel_from), or
    the fingers' alone with RigidCheck.relabel_body False; none without parts."""
    from romo.labeling import pipeline
    from romo.labeling.rigid import RigidCheck

    take = still_take(frames=30)
    template = default_template()
    names, parts = template.layout.names, template.layout.parts
    conf = _leaning_confidences(take.labels, len(names), rng)
    seen = []
    real_check = pipeline.check_labels

    def check(points, offsets, labels, n_labels, config, votes, voted_labels, misfit_labels, relabel_from, *rest):
        seen.append((misfit_labels, relabel_from))
        return real_check(points, offsets, labels, n_labels, config, votes, voted_labels, misfit_labels, relabel_from,
                          *rest)

    monkeypatch.setattr(pipeline, "check_labels", check)
    raw = RawTake(take.points, take.offsets, take.rate)
    feats = np.ones((len(conf), 4), np.float32)
    for relabel_body, yielding in ((True, np.ones(len(names), bool)), (False, np.asarray(parts) > 0)):
        seen.clear()
        config = LabelConfig(rigid=RigidCheck(relabel_body=relabel_body))
        pipeline.labels_from_confidences(raw, conf, feats, names, config, parts)
        np.testing.assert_array_equal(seen[0][0], np.asarray(parts) == 0)
        np.testing.assert_array_equal(seen[0][1], yielding)
    seen.clear()
    pipeline.labels_from_confidences(raw, conf, feats, names, LabelConfig())
    assert seen == [(None, None)]


def test_the_rigid_check_learns_lone_labels_from_the_sure_votes(rng, monkeypatch):
    """label_batches gives check_labels, as sure_votes, each point's own vote where its best
    confidence is at least RigidCheck.sure_pairs (-1 elsewhere), and none with sure_pairs 0."""
    from romo.labeling import pipeline
    from romo.labeling.rigid import RigidCheck

    take = still_take(frames=30)
    names, parts = default_template().layout.names, default_template().layout.parts
    # Rows whose true label takes a share u in [0.3, 1) of the mass: best confidences on both sides of each level.
    share = rng.uniform(0.3, 1.0, len(take.labels))[:, None]
    truth = np.eye(len(names) + 1, dtype=np.float32)[take.labels]  # a ghost's (-1) row: the dustbin's
    conf = ((1 - share) * _leaning_confidences(take.labels, len(names), rng) + share * truth).astype(np.float32)
    seen = []
    real_check = pipeline.check_labels

    def check(points, offsets, labels, n_labels, config, votes, *rest):
        seen.append((votes, rest[-1]))
        return real_check(points, offsets, labels, n_labels, config, votes, *rest)

    monkeypatch.setattr(pipeline, "check_labels", check)
    raw = RawTake(take.points, take.offsets, take.rate)
    feats = np.ones((len(conf), 4), np.float32)
    best = conf[:, :-1].max(1)
    for level in (0.6, 0.75, 0.9):
        seen.clear()
        pipeline.labels_from_confidences(raw, conf, feats, names, LabelConfig(rigid=RigidCheck(sure_pairs=level)), parts)
        votes, sure_votes = seen[0]
        np.testing.assert_array_equal(sure_votes, np.where(best >= level, votes, -1))
        assert 0 < (sure_votes >= 0).sum() < (votes >= 0).sum()  # the level parts the votes
    seen.clear()
    pipeline.labels_from_confidences(raw, conf, feats, names, LabelConfig(rigid=RigidCheck(sure_pairs=0.0)), parts)
    assert seen[0][1] is None


def test_the_continuity_check_runs_before_and_after_the_rigid_check(rng, monkeypatch):
    """label_batches runs mend_glitches on every label before the rigid check, without
    take_unpredicted, and after it with the configuration as given; before_rigid False
    leaves the second run alone, and continuity None both."""
    from romo.labeling import pipeline
    from romo.labeling.continuity import ContinuityCheck

    take = still_take(frames=30)
    names = default_template().layout.names
    N = len(names)
    conf = _leaning_confidences(take.labels, N, rng)
    calls = []
    real_mend, real_check = pipeline.mend_glitches, pipeline.check_labels

    def mend(points, offsets, labels, among, config, rate):
        calls.append(("mend", config, np.array(among)))
        return real_mend(points, offsets, labels, among, config, rate)

    def check(*args, **kwargs):
        calls.append(("rigid", None, None))
        return real_check(*args, **kwargs)

    monkeypatch.setattr(pipeline, "mend_glitches", mend)
    monkeypatch.setattr(pipeline, "check_labels", check)
    raw = RawTake(take.points, take.offsets, take.rate)
    given = ContinuityCheck(accept=0.02)
    feats = np.ones((len(conf), 4), np.float32)
    pipeline.labels_from_confidences(raw, conf, feats, names, LabelConfig(continuity=given))
    assert [c[0] for c in calls] == ["mend", "rigid", "mend"]
    assert calls[0][1] == dataclasses.replace(given, take_unpredicted=False) and calls[2][1] == given
    assert all((c[2] == np.arange(N)).all() for c in calls if c[0] == "mend")
    calls.clear()
    pipeline.labels_from_confidences(raw, conf, feats, names,
                                     LabelConfig(continuity=dataclasses.replace(given, before_rigid=False)))
    assert [c[0] for c in calls] == ["rigid", "mend"]
    calls.clear()
    pipeline.labels_from_confidences(raw, conf, feats, names, LabelConfig(continuity=None))
    assert [c[0] for c in calls] == ["rigid"]
    with pytest.raises(ValueError, match="LabelConfig.continuity"):
        LabelConfig(continuity=dict(accept=0.01))


def test_the_rigid_check_runs_on_the_pooled_labels(rng):
    from romo.labeling.pipeline import labels_from_confidences
    from romo.labeling.rigid import RigidCheck, check_labels

    # A still body with ghosts, labeled by noisy confidences that lean to the truth; in
    # its first 5 frames one marker's point is 0.5 m off its place, where it forms a
    # tracklet of its own that keeps the marker's label. With the check on, the labels
    # are those pooled labels after check_labels, which drops those 5 (the continuity
    # check, which runs around the rigid check, is off here).
    take = still_take(frames=60)
    names = default_template().layout.names
    N = len(names)
    conf = _leaning_confidences(take.labels, N, rng)
    frame = np.repeat(np.arange(len(take.offsets) - 1), np.diff(take.offsets))
    moved = (take.labels == names.index("LFHD")) & (frame < 5)
    points = take.points.copy()
    points[moved] += np.float32([0.5, 0.0, 0.0])
    raw = RawTake(points, take.offsets, take.rate)
    feats = np.zeros((len(conf), 1), np.float32)
    check = RigidCheck()
    off = labels_from_confidences(raw, conf, feats, names, LabelConfig(use_features=False, continuity=None, rigid=None))
    on = labels_from_confidences(raw, conf, feats, names, LabelConfig(use_features=False, continuity=None, rigid=check))
    want = check_labels(raw.points, raw.offsets, off.point_labels, N, check)
    np.testing.assert_array_equal(on.point_labels, want)
    assert (off.point_labels[moved] == names.index("LFHD")).all() and (on.point_labels[moved] == -1).all()
    np.testing.assert_array_equal(on.point_labels[~moved], off.point_labels[~moved])
    # The markers follow the checked labels.
    real = want >= 0
    np.testing.assert_array_equal(on.markers[frame[real], want[real]], raw.points[real])
    assert np.isfinite(on.markers[..., 0]).sum() == real.sum()
    # Given the labels' parts, the check gets each point's own vote (its arg-max against
    # the weighted dustbin) and the body's labels, unless use_votes is off.
    parts = np.asarray(default_template().layout.parts)
    pooled = labels_from_confidences(raw, conf, feats, names, LabelConfig(use_features=False, continuity=None, rigid=None), parts)
    voted = labels_from_confidences(raw, conf, feats, names, LabelConfig(use_features=False, continuity=None, rigid=check), parts)
    weighted = conf.copy()
    weighted[:, N] *= LabelConfig().dustbin_weight
    votes = np.where(weighted.argmax(1) < N, weighted.argmax(1), -1)
    np.testing.assert_array_equal(voted.point_labels, check_labels(raw.points, raw.offsets, pooled.point_labels, N,
                                                                   check, votes, parts == 0))
    unvoted = LabelConfig(use_features=False, continuity=None, rigid=dataclasses.replace(check, use_votes=False))
    np.testing.assert_array_equal(labels_from_confidences(raw, conf, feats, names, unvoted, parts).point_labels,
                                  check_labels(raw.points, raw.offsets, pooled.point_labels, N, check))
    # Single frame (no tracklets): no check, it needs the take.
    single = LabelConfig(use_features=False, continuity=None, use_tracklets=False)
    np.testing.assert_array_equal(labels_from_confidences(raw, conf, feats, names, single).point_labels,
                                  labels_from_confidences(raw, conf, feats, names,
                                                          LabelConfig(use_features=False, continuity=None, use_tracklets=False,
                                                                      rigid=None)).point_labels)
    with pytest.raises(ValueError, match="rigid"):
        LabelConfig(rigid=0.02)


@pytest.mark.parametrize("dustbin_weight", [1.0, 0.8, 0.3])
def test_own_votes_are_each_points_arg_max_over_labels_and_weighted_dustbin(rng, dustbin_weight):
    N = 20
    conf = rng.dirichlet(np.full(N + 1, 0.3), size=500).astype(np.float32)
    # top-k as label_batches keeps them (arg-partition: unordered)
    best = np.argpartition(-conf[:, :N], TOP_K - 1, axis=1)[:, :TOP_K]
    top = np.take_along_axis(conf, best, 1)
    got = own_votes(best.astype(np.int16), top, conf[:, N], dustbin_weight)
    weighted = conf.copy()
    weighted[:, N] *= dustbin_weight
    want = [int(np.argmax(row)) if np.argmax(row) < N else -1 for row in weighted]
    np.testing.assert_array_equal(got, want)
    assert (got == -1).any() and (got >= 0).any()
    assert own_votes(np.zeros((0, TOP_K), np.int16), np.zeros((0, TOP_K), np.float32), np.zeros(0, np.float32), 1.0).shape == (0,)


class _TurnedAligner(torch.nn.Module):
    """The shipped aligner, with its rotation turned half round about the root's up axis
    in frames [first, last) of the take (counted over its calls, one batch after another):
    the back taken for the front, as the aligner does now and then."""

    def __init__(self, inner, first, last):
        super().__init__()
        self.inner, self.first, self.last, self.seen = inner, first, last, 0

    def forward(self, points, mask):
        M = self.inner(points, mask)
        frame = self.seen + torch.arange(len(points))
        self.seen += len(points)
        turned = ((frame >= self.first) & (frame < self.last))[:, None, None]
        return torch.where(turned, M @ torch.diag(torch.tensor([-1.0, -1.0, 1.0])), M)


def test_the_turn_guard_undoes_an_aligner_that_takes_the_back_for_the_front():
    from romo.labeling.networks import body_rotations, network_confidences
    from romo.labeling.turns import geodesic_deg

    take = still_take(frames=96)
    raw = RawTake(take.points, take.offsets, take.rate)
    model = load_model()
    cfg = LabelConfig(batch_frames=32, workers=1)
    straight = body_rotations(model, raw, cfg)
    votes = network_confidences(model, raw, cfg)[0].argmax(1)  # each point alone
    labels = label_take(raw, model, cfg).point_labels
    assert (labels == take.labels).mean() > 0.95  # the shipped model labels this take
    inner = model.aligner
    runs = {}
    for name, guard in (("off", None), ("on", cfg.turn_guard)):
        turned_cfg = dataclasses.replace(cfg, turn_guard=guard)
        model.aligner = _TurnedAligner(inner, 40, 70)
        R = body_rotations(model, raw, turned_cfg)
        model.aligner = _TurnedAligner(inner, 40, 70)
        v = network_confidences(model, raw, turned_cfg)[0].argmax(1)
        model.aligner = _TurnedAligner(inner, 40, 70)
        runs[name] = geodesic_deg(R, straight), v, label_take(raw, model, turned_cfg).point_labels
    model.aligner = inner
    frame = np.repeat(np.arange(raw.n_frames), np.diff(raw.offsets))
    # Batches of 32 frames, each with its steady rotations: the second batch (frames 32-63)
    # is turned whole, the six turned frames of the third are mended by their neighbours.
    stretch = (frame >= 32) & (frame < 64)
    off, v, _ = runs["off"]
    assert (off[32:64] > 170).all() and (off[:32] < 0.5).all() and (off[64:] < 5).all()
    assert (v[stretch] == votes[stretch]).mean() < 0.5  # the body seen turned round
    # The guard: the still actor's rotation before the stretch holds through it (the
    # aligner's own frame-to-frame noise aside), and the points vote as without the turn.
    off, v, turned_labels = runs["on"]
    assert (off < 10).all()
    assert (v[stretch] == votes[stretch]).mean() > 0.95
    assert (turned_labels == labels).mean() > 0.99


def test_without_jumps_the_turn_guard_changes_nothing():
    from romo.labeling.networks import body_rotations

    take = still_take(frames=48)
    raw = RawTake(take.points, take.offsets, take.rate)
    model = load_model()
    on = body_rotations(model, raw, LabelConfig(batch_frames=16, workers=1))
    off = body_rotations(model, raw, LabelConfig(batch_frames=16, workers=1, turn_guard=None))
    np.testing.assert_array_equal(on, off)
    assert on.shape == (48, 3, 3) and on.dtype == np.float32
    assert body_rotations(LabelingModel.untrained(sizes={n: (16, 1) for n in LabelingModel.NETS}),
                          RawTake(take.points[:0], np.zeros(1, np.int64), take.rate), LabelConfig()).shape == (0, 3, 3)


def _refitted_hands_every_hand(model, conf, body_rows, hands, rows, f, about_centres, mask, frame, config, rate):
    """networks._refitted_hands as first written: every hand labeled again in every pass."""
    from romo.kernels import repack
    from romo.labeling import networks
    from romo.labeling.sides import most_confident_points

    rig = model.rig
    n_finger = len(rig.finger_index["right"])
    sure = networks._hand_certainty(hands, rows, frame, n_finger)
    for _ in range(config.hand_refit.passes):
        mixed = conf.copy()
        networks._mix_hands(model, mixed, None, body_rows, hands, rows, f, 0)
        mixed /= np.maximum(mixed.sum(1, keepdims=True), 1e-12)
        turned = []
        for side, (about, R, keep) in zip(("left", "right"), about_centres):
            found = most_confident_points(mixed, frame, about[mask], rig.wrist_index[side], len(about),
                                          config.hand_refit.min_confidence)
            R, _ = networks.refit_hand_frames(found, R, rig, config.hand_refit, rate, config.hand_steady_s,
                                              config.hand_steady_deg)
            turned.append(repack(np.einsum("bji,bnj->bni", R, about).astype(np.float32), keep)[0])
        again = hands.with_points(turned)
        rows2, f2 = networks._part_confidences(model.hand, again.points, again.mask, config.sinkhorn_iters)
        sure2 = networks._hand_certainty(hands, rows2, frame, n_finger)
        back = (sure > sure2)[hands.side, frame[hands.slots]][:, None]
        rows, f = np.where(back, rows, rows2), np.where(back, f, f2)
        sure = np.maximum(sure, sure2)
    return rows, f


@pytest.mark.parametrize("passes", [1, 2, 3])
def test_the_refit_labels_again_only_the_hands_whose_frame_moved(monkeypatch, passes):
    # A hand whose refitted frame is that of the pass before gets the same answer again,
    # so the pipeline does not ask the hand net twice: the confidences must be those of
    # labeling every hand in every pass, with fewer hands through the net.
    from romo.labeling import networks
    from romo.labeling.hand_refit import HandRefit
    from romo.synth.corrupt import PROFILES

    # Jitter of 5 mm and the grab profile's ghosts move the markers found from frame to frame.
    noisy = dataclasses.replace(PROFILES["grab"], body_occlusion=0.0, hand_occlusion=0.0)
    take = still_take(frames=48, profile=noisy, seed=3)
    raw = RawTake(take.points, take.offsets, take.rate)
    model = load_model()
    cfg = LabelConfig(batch_frames=24, workers=1, hand_refit=HandRefit(passes=passes))
    fits = networks.refit_hand_frames
    calls = []

    def some_moved(found, fallback, *args):
        # From the second refit on, the right hand's first 6 frames of each batch turn a
        # little further each pass (the steady fits of a still take would not move at all).
        R, fitted = fits(found, fallback, *args)
        later = len(calls) % (2 * passes)
        calls.append(len(found))
        if later >= 2 and later % 2:
            c, s = np.cos(0.02 * later), np.sin(0.02 * later)
            R = R.copy()
            R[:6] = R[:6] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
        return R, fitted

    monkeypatch.setattr(networks, "refit_hand_frames", some_moved)
    clouds = []
    scores = model.hand.scores
    monkeypatch.setattr(model.hand, "scores", lambda points, mask: clouds.append(len(points)) or scores(points, mask))
    conf, feats = networks.network_confidences(model, raw, cfg)
    skipped = list(clouds)
    clouds.clear()
    calls.clear()
    monkeypatch.setattr(networks, "_refitted_hands", _refitted_hands_every_hand)
    conf_all, feats_all = networks.network_confidences(model, raw, cfg)
    np.testing.assert_allclose(conf, conf_all, rtol=0, atol=1e-5)
    np.testing.assert_allclose(feats, feats_all, rtol=0, atol=1e-4)
    assert (conf.argmax(1) == conf_all.argmax(1)).all()
    # Labeling every hand: both hands of a batch (2 x 24 clouds) in the first pass and each refit.
    assert clouds == [48] * (1 + passes) * 2
    # Only the hands that moved: all of them in the first refit (fitted frames replace the
    # hand aligner's), then the 6 turned right hands per batch.
    assert skipped == ([48, 48] + [6] * (passes - 1)) * 2


def _strided_frames_naive(seen, step):
    """Block by block: the seen frame nearest the block's middle (the earlier on a tie), else its middle's nearest."""
    picks, block = [], np.zeros(len(seen), np.int64)
    for b, start in enumerate(range(0, len(seen), step)):
        frames = list(range(start, min(start + step, len(seen))))
        middle = frames[(len(frames) - 1) // 2]
        block[frames] = b
        candidates = [f for f in frames if seen[f]] or frames
        picks.append(min(candidates, key=lambda f: (abs(f - middle), f)))
    return np.array(picks), block


@pytest.mark.parametrize("step", [1, 2, 3, 4, 7])
def test_strided_frames_pick_a_seen_frame_near_each_blocks_middle(rng, step):
    from romo.labeling.networks import _strided_frames

    for B in (1, 5, 16, 37):
        for share_seen in (0.0, 0.3, 1.0):
            seen = rng.random(B) < share_seen
            picks, block = _strided_frames(seen, step)
            want_picks, want_block = _strided_frames_naive(seen, step)
            np.testing.assert_array_equal(picks, want_picks)
            np.testing.assert_array_equal(block, want_block)
            assert (block[picks] == np.arange(len(picks))).all()  # each block's pick lies in it


def test_a_strided_body_aligner_runs_on_the_picked_frames_and_shares_their_rotations():
    from romo.labeling.networks import _aligner_rotations, _frames_of, _strided_frames
    from romo.nets.align import rotation

    take = still_take(frames=30)
    raw = RawTake(take.points, take.offsets, take.rate)
    pts, mask = _frames_of(raw, np.arange(raw.n_frames))
    mask[[4, 5, 6]] = False  # frames without points: their block picks another
    pts[[4, 5, 6]] = 0.0
    model = load_model()
    seen_inputs = []
    inner = model.aligner

    class Recording(torch.nn.Module):
        def forward(self, points, m):
            seen_inputs.append(points.shape[0])
            return inner(points, m)

    model.aligner = Recording()
    try:
        every = _aligner_rotations(model, pts, mask, LabelConfig(body_steady_s=0.0), take.rate)
        step_s = 4 / take.rate  # blocks of 4 frames
        strided = _aligner_rotations(model, pts, mask, LabelConfig(body_steady_s=0.0, body_align_step_s=step_s), take.rate)
        # Steps under a frame and a half: every frame, as without.
        short = _aligner_rotations(model, pts, mask, LabelConfig(body_steady_s=0.0, body_align_step_s=0.4 / take.rate),
                                   take.rate)
    finally:
        model.aligner = inner
    assert seen_inputs == [30, 8, 30]
    picks, block = _strided_frames(mask.any(1), 4)
    assert not np.isin(picks, [4, 5, 6]).any()
    # Each frame has its block's pick's rotation, that of the aligner on that frame alone (float32 tolerance).
    with torch.no_grad():
        alone = np.stack([rotation(inner(torch.from_numpy(pts[[p]]), torch.from_numpy(mask[[p]])))[0].numpy()
                          for p in picks])
    np.testing.assert_allclose(strided, alone[block], atol=2e-5)
    np.testing.assert_allclose(strided[picks], every[picks], atol=2e-5)
    np.testing.assert_array_equal(short, every)


def test_mirror_labels_pair_left_and_right_names():
    from romo.labeling.pipeline import mirror_labels

    names = ("LMT1", "RMT1", "C7", "LFHD", "RFHD", "LTHM3", "RTHM3", "LONLY", "R")
    mirror, side = mirror_labels(names)
    np.testing.assert_array_equal(mirror, [1, 0, -1, 4, 3, 6, 5, -1, -1])
    np.testing.assert_array_equal(side, [1, -1, 0, 1, -1, 1, -1, 0, 0])
    body = np.array([True, True, True, True, True, False, False, True, True])
    mirror, side = mirror_labels(names, body)
    np.testing.assert_array_equal(mirror, [1, 0, -1, 4, 3, -1, -1, -1, -1])
    # The default suit: every sided body label has its mirror, no finger label one.
    lay = default_template().layout
    mirror, side = mirror_labels(lay.names, lay.parts == 0)
    paired = mirror >= 0
    assert paired.sum() == 46 and (mirror[mirror[paired]] == np.nonzero(paired)[0]).all()
    assert not paired[lay.parts > 0].any()
    assert [lay.names[i] for i in np.nonzero(~paired & (lay.parts == 0))[0]] == ["ARIEL", "C7", "T10", "CLAV", "STRN",
                                                                                  "MFWT", "MBWT"]


@pytest.mark.shared_data
def test_selection_takes_are_the_training_splits_alternating_profiles(shared_data):
    from romo.eval.label_eval import held_out_takes, selection_takes
    from romo.train.loop import TakeSource

    _, takes = selection_takes(shared_data, "grasps", 424242, 3, 40)
    train = TakeSource(shared_data, held_out=False, hand_takes=4)
    for i, take in enumerate(takes):
        # the same take as the training split's source makes, in the alternating profile
        np.testing.assert_array_equal(take.points, train.take(424242 + i, ("production", "grab")[i % 2], 40).points)
        assert take.n_frames == 40
    other = train.take(424243, "production", 40)
    assert not np.array_equal(takes[1].points, other.points)  # take 1 is grab's, not production's
    _, held = held_out_takes(shared_data, ["production"], 1, 40, seed=424242)
    assert not np.array_equal(takes[0].points, held["production"][0].points)
    _, procedural = selection_takes(shared_data, "procedural", 424242, 1, 40)
    fingers = np.nonzero(default_template().layout.parts > 0)[0]
    rel = lambda t: t.markers[:, fingers] - t.markers[:, fingers].mean(1, keepdims=True)  # noqa: E731
    assert np.abs(rel(procedural[0]) - rel(takes[0])).max() > 0.01
    # grasps (4, 6): the same bodies, fingers by the two training-split takes a 4-take run never saw
    _, unseen = selection_takes(shared_data, "grasps", 424242, 1, 40, grasps=(4, 6))
    body_joints = [k for k, n in enumerate(default_template().skeleton.names) if not n[-1] in "123"]
    np.testing.assert_array_equal(unseen[0].local_rot[:, body_joints], takes[0].local_rot[:, body_joints])
    assert np.abs(rel(unseen[0]) - rel(takes[0])).max() > 0.01
    for bad in ((4, 7), (3, 3), (2,)):
        with pytest.raises(ValueError, match="grasps: expected"):
            selection_takes(shared_data, "grasps", 424242, 1, 40, grasps=bad)
    with pytest.raises(ValueError, match="fingers expected one of"):
        selection_takes(shared_data, "gloves", 424242, 1, 40)
    with pytest.raises(ValueError, match="n_takes >= 1"):
        selection_takes(shared_data, "grasps", 424242, 0, 40)


@pytest.mark.shared_data
def test_romo_eval_select_prints_each_set_and_the_pool(shared_data, tiny_model_file, capsys):
    from romo.cli import main
    from romo.eval.label_eval import full_labels, pooled_f1, selection_takes

    assert main(["eval", "select", "--model", str(tiny_model_file), "--data", str(shared_data), "--fingers", "grasps",
                 "--seeds", "7", "8", "--takes", "2", "--first", "1", "--frames", "30"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if not line.startswith("#")]
    assert [r.split(":")[0] for r in rows] == ["grasps, seeds 7 + i, 1 takes", "grasps, seeds 7 + i, 2 takes",
                                               "grasps, seeds 8 + i, 1 takes", "grasps, seeds 8 + i, 2 takes",
                                               "grasps, pooled over 4 takes"]
    # the printed pool is the four takes' points together
    model = load_model(str(tiny_model_file))
    template, a = selection_takes(shared_data, "grasps", 7, 2, 30)
    _, b = selection_takes(shared_data, "grasps", 8, 2, 30)
    body, hand = pooled_f1(full_labels(model, a + b, template.layout.parts), [t.labels for t in a + b],
                           template.layout.parts)
    assert rows[-1].split(": ")[1] == f"{100 * body:.3f} / {100 * hand:.3f}"
    for bad, message in ((["--takes", "0"], "--takes and --frames"), (["--first", "3"], "--first"),
                         (["--grasp-takes", "4"], "--grasp-takes: expected A:B"),
                         (["--grasp-takes", "5:7"], "grasps: expected")):
        assert main(["eval", "select", "--model", str(tiny_model_file), "--data", str(shared_data), "--takes", "2"]
                    + bad) == 1
        assert message in capsys.readouterr().err
