#include "skinning.h"

#include <Eigen/Core>
#include <vector>

namespace romo {

template <class T>
void skin_markers(const T* global_rot, const T* global_pos, const T* rest_joints,
                  const T* rest_markers, const T* weights, int64_t F, int64_t K, int64_t N, T* out) {
  using Mat3 = Eigen::Matrix<T, 3, 3, Eigen::RowMajor>;
  using Vec3 = Eigen::Matrix<T, 3, 1>;
  // Sparse influences: (marker, joint, weight, marker offset in the joint's rest frame).
  struct Influence { int64_t joint; T w; Vec3 local; };
  std::vector<int64_t> start(N + 1, 0);
  std::vector<Influence> inf;
  for (int64_t n = 0; n < N; ++n) {
    for (int64_t k = 0; k < K; ++k) {
      const T w = weights[n * K + k];
      if (w == 0) continue;
      inf.push_back({k, w, Eigen::Map<const Vec3>(rest_markers + 3 * n) - Eigen::Map<const Vec3>(rest_joints + 3 * k)});
    }
    start[n + 1] = static_cast<int64_t>(inf.size());
  }
#pragma omp parallel for schedule(static)
  for (int64_t f = 0; f < F; ++f) {
    const T* G = global_rot + f * K * 9;
    const T* X = global_pos + f * K * 3;
    for (int64_t n = 0; n < N; ++n) {
      Vec3 m = Vec3::Zero();
      for (int64_t i = start[n]; i < start[n + 1]; ++i) {
        const Influence& a = inf[i];
        m += a.w * (Eigen::Map<const Mat3>(G + 9 * a.joint) * a.local + Eigen::Map<const Vec3>(X + 3 * a.joint));
      }
      Eigen::Map<Vec3>(out + (f * N + n) * 3) = m;
    }
  }
}

template void skin_markers<float>(const float*, const float*, const float*, const float*, const float*,
                                  int64_t, int64_t, int64_t, float*);
template void skin_markers<double>(const double*, const double*, const double*, const double*,
                                   const double*, int64_t, int64_t, int64_t, double*);

}  // namespace romo
