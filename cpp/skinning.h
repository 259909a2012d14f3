// Linear blend skinning of markers: each marker rides on up to a few joints.
#pragma once
#include <cstdint>

namespace romo {

// global_rot (F, K, 3, 3), global_pos (F, K, 3), rest_joints (K, 3),
// rest_markers (N, 3), weights (N, K) (rows sum to 1) -> out (F, N, 3):
// m_fn = sum_k w_nk (G_fk (m_n - J_k) + p_fk). Zero weights are skipped.
template <class T>
void skin_markers(const T* global_rot, const T* global_pos, const T* rest_joints,
                  const T* rest_markers, const T* weights, int64_t F, int64_t K, int64_t N, T* out);

}  // namespace romo
