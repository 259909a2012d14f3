#include "rigid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace romo {

template <class T>
void rigid_residuals(const T* x, const int64_t* frames, const int64_t* labels, int64_t M, const T* markers,
                     int64_t N, const int64_t* partners, const T* rest, int64_t K, const int64_t* moved_labels,
                     const T* moved_points, T* median, int64_t* seen) {
#pragma omp parallel
  {
    std::vector<T> r(static_cast<size_t>(K));
#pragma omp for schedule(static)
    for (int64_t m = 0; m < M; ++m) {
      const int64_t l = labels[m];
      const T* base = markers + frames[m] * N * 3;
      int64_t n = 0;
      for (int64_t k = 0; k < K; ++k) {
        const int64_t j = partners[l * K + k];
        if (j < 0) continue;
        const T* p = (moved_labels && moved_labels[m] == j) ? moved_points + 3 * m : base + 3 * j;
        if (std::isnan(p[0])) continue;
        const T dx = x[3 * m] - p[0], dy = x[3 * m + 1] - p[1], dz = x[3 * m + 2] - p[2];
        r[n++] = std::abs(std::sqrt(dx * dx + dy * dy + dz * dz) - rest[l * K + k]);
      }
      seen[m] = n;
      if (n == 0) {
        median[m] = std::numeric_limits<T>::quiet_NaN();
        continue;
      }
      std::sort(r.begin(), r.begin() + n);
      median[m] = (r[(n - 1) / 2] + r[n / 2]) / T(2);  // the middle pair (one entry twice when n is odd)
    }
  }
}

template void rigid_residuals<float>(const float*, const int64_t*, const int64_t*, int64_t, const float*, int64_t,
                                     const int64_t*, const float*, int64_t, const int64_t*, const float*, float*,
                                     int64_t*);
template void rigid_residuals<double>(const double*, const int64_t*, const int64_t*, int64_t, const double*, int64_t,
                                      const int64_t*, const double*, int64_t, const int64_t*, const double*, double*,
                                      int64_t*);

}  // namespace romo
