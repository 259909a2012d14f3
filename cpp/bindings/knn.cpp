#include "arrays.h"
#include "knn.h"

namespace romo::bind {
namespace {


template <class T>
Pair knn_t(const py::array& x_in, const std::vector<int64_t>& counts, int64_t k, bool positions) {
  const auto x = contiguous<T>(x_in);
  const py::ssize_t B = x.shape(0), n = x.shape(1), d = x.shape(2);
  for (py::ssize_t b = 0; b < B; ++b) check_finite(x.data() + b * n * d, counts[b] * d, positions ? "points" : "features");
  auto idx = empty<int64_t>({B, n, k});
  auto dist2 = empty<T>({B, n, k});
  int64_t* I = idx.mutable_data();
  T* D = dist2.mutable_data();
  {
    py::gil_scoped_release release;
    if (positions) knn_positions<T>(x.data(), B, n, counts.data(), k, I, D);
    else knn_features<T>(x.data(), B, n, d, counts.data(), k, I, D);
  }
  return Pair(idx, dist2);
}

Pair knn_entry(const py::array& x, int64_t k, const OptArray& counts, bool positions) {
  const char* name = positions ? "points" : "features";
  const Precision p = precision_of(x, name);
  check_shape(x, name, {-1, -1, positions ? 3 : -1}, positions ? "(B, n, 3)" : "(B, n, d)");
  if (k < 1) fail("k: expected >= 1, got " + std::to_string(k));
  const auto c = counts_or_full(counts, x.shape(0), x.shape(1), "counts");
  return p == Precision::f32 ? knn_t<float>(x, c, k, positions) : knn_t<double>(x, c, k, positions);
}

// Every valid row's neighbours must index a valid point of its own frame.
void check_neighbour_indices(const int64_t* I, const std::vector<int64_t>& counts, py::ssize_t B, py::ssize_t n, py::ssize_t k) {
  for (py::ssize_t b = 0; b < B; ++b)
    for (int64_t i = 0; i < counts[b] * k; ++i) {
      const int64_t j = I[b * n * k + i];
      if (j < 0 || j >= counts[b])
        fail("idx[" + std::to_string(b) + "] holds " + std::to_string(j) + ": expected a neighbour index in [0, " +
             std::to_string(counts[b]) + ") for every valid row");
    }
}

template <class T>
py::array edges_t(const py::array& x_in, const py::array_t<int64_t, py::array::c_style>& idx,
                  const std::vector<int64_t>& counts) {
  const auto x = contiguous<T>(x_in);
  const py::ssize_t B = x.shape(0), n = x.shape(1), d = x.shape(2), k = idx.shape(2);
  check_finite(x.data(), B * n * d, "features");
  const int64_t* I = idx.data();
  check_neighbour_indices(I, counts, B, n, k);
  auto out = empty<T>({B, n, k, 2 * d});
  T* o = out.mutable_data();
  {
    py::gil_scoped_release release;
    edge_features<T>(x.data(), B, n, d, counts.data(), I, k, o);
  }
  return out;
}

template <class T>
Pair extrema_t(const py::array& c_in, const py::array& nb_in, const py::array_t<int64_t, py::array::c_style>& idx,
               const std::vector<int64_t>& counts) {
  const auto c = contiguous<T>(c_in);
  const auto nb = contiguous<T>(nb_in);
  const py::ssize_t B = c.shape(0), n = c.shape(1), d = c.shape(2), k = idx.shape(2);
  for (py::ssize_t b = 0; b < B; ++b) {
    check_finite(c.data() + b * n * d, counts[b] * d, "centre");
    check_finite(nb.data() + b * n * d, counts[b] * d, "neighbour");
  }
  const int64_t* I = idx.data();
  check_neighbour_indices(I, counts, B, n, k);
  auto hi = empty<T>({B, n, d});
  auto lo = empty<T>({B, n, d});
  T* h = hi.mutable_data();
  T* l = lo.mutable_data();
  {
    py::gil_scoped_release release;
    edge_extrema<T>(c.data(), nb.data(), B, n, d, counts.data(), I, k, h, l);
  }
  return Pair(hi, lo);
}

template <class T>
py::array descriptors_t(const py::array& x_in, int64_t n_neighbours, const std::vector<double>& quantiles,
                        const std::vector<int64_t>& counts) {
  const auto x = contiguous<T>(x_in);
  const py::ssize_t B = x.shape(0), n = x.shape(1);
  for (py::ssize_t b = 0; b < B; ++b) check_finite(x.data() + b * n * 3, counts[b] * 3, "points");
  const std::vector<T> q(quantiles.begin(), quantiles.end());
  const py::ssize_t width = 1 + n_neighbours + static_cast<py::ssize_t>(q.size());
  auto out = empty<T>({B, n, width});
  T* o = out.mutable_data();
  {
    py::gil_scoped_release release;
    distance_descriptors<T>(x.data(), B, n, counts.data(), n_neighbours, q.data(), static_cast<int64_t>(q.size()), o);
  }
  return out;
}

}  // namespace

void bind_knn(py::module_& m) {
  const char* rule =
      "\n\nNeighbour rule: the k nearest valid points of the same frame, the point itself included "
      "(rank 0, distance 0), sorted by (distance, index). When k exceeds the frame's m valid points, "
      "slots m..k-1 repeat the farthest neighbour (sorted order and max-aggregation unchanged). "
      "Padding rows (i >= counts[b]) get index -1 and distance inf.";
  m.def(
      "knn_positions",
      [](const ArrayLike& points, int64_t k, const OptArray& counts) { return knn_entry(points, k, counts, true); },
      py::arg("points"), py::arg("k"), py::arg("counts") = py::none(),
      (std::string("k nearest neighbours in 3D per frame (nanoflann k-d tree).\n\n"
                   "Args:\n    points: (B, n, 3) float32/float64 metres, padded frames.\n"
                   "    k: neighbours per point (>= 1).\n    counts: (B,) valid points per frame, or None.\n\n"
                   "Returns:\n    (idx, dist2): (B, n, k) int64 indices within the frame and (B, n, k) squared distances (m^2).") +
       rule).c_str());
  m.def(
      "knn_features",
      [](const ArrayLike& features, int64_t k, const OptArray& counts) { return knn_entry(features, k, counts, false); },
      py::arg("features"), py::arg("k"), py::arg("counts") = py::none(),
      (std::string("k nearest neighbours in feature space per frame (brute force, exact differences).\n\n"
                   "Args:\n    features: (B, n, d) float32/float64, padded frames.\n    k: neighbours per point (>= 1).\n"
                   "    counts: (B,) valid points per frame, or None.\n\n"
                   "Returns:\n    (idx, dist2): (B, n, k) int64 indices within the frame and (B, n, k) squared distances.") +
       rule).c_str());
  m.def(
      "edge_features",
      [](const ArrayLike& features, const ArrayLike& idx_in, const OptArray& counts) -> py::array {
        const Precision p = precision_of(features, "features");
        check_shape(features, "features", {-1, -1, -1}, "(B, n, d)");
        const auto idx = int64_array(idx_in, "idx");
        check_shape(idx, "idx", {features.shape(0), features.shape(1), -1}, "(B, n, k) matching features");
        const auto c = counts_or_full(counts, features.shape(0), features.shape(1), "counts");
        return p == Precision::f32 ? edges_t<float>(features, idx, c) : edges_t<double>(features, idx, c);
      },
      py::arg("features"), py::arg("idx"), py::arg("counts") = py::none(),
      "EdgeConv local aggregation inputs [x_i, x_j - x_i] (DGCNN Eq. 7, RoMo Sec. 3.1).\n\n"
      "Args:\n    features: (B, n, d) float32/float64.\n    idx: (B, n, k) neighbour indices within the frame "
      "(from knn_features or knn_positions).\n    counts: (B,) valid points per frame, or None.\n\n"
      "Returns:\n    (B, n, k, 2d) edge features, same dtype; zero for padding rows.");
  m.def(
      "edge_extrema",
      [](const ArrayLike& centre, const ArrayLike& neighbour, const ArrayLike& idx_in, const OptArray& counts) -> Pair {
        const Precision p = precision_of(centre, "centre");
        same_precision(neighbour, "neighbour", p);
        check_shape(centre, "centre", {-1, -1, -1}, "(B, n, d)");
        check_shape(neighbour, "neighbour", {centre.shape(0), centre.shape(1), centre.shape(2)}, "(B, n, d) as centre");
        const auto idx = int64_array(idx_in, "idx");
        check_shape(idx, "idx", {centre.shape(0), centre.shape(1), -1}, "(B, n, k) matching centre");
        if (idx.shape(2) < 1) fail("idx: expected k >= 1 neighbours");
        const auto c = counts_or_full(counts, centre.shape(0), centre.shape(1), "counts");
        return p == Precision::f32 ? extrema_t<float>(centre, neighbour, idx, c) : extrema_t<double>(centre, neighbour, idx, c);
      },
      py::arg("centre"), py::arg("neighbour"), py::arg("idx"), py::arg("counts") = py::none(),
      R"doc(EdgeConv aggregation without materialising the edges (RoMo Sec. 3.1; DGCNN Eq. 7).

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
    (hi, lo): (B, n, d) each, same dtype; zero for padding rows.)doc");
  m.def(
      "distance_descriptors",
      [](const ArrayLike& points, int64_t n_neighbours, const std::vector<double>& quantiles,
         const OptArray& counts) -> py::array {
        const Precision p = precision_of(points, "points");
        check_shape(points, "points", {-1, -1, 3}, "(B, n, 3)");
        if (n_neighbours < 0) fail("n_neighbours: expected >= 0, got " + std::to_string(n_neighbours));
        for (double q : quantiles)
          if (!(q >= 0.0 && q <= 1.0)) fail("quantiles: expected values in [0, 1], got " + std::to_string(q));
        const auto c = counts_or_full(counts, points.shape(0), points.shape(1), "counts");
        return p == Precision::f32 ? descriptors_t<float>(points, n_neighbours, quantiles, c)
                                   : descriptors_t<double>(points, n_neighbours, quantiles, c);
      },
      py::arg("points"), py::arg("n_neighbours"), py::arg("quantiles"), py::arg("counts") = py::none(),
      R"doc(Rotation-invariant per-point descriptors of padded frames (the alignment nets' inputs).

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
    (B, n, 1 + n_neighbours + len(quantiles)) same dtype, metres.)doc");
}

}  // namespace romo::bind
