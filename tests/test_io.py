import os

import numpy as np
import pytest

from romo.bodies import Skeleton, default_template
from romo.io.bvh import euler_to_matrix, matrix_to_euler, read_bvh, write_bvh
from romo.io.c3d import read_c3d, write_c3d
from romo.io.trc import write_trc
from reference import random_rotations
from tests_helpers import assert_same_points_per_frame

BROKEN = {"others__Empty.c3d", "others__badParameterOffset.c3d", "c3d.org__sample18__bad_parameter_section.c3d", "others__mocap36.c3d"}


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YXZ", "ZYX", "XZY", "YZX"])
def test_euler_round_trip(rng, order):
    a = rng.uniform(-85, 85, (200, 3))
    R = euler_to_matrix(a, order)
    np.testing.assert_allclose(matrix_to_euler(R, order), a, atol=1e-9)
    # R = R_first @ R_second @ R_third, applied to column vectors
    first = euler_to_matrix(np.c_[a[:, 0], 0 * a[:, :2]], order)
    np.testing.assert_allclose(first[:, "XYZ".index(order[0]), "XYZ".index(order[0])], 1, atol=1e-12)


@pytest.mark.shared_data
def test_bvh_round_trip(shared_data, tmp_path, rng):
    sk = default_template().skeleton
    R = random_rotations((20, sk.n_joints), rng)
    trans = rng.normal(size=(20, 3))
    path = tmp_path / "out.bvh"
    write_bvh(path, sk.names, sk.parents, sk.offsets, R, trans, rate=120.0)
    back = read_bvh(path, unit="cm")
    order = [back.index(n) for n in sk.names]  # the file lists joints depth first
    assert sorted(back.names) == sorted(sk.names) and back.rate == 120.0
    assert [back.names[back.parents[i]] if back.parents[i] >= 0 else None for i in order] == [
        sk.names[p] if p >= 0 else None for p in sk.parents]
    np.testing.assert_allclose(back.local_rot[:, order], R, atol=1e-4)
    np.testing.assert_allclose(back.offsets[order][1:], sk.offsets[1:], atol=1e-4)
    G, X = back.global_transforms()
    _, X_ref = sk.forward(R, trans)
    np.testing.assert_allclose(X[:, order], X_ref, atol=1e-4)
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.shared_data
def test_bvh_reads_both_rigs(shared_data):
    body = read_bvh(shared_data / "motion" / "bandai1" / "dataset-1_bow_active_001.bvh")
    assert len(body.names) == 22 and body.rate == 30.0 and all(len(c) == 6 for c in body.channels)
    _, X = body.global_transforms()
    assert 1.2 < X[0, body.index("Head"), 2] < 2.0  # Z up, metres
    hand = read_bvh(shared_data / "motion" / "manipnet_hands" / "cup1_leftHand.bvh", unit="m")
    assert hand.names[0] == "WRIST" and hand.rate == 120.0 and len(hand.channels[1]) == 3


def test_bvh_errors(tmp_path):
    (tmp_path / "a.bvh").write_text("HELLO")
    with pytest.raises(ValueError, match="not a BVH"):
        read_bvh(tmp_path / "a.bvh")
    (tmp_path / "b.bvh").write_text("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0\n")
    with pytest.raises(ValueError, match="MOTION holds"):
        read_bvh(tmp_path / "b.bvh")
    with pytest.raises(ValueError, match="unit"):
        read_bvh(tmp_path / "b.bvh", unit="furlong")


@pytest.mark.shared_data
def test_every_shared_c3d_loads_or_fails_clearly(shared_data):
    files = sorted((shared_data / "c3d").glob("*/*"))
    assert len(files) >= 20
    for f in files:
        before = os.stat(f).st_mtime_ns
        if f.name in BROKEN:
            with pytest.raises(ValueError, match=str(f.name)):
                read_c3d(f)
        else:
            cap = read_c3d(f)
            assert cap.markers.dtype == np.float32 and cap.markers.shape[:1] == cap.unlabeled.shape[:1]
            finite = cap.markers[np.isfinite(cap.markers)]
            assert finite.size == 0 or np.abs(finite).max() < 20  # metres, not millimetres
        assert os.stat(f).st_mtime_ns == before  # never modified


