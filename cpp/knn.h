// k-nearest neighbours per frame and EdgeConv local aggregation features
// (RoMo Sec. 3.1; DGCNN, Wang et al. 2019, Eq. 7 with h(x_i, x_j - x_i)).
#pragma once
#include <cstdint>

namespace romo {

// Neighbour rule, shared by both searches. In a frame with m valid points the
// neighbours of point i are the k nearest valid points of that frame, the
// point itself included (distance 0, rank 0), sorted by (distance, index).
// When k > m the last m..k-1 slots repeat the farthest neighbour, so sorted
// order and max-aggregation over the k slots are both unchanged. Padding rows
// (i >= m) get index -1 and distance +inf.
//
// points (B, n, 3), features (B, n, d); idx (B, n, k) local indices into the
// frame; dist2 (B, n, k) squared Euclidean distances.
template <class T>
void knn_positions(const T* points, int64_t B, int64_t n, const int64_t* counts, int64_t k,
                   int64_t* idx, T* dist2);

template <class T>
void knn_features(const T* features, int64_t B, int64_t n, int64_t d, const int64_t* counts,
                  int64_t k, int64_t* idx, T* dist2);

// out (B, n, k, 2d): [x_i, x_j - x_i] for j = idx[b, i, s]; zero for padding rows.
template <class T>
void edge_features(const T* features, int64_t B, int64_t n, int64_t d, const int64_t* counts,
                   const int64_t* idx, int64_t k, T* out);

// EdgeConv's aggregation without the (B, n, k, d) tensor: for each valid point i,
// hi[b, i] = max_s (centre[b, i] + neighbour[b, idx[b, i, s]]) and lo[b, i] the min
// (elementwise over d). Since GELU decreases up to its minimum and increases after,
// max_s GELU(a_s) = max(GELU(max_s a_s), GELU(min_s a_s)). Padding rows are 0.
template <class T>
void edge_extrema(const T* centre, const T* neighbour, int64_t B, int64_t n, int64_t d, const int64_t* counts,
                  const int64_t* idx, int64_t k, T* hi, T* lo);

// Rotation-invariant descriptors of each valid point (the alignment nets' inputs,
// romo.nets.align.invariant_descriptors): out (B, n, 1 + n_neighbours + n_quantiles)
// holds |x_i|, the n_neighbours smallest distances to the other valid points of the
// frame, ascending (0 past the m - 1 there are), and the quantiles of all m - 1 of
// them by linear interpolation between order statistics (numpy's and torch's
// "linear": position q (m - 2)); all 0 for a frame's only point and padding rows.
template <class T>
void distance_descriptors(const T* points, int64_t B, int64_t n, const int64_t* counts, int64_t n_neighbours,
                          const T* quantiles, int64_t n_quantiles, T* out);

}  // namespace romo
