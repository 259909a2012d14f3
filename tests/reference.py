"""Plain NumPy references for every compiled kernel.

Readable first, vectorised over frames where that stays readable (the
benchmarks time them against the kernels). Each mirrors the definition in
the kernel's docstring, built from independent primitives (axis-angle and
quaternion formulas, numpy's SVD, dict-based clustering) so that a shared
mistake is unlikely.
"""
from __future__ import annotations

import numpy as np


# --------------------------------------------------------------------- Sinkhorn
def _logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    mx = np.max(x, axis=axis, keepdims=True)
    mx = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return np.squeeze(mx, axis) + np.log(np.sum(np.exp(x - mx), axis=axis))


def sinkhorn_log_naive(scores, dustbin, iters, row_counts=None, col_counts=None):
    """Item-by-item log-domain Sinkhorn in float64; same contract as romo.kernels.sinkhorn_log."""
    scores = np.asarray(scores, np.float64)
    B, n, N = scores.shape
    rows = np.full(B, n) if row_counts is None else np.asarray(row_counts)
    cols = np.full(B, N) if col_counts is None else np.asarray(col_counts)
    out = np.full((B, n + 1, N + 1), -np.inf)
    for b in range(B):
        m, c = int(rows[b]), int(cols[b])
        if m + c == 0:
            continue
        Z = np.full((m + 1, c + 1), float(dustbin))
        Z[:m, :c] = scores[b, :m, :c]
        norm = -np.log(m + c)
        with np.errstate(divide="ignore"):
            log_mu = np.r_[np.full(m, norm), np.log(c) + norm]
            log_nu = np.r_[np.full(c, norm), np.log(m) + norm]
        u, v = np.zeros(m + 1), np.zeros(c + 1)
        for _ in range(iters):
            with np.errstate(invalid="ignore"):
                u = np.where(np.isneginf(log_mu), -np.inf, log_mu - _logsumexp(Z + v[None, :], 1))
                v = np.where(np.isneginf(log_nu), -np.inf, log_nu - _logsumexp(Z + u[:, None], 0))
        P = Z + u[:, None] + v[None, :] - norm
        ri = list(range(m)) + [n]
        ci = list(range(c)) + [N]
        out[b][np.ix_(ri, ci)] = P
    return out


# ----------------------------------------------------------------------- k-NN
def knn_naive(x, k, counts=None):
    """Per frame, full distance matrix, then a (distance, index) sort; the kernels' neighbour rule."""
    x = np.asarray(x, np.float64)
    B, n, _ = x.shape
    counts = np.full(B, n) if counts is None else np.asarray(counts)
    idx = np.full((B, n, k), -1, np.int64)
    dist2 = np.full((B, n, k), np.inf)
    for b in range(B):
        m = int(counts[b])
        if m == 0:
            continue
        X = x[b, :m]
        D = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
        for i in range(m):
            order = np.lexsort((np.arange(m), D[i]))[:k]
            order = np.r_[order, np.full(k - len(order), order[-1])]
            idx[b, i] = order
            dist2[b, i] = D[i, order]
    return idx, dist2


def distance_descriptors_naive(x, n_neighbours, quantiles, counts=None):
    """Per point, its norm, then its distances to the frame's other valid points sorted in
    float64: the first n_neighbours (0-filled) and numpy.quantile's linear quantiles."""
    x = np.asarray(x, np.float64)
    B, n, _ = x.shape
    counts = np.full(B, n) if counts is None else np.asarray(counts)
    out = np.zeros((B, n, 1 + n_neighbours + len(quantiles)))
    for b in range(B):
        m = int(counts[b])
        for i in range(m):
            out[b, i, 0] = np.linalg.norm(x[b, i])
            d = np.sort([np.linalg.norm(x[b, i] - x[b, j]) for j in range(m) if j != i])
            if len(d) == 0:
                continue
            near = d[:n_neighbours]
            out[b, i, 1:1 + len(near)] = near
            out[b, i, 1 + n_neighbours:] = np.quantile(d, quantiles, method="linear")
    return out


