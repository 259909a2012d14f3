#include "knn.h"

#include <Eigen/Core>
#include <algorithm>
#include <limits>
#include "nanoflann_compat.h"
#include <vector>

namespace romo {
namespace {

// nanoflann view of one frame's (m, 3) points.
template <class T>
struct FrameCloud {
  const T* pts;
  size_t m;
  size_t kdtree_get_point_count() const { return m; }
  T kdtree_get_pt(size_t i, size_t dim) const { return pts[3 * i + dim]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const { return false; }
};

template <class T>
using FrameTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<T, FrameCloud<T>>,
                                                      FrameCloud<T>, 3, uint32_t>;

// Writes one row of the neighbour rule from candidates already holding the
// min(k, m) nearest as (dist2, index), in any order.
template <class T>
void write_row(std::vector<std::pair<T, int64_t>>& cand, int64_t k, int64_t* idx, T* dist2) {
  std::sort(cand.begin(), cand.end());
  const int64_t found = static_cast<int64_t>(cand.size());
  for (int64_t s = 0; s < k; ++s) {
    const auto& c = cand[std::min(s, found - 1)];
    idx[s] = c.second;
    dist2[s] = c.first;
  }
}

// Scratch space of nearest_row and sort_by_value_index, sized once per frame: the
// values and indices to sort, then the same sorted.
template <class T>
struct RankScratch {
  std::vector<T> value, ranked_value;
  std::vector<int64_t> index, ranked_index;
  std::vector<std::pair<T, int64_t>> pairs;  // for rows over kRankSortMax
  explicit RankScratch(int64_t m) : value(m), ranked_value(m), index(m), ranked_index(m) {}
};

// Rows up to this long are sorted by rank counting, longer ones by std::sort: the
// counting's O(c^2) work overtakes std::sort's between 256 and 512 elements (one core
// of the development machine).
constexpr int64_t kRankSortMax = 256;

// Sorts scratch.value[0..c) and scratch.index[0..c) together, ascending by (value,
// position), into scratch.ranked_value and scratch.ranked_index. Up to kRankSortMax
// elements, each one's rank is counted: #{b < a : v[b] <= v[a]} + #{b > a : v[b] < v[a]},
// a permutation of 0..c-1. The counting has no branches and vectorises: for c = 79 it
// sorts 3.8x faster than std::sort (one core of the development machine).
template <class T>
void sort_by_value_index(RankScratch<T>& scratch, int64_t c) {
  const T* v = scratch.value.data();
  if (c > kRankSortMax) {
    scratch.pairs.resize(c);
    for (int64_t a = 0; a < c; ++a) scratch.pairs[a] = {v[a], a};
    std::sort(scratch.pairs.begin(), scratch.pairs.end());
    for (int64_t r = 0; r < c; ++r) {
      scratch.ranked_value[r] = scratch.pairs[r].first;
      scratch.ranked_index[r] = scratch.index[scratch.pairs[r].second];
    }
    return;
  }
  for (int64_t a = 0; a < c; ++a) {
    const T x = v[a];
    int32_t rank = 0;  // 32-bit counters: twice the lanes of 64-bit ones
    for (int64_t b = 0; b < a; ++b) rank += (v[b] <= x) ? 1 : 0;
    for (int64_t b = a + 1; b < c; ++b) rank += (v[b] < x) ? 1 : 0;
    scratch.ranked_value[rank] = x;
    scratch.ranked_index[rank] = scratch.index[a];
  }
}

// One row of the neighbour rule (knn.h) from the m >= 1 squared distances row[0..m):
// the kk = min(k, m) smallest by (value, index), ascending, into idx[0..k) and
// dist2[0..k), the last repeated past kk. The largest of the minima of kk disjoint
// chunks of the row bounds the kk-th smallest from above (those minima are kk distinct
// elements), so only the elements <= that bound (about half the row for k = 16 of 80)
// can rank below kk, and among themselves they rank as in the whole row (every element
// left out is larger). 3.2x faster than inserting each newcomer into a sorted buffer of
// kk (k = 16 of 80, one core of the development machine), whose branches mispredicted.
template <class T>
void nearest_row(const T* row, int64_t m, int64_t k, RankScratch<T>& scratch, int64_t* idx, T* dist2) {
  const int64_t kk = std::min(k, m);
  const int64_t chunk = m / kk;
  T bound = -std::numeric_limits<T>::infinity();
  for (int64_t c = 0; c < kk; ++c) {
    const int64_t end = (c == kk - 1) ? m : (c + 1) * chunk;
    T low = row[c * chunk];
    for (int64_t j = c * chunk + 1; j < end; ++j) low = std::min(low, row[j]);
    bound = std::max(bound, low);
  }
  int64_t kept = 0;  // branch-free compaction, in index order
  for (int64_t j = 0; j < m; ++j) {
    scratch.value[kept] = row[j];
    scratch.index[kept] = j;
    kept += (row[j] <= bound) ? 1 : 0;
  }
  sort_by_value_index(scratch, kept);
  for (int64_t s = 0; s < k; ++s) {
    idx[s] = scratch.ranked_index[std::min(s, kk - 1)];
    dist2[s] = scratch.ranked_value[std::min(s, kk - 1)];
  }
}

// Frames up to this many points are searched by brute force, larger ones with a k-d
// tree per frame. Measured at k = 16 on one thread (random points): brute force 1.2x
// faster at 128 points, 1.1x at 160, 1.3x slower at 256.
constexpr int64_t kBruteForceMax = 160;

template <class T>
void fill_padding(int64_t rows, int64_t k, int64_t* idx, T* dist2) {
  std::fill(idx, idx + rows * k, int64_t(-1));
  std::fill(dist2, dist2 + rows * k, std::numeric_limits<T>::infinity());
}

}  // namespace

template <class T>
void knn_positions(const T* points, int64_t B, int64_t n, const int64_t* counts, int64_t k,
                   int64_t* idx, T* dist2) {
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t m = counts[b];
    int64_t* idx_b = idx + b * n * k;
    T* d_b = dist2 + b * n * k;
    fill_padding(n - m, k, idx_b + m * k, d_b + m * k);
    if (m == 0) continue;
    if (m <= kBruteForceMax) {
      const T* P = points + b * n * 3;
      std::vector<T> row(m);
      RankScratch<T> scratch(m);
      for (int64_t i = 0; i < m; ++i) {
        const T* x = P + 3 * i;
        for (int64_t j = 0; j < m; ++j) {  // the k-d tree's metric: dx^2 + dy^2 + dz^2 in that order
          const T dx = x[0] - P[3 * j], dy = x[1] - P[3 * j + 1], dz = x[2] - P[3 * j + 2];
          row[j] = dx * dx + dy * dy + dz * dz;
        }
        nearest_row(row.data(), m, k, scratch, idx_b + i * k, d_b + i * k);
      }
      continue;
    }
    FrameCloud<T> cloud{points + b * n * 3, static_cast<size_t>(m)};
    FrameTree<T> tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    tree.buildIndex();
    const size_t kk = static_cast<size_t>(std::min(k, m));
    std::vector<uint32_t> found_idx(kk);
    std::vector<T> found_d(kk);
    std::vector<std::pair<T, int64_t>> cand;
    for (int64_t i = 0; i < m; ++i) {
      nanoflann::KNNResultSet<T, uint32_t> rs(kk);
      rs.init(found_idx.data(), found_d.data());
      tree.findNeighbors(rs, cloud.pts + 3 * i, SearchParams());
      cand.clear();
      for (size_t s = 0; s < rs.size(); ++s) cand.emplace_back(found_d[s], int64_t(found_idx[s]));
      write_row(cand, k, idx_b + i * k, d_b + i * k);
    }
  }
}

template <class T>
void knn_features(const T* features, int64_t B, int64_t n, int64_t d, const int64_t* counts,
                  int64_t k, int64_t* idx, T* dist2) {
  using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t m = counts[b];
    int64_t* idx_b = idx + b * n * k;
    T* d_b = dist2 + b * n * k;
    fill_padding(n - m, k, idx_b + m * k, d_b + m * k);
    if (m == 0) continue;
    Eigen::Map<const Mat> X(features + b * n * d, m, d);
    // Direct differences (not |x|^2 + |y|^2 - 2xy): exact zeros for
    // duplicates and no cancellation, at the same cost for n ~ 100.
    Mat D(m, m);
    for (int64_t i = 0; i < m; ++i) {
      D(i, i) = 0;
      for (int64_t j = i + 1; j < m; ++j) D(i, j) = D(j, i) = (X.row(i) - X.row(j)).squaredNorm();
    }
    RankScratch<T> scratch(m);
    for (int64_t i = 0; i < m; ++i) nearest_row(D.data() + i * m, m, k, scratch, idx_b + i * k, d_b + i * k);
  }
}

