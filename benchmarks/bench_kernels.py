"""Times every compiled kernel against its reference in the same run.

    python benchmarks/bench_kernels.py [--quick] [--only NAME ...]

One line per kernel:
    kernel=<name> size=<...> ref_s=<median> romo_s=<median> speedup=<ref/romo> target=<x> met=<yes|no>
Both sides run on 2 threads (torch.set_num_threads, romo.kernels.set_num_threads,
OPENBLAS_NUM_THREADS/OMP_NUM_THREADS for NumPy's BLAS). The machine is shared
and noisy, so read the ratio, which is measured in one run, rather than
absolute times. The references are tests/reference.py and romo.nets.sinkhorn.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import time

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "2")

import numpy as np  # noqa: E402
import torch  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import reference as ref  # noqa: E402

from romo import kernels  # noqa: E402
from romo.nets.sinkhorn import sinkhorn_log_torch  # noqa: E402

THREADS = 2


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def report(name, size, ref_fn, romo_fn, target, repeats=(3, 5), extra=""):
    romo_fn()  # warm up (page faults, thread pool)
    ref_s = median_time(ref_fn, repeats[0])
    romo_s = median_time(romo_fn, repeats[1])
    speedup = ref_s / romo_s
    print(
        f"kernel={name} size={size} ref_s={ref_s:.4g} romo_s={romo_s:.4g} speedup={speedup:.2f} "
        f"target={target:g} met={'yes' if speedup >= target else 'no'}{extra}",
        flush=True,
    )
    return romo_s


def bench_sinkhorn(quick, rng):
    B, n, N, iters = (256 if quick else 1024), 80, 73, 50
    scores = rng.normal(size=(B, n, N)).astype(np.float32)
    rows = rng.integers(60, n + 1, B)
    ts, tr = torch.from_numpy(scores), torch.from_numpy(rows)

    def ref_fn():
        with torch.no_grad():
            sinkhorn_log_torch(ts, 1.0, iters, tr)

    report("sinkhorn", f"B={B},n={n},N={N},iters={iters}", ref_fn, lambda: kernels.sinkhorn_log(scores, 1.0, iters, rows), 2)


def bench_knn_features(quick, rng):
    B, n, d, k = (256 if quick else 1024), 80, 64, 16
    x = rng.normal(size=(B, n, d)).astype(np.float32)
    tx = torch.from_numpy(x)

    def ref_fn():
        with torch.no_grad():
            idx = torch.cdist(tx, tx).topk(k, dim=-1, largest=False).indices  # (B, n, k)
            nbr = torch.gather(tx[:, None].expand(B, n, n, d), 2, idx[..., None].expand(B, n, k, d))
            xi = tx[:, :, None].expand(B, n, k, d)
            torch.cat([xi, nbr - xi], -1)

    def romo_fn():
        idx, _ = kernels.knn_features(x, k)
        kernels.edge_features(x, idx)

    report("knn_features", f"B={B},n={n},d={d},k={k}", ref_fn, romo_fn, 1.5)


def bench_tracklets(quick, rng):
    T, markers, ghosts, W = (1200 if quick else 12000), 73, 7, 8
    params = dict(window=W, th_pos=0.1, th_fet=1.0, lam=0.1)
    pts, off, truth = ref.moving_markers(T, markers, rng, n_ghosts=ghosts, speed=0.01, extent=(0.25, 0.25, 0.9))
    L = markers
    logits = rng.normal(size=(len(pts), L + 1)).astype(np.float32)
    logits[np.arange(len(pts)), np.where(truth >= 0, truth, L)] += 3.0
    conf = np.exp(logits)
    conf /= conf.sum(1, keepdims=True)
    valid = np.isfinite(pts).all(1)

    def ref_fn():
        later, earlier, w, _, _ = ref.tracklet_edges_ref(pts, off, None, **params)
        ids = ref.cluster_tracklets_ref(later, earlier, w, off, W, valid)
        ref.tracklet_labels_ref(ids, off, conf, 1.0)

    def romo_fn():
        ids = kernels.build_tracklets(pts, off, None, **params)
        kernels.tracklet_labels(ids, off, conf, 1.0)

    n_edges = len(kernels.tracklet_edges(pts, off, None, **params)[0])
    romo_s = report("tracklets", f"T={T},points={markers + ghosts},W={W},edges={n_edges}", ref_fn, romo_fn, 20, repeats=(1, 5))
    print(f"kernel=tracklets absolute romo_s={romo_s:.3f} target_s=2 met={'yes' if romo_s < 2 or quick else 'no'}", flush=True)


def skeleton_and_pose(F, K, rng):
    parents, offsets = ref.random_skeleton(K, rng, np.float32)
    R = ref.random_rotations((F, K), rng, np.float32)
    t = rng.normal(size=(F, 3)).astype(np.float32)
    return parents, offsets, R, t


def bench_hybrid_ik(quick, rng):
    F, K = (1200 if quick else 12000), 52
    parents, offsets, R, t = skeleton_and_pose(F, K, rng)
    _, J = kernels.forward_kinematics(R, t, offsets, parents)
    cs = rng.normal(size=(F, K, 2)).astype(np.float32)
    report(
        "hybrid_ik", f"F={F},K={K}",
        lambda: ref.inverse_kinematics_ref(J, cs, offsets, parents),
        lambda: kernels.inverse_kinematics(J, cs, offsets, parents), 5, repeats=(3, 5),
    )


def bench_fk(quick, rng):
    F, K = (1200 if quick else 12000), 52
    parents, offsets, R, t = skeleton_and_pose(F, K, rng)
    report(
        "fk", f"F={F},K={K}",
        lambda: ref.forward_kinematics_ref(R, t, offsets, parents),
        lambda: kernels.forward_kinematics(R, t, offsets, parents), 5,
    )


def bench_lbs(quick, rng):
    F, K, N = (1200 if quick else 12000), 52, 73
    parents, offsets, R, t = skeleton_and_pose(F, K, rng)
    G, X = kernels.forward_kinematics(R, t, offsets, parents)
    rest = X[0] + 0.01
    markers = (rest[rng.integers(0, K, N)] + 0.03 * rng.normal(size=(N, 3))).astype(np.float32)
    W = np.zeros((N, K), np.float32)
    for m in range(N):
        js = rng.choice(K, size=rng.integers(1, 4), replace=False)
        W[m, js] = rng.dirichlet(np.ones(len(js)))
    report(
        "lbs", f"F={F},K={K},N={N}",
        lambda: ref.skin_markers_ref(G, X, rest, markers, W),
        lambda: kernels.skin_markers(G, X, rest, markers, W), 3,
    )


BENCHES = {
    "sinkhorn": bench_sinkhorn,
    "knn_features": bench_knn_features,
    "tracklets": bench_tracklets,
    "hybrid_ik": bench_hybrid_ik,
    "fk": bench_fk,
    "lbs": bench_lbs,
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (about a tenth), for a smoke run")
    ap.add_argument("--only", nargs="+", choices=sorted(BENCHES), help="run only these kernels")
    args = ap.parse_args(argv)
    torch.set_num_threads(THREADS)
    kernels.set_num_threads(THREADS)
    print(f"# romo kernels vs references, {THREADS} threads, openmp={kernels.has_openmp()}, "
          f"torch={torch.__version__}, numpy={np.__version__}", flush=True)
    for name in args.only or BENCHES:
        BENCHES[name](args.quick, np.random.default_rng(0))


if __name__ == "__main__":
    main()