def edge_features_naive(x, idx, counts=None):
    x = np.asarray(x)
    B, n, d = x.shape
    k = idx.shape[2]
    counts = np.full(B, n) if counts is None else np.asarray(counts)
    out = np.zeros((B, n, k, 2 * d), x.dtype)
    for b in range(B):
        for i in range(int(counts[b])):
            for s in range(k):
                j = idx[b, i, s]
                out[b, i, s, :d] = x[b, i]
                out[b, i, s, d:] = x[b, j] - x[b, i]
    return out


# ------------------------------------------------------------------ tracklets
def tracklet_edges_ref(points, offsets, features=None, window=8, th_pos=0.05, th_fet=1.0, lam=0.1, point_th_pos=None,
                       gap_growth=0.0):
    """Edges frame pair by frame pair with broadcasting, float64. Returns later, earlier, weight, w_pos, w_fet.
    point_th_pos: (P,) per-point thresholds (a pair within the smaller of its two), or None;
    over a gap of g frames the thresholds are times 1 + gap_growth * (g - 1)."""
    points = np.asarray(points, np.float64)
    T = len(offsets) - 1
    unit = None
    if features is not None:
        f = np.asarray(features, np.float64)
        nrm = np.linalg.norm(f, axis=1, keepdims=True)
        unit = np.divide(f, nrm, out=np.zeros_like(f), where=nrm > 0)
    out = []
    for t in range(T):
        a0, a1 = offsets[t], offsets[t + 1]
        for s in range(max(0, t - window), t):
            b0, b1 = offsets[s], offsets[s + 1]
            if a1 == a0 or b1 == b0:
                continue
            D = np.linalg.norm(points[a0:a1, None, :] - points[None, b0:b1, :], axis=-1)
            scale = 1.0 + gap_growth * (t - s - 1)
            if point_th_pos is None:
                ok = D <= th_pos * scale  # False for NaN rows
            else:
                th = np.asarray(point_th_pos, np.float64)
                ok = D <= np.minimum(th[a0:a1, None], th[None, b0:b1]) * scale
            wf = np.zeros_like(D)
            if unit is not None:
                wf = np.maximum(0.0, 1.0 - unit[a0:a1] @ unit[b0:b1].T)
                ok &= wf <= th_fet
            i, j = np.nonzero(ok)
            out.append(np.stack([i + a0, j + b0, D[i, j] + lam * wf[i, j], D[i, j], wf[i, j]], 1))
    if not out:
        return (np.zeros(0, np.int64),) * 2 + (np.zeros(0),) * 3
    E = np.concatenate(out)
    E = E[np.lexsort((E[:, 1], E[:, 0]))]
    return E[:, 0].astype(np.int64), E[:, 1].astype(np.int64), E[:, 2], E[:, 3], E[:, 4]


def cluster_tracklets_ref(later, earlier, weight, offsets, window, valid, fixed_ids=(), first_new_id=0):
    """Greedy clique clustering with dict-based tracklets (frame -> point), ids by first point.
    fixed_ids: ids of the first points (a continued take): no edges among them, groups of
    one id start merged and keep it, two groups holding fixed points never merge."""
    P = int(offsets[-1])
    n_fixed = len(fixed_ids)
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    adjacent = set(zip(later.tolist(), earlier.tolist()))
    owner = list(range(P))
    members = {p: {int(frame[p]): p} for p in range(P)}
    fixed = set()
    first_of = {}
    for p in range(n_fixed):
        if fixed_ids[p] < 0 or not valid[p]:
            continue
        head = first_of.setdefault(int(fixed_ids[p]), p)
        if head != p:
            members[head][int(frame[p])] = p
            owner[p] = head
            del members[p]
        fixed.add(head)
    for e in np.lexsort((earlier, later, weight)):
        if later[e] < n_fixed:
            continue
        a, b = owner[later[e]], owner[earlier[e]]
        if a == b or (a in fixed and b in fixed):
            continue
        small, large = (b, a) if len(members[b]) <= len(members[a]) else (a, b)
        S, L = members[small], members[large]
        ok = True
        for f, x in S.items():
            if f in L:
                ok = False
                break
            for g in range(f - window, f + window + 1):
                y = L.get(g)
                if y is not None and (max(x, y), min(x, y)) not in adjacent:
                    ok = False
                    break
            if not ok:
                break
        if not ok:
            continue
        for f, x in S.items():
            L[f] = x
            owner[x] = large
        del members[small]
        if small in fixed:
            fixed.add(large)
    ids = np.full(P, -1, np.int64)
    names, next_id = {}, first_new_id
    for p in range(P):
        if not valid[p]:
            continue
        if owner[p] not in names:  # p is the first point of its tracklet
            if p < n_fixed and fixed_ids[p] >= 0:
                names[owner[p]] = int(fixed_ids[p])
            else:
                names[owner[p]], next_id = next_id, next_id + 1
        ids[p] = names[owner[p]]
    return ids