template <class T>
void edge_features(const T* features, int64_t B, int64_t n, int64_t d, const int64_t* counts,
                   const int64_t* idx, int64_t k, T* out) {
  using RowV = Eigen::Matrix<T, 1, Eigen::Dynamic>;
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t m = counts[b];
    const T* X = features + b * n * d;
    T* o_b = out + b * n * k * 2 * d;
    std::fill(o_b + m * k * 2 * d, o_b + n * k * 2 * d, T(0));
    for (int64_t i = 0; i < m; ++i) {
      Eigen::Map<const RowV> xi(X + i * d, d);
      for (int64_t s = 0; s < k; ++s) {
        const int64_t j = idx[(b * n + i) * k + s];
        T* o = o_b + (i * k + s) * 2 * d;
        Eigen::Map<RowV>(o, d) = xi;
        Eigen::Map<RowV>(o + d, d) = Eigen::Map<const RowV>(X + j * d, d) - xi;
      }
    }
  }
}

template <class T>
void edge_extrema(const T* centre, const T* neighbour, int64_t B, int64_t n, int64_t d, const int64_t* counts,
                  const int64_t* idx, int64_t k, T* hi, T* lo) {
  using RowV = Eigen::Array<T, 1, Eigen::Dynamic>;
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t m = counts[b];
    const T* C = centre + b * n * d;
    const T* NB = neighbour + b * n * d;
    std::fill(hi + (b * n + m) * d, hi + (b + 1) * n * d, T(0));
    std::fill(lo + (b * n + m) * d, lo + (b + 1) * n * d, T(0));
    for (int64_t i = 0; i < m; ++i) {
      Eigen::Map<RowV> h(hi + (b * n + i) * d, d), l(lo + (b * n + i) * d, d);
      const int64_t* nbr = idx + (b * n + i) * k;
      h = Eigen::Map<const RowV>(NB + nbr[0] * d, d);
      l = h;
      for (int64_t s = 1; s < k; ++s) {
        const Eigen::Map<const RowV> row(NB + nbr[s] * d, d);
        h = h.max(row);
        l = l.min(row);
      }
      const Eigen::Map<const RowV> c(C + i * d, d);
      h += c;
      l += c;
    }
  }
}

