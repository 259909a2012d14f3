#include "arrays.h"
#include "skinning.h"

namespace romo::bind {
namespace {

template <class T>
py::array skin_t(const py::array& G_in, const py::array& X_in, const py::array& J_in, const py::array& M_in,
                 const py::array& W_in) {
  const auto G = contiguous<T>(G_in);
  const auto X = contiguous<T>(X_in);
  const auto J = contiguous<T>(J_in);
  const auto M = contiguous<T>(M_in);
  const auto W = contiguous<T>(W_in);
  const py::ssize_t F = G.shape(0), K = G.shape(1), N = M.shape(0);
  check_finite(G.data(), F * K * 9, "global_rot");
  check_finite(X.data(), F * K * 3, "global_pos");
  check_finite(J.data(), K * 3, "rest_joints");
  check_finite(M.data(), N * 3, "rest_markers");
  for (py::ssize_t n = 0; n < N; ++n) {
    double s = 0;
    for (py::ssize_t k = 0; k < K; ++k) {
      const T w = W.data()[n * K + k];
      if (!(w >= 0) || !std::isfinite(w)) fail("weights[" + std::to_string(n) + "]: expected finite weights >= 0");
      s += w;
    }
    if (std::abs(s - 1.0) > 1e-4)
      fail("weights[" + std::to_string(n) + "] sums to " + std::to_string(s) + ": expected each marker's weights to sum to 1");
  }
  auto out = empty<T>({F, N, 3});
  T* o = out.mutable_data();
  {
    py::gil_scoped_release release;
    skin_markers<T>(G.data(), X.data(), J.data(), M.data(), W.data(), F, K, N, o);
  }
  return out;
}

}  // namespace

void bind_skinning(py::module_& m) {
  m.def(
      "skin_markers",
      [](const ArrayLike& global_rot, const ArrayLike& global_pos, const ArrayLike& rest_joints,
         const ArrayLike& rest_markers, const ArrayLike& weights) -> py::array {
        const Precision p = precision_of(global_rot, "global_rot");
        same_precision(global_pos, "global_pos", p);
        same_precision(rest_joints, "rest_joints", p);
        same_precision(rest_markers, "rest_markers", p);
        same_precision(weights, "weights", p);
        check_shape(global_rot, "global_rot", {-1, -1, 3, 3}, "(F, K, 3, 3)");
        const py::ssize_t F = global_rot.shape(0), K = global_rot.shape(1);
        check_shape(global_pos, "global_pos", {F, K, 3}, "(F, K, 3)");
        check_shape(rest_joints, "rest_joints", {K, 3}, "(K, 3)");
        check_shape(rest_markers, "rest_markers", {-1, 3}, "(N, 3)");
        check_shape(weights, "weights", {rest_markers.shape(0), K}, "(N, K)");
        return p == Precision::f32 ? skin_t<float>(global_rot, global_pos, rest_joints, rest_markers, weights)
                                   : skin_t<double>(global_rot, global_pos, rest_joints, rest_markers, weights);
      },
      py::arg("global_rot"), py::arg("global_pos"), py::arg("rest_joints"), py::arg("rest_markers"), py::arg("weights"),
      R"doc(Linear blend skinning of markers.

m_fn = sum_k w_nk (G_fk (m_n - J_k) + p_fk), where m_n - J_k is the marker's
rest offset from joint k (both global rest positions); zero weights are skipped.

Args:
    global_rot: (F, K, 3, 3) global joint rotations (from forward_kinematics).
    global_pos: (F, K, 3) global joint positions, metres.
    rest_joints: (K, 3) global rest joint positions, metres.
    rest_markers: (N, 3) global rest marker positions, metres.
    weights: (N, K) non-negative, each row summing to 1 (within 1e-4).

Returns:
    (F, N, 3) marker positions, same dtype.)doc");
}

}  // namespace romo::bind
