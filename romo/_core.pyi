"""
romo's compiled kernels (C++17, Eigen, nanoflann, OpenMP). Arrays in and out are numpy; float kernels take float32 or float64 and answer in the same precision.
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['build_tracklets', 'distance_descriptors', 'edge_extrema', 'edge_features', 'forward_kinematics', 'get_num_threads', 'has_openmp', 'inverse_kinematics', 'kabsch', 'knn_features', 'knn_positions', 'label_candidates', 'labels_from_candidates', 'rigid_residuals', 'set_num_threads', 'sinkhorn_log', 'skin_markers', 'swing_rotation', 'tracklet_edges', 'tracklet_labels', 'tracklet_score_sums', 'twist_rotation', 'twist_swing']
def build_tracklets(points: numpy.typing.ArrayLike, offsets: numpy.typing.ArrayLike, features: numpy.typing.ArrayLike | None = None, window: typing.SupportsInt | typing.SupportsIndex = 8, th_pos: typing.SupportsFloat | typing.SupportsIndex = 0.05, th_fet: typing.SupportsFloat | typing.SupportsIndex = 1.0, lam: typing.SupportsFloat | typing.SupportsIndex = 0.1, fixed_ids: numpy.typing.ArrayLike | None = None, first_new_id: typing.SupportsInt | typing.SupportsIndex = 0, point_th_pos: numpy.typing.ArrayLike | None = None, gap_growth: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> numpy.ndarray:
    """
    Tracklets by greedy K-partite clique clustering (RoMo Sec. 3.2).
    
    Edges as in tracklet_edges are taken in ascending weight (ties: by later,
    then earlier point); an edge merges its two tracklets when the union holds at
    most one point per frame and every pair of its points whose frames lie within
    the window is itself an edge (pairs farther apart have no edge to check).
    
    A take can be clustered batch by batch: pass the last `window` frames of the
    previous batch first, with the ids they got as fixed_ids. Those points get no
    new edges among themselves; points sharing a fixed id start as one tracklet
    that keeps the id, and two such tracklets never merge.
    
    Args: as tracklet_edges, and
        fixed_ids: (n_fixed,) int ids (-1: none) of the first n_fixed points, whole
            leading frames (n_fixed is one of offsets), or None.
        first_new_id: the first id given to a new tracklet (above every fixed id).
    
    Returns:
        (P,) int64 tracklet id per point: fixed ids for the tracklets carried on,
        new ones numbered from first_new_id in order of first point; -1 for NaN rows.
    """
def distance_descriptors(points: numpy.typing.ArrayLike, n_neighbours: typing.SupportsInt | typing.SupportsIndex, quantiles: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], counts: numpy.typing.ArrayLike | None = None) -> numpy.ndarray:
    """
    Rotation-invariant per-point descriptors of padded frames (the alignment nets' inputs).
    
    For each valid point i of a frame with m valid points: |x_i| (the frames are centred
    by the caller), its n_neighbours smallest distances to the other m - 1 valid points,
    ascending (0 past the m - 1 there are), and the given quantiles of those m - 1
    distances by linear interpolation between order statistics (position q (m - 2), as
    numpy.quantile's and torch.quantile's "linear"). A frame's only point has 0 for
    every distance term; padding rows are 0.
    
    Args:
        points: (B, n, 3) float32/float64 metres, padded frames.
        n_neighbours: nearest distances per point (>= 0).
        quantiles: values in [0, 1].
        counts: (B,) valid points per frame, or None.
    
    Returns:
        (B, n, 1 + n_neighbours + len(quantiles)) same dtype, metres.
    """
def edge_extrema(centre: numpy.typing.ArrayLike, neighbour: numpy.typing.ArrayLike, idx: numpy.typing.ArrayLike, counts: numpy.typing.ArrayLike | None = None) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    EdgeConv aggregation without materialising the edges (RoMo Sec. 3.1; DGCNN Eq. 7).
    
    With a linear first layer, W [x_i, x_j - x_i] = A x_i + B x_j. Given centre = A x (+ bias)
    and neighbour = B x, this returns, for every valid point i and feature c,
    hi = max_s (centre_i + neighbour_j(s)) and lo = min_s (...) over its k neighbours j(s).
    GELU decreases up to its minimum and increases after it, so
    max_s GELU(a_s) = max(GELU(hi), GELU(lo)): the aggregation needs two GELUs per
    point instead of k.
    
    Args:
        centre, neighbour: (B, n, d) float32/float64.
        idx: (B, n, k) neighbour indices within the frame (knn_features).
        counts: (B,) valid points per frame, or None.
    
    Returns:
        (hi, lo): (B, n, d) each, same dtype; zero for padding rows.
    """
def edge_features(features: numpy.typing.ArrayLike, idx: numpy.typing.ArrayLike, counts: numpy.typing.ArrayLike | None = None) -> numpy.ndarray:
    """
    EdgeConv local aggregation inputs [x_i, x_j - x_i] (DGCNN Eq. 7, RoMo Sec. 3.1).
    
    Args:
        features: (B, n, d) float32/float64.
        idx: (B, n, k) neighbour indices within the frame (from knn_features or knn_positions).
        counts: (B,) valid points per frame, or None.
    
    Returns:
        (B, n, k, 2d) edge features, same dtype; zero for padding rows.
    """
def forward_kinematics(local_rot: numpy.typing.ArrayLike, root_trans: numpy.typing.ArrayLike, offsets: numpy.typing.ArrayLike, parents: numpy.typing.ArrayLike) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    Forward kinematics (RoMo Eq. 4, read forwards).
    
    G_0 = R_0, pos_0 = root_trans + offsets_0; G_k = G_parent R_k,
    pos_k = pos_parent + G_parent offsets_k.
    
    Args:
        local_rot: (F, K, 3, 3) local joint rotations (column vectors, parent <- joint).
        root_trans: (F, 3) root translation, metres.
        offsets: (K, 3) rest offset of each joint in its parent's frame, metres
            (offsets[0] is the root's rest position).
        parents: (K,) int, parents[0] = -1 and 0 <= parents[k] < k.
    
    Returns:
        (global_rot, global_pos): (F, K, 3, 3) and (F, K, 3), same dtype.
    """
def get_num_threads() -> int:
    """
    Number of threads the kernels use (OMP_NUM_THREADS by default).
    """
def has_openmp() -> bool:
    """
    Whether the kernels were built with OpenMP (parallel over frames).
    """
def inverse_kinematics(joints: numpy.typing.ArrayLike, twist: numpy.typing.ArrayLike, offsets: numpy.typing.ArrayLike, parents: numpy.typing.ArrayLike, child_weights: numpy.typing.ArrayLike | None = None, hybrid: bool = True) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    Hybrid IK: joint positions and twists to local rotations (RoMo Sec. 3.3, Eq. 4).
    
    Joints are solved in order; J'_k is the position of joint k under FK of the
    rotations solved so far (J'_0 = J_0). A joint with one child c takes
    R_k = swing(o_c, G_parent^T (J_c - J'_k)) twist(o_c, theta_k); with several
    children, the weighted Kabsch rotation of its rest child directions onto the
    observed ones (twist unused; the root's orientation by SVD this way); a leaf
    its twist about its own offset o_k. hybrid=False is the naive variant that
    uses J_k instead of J'_k, so parent errors accumulate.
    
    Args:
        joints: (F, K, 3) global joint positions, metres.
        twist: (F, K, 2) twist per joint as (cos, sin), normalised here; (0, 0) is no twist.
        offsets: (K, 3) template rest offsets (non-zero for every k >= 1).
        parents: (K,) int as in forward_kinematics.
        child_weights: (K,) weight of each joint in its parent's Kabsch fit, or None for 1.
        hybrid: use FK positions J' (RoMo) rather than the observed J (naive).
    
    Returns:
        (local_rot, root_trans): (F, K, 3, 3) and (F, 3) with root_trans = J_0 - offsets_0.
        forward_kinematics(local_rot, root_trans, offsets, parents) reproduces the joints
        exactly when they come from a skeleton with the template's bone lengths.
    """
def kabsch(src: numpy.typing.ArrayLike, dst: numpy.typing.ArrayLike, weights: numpy.typing.ArrayLike | None = None) -> numpy.ndarray:
    """
    Weighted Kabsch: the rotation R minimising sum_i w_i |R src_i - dst_i|^2.
    
    The vectors are used as given (centre point sets first). det(R) = +1 is
    enforced (reflection fix: the smallest singular direction flips). Solved by a
    3x3 SVD in float64.
    
    Args:
        src, dst: (..., M, 3) vectors.
        weights: (..., M) non-negative weights, or None for 1.
    
    Returns:
        (..., 3, 3) rotations, dtype of src.
    """
def knn_features(features: numpy.typing.ArrayLike, k: typing.SupportsInt | typing.SupportsIndex, counts: numpy.typing.ArrayLike | None = None) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    k nearest neighbours in feature space per frame (brute force, exact differences).
    
    Args:
        features: (B, n, d) float32/float64, padded frames.
        k: neighbours per point (>= 1).
        counts: (B,) valid points per frame, or None.
    
    Returns:
        (idx, dist2): (B, n, k) int64 indices within the frame and (B, n, k) squared distances.
    
    Neighbour rule: the k nearest valid points of the same frame, the point itself included (rank 0, distance 0), sorted by (distance, index). When k exceeds the frame's m valid points, slots m..k-1 repeat the farthest neighbour (sorted order and max-aggregation unchanged). Padding rows (i >= counts[b]) get index -1 and distance inf.
    """
def knn_positions(points: numpy.typing.ArrayLike, k: typing.SupportsInt | typing.SupportsIndex, counts: numpy.typing.ArrayLike | None = None) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    k nearest neighbours in 3D per frame (nanoflann k-d tree).
    
    Args:
        points: (B, n, 3) float32/float64 metres, padded frames.
        k: neighbours per point (>= 1).
        counts: (B,) valid points per frame, or None.
    
    Returns:
        (idx, dist2): (B, n, k) int64 indices within the frame and (B, n, k) squared distances (m^2).
    
    Neighbour rule: the k nearest valid points of the same frame, the point itself included (rank 0, distance 0), sorted by (distance, index). When k exceeds the frame's m valid points, slots m..k-1 repeat the farthest neighbour (sorted order and max-aggregation unchanged). Padding rows (i >= counts[b]) get index -1 and distance inf.
    """
def label_candidates(sums: numpy.typing.ArrayLike, q: typing.SupportsFloat | typing.SupportsIndex = 1.0, max_candidates: typing.SupportsInt | typing.SupportsIndex = 0) -> tuple[numpy.ndarray, numpy.ndarray, numpy.ndarray]:
    """
    The labels each tracklet can take, from its summed scores (tracklet_score_sums).
    
    A tracklet's score is sums^(1/q) (q > 0) or sums (q = 0); its candidates are the
    real labels scoring above its dustbin score and above 0, the only labels
    tracklet_labels can give it. Keeping only these is what lets a long take keep
    its finished tracklets cheaply.
    
    Args:
        sums: (n_tracklets, L + 1) float64 sums, last column the dustbin; q: their norm's order.
        max_candidates: keep only this many of each tracklet's best (ties: lower
            label); 0 keeps all. A tracklet whose kept ones are all taken in its
            frames then becomes a ghost where the whole take would give it a worse label.
    
    Returns:
        (ptr, labels, scores): (n_tracklets + 1,) int64 row starts and (C,) int32
        labels / (C,) float32 scores in label order: tracklet t's candidates are
        [ptr[t], ptr[t+1]).
    """
def labels_from_candidates(ids: numpy.typing.ArrayLike, offsets: numpy.typing.ArrayLike, ptr: numpy.typing.ArrayLike, labels: numpy.typing.ArrayLike, scores: numpy.typing.ArrayLike, n_labels: typing.SupportsInt | typing.SupportsIndex, split_conflicts: bool = False, share_prior: typing.SupportsFloat | typing.SupportsIndex | None = None, q: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    tracklet_labels from each tracklet's candidate labels (label_candidates).
    
    Tracklets are visited in descending order of their best candidate's score
    (ties by id); each takes its best candidate (ties: lower label) still free in
    every frame it spans, else it is a ghost (-1); with split_conflicts, per
    member as in tracklet_labels, and with share_prior in the order of the shares
    (tracklet_labels; q: the order the scores were pooled with). So
    tracklet_labels(ids, offsets, c, q, s, a) equals labels_from_candidates(ids,
    offsets, *label_candidates(tracklet_score_sums(ids, c, q, n), q), n_labels = L,
    split_conflicts = s, share_prior = a, q = q).
    
    Args:
        ids: (P,) int tracklet id per point (-1: none); offsets: (T + 1,) frame offsets.
        ptr, labels, scores: the candidates as label_candidates gives them, a row per id.
        n_labels: L, the number of real labels.
        split_conflicts: resolve conflicts per member rather than per tracklet.
        share_prior: members, >= 0, or None; q: >= 0 (as in tracklet_labels).
    
    Returns:
        (point_labels, tracklet_labels): (P,) int32 and (n_tracklets,) int32, -1 for ghosts.
    """
def rigid_residuals(points: numpy.typing.ArrayLike, frames: numpy.typing.ArrayLike, labels: numpy.typing.ArrayLike, markers: numpy.typing.ArrayLike, partners: numpy.typing.ArrayLike, rest: numpy.typing.ArrayLike, moved_labels: numpy.typing.ArrayLike | None = None, moved_points: numpy.typing.ArrayLike | None = None) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    How well points fit labels, by the take's rigid partner distances (romo.labeling.rigid).
    
    For point m tried as label l = labels[m] in frame t = frames[m]: the median over the
    partners j = partners[l, k] (-1: none) seen in that frame (markers[t, j] not NaN) of
    | |points[m] - markers[t, j]| - rest[l, k] |, and how many were seen.
    
    Args:
        points: (M, 3) metres, finite.
        frames: (M,) ints in [0, T); labels: (M,) ints in [0, N).
        markers: (T, N, 3) metres, NaN where a label is not seen.
        partners: (N, K) ints in [-1, N); rest: (N, K) metres, finite where a partner is given.
        moved_labels, moved_points: (M,) ints in [-1, N) and (M, 3), or both None: for
            point m, label moved_labels[m] (unless -1) is taken to sit at moved_points[m].
    
    Returns:
        (median (M,) same dtype, NaN where no partner is seen; seen (M,) int64).
    """
def set_num_threads(n: typing.SupportsInt | typing.SupportsIndex) -> None:
    """
    Set the number of threads the kernels use (no effect without OpenMP).
    """
def sinkhorn_log(scores: numpy.typing.ArrayLike, dustbin: typing.SupportsFloat | typing.SupportsIndex, iters: typing.SupportsInt | typing.SupportsIndex = 100, row_counts: numpy.typing.ArrayLike | None = None, col_counts: numpy.typing.ArrayLike | None = None) -> numpy.ndarray:
    """
    Log-domain Sinkhorn with a dustbin row and column (RoMo Sec. 3.1; SuperGlue Sec. 3.3).
    
    Args:
        scores: (B, n, N) float32/float64 matching scores, points in rows, labels in columns.
            Item b uses rows [0, row_counts[b]) and columns [0, col_counts[b]); padding is never read.
        dustbin: the score of every dustbin entry (SuperGlue's alpha).
        iters: number of Sinkhorn iterations (each updates the row, then the column potentials).
        row_counts, col_counts: (B,) integer valid counts, or None for all valid.
    
    Returns:
        (B, n + 1, N + 1) log assignment, same dtype. Row n is the dustbin row and column N the
        dustbin column. With m valid rows and c valid columns the target marginals are 1 for
        each real row and column, c for the dustbin row and m for the dustbin column (total
        mass m + c); the last half-iteration fits the columns exactly. Padding entries, and
        entries of a zero-mass dustbin (m = 0 or c = 0), are -inf.
    """
def skin_markers(global_rot: numpy.typing.ArrayLike, global_pos: numpy.typing.ArrayLike, rest_joints: numpy.typing.ArrayLike, rest_markers: numpy.typing.ArrayLike, weights: numpy.typing.ArrayLike) -> numpy.ndarray:
    """
    Linear blend skinning of markers.
    
    m_fn = sum_k w_nk (G_fk (m_n - J_k) + p_fk), where m_n - J_k is the marker's
    rest offset from joint k (both global rest positions); zero weights are skipped.
    
    Args:
        global_rot: (F, K, 3, 3) global joint rotations (from forward_kinematics).
        global_pos: (F, K, 3) global joint positions, metres.
        rest_joints: (K, 3) global rest joint positions, metres.
        rest_markers: (N, 3) global rest marker positions, metres.
        weights: (N, K) non-negative, each row summing to 1 (within 1e-4).
    
    Returns:
        (F, N, 3) marker positions, same dtype.
    """
def swing_rotation(a: numpy.typing.ArrayLike, b: numpy.typing.ArrayLike) -> numpy.ndarray:
    """
    Minimal rotation taking direction a to direction b (Rodrigues).
    
    R = I + [v]x + [v]x^2 / (1 + c) with v = a x b, c = a . b for unit a, b (exact
    at small angles, no division by sin); for c < 0 the equivalent (1 - c)[k]x^2,
    k = v/|v|; antiparallel vectors turn by pi about an axis orthogonal to a.
    A zero vector gives the identity.
    
    Args:
        a, b: (..., 3) float32/float64 vectors of any non-zero length.
    
    Returns:
        (..., 3, 3) rotations with R a/|a| = b/|b|.
    """
def tracklet_edges(points: numpy.typing.ArrayLike, offsets: numpy.typing.ArrayLike, features: numpy.typing.ArrayLike | None = None, window: typing.SupportsInt | typing.SupportsIndex = 8, th_pos: typing.SupportsFloat | typing.SupportsIndex = 0.05, th_fet: typing.SupportsFloat | typing.SupportsIndex = 1.0, lam: typing.SupportsFloat | typing.SupportsIndex = 0.1, point_th_pos: numpy.typing.ArrayLike | None = None, gap_growth: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> tuple[numpy.ndarray, numpy.ndarray, numpy.ndarray]:
    """
    Candidate tracklet edges (RoMo Sec. 3.2, Eq. 2).
    
    Points m in frame i and n in frame j are joined when 0 < |i - j| <= window,
    ||p_m - p_n|| <= th_pos * (1 + gap_growth * (|i - j| - 1)) and
    w_fet = 1 - cos(f_m, f_n) <= th_fet, with weight w = ||p_m - p_n|| + lam * w_fet
    (w = ||p_m - p_n|| without features).
    
    Args:
        points: (P, 3) float32 metres, all frames flat; rows with NaN are ignored.
        offsets: (T + 1,) int, frame t holds points[offsets[t]:offsets[t+1]].
        features: (P, d) float, or None for positions only.
        window: W in frames; th_pos in metres; th_fet in [0, 2]; lam in metres.
        point_th_pos: (P,) float metres, or None: per-point distance thresholds in
            place of th_pos; two points are joined only within the smaller of theirs
            (so fingers, 2 cm apart, can be held to less than the body's markers).
        gap_growth: >= 0, the share of the threshold it grows by per frame of an edge
            beyond the first (0: one threshold over the window).
    
    Returns:
        (later, earlier, weight): (E,) int64 point indices (later > earlier, in
        an earlier frame) and (E,) float32 weights, sorted by (later, earlier).
    """
def tracklet_labels(ids: numpy.typing.ArrayLike, offsets: numpy.typing.ArrayLike, confidences: numpy.typing.ArrayLike, q: typing.SupportsFloat | typing.SupportsIndex = 1.0, split_conflicts: bool = False, share_prior: typing.SupportsFloat | typing.SupportsIndex | None = None) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    Tracklet labels from L-q pooled confidences (RoMo Sec. 3.2, Eq. 3).
    
    score_l = (sum_m c_ml^q)^(1/q) over the tracklet's members for q > 0 (q = 1:
    sum), or for q = 0 the number of members whose arg-max (dustbin included) is l
    (voting). Conflicts: tracklets are visited in descending order of their best
    real-label score (ties by id); each takes its highest-scoring real label that
    scores above its own dustbin score and is still free in every frame it spans,
    so no two points of one frame share a real label; with none left it is a
    ghost (-1). split_conflicts: each candidate in turn, best first, goes instead
    to the members still unlabeled whose frame has it free (a conflict in some
    frames costs those frames only; the rest of the members may be ghosts).
    share_prior: visit the tracklets in descending order of their best score's
    share of their n members instead, best / (n + share_prior)^(1/q) (for q = 0,
    best / (n + share_prior): the share of the votes, as if share_prior more
    members voted for nothing), so that a long tracklet does not win a conflict
    by its length alone.
    
    Args:
        ids: (P,) int tracklet id per point (-1: none), from build_tracklets.
        offsets: (T + 1,) frame offsets as in build_tracklets.
        confidences: (P, L + 1) float, per point probabilities over L labels, last column the dustbin
            (the rows of exp(sinkhorn_log(...))).
        q: the norm's order, q >= 0.
        split_conflicts: resolve conflicts per member rather than per tracklet.
        share_prior: members, >= 0, or None (order by the score itself).
    
    Returns:
        (point_labels, tracklet_labels): (P,) int32 label per point and (n_tracklets,) int32, -1 for ghosts
            (with split_conflicts, a tracklet's first label taken).
    """
def tracklet_score_sums(ids: numpy.typing.ArrayLike, confidences: numpy.typing.ArrayLike, q: typing.SupportsFloat | typing.SupportsIndex = 1.0, n_tracklets: typing.SupportsInt | typing.SupportsIndex = 0) -> numpy.ndarray:
    """
    The per-tracklet sums that tracklet_labels pools (RoMo Sec. 3.2, Eq. 3), before the 1/q root.
    
    sums[t, l] = sum over the points p of tracklet t of c_pl^q (q > 0), or of
    [l is p's arg-max] (q = 0). Sums over batches of a take add up, so a take
    can be pooled batch by batch (label_candidates and labels_from_candidates then label it).
    
    Args:
        ids: (P,) int tracklet id per point in [0, n_tracklets), -1 for none.
        confidences: (P, L + 1) float probabilities, last column the dustbin.
        q: the norm's order, q >= 0; n_tracklets: rows of the result.
    
    Returns:
        (n_tracklets, L + 1) float64 sums.
    """
def twist_rotation(axis: numpy.typing.ArrayLike, cos_sin: numpy.typing.ArrayLike) -> numpy.ndarray:
    """
    Rotation about an axis by an angle given as (cos, sin).
    
    R = c I + s [u]x + (1 - c) u u^T with u = axis/|axis| and (c, s) normalised first;
    (0, 0) or a zero axis gives the identity.
    
    Args:
        axis: (..., 3) or (3,) axes.
        cos_sin: (..., 2) angles as (cos, sin), any non-zero scale.
    
    Returns:
        (..., 3, 3) rotations.
    """
def twist_swing(rot: numpy.typing.ArrayLike, axis: numpy.typing.ArrayLike) -> tuple[numpy.ndarray, numpy.ndarray]:
    """
    Swing-twist decomposition rot = swing @ twist(axis, theta).
    
    The twist turns about the axis first (in rot's own frame), then the swing,
    the minimal rotation taking axis to rot @ axis.
    
    Args:
        rot: (..., 3, 3) rotations.
        axis: (..., 3) or (3,) non-zero twist axes.
    
    Returns:
        (swing, cos_sin): (..., 3, 3) and (..., 2) = (cos theta, sin theta).
    """
