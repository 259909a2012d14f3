#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "arrays.h"
#include "tracklets.h"

namespace romo::bind {
namespace {

// Positions and features cross as float32 (the native precision of a take);
// float64 input is converted once here.
py::array_t<float, py::array::c_style> as_float32(const py::array& a, const char* name) {
  precision_of(a, name);
  return py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
}

struct Take {
  py::array_t<float, py::array::c_style> points;
  py::array_t<int64_t, py::array::c_style> offsets;
  int64_t P = 0, T = 0;
};

Take check_take(const py::array& points_in, const py::array& offsets_in) {
  Take t;
  check_shape(points_in, "points", {-1, 3}, "(P, 3)");
  t.points = as_float32(points_in, "points");
  t.offsets = int64_array(offsets_in, "offsets");
  check_shape(t.offsets, "offsets", {-1}, "(T + 1,)");
  t.P = points_in.shape(0);
  t.T = t.offsets.shape(0) - 1;
  if (t.T < 0) fail("offsets: expected at least one entry (offsets[0] = 0), got an empty array");
  const int64_t* o = t.offsets.data();
  if (o[0] != 0) fail("offsets[0] = " + std::to_string(o[0]) + ": expected 0");
  for (int64_t i = 0; i < t.T; ++i)
    if (o[i + 1] < o[i]) fail("offsets: expected non-decreasing values, but offsets[" + std::to_string(i + 1) + "] < offsets[" + std::to_string(i) + "]");
  if (o[t.T] != t.P)
    fail("offsets[-1] = " + std::to_string(o[t.T]) + ": expected the number of points P = " + std::to_string(t.P));
  if (t.P >= std::numeric_limits<int32_t>::max()) fail("points: at most 2^31 - 2 points per call");
  const float* p = t.points.data();
  for (int64_t i = 0; i < 3 * t.P; ++i)
    if (std::isinf(p[i])) fail("points: contains inf (NaN rows are allowed and ignored)");
  return t;
}

TrackletParams check_params(int64_t window, double th_pos, double th_fet, double lam, double gap_growth) {
  if (window < 0) fail("window: expected >= 0 frames, got " + std::to_string(window));
  if (!(th_pos > 0) || !std::isfinite(th_pos)) fail("th_pos: expected a finite distance > 0 (metres), got " + std::to_string(th_pos));
  if (!(th_fet >= 0)) fail("th_fet: expected >= 0 (1 - cos lies in [0, 2]), got " + std::to_string(th_fet));
  if (!(lam >= 0) || !std::isfinite(lam)) fail("lam: expected a finite value >= 0, got " + std::to_string(lam));
  if (!(gap_growth >= 0) || !std::isfinite(gap_growth))
    fail("gap_growth: expected a finite share >= 0, got " + std::to_string(gap_growth));
  return TrackletParams{window, float(th_pos), float(std::min(th_fet, 4.0)), float(lam), float(gap_growth)};
}

struct Features {
  py::array_t<float, py::array::c_style> f;
  int64_t d = 0;
  const float* ptr() const { return d ? f.data() : nullptr; }
};

Features check_features(const OptArray& features, const Take& t) {
  Features out;
  if (!features.has_value()) return out;
  const py::array& a = *features;
  check_shape(a, "features", {t.P, -1}, "(P, d) with P matching points");
  out.f = as_float32(a, "features");
  out.d = a.shape(1);
  if (out.d == 0) fail("features: expected d >= 1 (or None for positions only)");
  const float* p = t.points.data();
  for (int64_t i = 0; i < t.P; ++i) {
    if (std::isnan(p[3 * i]) || std::isnan(p[3 * i + 1]) || std::isnan(p[3 * i + 2])) continue;
    for (int64_t c = 0; c < out.d; ++c)
      if (!std::isfinite(out.f.data()[i * out.d + c]))
        fail("features[" + std::to_string(i) + "] is not finite for a valid point");
  }
  return out;
}

// ids (P,) of tracklets (-1: none): returns the number of tracklets (max id + 1)
// after checking that no tracklet holds two points of one frame.
int64_t check_tracklet_ids(const py::array_t<int64_t, py::array::c_style>& ids, const int64_t* off, int64_t T,
                           const char* name) {
  const int64_t* id = ids.data();
  const int64_t P = ids.shape(0);
  int64_t n_tr = 0;
  for (int64_t p = 0; p < P; ++p) {
    if (id[p] < -1) fail(std::string(name) + ": expected -1 (no tracklet) or a tracklet id >= 0, got " + std::to_string(id[p]));
    n_tr = std::max(n_tr, id[p] + 1);
  }
  std::vector<int64_t> seen_in_frame(n_tr, -1);
  for (int64_t t = 0; t < T; ++t) {
    if (off[t + 1] < off[t]) fail("offsets: expected non-decreasing values");
    for (int64_t p = off[t]; p < std::min(off[t + 1], P); ++p) {
      if (id[p] < 0) continue;
      if (seen_in_frame[id[p]] == t)
        fail(std::string(name) + ": tracklet " + std::to_string(id[p]) + " holds two points of frame " + std::to_string(t));
      seen_in_frame[id[p]] = t;
    }
  }
  return n_tr;
}

// Tracklet ids (P,) of a take's points, read as int64.
py::array_t<int64_t, py::array::c_style> check_ids(const ArrayLike& ids_in) {
  auto ids = int64_array(ids_in, "ids");
  check_shape(ids, "ids", {-1}, "(P,)");
  return ids;
}

// Per-point confidences (P, L + 1), last column the dustbin: float32, finite and >= 0.
py::array_t<float, py::array::c_style> check_confidences(const ArrayLike& conf_in, py::ssize_t P) {
  check_shape(conf_in, "confidences", {P, -1}, "(P, L + 1) with P matching ids");
  auto conf = as_float32(conf_in, "confidences");
  const py::ssize_t n = P * conf.shape(1);
  if (conf.shape(1) < 1) fail("confidences: expected L + 1 >= 1 columns (the last is the dustbin)");
  const float* c = conf.data();
  // Reductions that vectorise: NaN or inf anywhere makes `poison` NaN.
  float poison = 0.f, lowest = 0.f;
#pragma omp simd reduction(+ : poison) reduction(min : lowest)
  for (py::ssize_t i = 0; i < n; ++i) {
    poison += c[i] * 0.f;
    lowest = std::min(lowest, c[i]);
  }
  if (!(poison == 0.f) || lowest < 0.f) fail("confidences: expected finite values >= 0 (probabilities)");
  return conf;
}

void check_q(double q) {
  if (!(q >= 0) || !std::isfinite(q)) fail("q: expected a finite q >= 0, got " + std::to_string(q));
}

// None -> -1 (order by score); otherwise a finite number of members >= 0.
double check_share_prior(const std::optional<double>& prior) {
  if (!prior) return -1.0;
  if (!(std::isfinite(*prior) && *prior >= 0))
    fail("share_prior: expected None or a finite number of members >= 0, got " + std::to_string(*prior));
  return *prior;
}

py::array_t<int64_t, py::array::c_style> check_offsets_for(const ArrayLike& offsets, py::ssize_t P) {
  auto off = int64_array(offsets, "offsets");
  check_shape(off, "offsets", {-1}, "(T + 1,)");
  const int64_t T = off.shape(0) - 1;
  if (T < 0 || off.data()[0] != 0 || off.data()[T] != P)
    fail("offsets: expected (T + 1,) with offsets[0] = 0 and offsets[-1] = P = " + std::to_string(P));
  return off;
}

// Per-point distance thresholds (P,) metres, finite and > 0 on valid points; empty when not given.
py::array_t<float, py::array::c_style> check_point_thresholds(const OptArray& th, const Take& t) {
  py::array_t<float, py::array::c_style> out;
  if (!th.has_value()) return out;
  check_shape(*th, "point_th_pos", {t.P}, "(P,) with P matching points");
  out = as_float32(*th, "point_th_pos");
  const float* p = t.points.data();
  for (int64_t i = 0; i < t.P; ++i) {
    if (std::isnan(p[3 * i]) || std::isnan(p[3 * i + 1]) || std::isnan(p[3 * i + 2])) continue;
    const float v = out.data()[i];
    if (!(v > 0) || !std::isfinite(v))
      fail("point_th_pos[" + std::to_string(i) + "]: expected a finite distance > 0 (metres), got " + std::to_string(v));
  }
  return out;
}

}  // namespace

void bind_tracklets(py::module_& m) {
  m.def(
      "tracklet_edges",
      [](const ArrayLike& points, const ArrayLike& offsets, const OptArray& features, int64_t window,
         double th_pos, double th_fet, double lam, const OptArray& point_th_pos, double gap_growth) -> Triple {
        const Take t = check_take(points, offsets);
        const TrackletParams prm = check_params(window, th_pos, th_fet, lam, gap_growth);
        const Features f = check_features(features, t);
        const auto th = check_point_thresholds(point_th_pos, t);
        TrackletGraph g;
        {
          py::gil_scoped_release release;
          g = tracklet_graph(t.points.data(), t.offsets.data(), t.T, f.ptr(), f.d, prm, 0, th.size() ? th.data() : nullptr);
        }
        const py::ssize_t E = static_cast<py::ssize_t>(g.nbr.size());
        auto later = empty<int64_t>({E});
        auto earlier = empty<int64_t>({E});
        auto weight = empty<float>({E});
        for (int64_t p = 0; p < t.P; ++p)
          for (int64_t e = g.row_ptr[p]; e < g.row_ptr[p + 1]; ++e) {
            later.mutable_data()[e] = p;
            earlier.mutable_data()[e] = g.nbr[e];
            weight.mutable_data()[e] = g.weight[e];
          }
        return Triple(later, earlier, weight);
      },
      py::arg("points"), py::arg("offsets"), py::arg("features") = py::none(), py::arg("window") = 8,
      py::arg("th_pos") = 0.05, py::arg("th_fet") = 1.0, py::arg("lam") = 0.1, py::arg("point_th_pos") = py::none(),
      py::arg("gap_growth") = 0.0,
      R"doc(Candidate tracklet edges (RoMo Sec. 3.2, Eq. 2).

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
    an earlier frame) and (E,) float32 weights, sorted by (later, earlier).)doc");
  m.def(
      "build_tracklets",
      [](const ArrayLike& points, const ArrayLike& offsets, const OptArray& features, int64_t window,
         double th_pos, double th_fet, double lam, const OptArray& fixed_ids_in, int64_t first_new_id,
         const OptArray& point_th_pos, double gap_growth) -> py::array {
        const Take t = check_take(points, offsets);
        const TrackletParams prm = check_params(window, th_pos, th_fet, lam, gap_growth);
        const Features f = check_features(features, t);
        const auto th = check_point_thresholds(point_th_pos, t);
        py::array_t<int64_t, py::array::c_style> fixed;
        int64_t n_fixed = 0;
        if (fixed_ids_in.has_value()) {
          fixed = int64_array(*fixed_ids_in, "fixed_ids");
          check_shape(fixed, "fixed_ids", {-1}, "(n_fixed,)");
          n_fixed = fixed.shape(0);
          const int64_t* o = t.offsets.data();
          if (!std::binary_search(o, o + t.T + 1, n_fixed))
            fail("fixed_ids: expected ids for whole leading frames (n_fixed one of offsets), got " + std::to_string(n_fixed) + " ids");
          const int64_t n_tr = check_tracklet_ids(fixed, o, t.T, "fixed_ids");
          if (n_tr > first_new_id)
            fail("first_new_id: expected more than every fixed id (" + std::to_string(n_tr - 1) + "), got " + std::to_string(first_new_id));
        }
        if (first_new_id < 0) fail("first_new_id: expected >= 0, got " + std::to_string(first_new_id));
        std::vector<int64_t> ids;
        {
          py::gil_scoped_release release;
          const TrackletGraph g = tracklet_graph(t.points.data(), t.offsets.data(), t.T, f.ptr(), f.d, prm, n_fixed,
                                                 th.size() ? th.data() : nullptr);
          ids = cluster_tracklets(g, t.points.data(), t.offsets.data(), t.T, prm.window, n_fixed ? fixed.data() : nullptr,
                                  n_fixed, first_new_id);
        }
        auto out = empty<int64_t>({t.P});
        std::copy(ids.begin(), ids.end(), out.mutable_data());
        return out;
      },
      py::arg("points"), py::arg("offsets"), py::arg("features") = py::none(), py::arg("window") = 8,
      py::arg("th_pos") = 0.05, py::arg("th_fet") = 1.0, py::arg("lam") = 0.1, py::arg("fixed_ids") = py::none(),
      py::arg("first_new_id") = 0, py::arg("point_th_pos") = py::none(), py::arg("gap_growth") = 0.0,
      R"doc(Tracklets by greedy K-partite clique clustering (RoMo Sec. 3.2).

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
    new ones numbered from first_new_id in order of first point; -1 for NaN rows.)doc");
  m.def(
      "tracklet_labels",
      [](const ArrayLike& ids_in, const ArrayLike& offsets, const ArrayLike& conf_in, double q,
         bool split_conflicts, std::optional<double> share_prior) -> Pair {
        const auto ids = check_ids(ids_in);
        const py::ssize_t P = ids.shape(0);
        const auto conf = check_confidences(conf_in, P);
        const py::ssize_t L1 = conf.shape(1);
        check_q(q);
        const auto off = check_offsets_for(offsets, P);
        const int64_t T = off.shape(0) - 1;
        const float* c = conf.data();
        const int64_t* id = ids.data();
        check_tracklet_ids(ids, off.data(), T, "ids");  // at most one point per frame, as build_tracklets makes them
        const double prior = check_share_prior(share_prior);
        auto point_labels = empty<int32_t>({P});
        std::vector<int32_t> per_tracklet;
        int32_t* out = point_labels.mutable_data();
        {
          py::gil_scoped_release release;
          tracklet_labels(id, P, off.data(), T, c, L1, q, out, per_tracklet, split_conflicts, prior);
        }
        auto tl = empty<int32_t>({static_cast<py::ssize_t>(per_tracklet.size())});
        std::copy(per_tracklet.begin(), per_tracklet.end(), tl.mutable_data());
        return Pair(point_labels, tl);
      },
      py::arg("ids"), py::arg("offsets"), py::arg("confidences"), py::arg("q") = 1.0,
      py::arg("split_conflicts") = false, py::arg("share_prior") = py::none(),
      R"doc(Tracklet labels from L-q pooled confidences (RoMo Sec. 3.2, Eq. 3).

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
        (with split_conflicts, a tracklet's first label taken).)doc");
  m.def(
      "tracklet_score_sums",
      [](const ArrayLike& ids_in, const ArrayLike& conf_in, double q, int64_t n_tracklets) -> py::array {
        const auto ids = check_ids(ids_in);
        const py::ssize_t P = ids.shape(0);
        const auto conf = check_confidences(conf_in, P);
        const py::ssize_t L1 = conf.shape(1);
        check_q(q);
        if (n_tracklets < 0) fail("n_tracklets: expected >= 0, got " + std::to_string(n_tracklets));
        for (py::ssize_t p = 0; p < P; ++p)
          if (ids.data()[p] < -1 || ids.data()[p] >= n_tracklets)
            fail("ids: expected -1 or an id in [0, n_tracklets = " + std::to_string(n_tracklets) + "), got " + std::to_string(ids.data()[p]));
        const float* c = conf.data();
        std::vector<double> sums;
        {
          py::gil_scoped_release release;
          sums = tracklet_score_sums(ids.data(), P, c, L1, q, n_tracklets);
        }
        auto out = empty<double>({static_cast<py::ssize_t>(n_tracklets), L1});
        std::copy(sums.begin(), sums.end(), out.mutable_data());
        return out;
      },
      py::arg("ids"), py::arg("confidences"), py::arg("q") = 1.0, py::arg("n_tracklets") = 0,
      R"doc(The per-tracklet sums that tracklet_labels pools (RoMo Sec. 3.2, Eq. 3), before the 1/q root.

sums[t, l] = sum over the points p of tracklet t of c_pl^q (q > 0), or of
[l is p's arg-max] (q = 0). Sums over batches of a take add up, so a take
can be pooled batch by batch (label_candidates and labels_from_candidates then label it).

Args:
    ids: (P,) int tracklet id per point in [0, n_tracklets), -1 for none.
    confidences: (P, L + 1) float probabilities, last column the dustbin.
    q: the norm's order, q >= 0; n_tracklets: rows of the result.

Returns:
    (n_tracklets, L + 1) float64 sums.)doc");
  m.def(
      "label_candidates",
      [](const ArrayLike& sums_in, double q, int64_t max_candidates) -> Triple {
        check_shape(sums_in, "sums", {-1, -1}, "(n_tracklets, L + 1)");
        if (precision_of(sums_in, "sums") != Precision::f64) fail("sums: expected float64 (from tracklet_score_sums)");
        const auto sums = contiguous<double>(sums_in);
        const int64_t n_tr = sums.shape(0), L1 = sums.shape(1);
        if (L1 < 1) fail("sums: expected L + 1 >= 1 columns (the last is the dustbin)");
        for (int64_t i = 0; i < n_tr * L1; ++i)
          if (!(sums.data()[i] >= 0) || !std::isfinite(sums.data()[i])) fail("sums: expected finite values >= 0");
        check_q(q);
        if (max_candidates < 0) fail("max_candidates: expected >= 0 (0: all), got " + std::to_string(max_candidates));
        std::vector<int64_t> ptr;
        std::vector<int32_t> label;
        std::vector<float> score;
        {
          py::gil_scoped_release release;
          label_candidates(sums.data(), n_tr, L1, q, ptr, label, score, max_candidates);
        }
        const py::ssize_t C = static_cast<py::ssize_t>(label.size());
        auto ptr_out = empty<int64_t>({n_tr + 1});
        auto label_out = empty<int32_t>({C});
        auto score_out = empty<float>({C});
        std::copy(ptr.begin(), ptr.end(), ptr_out.mutable_data());
        std::copy(label.begin(), label.end(), label_out.mutable_data());
        std::copy(score.begin(), score.end(), score_out.mutable_data());
        return Triple(ptr_out, label_out, score_out);
      },
      py::arg("sums"), py::arg("q") = 1.0, py::arg("max_candidates") = 0,
      R"doc(The labels each tracklet can take, from its summed scores (tracklet_score_sums).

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
    [ptr[t], ptr[t+1]).)doc");
  m.def(
      "labels_from_candidates",
      [](const ArrayLike& ids_in, const ArrayLike& offsets, const ArrayLike& ptr_in, const ArrayLike& label_in,
         const ArrayLike& score_in, int64_t n_labels, bool split_conflicts, std::optional<double> share_prior,
         double q) -> Pair {
        const auto ids = check_ids(ids_in);
        const py::ssize_t P = ids.shape(0);
        const auto off = check_offsets_for(offsets, P);
        const int64_t T = off.shape(0) - 1;
        const int64_t n_needed = check_tracklet_ids(ids, off.data(), T, "ids");
        const auto ptr = int64_array(ptr_in, "ptr");
        check_shape(ptr, "ptr", {-1}, "(n_tracklets + 1,)");
        const int64_t n_tr = ptr.shape(0) - 1;
        if (n_tr < n_needed)
          fail("ptr: expected a row per tracklet id (at least " + std::to_string(n_needed + 1) + " entries), got " + std::to_string(n_tr + 1));
        const auto label64 = int64_array(label_in, "labels");
        check_shape(label64, "labels", {-1}, "(C,)");
        const py::ssize_t C = label64.shape(0);
        check_shape(score_in, "scores", {C}, "(C,) matching labels");
        const auto score = as_float32(score_in, "scores");
        if (n_labels < 0) fail("n_labels: expected >= 0, got " + std::to_string(n_labels));
        const int64_t* pp = ptr.data();
        if (pp[0] != 0 || pp[n_tr] != C) fail("ptr: expected ptr[0] = 0 and ptr[-1] = C = " + std::to_string(C));
        for (int64_t t = 0; t < n_tr; ++t)
          if (pp[t + 1] < pp[t]) fail("ptr: expected non-decreasing values");
        std::vector<int32_t> label(C);
        for (py::ssize_t c = 0; c < C; ++c) {
          const int64_t l = label64.data()[c];
          if (l < 0 || l >= n_labels)
            fail("labels: expected values in [0, n_labels = " + std::to_string(n_labels) + "), got " + std::to_string(l));
          if (!std::isfinite(score.data()[c])) fail("scores: expected finite values");
          label[c] = static_cast<int32_t>(l);
        }
        const double prior = check_share_prior(share_prior);
        check_q(q);
        auto point_labels = empty<int32_t>({P});
        std::vector<int32_t> per_tracklet;
        {
          py::gil_scoped_release release;
          labels_from_candidates(ids.data(), P, off.data(), T, n_tr, pp, label.data(), score.data(), n_labels,
                                 point_labels.mutable_data(), per_tracklet, split_conflicts, prior, q);
        }
        auto tl = empty<int32_t>({static_cast<py::ssize_t>(per_tracklet.size())});
        std::copy(per_tracklet.begin(), per_tracklet.end(), tl.mutable_data());
        return Pair(point_labels, tl);
      },
      py::arg("ids"), py::arg("offsets"), py::arg("ptr"), py::arg("labels"), py::arg("scores"), py::arg("n_labels"),
      py::arg("split_conflicts") = false, py::arg("share_prior") = py::none(), py::arg("q") = 0.0,
      R"doc(tracklet_labels from each tracklet's candidate labels (label_candidates).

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
    (point_labels, tracklet_labels): (P,) int32 and (n_tracklets,) int32, -1 for ghosts.)doc");
}

}  // namespace romo::bind
