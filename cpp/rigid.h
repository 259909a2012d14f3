// The rigid check's residuals (romo/labeling/rigid.py): how well points fit labels
// given the take's rigid partner distances of those labels.
#pragma once
#include <cstdint>

namespace romo {

// x (M, 3) points tried as labels (M,) in frames (M,); markers (T, N, 3), NaN where a
// label is not seen; partners (N, K) label ids (-1: no partner) at rest distances
// rest (N, K). moved_labels (M,) (-1: none) and moved_points (M, 3) may be null: for
// point m, label moved_labels[m] is taken to sit at moved_points[m] in its frame.
// Out: median (M,) of | |x - p_j| - rest_j | over the partners j seen (NaN if none),
// seen (M,) their number.
template <class T>
void rigid_residuals(const T* x, const int64_t* frames, const int64_t* labels, int64_t M, const T* markers,
                     int64_t N, const int64_t* partners, const T* rest, int64_t K, const int64_t* moved_labels,
                     const T* moved_points, T* median, int64_t* seen);

}  // namespace romo