template <class T>
void distance_descriptors(const T* points, int64_t B, int64_t n, const int64_t* counts, int64_t n_neighbours,
                          const T* quantiles, int64_t n_quantiles, T* out) {
  const int64_t width = 1 + n_neighbours + n_quantiles;
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t m = counts[b];
    const T* P = points + b * n * 3;
    T* o_b = out + b * n * width;
    std::fill(o_b, o_b + n * width, T(0));
    // Direct differences, as torch.cdist's "donot_use_mm_for_euclid_dist".
    std::vector<T> D(static_cast<size_t>(m * m), T(0));
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = i + 1; j < m; ++j) {
        const T dx = P[3 * i] - P[3 * j], dy = P[3 * i + 1] - P[3 * j + 1], dz = P[3 * i + 2] - P[3 * j + 2];
        D[i * m + j] = D[j * m + i] = std::sqrt(dx * dx + dy * dy + dz * dz);
      }
    const int64_t c = m - 1;  // distances per point
    RankScratch<T> scratch(std::max<int64_t>(c, 0));
    const std::vector<T>& others = scratch.ranked_value;  // ascending
    for (int64_t i = 0; i < m; ++i) {
      T* o = o_b + i * width;
      const T* x = P + 3 * i;
      o[0] = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
      if (c == 0) continue;
      for (int64_t j = 0, s = 0; j < m; ++j)
        if (j != i) scratch.value[s++] = D[i * m + j];
      sort_by_value_index(scratch, c);  // only the values are read
      for (int64_t s = 0; s < std::min(n_neighbours, c); ++s) o[1 + s] = others[s];
      const int64_t top = c - 1;
      for (int64_t q = 0; q < n_quantiles; ++q) {
        const T pos = quantiles[q] * T(top);
        const int64_t lo = std::min(static_cast<int64_t>(std::floor(pos)), top);
        const int64_t hi = std::min(lo + 1, top);
        o[1 + n_neighbours + q] = others[lo] + (pos - T(lo)) * (others[hi] - others[lo]);
      }
    }
  }
}

#define ROMO_KNN_INSTANTIATE(T)                                                                   \
  template void knn_positions<T>(const T*, int64_t, int64_t, const int64_t*, int64_t, int64_t*, T*); \
  template void knn_features<T>(const T*, int64_t, int64_t, int64_t, const int64_t*, int64_t,       \
                                int64_t*, T*);                                                     \
  template void edge_features<T>(const T*, int64_t, int64_t, int64_t, const int64_t*,              \
                                 const int64_t*, int64_t, T*);                                    \
  template void edge_extrema<T>(const T*, const T*, int64_t, int64_t, int64_t, const int64_t*, const int64_t*,  \
                                int64_t, T*, T*);                                                     \
  template void distance_descriptors<T>(const T*, int64_t, int64_t, const int64_t*, int64_t, const T*, int64_t, T*);
ROMO_KNN_INSTANTIATE(float)
ROMO_KNN_INSTANTIATE(double)

}  // namespace romo
