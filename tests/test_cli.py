import pathlib
import subprocess
import sys

from romo.cli import main
from romo.demo import DemoConfig, run_demo

ROOT = pathlib.Path(__file__).resolve().parents[1]
BODY_F1_FLOOR = 0.5


def test_demo_labels_a_take_with_the_default_model(capsys, tmp_path):
    from romo.io.c3d import read_c3d

    out = tmp_path / "demo.c3d"
    figures = run_demo(DemoConfig(frames=240, seed=3, output=str(out)))
    for key in ("body_f1", "body_accuracy", "hand_f1", "hand_accuracy"):
        assert 0 <= figures[key] <= 1
    assert figures["body_f1"] > BODY_F1_FLOOR  # far below the targets, but not chance
    assert figures["frames_per_s"] > 0
    printed = capsys.readouterr().out
    assert "labeled by the default model" in printed and "body:  F1" in printed
    assert read_c3d(out).n_frames == 240


def test_demo_runs_without_the_shared_data(monkeypatch, capsys):
    monkeypatch.setenv("ROMO_SHARED_DATA", "/nonexistent")
    monkeypatch.setattr("romo.data.shared_data_dir", lambda: None)
    figures = run_demo(DemoConfig(frames=240, seed=0))
    assert "procedural motion" in capsys.readouterr().out and 0 <= figures["hand_f1"] <= 1
    # eleventh and twelfth releases: 1.000 / 0.999 measured; the tenth (fingers of grasps alone) 0.943 / 0.522,
    # with the arms over the head 0.61 on bodies
    assert figures["body_f1"] > 0.97 and figures["hand_f1"] > 0.9


def test_procedural_motion_hangs_the_arms_and_points_the_toes():
    from romo.bodies import default_template
    from romo.demo import procedural_motion
    from romo.synth.corrupt import CorruptionProfile
    from romo.synth.takes import make_take

    take = make_take(default_template(), procedural_motion(120), CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0))
    names = list(default_template().layout.names)
    m = {n: take.markers[:, names.index(n)] for n in ("LELB", "RELB", "LIWR", "RIWR", "LHEL", "LTOE", "CLAV")}
    for side in "LR":
        assert (m[side + "IWR"][:, 2] < m[side + "ELB"][:, 2]).all() and (m[side + "ELB"][:, 2] < m["CLAV"][:, 2]).all()
    assert (m["LTOE"][:, 2] - m["LHEL"][:, 2]).mean() < -0.02  # toes below the heels on average, as in the training motions


def test_cli_demo_and_bad_arguments(capsys):
    assert main(["demo", "--frames", "30"]) == 0
    assert main(["demo", "--frames", "0"]) == 2
    assert "--frames must be >= 1" in capsys.readouterr().err


def test_romo_label_function_checks_its_input(tmp_path):
    import numpy as np
    import pytest

    import romo
    from romo.takes import RawTake

    raw = RawTake(np.zeros((0, 3), np.float32), np.zeros(3, np.int64), 120.0)
    with pytest.warns(UserWarning, match="no point in its 2 frames"):
        assert romo.label(raw).markers.shape == (2, 73, 3)
    with pytest.raises(ValueError, match="RawTake or the path of a C3D file"):
        romo.label(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="no such file"):
        romo.label(tmp_path / "none.c3d")
    with pytest.raises(ValueError, match="LabelingModel"):
        romo.label(raw, model=42)
    with pytest.raises(ValueError, match="no such labeling model"):
        romo.label(raw, model=tmp_path / "none.pt")


def test_benchmark_script_prints_one_line_per_kernel():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_kernels.py"), "--quick", "--only", "fk", "lbs"],
        check=True, capture_output=True, text=True, timeout=300,
    ).stdout
    lines = [line for line in out.splitlines() if line.startswith("kernel=")]
    assert [line.split()[0] for line in lines] == ["kernel=fk", "kernel=lbs"]
    for line in lines:
        fields = dict(f.split("=", 1) for f in line.split())
        assert float(fields["ref_s"]) > 0 and float(fields["romo_s"]) > 0
        assert abs(float(fields["speedup"]) - float(fields["ref_s"]) / float(fields["romo_s"])) < 0.02 * float(fields["speedup"]) + 0.01


