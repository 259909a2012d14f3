#include "arrays.h"
#include "sinkhorn.h"

namespace romo::bind {
namespace {

template <class T>
py::array sinkhorn_t(const py::array& scores_in, double dustbin, int iters, const std::vector<int64_t>& rows,
                     const std::vector<int64_t>& cols) {
  const auto scores = contiguous<T>(scores_in);
  const py::ssize_t B = scores.shape(0), n = scores.shape(1), N = scores.shape(2);
  const T* s = scores.data();
  for (py::ssize_t b = 0; b < B; ++b)
    for (int64_t i = 0; i < rows[b]; ++i)
      for (int64_t j = 0; j < cols[b]; ++j)
        if (!std::isfinite(s[(b * n + i) * N + j]))
          fail("scores[" + std::to_string(b) + ", " + std::to_string(i) + ", " + std::to_string(j) +
               "] is not finite: valid scores must be finite (padding may hold anything)");
  auto out = empty<T>({B, n + 1, N + 1});
  T* o = out.mutable_data();
  {
    py::gil_scoped_release release;
    sinkhorn_log<T>(s, B, n, N, rows.data(), cols.data(), static_cast<T>(dustbin), iters, o);
  }
  return out;
}

}  // namespace

void bind_sinkhorn(py::module_& m) {
  m.def(
      "sinkhorn_log",
      [](const ArrayLike& scores, double dustbin, int iters, const OptArray& row_counts,
         const OptArray& col_counts) -> py::array {
        const Precision p = precision_of(scores, "scores");
        check_shape(scores, "scores", {-1, -1, -1}, "(B, n, N)");
        if (!std::isfinite(dustbin)) fail("dustbin: expected a finite score, got " + std::to_string(dustbin));
        if (iters < 0) fail("iters: expected >= 0, got " + std::to_string(iters));
        const auto rows = counts_or_full(row_counts, scores.shape(0), scores.shape(1), "row_counts");
        const auto cols = counts_or_full(col_counts, scores.shape(0), scores.shape(2), "col_counts");
        return p == Precision::f32 ? sinkhorn_t<float>(scores, dustbin, iters, rows, cols)
                                   : sinkhorn_t<double>(scores, dustbin, iters, rows, cols);
      },
      py::arg("scores"), py::arg("dustbin"), py::arg("iters") = 100, py::arg("row_counts") = py::none(),
      py::arg("col_counts") = py::none(),
      R"doc(Log-domain Sinkhorn with a dustbin row and column (RoMo Sec. 3.1; SuperGlue Sec. 3.3).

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
    entries of a zero-mass dustbin (m = 0 or c = 0), are -inf.)doc");
}

}  // namespace romo::bind