def tracklet_labels_ref(ids, offsets, conf, q, split_conflicts=False, share_prior=None):
    """L-q pooled labels with the kernel's conflict rule, written with sorts and a set
    (split_conflicts: each label in turn to the members whose frame has it free;
    share_prior: tracklets ranked by best / (n + share_prior)^(1/q), 1/q read as 1 at q = 0)."""
    conf = np.asarray(conf, np.float64)
    L = conf.shape[1] - 1
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    n_tr = int(ids.max(initial=-1)) + 1
    order = np.argsort(ids, kind="stable")
    order = order[ids[order] >= 0]
    groups = np.split(order, np.cumsum(np.bincount(ids[order], minlength=n_tr))[:-1])
    scores = np.zeros((n_tr, L + 1))
    for t, members in enumerate(groups):
        c = conf[members]
        if q == 0:
            scores[t] = np.bincount(c.argmax(1), minlength=L + 1)
        else:
            scores[t] = (c**q).sum(0) ** (1.0 / q)
    scores = scores.astype(np.float32)
    best = scores[:, :L].max(1) if L else np.zeros(n_tr)
    if share_prior is not None:
        n = np.array([len(g) for g in groups], np.float64) + share_prior
        best = np.where(best > 0, best.astype(np.float64) / n ** (1.0 if q in (0, 1) else 1.0 / q), best)
    taken = set()
    labels = np.full(n_tr, -1, np.int32)
    point = np.full(len(ids), -1, np.int32)
    for t in sorted(range(n_tr), key=lambda t: (-best[t], t)):
        frames = frame[groups[t]].tolist()
        s = scores[t]
        for lab in sorted((l for l in range(L) if s[l] > s[L] and s[l] > 0), key=lambda l: (-s[l], l)):
            if split_conflicts:
                for p, f in zip(groups[t], frames):
                    if point[p] < 0 and (f, lab) not in taken:
                        point[p] = lab
                        taken.add((f, lab))
                        if labels[t] < 0:
                            labels[t] = lab
                continue
            if all((f, lab) not in taken for f in frames):
                taken.update((f, lab) for f in frames)
                labels[t] = lab
                break
    if not split_conflicts:
        point = np.where(ids >= 0, labels[np.maximum(ids, 0)], -1).astype(np.int32)
    return point, labels


def moving_markers(T, N, rng, n_ghosts=0, drop=0.0, speed=0.01, dtype=np.float32, extent=(1.0, 1.0, 1.0)):
    """A synthetic raw take: N markers drifting smoothly (metres, about `speed` m per frame)
    in a box of half-sizes `extent`, shuffled per frame, with dropped markers and uniform ghosts.

    Returns points (P, 3), offsets (T + 1,), truth (P,) marker index or -1 for ghosts.
    """
    extent = np.asarray(extent)
    start = rng.uniform(-extent, extent, (N, 3))
    vel = rng.normal(0, speed, (N, 3))
    wobble = rng.normal(0, speed / 4, (T, N, 3)).cumsum(0) * 0.1
    pos = start[None] + vel[None] * np.arange(T)[:, None, None] + wobble
    return shuffled_frames(pos, rng, n_ghosts, drop, -1.5 * extent, 1.5 * extent, dtype)