def _run_notebook(name: str) -> dict:
    """The namespace left by a notebook's code cells, run in order."""
    import json

    nb = json.loads((ROOT / "notebooks" / name).read_text())
    namespace: dict = {}
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            exec(compile("".join(cell["source"]), name, "exec"), namespace)  # noqa: S102
    return namespace


def test_example_and_notebook_run():
    subprocess.run([sys.executable, str(ROOT / "examples" / "kernels_tour.py")], check=True, capture_output=True, timeout=120)
    assert _run_notebook("kernels_tour.ipynb")["ids"].max() > 0


def test_labeling_example_and_notebook_run(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "label_take.py"), "--frames", "120", "--out", str(tmp_path)],
                         check=True, capture_output=True, text=True, timeout=300).stdout
    assert "labels from the C3D file: 100.0% the array's" in out
    assert {p.name for p in tmp_path.iterdir()} == {"raw.c3d", "labeled.c3d", "labeled.trc", "raw_labeled.c3d"}
    ns = _run_notebook("labeling.ipynb")
    assert ns["labeled"].markers.shape == (240, 73, 3) and len(ns["trajectories"]) == 73
    body, hands = ns["scores"]["tracklets"]
    assert body > 0.97 and hands > 0.9  # measured 1.000 / 0.999 (eighteenth release)


def test_romo_label_reads_a_c3d_file_as_its_raw_cloud(tmp_path):
    import numpy as np

    import romo
    from romo.io.c3d import read_c3d
    from romo.takes import RawTake
    from tests_helpers import unlabeled_c3d

    path = tmp_path / "raw.c3d"
    cloud = unlabeled_c3d(path, frames=40)
    before = path.read_bytes()
    from_file = romo.label(path)
    capture = read_c3d(path)
    expected = romo.label(RawTake(*capture.raw_cloud(), capture.rate))
    np.testing.assert_array_equal(capture.raw_take().points, capture.raw_cloud()[0])
    assert capture.raw_take().rate == capture.rate
    np.testing.assert_array_equal(from_file.point_labels, expected.point_labels)
    np.testing.assert_array_equal(from_file.markers, expected.markers)
    assert path.read_bytes() == before  # only read
    # The file's cloud is the array's, to float32 rounding of millimetres.
    np.testing.assert_allclose(capture.raw_cloud()[0], RawTake.from_padded(cloud, capture.rate).points, atol=1e-6)


def test_cli_synth_and_info(shared_data, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROMO_SHARED_DATA", str(shared_data))
    out = tmp_path / "take.npz"
    body = shared_data / "motion" / "bandai1" / "dataset-1_bow_normal_001.bvh"
    hand = shared_data / "motion" / "manipnet_hands" / "mug1_rightHand.bvh"
    assert main(["synth", "--body", str(body), "--right-hand", str(hand), "--frames", "300", "--seed", "2", "-o", str(out)]) == 0
    from romo.synth import SynthTake

    take = SynthTake.load(out)
    assert take.n_frames == 300 and take.rate == 120.0
    assert main(["info", str(out), str(shared_data / "c3d" / "raw" / "KneeltoProne01.c3d"), str(body)]) == 0
    text = capsys.readouterr().out
    assert "300 frames at 120 Hz" in text and "62 labeled markers" in text and "22 joints" in text
    assert main(["info", str(shared_data / "c3d" / "formats" / "others__Empty.c3d")]) == 1
    assert "not a C3D file" in capsys.readouterr().err
    monkeypatch.setenv("ROMO_SHARED_DATA", str(tmp_path / "nowhere"))
    monkeypatch.chdir(tmp_path)
    assert main(["synth", "--body", str(body), "-o", str(tmp_path / "x.npz")]) == 1
    assert "occlusion statistics not found" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_cli_train_needs_data(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROMO_SHARED_DATA", str(tmp_path / "nowhere"))
    monkeypatch.chdir(tmp_path)
    assert main(["train", "labeler", "--out", str(tmp_path / "o"), "--steps", "1"]) == 1
    assert "training data not found" in capsys.readouterr().err
