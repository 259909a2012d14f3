// Log-domain Sinkhorn with a dustbin row and column (RoMo Sec. 3.1, after
// SuperGlue, Sarlin et al. 2020, Sec. 3.3).
#pragma once
#include <cstdint>

namespace romo {

// scores:     (B, n, N) row-major; item b uses rows [0, row_counts[b]) and
//             columns [0, col_counts[b]) (the rest is padding, never read).
// dustbin:    the score of every dustbin entry (the learnable `alpha`).
// out:        (B, n + 1, N + 1) log assignment. Row n is the dustbin row,
//             column N the dustbin column. With m valid rows and c valid
//             columns the target marginals are 1 for each real row and column,
//             c for the dustbin row and m for the dustbin column; padding and
//             zero-mass entries are -inf.
template <class T>
void sinkhorn_log(const T* scores, int64_t B, int64_t n, int64_t N,
                  const int64_t* row_counts, const int64_t* col_counts,
                  T dustbin, int iters, T* out);

}  // namespace romo