def shuffled_frames(pos, rng, n_ghosts, drop, ghost_low, ghost_high, dtype=np.float32):
    """Marker positions (T, N, 3) as a raw take: each marker dropped with probability
    `drop` per frame, n_ghosts uniform ghosts per frame in the box [ghost_low, ghost_high],
    shuffled per frame. Returns points (P, 3), offsets (T + 1,), truth (P,) marker index or -1."""
    T, N, _ = pos.shape
    pts, truth, offsets = [], [], [0]
    for t in range(T):
        keep = np.nonzero(rng.random(N) >= drop)[0]
        g = rng.uniform(ghost_low, ghost_high, (n_ghosts, 3))
        frame = np.concatenate([pos[t, keep], g])
        lab = np.concatenate([keep, np.full(n_ghosts, -1)])
        perm = rng.permutation(len(frame))
        pts.append(frame[perm])
        truth.append(lab[perm])
        offsets.append(offsets[-1] + len(frame))
    return np.concatenate(pts).astype(dtype), np.array(offsets, np.int64), np.concatenate(truth)


# ----------------------------------------------------------------- kinematics
def skew(v):
    v = np.asarray(v)
    K = np.zeros(v.shape[:-1] + (3, 3), v.dtype)
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


def axis_angle_matrix(axis, angle):
    """Rodrigues: R = I + sin(a) K + (1 - cos(a)) K^2 for unit axes (..., 3) and angles (...)."""
    K = skew(axis)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def swing_rotation_ref(a, b):
    """Minimal rotation a -> b by axis a x b and angle atan2(|a x b|, a . b); (..., 3) -> (..., 3, 3).
    Antiparallel inputs give a half turn about the cross product with the least-aligned basis axis."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    a, b = np.broadcast_arrays(a, b)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    v = np.cross(a, b)
    s = np.linalg.norm(v, axis=-1)
    c = np.sum(a * b, -1)
    angle = np.arctan2(s, c)
    axis = np.divide(v, s[..., None], out=np.zeros_like(v), where=s[..., None] > 0)
    R = axis_angle_matrix(axis, angle)
    anti = (s == 0) & (c < 0)
    if anti.any():
        e = np.eye(3)[np.argmin(np.abs(a[anti]), -1)]
        n = np.cross(a[anti], e)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        R[anti] = 2 * n[..., :, None] * n[..., None, :] - np.eye(3)
    return R


def twist_rotation_ref(axis, cos_sin):
    axis = np.asarray(axis, np.float64)
    u = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    cs = np.asarray(cos_sin, np.float64)
    angle = np.arctan2(cs[..., 1], cs[..., 0])
    return axis_angle_matrix(np.broadcast_to(u, cs.shape[:-1] + (3,)), angle)


def quaternion_wxyz(R):
    """Unit quaternion (w, x, y, z) of rotations (..., 3, 3) (Shepperd's branch on the largest term)."""
    R = np.asarray(R, np.float64)
    tr = np.trace(R, axis1=-2, axis2=-1)
    diag = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], -1)
    k = np.argmax(diag, -1)
    q = np.zeros(R.shape[:-2] + (4,))
    r = lambda i, j: R[..., i, j]  # noqa: E731
    cand = [
        np.stack([1 + tr, r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1)], -1),
        np.stack([r(2, 1) - r(1, 2), 1 + 2 * r(0, 0) - tr, r(0, 1) + r(1, 0), r(0, 2) + r(2, 0)], -1),
        np.stack([r(0, 2) - r(2, 0), r(0, 1) + r(1, 0), 1 + 2 * r(1, 1) - tr, r(1, 2) + r(2, 1)], -1),
        np.stack([r(1, 0) - r(0, 1), r(0, 2) + r(2, 0), r(1, 2) + r(2, 1), 1 + 2 * r(2, 2) - tr], -1),
    ]
    for i in range(4):
        q = np.where((k == i)[..., None], cand[i], q)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q


