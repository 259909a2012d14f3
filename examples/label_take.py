"""Labeling a raw take with the default model, from numpy arrays or a C3D file.

    python examples/label_take.py [--frames 240] [--out DIR]

Makes a synthetic take of the default 73-marker suit (procedural motion, ghosts and
jitter; no shared data needed), hands it to romo as a padded (T, M, 3) array in
metres, as ezc3d, kineticstoolkit or a C3dCapture hold unlabeled points, then as an
unlabeled C3D file, scores the labels against the take's truth and writes the
labeled markers as C3D (read back here with ezc3d) and TRC. Units and frames follow
docs/conventions.md.
"""
import argparse
import pathlib
import tempfile

import numpy as np

import romo
from romo.bodies import default_template
from romo.demo import procedural_motion
from romo.eval.metrics import label_scores
from romo.io.c3d import read_c3d, write_c3d
from romo.io.trc import write_trc
from romo.synth.corrupt import CorruptionProfile
from romo.synth.takes import make_take
from romo.takes import RawTake


def padded_cloud(take, seed=0):
    """(T, M, 3) float32 metres, NaN-padded: each frame's points in shuffled slots (M: the
    most points a frame has), and (T, M) the true label of each slot (-1 ghost, -2 empty)."""
    rng = np.random.default_rng(seed)
    counts = np.diff(take.offsets)
    M = int(counts.max())
    cloud = np.full((take.n_frames, M, 3), np.nan, np.float32)
    truth = np.full((take.n_frames, M), -2, np.int64)
    for t in range(take.n_frames):
        a, b = take.offsets[t], take.offsets[t + 1]
        slots = rng.permutation(M)[: b - a]
        cloud[t, slots], truth[t, slots] = take.points[a:b], take.labels[a:b]
    return cloud, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--out", help="folder for the files written (default: a temporary one)")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out or tempfile.mkdtemp(prefix="romo_label_"))
    out.mkdir(parents=True, exist_ok=True)

    # 1. A take: 120 Hz, ghosts and 2 mm jitter, no occlusion (that needs the real statistics).
    template = default_template()
    ghosts_only = CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0)
    take = make_take(template, procedural_motion(args.frames, seed=1), ghosts_only, seed=1)
    cloud, truth = padded_cloud(take)
    print(f"padded cloud {cloud.shape} (T, M, 3) metres, {np.isfinite(cloud[..., 0]).sum(1).mean():.1f} points per frame")

    # 2. From the array: slots carry no identity, NaN rows are not seen.
    raw = RawTake.from_padded(cloud, rate=take.rate)
    labeled = romo.label(raw)
    print(f"labeled markers {labeled.markers.shape} (T, N, 3), {len(labeled.point_labels)} points, "
          f"{(labeled.point_labels < 0).mean():.1%} called ghosts")

    # 3. Scores: the label of each slot against its truth, body and hands apart.
    seen = truth > -2
    parts = template.layout.parts
    for name, labels in (("body", np.nonzero(parts == 0)[0]), ("hands", np.nonzero(parts > 0)[0])):
        s = label_scores(labeled.point_labels, truth[seen], labels)
        print(f"{name:5s}: F1 {100 * s['f1']:.2f}  accuracy {100 * s['accuracy']:.2f}")

    # 4. Per label: frames seen and the median confidence of its points.
    names = labeled.marker_names
    conf = [np.median(labeled.point_confidence[labeled.point_labels == i]) if (labeled.point_labels == i).any() else 0.0
            for i in range(len(names))]
    seen_frames = np.isfinite(labeled.markers[..., 0]).sum(0)
    least = np.argsort(conf)[:3]
    print("least sure labels:", ", ".join(f"{names[i]} (median {conf[i]:.2f}, {seen_frames[i]} frames)" for i in least))

    # 5. The same take as an unlabeled C3D ('*0', '*1', ... trajectories): romo.label reads it.
    raw_path = out / "raw.c3d"
    write_c3d(raw_path, [f"*{m}" for m in range(cloud.shape[1])], cloud, take.rate)
    from_file = romo.label(raw_path)
    # The file holds millimetres: the points come back within float32 rounding, the labels unchanged.
    same = np.mean(from_file.point_labels == labeled.point_labels)
    print(f"labels from the C3D file: {same:.1%} the array's, markers within "
          f"{np.nanmax(np.abs(from_file.markers - labeled.markers)) * 1000:.4f} mm")

    # 6. The labeled markers as C3D (millimetres) and TRC; ezc3d reads them back as (4, N, T).
    c3d_path, trc_path = out / "labeled.c3d", out / "labeled.trc"
    write_c3d(c3d_path, names, labeled.markers, labeled.rate)
    write_trc(trc_path, names, labeled.markers, labeled.rate)
    import ezc3d

    back = ezc3d.c3d(str(c3d_path))["data"]["points"][:3].transpose(2, 1, 0) / 1000.0  # (T, N, 3) metres
    back[np.all(back == 0, axis=-1)] = np.nan
    print(f"wrote {c3d_path} and {trc_path}; ezc3d reads the markers back to "
          f"{np.nanmax(np.abs(back - labeled.markers)) * 1000:.4f} mm")

    # 7. The raw C3D labeled as `romo label` writes it: the capture with its trajectories
    #    replaced by the labeled markers and, as *0, *1, ..., the points no label took; a
    #    lab's file keeps its analog channels, events and model outputs too (like=).
    capture = read_c3d(raw_path)
    left = capture.unlabeled_points(from_file.point_labels)
    write_c3d(out / "raw_labeled.c3d", names, from_file.markers, capture.rate, unlabeled=left, like=raw_path)
    print(f"wrote {out / 'raw_labeled.c3d'}: {len(names)} labeled markers and {left.shape[1]} trajectories of "
          f"{int(np.isfinite(left[..., 0]).sum())} points no label took")
    return labeled, from_file


if __name__ == "__main__":
    main()