@pytest.mark.shared_data
def test_c3d_details(shared_data):
    pig = read_c3d(shared_data / "c3d" / "formats" / "PiG__PiG_Motion-FlatFoot-Hole.c3d")
    assert not any(n.endswith(("Angles", "Force", "Moment", "Power")) for n in pig.marker_names)  # model outputs left out
    sub = read_c3d(shared_data / "c3d" / "formats" / "others__shd01.c3d")
    assert "AbcdeFghijk" in sub.subjects and not any(":" in n for n in sub.marker_names)
    sgi = read_c3d(shared_data / "c3d" / "formats" / "c3d.org__sample01__Eb015si.c3d")  # big-endian: the fallback
    pc = read_c3d(shared_data / "c3d" / "formats" / "c3d.org__sample01__Eb015pi.c3d")
    np.testing.assert_allclose(sgi.markers, pc.markers, atol=1e-4, equal_nan=True)
    raw = read_c3d(shared_data / "c3d" / "raw" / "S01_Pronetokneel01_mksrem.c3d")
    assert raw.rate == 240.0 and len(raw.marker_names) == 0 and raw.unlabeled.shape[1] == 76
    pts, off = raw.raw_cloud()
    assert off[-1] == len(pts) and np.isfinite(pts).all() and len(off) == raw.n_frames + 1
    # A file without point frames reads, but gives nothing to label: the error names it.
    empty = read_c3d(shared_data / "c3d" / "formats" / "c3d.org__sample20__phasespace_sample.c3d")
    assert empty.n_frames == 0 and empty.rate == 0
    with pytest.raises(ValueError, match="phasespace_sample.c3d: no point frame rate"):
        empty.raw_take()


def test_c3d_write_read_back(tmp_path, rng):
    T, N = 30, 300  # more than 255 points: labels go on in LABELS2
    names = [f"M{i:03d}" for i in range(N)]
    markers = rng.normal(size=(T, N, 3)).astype(np.float32)
    markers[rng.random((T, N)) < 0.1] = np.nan
    path = tmp_path / "take.c3d"
    write_c3d(path, names, markers, 120.0)
    back = read_c3d(path)
    assert back.marker_names == tuple(names) and back.rate == 120.0
    np.testing.assert_allclose(back.markers, markers, atol=1e-5, equal_nan=True)
    with pytest.raises(ValueError, match="markers"):
        write_c3d(path, names[:3], markers, 120.0)


def _capture_with_more(path, rng, T=12):
    """A C3D file as a lab writes one, in metres: labeled markers A and B, an unlabeled
    trajectory *0, a model output (POINT:ANGLES), two analog channels at 4x the point
    rate, an event and a first frame of 100. Returns its points (T, 3, 3) metres, NaN unseen."""
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    points = rng.normal(size=(T, 3, 3))
    points[3:5, 2] = np.nan
    data = np.ones((4, 4, T))
    data[:3, :3] = np.nan_to_num(points).transpose(2, 1, 0)
    data[:3, 3] = rng.uniform(-90, 90, (3, T))  # degrees, stored as a point
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ["A", "B", "*0", "LKneeAngles"]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["m"]
    c.add_parameter("POINT", "ANGLES", ["LKneeAngles"])
    c["data"]["points"] = data
    residuals = np.zeros((1, 4, T))
    residuals[0, 2, 3:5] = -1
    c["data"]["meta_points"] = {"residuals": residuals, "camera_masks": np.zeros((7, 4, T), bool)}
    c["parameters"]["ANALOG"]["RATE"]["value"] = [400.0]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = ["Fx", "Fz"]
    c["data"]["analogs"] = rng.normal(size=(1, 2, 4 * T))
    c.add_parameter("EVENT", "USED", [1])
    c.add_parameter("EVENT", "LABELS", ["Foot Strike"])
    c.add_parameter("EVENT", "TIMES", np.array([[0.0], [1.05]]))
    c["header"]["points"]["first_frame"] = 100
    c.write(str(path))
    return points


