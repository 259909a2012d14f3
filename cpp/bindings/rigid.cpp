#include "arrays.h"
#include "rigid.h"

namespace romo::bind {
namespace {

// Integer ids (M,) or (N, K) in [lo, hi).
py::array_t<int64_t, py::array::c_style> ids_in(const py::array& a, const char* name, int64_t lo, int64_t hi) {
  auto out = int64_array(a, name);
  const int64_t* v = out.data();
  for (py::ssize_t i = 0; i < out.size(); ++i)
    if (v[i] < lo || v[i] >= hi)
      fail(std::string(name) + "[" + std::to_string(i) + "] = " + std::to_string(v[i]) + ": expected " +
           std::to_string(lo) + " <= id < " + std::to_string(hi));
  return out;
}

template <class T>
Pair residuals_t(const py::array& x_in, const py::array& frames_in, const py::array& labels_in,
                 const py::array& markers_in, const py::array& partners_in, const py::array& rest_in,
                 const OptArray& moved_labels_in, const OptArray& moved_points_in) {
  const auto x = contiguous<T>(x_in);
  const auto markers = contiguous<T>(markers_in);
  const auto rest = contiguous<T>(rest_in);
  const py::ssize_t M = x.shape(0), T_ = markers.shape(0), N = markers.shape(1), K = partners_in.shape(1);
  check_finite(x.data(), 3 * M, "points");
  const auto frames = ids_in(frames_in, "frames", 0, T_);
  const auto labels = ids_in(labels_in, "labels", 0, N);
  const auto partners = ids_in(partners_in, "partners", -1, N);
  for (py::ssize_t i = 0; i < N * K; ++i)  // slots without a partner may hold anything
    if (partners.data()[i] >= 0 && !std::isfinite(rest.data()[i]))
      fail("rest: contains NaN or inf where a partner is given (at flat index " + std::to_string(i) + ")");
  std::optional<py::array_t<int64_t, py::array::c_style>> moved_labels;
  std::optional<py::array_t<T, py::array::c_style>> moved_points;
  if (moved_labels_in.has_value()) {
    moved_labels = ids_in(*moved_labels_in, "moved_labels", -1, N);
    moved_points = contiguous<T>(*moved_points_in);
  }
  auto median = empty<T>({M});
  auto seen = empty<int64_t>({M});
  T* med = median.mutable_data();
  int64_t* sn = seen.mutable_data();
  {
    py::gil_scoped_release release;
    rigid_residuals<T>(x.data(), frames.data(), labels.data(), M, markers.data(), N, partners.data(), rest.data(), K,
                       moved_labels ? moved_labels->data() : nullptr, moved_points ? moved_points->data() : nullptr,
                       med, sn);
  }
  return {median, seen};
}

}  // namespace

void bind_rigid(py::module_& m) {
  m.def(
      "rigid_residuals",
      [](const ArrayLike& points, const ArrayLike& frames, const ArrayLike& labels, const ArrayLike& markers,
         const ArrayLike& partners, const ArrayLike& rest, const OptArray& moved_labels,
         const OptArray& moved_points) -> Pair {
        const Precision p = precision_of(points, "points");
        same_precision(markers, "markers", p);
        same_precision(rest, "rest", p);
        check_shape(points, "points", {-1, 3}, "(M, 3)");
        const py::ssize_t M = points.shape(0);
        check_shape(frames, "frames", {M}, "(M,)");
        check_shape(labels, "labels", {M}, "(M,)");
        check_shape(markers, "markers", {-1, -1, 3}, "(T, N, 3)");
        const py::ssize_t N = markers.shape(1);
        check_shape(partners, "partners", {N, -1}, "(N, K)");
        check_shape(rest, "rest", {N, partners.shape(1)}, "(N, K)");
        if (moved_labels.has_value() != moved_points.has_value())
          fail("moved_labels and moved_points: give both or neither");
        if (moved_labels.has_value()) {
          check_shape(*moved_labels, "moved_labels", {M}, "(M,)");
          check_shape(*moved_points, "moved_points", {M, 3}, "(M, 3)");
          same_precision(*moved_points, "moved_points", p);
        }
        return p == Precision::f32
                   ? residuals_t<float>(points, frames, labels, markers, partners, rest, moved_labels, moved_points)
                   : residuals_t<double>(points, frames, labels, markers, partners, rest, moved_labels, moved_points);
      },
      py::arg("points"), py::arg("frames"), py::arg("labels"), py::arg("markers"), py::arg("partners"),
      py::arg("rest"), py::arg("moved_labels") = py::none(), py::arg("moved_points") = py::none(),
      R"doc(How well points fit labels, by the take's rigid partner distances (romo.labeling.rigid).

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
    (median (M,) same dtype, NaN where no partner is seen; seen (M,) int64).)doc");
}

}  // namespace romo::bind