def twist_angle_ref(R, axis):
    """Twist angle about axis (rot = swing @ twist) by projecting the quaternion onto the axis."""
    q = quaternion_wxyz(R)
    u = np.asarray(axis, np.float64)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    # rot = swing @ twist with twist about u in rot's own frame: the twist's
    # quaternion is the projection of q's vector part onto u.
    return 2 * np.arctan2(np.sum(q[..., 1:] * u, -1), q[..., 0])


def kabsch_ref(src, dst, weights=None):
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    w = np.ones(src.shape[:-1]) if weights is None else np.asarray(weights, np.float64)
    H = np.einsum("...m,...mi,...mj->...ij", w, src, dst)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.swapaxes(-1, -2) @ U.swapaxes(-1, -2)))
    D = np.broadcast_to(np.eye(3), H.shape).copy()
    D[..., 2, 2] = np.where(d == 0, 1, d)
    return Vt.swapaxes(-1, -2) @ D @ U.swapaxes(-1, -2)


def forward_kinematics_ref(local_rot, root_trans, offsets, parents):
    """FK joint by joint, vectorised over frames: (F, K, 3, 3), (F, K, 3)."""
    F, K = local_rot.shape[:2]
    G = np.empty_like(local_rot)
    X = np.empty(local_rot.shape[:2] + (3,), local_rot.dtype)
    G[:, 0] = local_rot[:, 0]
    X[:, 0] = root_trans + offsets[0]
    for k in range(1, K):
        p = parents[k]
        G[:, k] = G[:, p] @ local_rot[:, k]
        X[:, k] = X[:, p] + G[:, p] @ offsets[k]
    return G, X


def inverse_kinematics_ref(joints, twist, offsets, parents, child_weights=None, hybrid=True):
    """The hybrid IK of RoMo Sec. 3.3 joint by joint, vectorised over frames, in float64."""
    J = np.asarray(joints, np.float64)
    offsets = np.asarray(offsets, np.float64)
    F, K = J.shape[:2]
    w = np.ones(K) if child_weights is None else np.asarray(child_weights, np.float64)
    children = [[c for c in range(1, K) if parents[c] == k] for k in range(K)]
    G = np.zeros((F, K, 3, 3))
    X = np.zeros((F, K, 3))
    R = np.zeros((F, K, 3, 3))
    for k in range(K):
        p = parents[k]
        Gp = np.broadcast_to(np.eye(3), (F, 3, 3)) if p < 0 else G[:, p]
        X[:, k] = J[:, 0] if p < 0 else X[:, p] + Gp @ offsets[k]
        base = X[:, k] if hybrid else J[:, k]
        ch = children[k]
        if not ch:
            Rk = twist_rotation_ref(offsets[k], twist[:, k])
        elif len(ch) == 1:
            o = offsets[ch[0]]
            target = np.einsum("fji,fj->fi", Gp, J[:, ch[0]] - base)
            Rk = swing_rotation_ref(np.broadcast_to(o, target.shape), target) @ twist_rotation_ref(o, twist[:, k])
        else:
            src = offsets[ch] / np.linalg.norm(offsets[ch], axis=-1, keepdims=True)
            dst = np.einsum("fji,fcj->fci", Gp, J[:, ch] - base[:, None])
            dst /= np.linalg.norm(dst, axis=-1, keepdims=True)
            Rk = kabsch_ref(np.broadcast_to(src, dst.shape), dst, np.broadcast_to(w[ch], dst.shape[:2]))
        G[:, k] = Gp @ Rk
        R[:, k] = Rk
    return R, J[:, 0] - offsets[0]


def skin_markers_ref(global_rot, global_pos, rest_joints, rest_markers, weights):
    """LBS as smplx's lbs: blend the (F, K) rigid transforms with the weights, then apply."""
    F, K = global_rot.shape[:2]
    trans = global_pos - np.einsum("fkij,kj->fki", global_rot, rest_joints)
    A = np.concatenate([global_rot.reshape(F, K, 9), trans], -1)  # (F, K, 12)
    blended = (weights @ A).reshape(F, -1, 12)  # (F, N, 12) via one matmul per frame
    Rb = blended[..., :9].reshape(F, -1, 3, 3)
    return np.einsum("fnij,nj->fni", Rb, rest_markers) + blended[..., 9:]