def test_c3d_written_like_its_capture_keeps_the_rest_of_it(tmp_path, rng):
    ezc3d = pytest.importorskip("ezc3d")
    src = tmp_path / "capture.c3d"
    _capture_with_more(src, rng)
    before = src.read_bytes()
    cap = read_c3d(src)
    raw = cap.raw_take()
    # A labeling that calls the second point of each frame a ghost and puts the rest on X and Y.
    labels = np.zeros(len(raw.points), np.int64)
    for t in range(cap.n_frames):
        a, b = raw.offsets[t], raw.offsets[t + 1]
        labels[a:b] = [-1, 0, 1][:b - a] if b - a == 3 else [0, -1][:b - a]
    markers = np.full((cap.n_frames, 2, 3), np.nan, np.float32)
    for t in range(cap.n_frames):
        for label in (0, 1):
            pick = np.nonzero(labels[raw.offsets[t]:raw.offsets[t + 1]] == label)[0]
            if len(pick):
                markers[t, label] = raw.points[raw.offsets[t] + pick[0]]
    unlabeled = cap.unlabeled_points(labels)
    out = tmp_path / "labeled.c3d"
    write_c3d(out, ["X", "Y"], markers, cap.rate, unlabeled=unlabeled, like=src)
    assert src.read_bytes() == before  # only read
    back = read_c3d(out)
    assert back.marker_names == ("X", "Y") and back.rate == 100.0 and back.units == "m"
    np.testing.assert_allclose(back.markers, markers, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(back.unlabeled, unlabeled, atol=1e-6, equal_nan=True)
    # every point of the capture is in the file written, labeled or not
    assert_same_points_per_frame(back.raw_cloud(), cap.raw_cloud())
    old, new = ezc3d.c3d(str(src)), ezc3d.c3d(str(out))
    np.testing.assert_array_equal(new["data"]["analogs"], old["data"]["analogs"])
    assert list(new["parameters"]["ANALOG"]["LABELS"]["value"]) == ["Fx", "Fz"]
    np.testing.assert_array_equal(new["parameters"]["EVENT"]["TIMES"]["value"], old["parameters"]["EVENT"]["TIMES"]["value"])
    assert new["header"]["points"]["first_frame"] == 100
    labels_out = [s.strip() for s in new["parameters"]["POINT"]["LABELS"]["value"]]
    assert labels_out == ["X", "Y"] + [f"*{u}" for u in range(unlabeled.shape[1])] + ["LKneeAngles"]
    np.testing.assert_allclose(new["data"]["points"][:3, -1], old["data"]["points"][:3, 3], atol=1e-4)
    assert "LKneeAngles" not in back.marker_names  # still a model output, not a marker


def test_c3d_written_like_a_capture_past_255_points(tmp_path, rng):
    """Labels past 255 go on in LABELS2, the model output last, when the file is written like another."""
    ezc3d = pytest.importorskip("ezc3d")
    src = tmp_path / "capture.c3d"
    _capture_with_more(src, rng)
    unlabeled = rng.normal(size=(12, 300, 3)).astype(np.float32)
    out = tmp_path / "many.c3d"
    write_c3d(out, ["X"], np.zeros((12, 1, 3)), 100.0, unlabeled=unlabeled, like=src)
    back = read_c3d(out)
    assert back.marker_names == ("X",) and back.unlabeled.shape == (12, 300, 3)
    np.testing.assert_allclose(back.unlabeled, unlabeled, atol=1e-6)
    P = ezc3d.c3d(str(out))["parameters"]["POINT"]
    assert [s.strip() for s in P["LABELS2"]["value"]][-1] == "LKneeAngles" and int(P["USED"]["value"][0]) == 302


def test_c3d_unlabeled_points_stay_in_the_trajectory_they_came_from(tmp_path, rng):
    cap = read_c3d(_write_three(tmp_path / "c.c3d", rng))
    points, offsets = cap.raw_cloud()
    labels = np.zeros(len(points), np.int64)
    labels[::2] = -1
    left = cap.unlabeled_points(labels)
    # raw_cloud's columns: the unlabeled trajectory *0, then A and B; rows of a frame in that order
    columns = np.concatenate([cap.unlabeled, cap.markers], 1)
    seen = np.isfinite(columns).all(-1)
    where = np.argwhere(seen)[labels < 0]  # (frame, column) of each unlabeled point
    kept_columns = np.unique(where[:, 1])
    assert left.shape == (cap.n_frames, len(kept_columns), 3) and left.dtype == np.float32
    expect = np.full(left.shape, np.nan, np.float32)
    for t, col in where:
        expect[t, np.searchsorted(kept_columns, col)] = columns[t, col]
    np.testing.assert_array_equal(left, expect)
    assert cap.unlabeled_points(np.zeros(len(points))).shape == (cap.n_frames, 0, 3)
    with pytest.raises(ValueError, match="one per point of the raw cloud"):
        cap.unlabeled_points(labels[:-1])


def _write_three(path, rng):
    """A C3D file of markers A, B and an unlabeled trajectory *0 (8 frames, some unseen)."""
    points = rng.normal(size=(8, 3, 3)).astype(np.float32)
    points[rng.random((8, 3)) < 0.25] = np.nan
    write_c3d(path, ["A", "B", "*0"], points, 60.0)
    return path


def test_c3d_like_a_file_that_does_not_match_is_refused(tmp_path, rng):
    src = tmp_path / "capture.c3d"
    _capture_with_more(src, rng, T=12)
    names, markers = ["X"], np.zeros((12, 1, 3))
    out = tmp_path / "out.c3d"
    for like, kwargs, message in ((src, dict(markers=np.zeros((11, 1, 3))), "12 point frames at 100 Hz, the markers 11"),
                                  (src, dict(rate=50.0), "at 100 Hz, the markers 12 at 50 Hz"),
                                  (tmp_path / "none.c3d", {}, "no such file")):
        args = dict(marker_names=names, markers=markers, rate=100.0) | kwargs
        with pytest.raises(ValueError, match="like: .*" + message):
            write_c3d(out, like=like, **args)
    broken = tmp_path / "broken.c3d"
    broken.write_bytes(src.read_bytes()[:700])
    with pytest.raises(ValueError, match="like: ezc3d cannot read"):
        write_c3d(out, names, markers, 100.0, like=broken)
    with pytest.raises(ValueError, match=r"unlabeled: expected \(12, U, 3\)"):
        write_c3d(out, names, markers, 100.0, unlabeled=np.zeros((12, 2)))
    assert not out.exists()


@pytest.mark.shared_data
def test_c3d_written_like_a_real_capture_keeps_its_analogs_model_outputs_and_first_frame(shared_data, tmp_path):
    ezc3d = pytest.importorskip("ezc3d")
    src = shared_data / "c3d" / "formats" / "others__FunctionalWalk.c3d"
    cap = read_c3d(src)
    points, offsets = cap.raw_cloud()
    labels = np.full(len(points), -1)  # nothing labeled: every point goes back as it came
    out = tmp_path / "walk.c3d"
    names = ["X"]
    write_c3d(out, names, np.full((cap.n_frames, 1, 3), np.nan), cap.rate, unlabeled=cap.unlabeled_points(labels),
              like=src)
    old, new = ezc3d.c3d(str(src)), ezc3d.c3d(str(out))
    np.testing.assert_array_equal(new["data"]["analogs"], old["data"]["analogs"])
    assert new["header"]["points"]["first_frame"] == old["header"]["points"]["first_frame"] == 479
    assert set(old["parameters"]) <= set(new["parameters"])  # ezc3d adds its own groups
    model = {v.strip() for g in ("ANGLES", "FORCES", "MOMENTS", "POWERS") for v in old["parameters"]["POINT"][g]["value"]}
    old_labels = [s.strip() for s in old["parameters"]["POINT"]["LABELS"]["value"]]
    new_labels = [s.strip() for s in new["parameters"]["POINT"]["LABELS"]["value"]]
    kept = [m for m in old_labels if m in model]
    assert len(kept) == 36 and new_labels[-len(kept):] == kept
    for m in kept:
        np.testing.assert_allclose(new["data"]["points"][:3, new_labels.index(m)],
                                   old["data"]["points"][:3, old_labels.index(m)], atol=1e-3)
    assert_same_points_per_frame(read_c3d(out).raw_cloud(), (points, offsets))


def test_trc(tmp_path):
    markers = np.array([[[0.1, 0.2, 0.3], [np.nan] * 3]])
    write_trc(tmp_path / "a.trc", ["A", "B"], markers, 100.0)
    lines = (tmp_path / "a.trc").read_text().splitlines()
    assert lines[0].startswith("PathFileType\t4") and lines[2].split("\t")[:5] == ["100", "100", "1", "2", "mm"]
    assert lines[3].split("\t")[2] == "A" and lines[6].split("\t")[2:5] == ["100.00000", "200.00000", "300.00000"]
    assert lines[6].split("\t")[5:] == ["", "", ""]


@pytest.mark.shared_data
def test_amass_onto_the_default_skeleton(shared_data):
    from romo.io.amass import read_amass

    sk = default_template().skeleton
    path = shared_data / "amass" / "hbp_amass_sample.npz"
    motion = read_amass(path, sk)
    assert motion.n_frames == 500 and motion.rate == 120.0
    _, X = sk.forward(motion.local_rot, motion.root_trans)
    with np.load(path, allow_pickle=True) as f:
        labels, markers = [str(s) for s in f["labels"]], f["markers"]

    def distance(joint, names):  # joint to the centre of the real markers around it, metres
        centre = markers[:, [labels.index(n) for n in names]].mean(1)
        return np.linalg.norm(X[:, sk.index(joint)] - centre, axis=1).mean()

    assert distance("pelvis", ["LFWT", "RFWT", "LBWT", "RBWT"]) < 0.1
    assert distance("head", ["LFHD", "RFHD", "LBHD", "RBHD"]) < 0.1
    assert distance("left_ankle", ["LANK"]) < 0.12
    with pytest.raises(ValueError, match="52-joint"):
        read_amass(path, Skeleton.from_rest_joints(["a", "b"], [-1, 0], np.eye(2, 3)))


def test_missing_c3d_extra_names_it(monkeypatch, tmp_path):
    import builtins

    real_import = builtins.__import__

    def no_c3d(name, *args, **kwargs):
        if name in ("c3d", "ezc3d"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_c3d)
    (tmp_path / "x.c3d").write_bytes(b"\0" * 1024)
    with pytest.raises(ImportError, match=r"romo\[c3d\]"):
        read_c3d(tmp_path / "x.c3d")
    with pytest.raises(ImportError, match=r"romo\[c3d\]"):
        write_c3d(tmp_path / "y.c3d", ["a"], np.zeros((1, 1, 3)), 100.0)


def test_written_whole_or_not_at_all(tmp_path):
    from romo.io.whole import written_whole

    target = tmp_path / "take.trc"
    target.write_text("old")
    with written_whole(target) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path) and tmp != str(target)
        with open(tmp, "w") as f:
            f.write("new")
        assert target.read_text() == "old"  # not replaced until the block ends
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["take.trc"]
    # A block that fails, or writes nothing, leaves the target as it was and no temporary file.
    with pytest.raises(RuntimeError, match="half"):
        with written_whole(target) as tmp:
            with open(tmp, "w") as f:
                f.write("ha")
            raise RuntimeError("half written")
    with pytest.raises(OSError, match="nothing was written"):
        with written_whole(target, ".c3d"):
            pass
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["take.trc"]
    # The folder is checked before anything is written.
    with pytest.raises(FileNotFoundError, match="nowhere does not exist"):
        with written_whole(tmp_path / "nowhere" / "a.trc"):
            raise AssertionError("the block must not run")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        with written_whole(tmp_path):
            raise AssertionError("the block must not run")


@pytest.mark.parametrize("writer", ["c3d", "trc", "bvh"])
def test_writers_fail_whole(tmp_path, monkeypatch, writer):
    import romo.io.whole as whole

    markers = np.zeros((2, 1, 3))
    sk = default_template().skeleton
    write = {"c3d": lambda p: write_c3d(p, ["A"], markers, 100.0),
             "trc": lambda p: write_trc(p, ["A"], markers, 100.0),
             "bvh": lambda p: write_bvh(p, sk.names, sk.parents, sk.offsets, np.broadcast_to(np.eye(3), (2, len(sk.names), 3, 3)),
                                        np.zeros((2, 3)), rate=100.0)}[writer]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write(tmp_path / "nowhere" / f"x.{writer}")
    target = tmp_path / f"x.{writer}"
    write(target)
    good = target.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(whole.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write(target)
    assert target.read_bytes() == good and os.listdir(tmp_path) == [target.name]