def random_rotations(shape, rng, dtype=np.float64):
    """Uniform random rotations (..., 3, 3) from normalised Gaussian quaternions."""
    q = rng.normal(size=tuple(shape) + (4,))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    ).reshape(tuple(shape) + (3, 3))
    return R.astype(dtype)


def random_skeleton(K, rng, dtype=np.float64, max_children=3):
    """A random tree in topological order with bones of 5-40 cm (metres)."""
    parents = [-1]
    for k in range(1, K):
        while True:
            p = int(rng.integers(0, k))
            if parents.count(p) < max_children:
                break
        parents.append(p)
    offsets = rng.normal(size=(K, 3))
    offsets *= rng.uniform(0.05, 0.4, (K, 1)) / np.linalg.norm(offsets, axis=1, keepdims=True)
    offsets[0] = rng.normal(size=3) * 0.1
    return np.array(parents, np.int64), offsets.astype(dtype)


def split_ambiguous_links_ref(points, offsets, ids, ratio, first=0):
    """Plain loops for romo.labeling.tracklets.split_ambiguous_links: walk each tracklet
    (ascending id) through its frames; a point at index >= first whose distance to the
    tracklet's previous point p exceeds |x_j - x_p| / ratio for another point j of its
    frame starts a new id (max(ids) + 1 onwards, in that walking order)."""
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    out = np.array(ids, np.int64).copy()
    next_id = int(np.max(ids)) + 1
    for k in sorted(set(int(i) for i in ids if i >= 0)):
        members = sorted(np.nonzero(ids == k)[0], key=lambda i: frame[i])
        current = k
        for p, i in zip(members[:-1], members[1:]):
            if i >= first:
                own = np.linalg.norm(points[i].astype(np.float64) - points[p])
                a, b = offsets[frame[i]], offsets[frame[i] + 1]
                alt = min((np.linalg.norm(points[j].astype(np.float64) - points[p]) for j in range(a, b) if j != i),
                          default=np.inf)
                if alt < ratio * own:
                    current = next_id
                    next_id += 1
            out[i] = current
    return out


def sticky_parts_ref(points, offsets, confidences, groups, radius, ratio):
    """Plain loops for romo.labeling.tracklets.StickyParts.parts over a whole take: frame by
    frame, each point takes the part of the nearest point of the frame before when that
    one lies within radius, every other point of that frame lies over 1 / ratio times as
    far and that part is not -1; otherwise the part (index into groups) holding over half
    its label mass, or -1."""
    parts = np.full(len(points), -1, np.int64)
    for t in range(len(offsets) - 1):
        for i in range(offsets[t], offsets[t + 1]):
            mass = float(np.sum(confidences[i, :-1], dtype=np.float64))
            for k, g in enumerate(groups):
                if float(np.sum(confidences[i, g], dtype=np.float64)) > 0.5 * mass:
                    parts[i] = k
            if t == 0:
                continue
            a, b = offsets[t - 1], offsets[t]
            d = sorted((np.linalg.norm(points[i].astype(np.float64) - points[j]), j) for j in range(a, b))
            if d and d[0][0] <= radius and (len(d) == 1 or d[0][0] < ratio * d[1][0]) and parts[d[0][1]] >= 0:
                parts[i] = parts[d[0][1]]
    return parts


def nearest_fitted_naive(fitted, reach):
    """Per frame the nearest fitted frame (ties: the earlier) and whether it is within reach."""
    B = len(fitted)
    nearest, near = np.arange(B), np.zeros(B, bool)
    for t in range(B):
        best = None
        for s in range(B):
            if fitted[s] and (best is None or abs(s - t) < abs(best - t)):
                best = s
        if best is not None:
            nearest[t], near[t] = best, abs(best - t) <= reach
    return nearest, near
