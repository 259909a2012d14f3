#include "tracklets.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include "nanoflann_compat.h"
#include <numeric>
#include <array>
#include <unordered_map>

namespace romo {
namespace {

// The valid points of one frame, compacted for nanoflann.
struct FramePoints {
  std::vector<float> xyz;     // (m, 3)
  std::vector<int32_t> global;  // (m,) index into the take's points
  size_t kdtree_get_point_count() const { return global.size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return xyz[3 * i + dim]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const { return false; }
};
using FrameTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, FramePoints>,
                                                      FramePoints, 3, uint32_t>;

// Result set for nanoflann's findNeighbors that keeps every point within a
// squared radius (works with the 1.4 and 1.5+ interfaces alike).
struct RadiusCollector {
  float radius2;
  std::vector<std::pair<uint32_t, float>>* hits;
  size_t size() const { return hits->size(); }
  bool empty() const { return hits->empty(); }
  bool full() const { return true; }
  bool addPoint(float dist2, uint32_t index) {
    if (dist2 <= radius2) hits->emplace_back(index, dist2);
    return true;
  }
  float worstDist() const { return radius2; }
  void sort() {}
};

bool is_valid(const float* p) { return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]); }

// An edge for the greedy pass: its weight's bits and its two points.
struct SortedEdge {
  uint32_t key;  // non-negative IEEE floats order as their bit patterns
  int32_t later, earlier;
};

// Stable LSD radix sort by key (11-bit digits; digits equal across all keys
// are skipped). Sorting the records themselves, rather than an index,
// keeps the greedy pass reading memory in order.
void radix_sort(std::vector<SortedEdge>& edges) {
  std::vector<SortedEdge> tmp(edges.size());
  for (int shift = 0; shift < 32; shift += 11) {
    std::vector<size_t> count(2049, 0);
    for (const auto& e : edges) ++count[((e.key >> shift) & 0x7FF) + 1];
    if (std::count(count.begin(), count.end(), edges.size()) == 1) continue;  // one bucket: nothing to do
    for (size_t b = 1; b <= 2048; ++b) count[b] += count[b - 1];
    for (const auto& e : edges) tmp[count[(e.key >> shift) & 0x7FF]++] = e;
    edges.swap(tmp);
  }
}

// A tracklet with two or more points: the point it holds in each frame of
// [lo, lo + slot.size()), -1 where none. Tracklets span at most W times their
// size, so these arrays stay small.
struct Span {
  int64_t lo = 0;
  std::vector<int32_t> slot;
  int64_t hi() const { return lo + static_cast<int64_t>(slot.size()) - 1; }
  int32_t at(int64_t f) const { return (f < lo || f > hi()) ? -1 : slot[f - lo]; }
  void cover(int64_t a, int64_t b) {  // grow geometrically so appends are amortised O(1)
    if (slot.empty()) { lo = a; slot.assign(b - a + 1, -1); return; }
    if (a >= lo && b <= hi()) return;
    const int64_t len = static_cast<int64_t>(slot.size());
    int64_t new_lo = std::min(lo, a), new_hi = std::max(hi(), b);
    if (new_lo < lo) new_lo = std::min(new_lo, lo - len);
    if (new_hi > hi()) new_hi = std::max(new_hi, hi() + len);
    std::vector<int32_t> s(new_hi - new_lo + 1, -1);
    std::copy(slot.begin(), slot.end(), s.begin() + (lo - new_lo));
    slot.swap(s);
    lo = new_lo;
  }
};

}  // namespace

TrackletGraph tracklet_graph(const float* points, const int64_t* offsets, int64_t T,
                             const float* features, int64_t d, const TrackletParams& prm, int64_t first_row,
                             const float* point_th_pos) {
  const int64_t P = offsets[T];
  std::vector<FramePoints> frames(T);
  std::vector<std::unique_ptr<FrameTree>> trees(T);
#pragma omp parallel for schedule(dynamic, 64)
  for (int64_t t = 0; t < T; ++t) {
    FramePoints& fp = frames[t];
    for (int64_t p = offsets[t]; p < offsets[t + 1]; ++p) {
      if (!is_valid(points + 3 * p)) continue;
      fp.xyz.insert(fp.xyz.end(), points + 3 * p, points + 3 * p + 3);
      fp.global.push_back(static_cast<int32_t>(p));
    }
    if (!fp.global.empty()) {
      trees[t] = std::make_unique<FrameTree>(3, fp, nanoflann::KDTreeSingleIndexAdaptorParams(10));
      trees[t]->buildIndex();
    }
  }
  // Unit features, so that cos is one dot product (zero features: cos = 0).
  std::vector<float> unit;
  if (features) {
    unit.assign(features, features + P * d);
#pragma omp parallel for schedule(static)
    for (int64_t p = 0; p < P; ++p) {
      float* f = unit.data() + p * d;
      double s = 0;
      for (int64_t c = 0; c < d; ++c) s += double(f[c]) * f[c];
      const float inv = s > 0 ? float(1.0 / std::sqrt(s)) : 0.f;
      for (int64_t c = 0; c < d; ++c) f[c] *= inv;
    }
  }
  std::vector<std::vector<int32_t>> nbr_f(T);
  std::vector<std::vector<float>> w_f(T);
  std::vector<std::vector<int64_t>> cnt_f(T);
#pragma omp parallel for schedule(dynamic, 64)
  for (int64_t t = 0; t < T; ++t) {
    std::vector<std::pair<uint32_t, float>> hits;
    std::vector<std::pair<int32_t, float>> row;
    auto& cnt = cnt_f[t];
    cnt.assign(offsets[t + 1] - offsets[t], 0);
    for (int64_t p = std::max(offsets[t], first_row); p < offsets[t + 1]; ++p) {
      if (!is_valid(points + 3 * p)) continue;
      row.clear();
      const float th_p = point_th_pos ? point_th_pos[p] : prm.th_pos;
      for (int64_t s = std::max<int64_t>(0, t - prm.window); s < t; ++s) {
        if (!trees[s]) continue;
        hits.clear();
        // A marker moves further over more frames: the thresholds grow with the gap.
        const float scale = 1.f + prm.gap_growth * float(t - s - 1);
        const float th_ps = th_p * scale;
        RadiusCollector rc{th_ps * th_ps, &hits};
        trees[s]->findNeighbors(rc, points + 3 * p, SearchParams());
        for (const auto& h : hits) {
          const int32_t q = frames[s].global[h.first];
          if (point_th_pos) {  // within the smaller of the two
            const float th_qs = point_th_pos[q] * scale;
            if (h.second > th_qs * th_qs) continue;
          }
          float w_fet = 0.f;
          if (features) {
            const float* a = unit.data() + p * d;
            const float* b = unit.data() + int64_t(q) * d;
            float dot = 0.f;
            for (int64_t c = 0; c < d; ++c) dot += a[c] * b[c];
            w_fet = std::max(0.f, 1.f - dot);
            if (w_fet > prm.th_fet) continue;
          }
          row.emplace_back(q, std::sqrt(h.second) + prm.lambda * w_fet);
        }
      }
      std::sort(row.begin(), row.end());
      cnt[p - offsets[t]] = static_cast<int64_t>(row.size());
      for (const auto& e : row) {
        nbr_f[t].push_back(e.first);
        w_f[t].push_back(e.second);
      }
    }
  }
  TrackletGraph g;
  g.row_ptr.assign(P + 1, 0);
  for (int64_t t = 0; t < T; ++t)
    for (size_t i = 0; i < cnt_f[t].size(); ++i) g.row_ptr[offsets[t] + i + 1] = cnt_f[t][i];
  for (int64_t p = 0; p < P; ++p) g.row_ptr[p + 1] += g.row_ptr[p];
  g.nbr.resize(g.row_ptr[P]);
  g.weight.resize(g.row_ptr[P]);
#pragma omp parallel for schedule(dynamic, 64)
  for (int64_t t = 0; t < T; ++t) {
    std::copy(nbr_f[t].begin(), nbr_f[t].end(), g.nbr.begin() + g.row_ptr[offsets[t]]);
    std::copy(w_f[t].begin(), w_f[t].end(), g.weight.begin() + g.row_ptr[offsets[t]]);
  }
  return g;
}

std::vector<int64_t> cluster_tracklets(const TrackletGraph& g, const float* points,
                                       const int64_t* offsets, int64_t T, int64_t window,
                                       const int64_t* fixed_ids, int64_t n_fixed, int64_t first_new_id) {
  const int64_t P = offsets[T];
  std::vector<int32_t> frame_of(P);
  for (int64_t t = 0; t < T; ++t)
    for (int64_t p = offsets[t]; p < offsets[t + 1]; ++p) frame_of[p] = static_cast<int32_t>(t);

  // Edge list in ascending weight; the stable sort keeps (later, earlier) order for ties.
  std::vector<SortedEdge> edges(g.nbr.size());
  for (int64_t p = 0; p < P; ++p)
    for (int64_t e = g.row_ptr[p]; e < g.row_ptr[p + 1]; ++e) {
      std::memcpy(&edges[e].key, &g.weight[e], 4);
      edges[e].later = static_cast<int32_t>(p);
      edges[e].earlier = g.nbr[e];
    }
  radix_sort(edges);

  // Symmetric adjacency (earlier then later neighbours, so each row is
  // ascending): the checks below look up many partners of one point x, and
  // x's own row then stays in cache.
  std::vector<int64_t> sym_ptr(P + 1, 0);
  for (int64_t p = 0; p < P; ++p) {
    sym_ptr[p + 1] += g.row_ptr[p + 1] - g.row_ptr[p];
    for (int64_t e = g.row_ptr[p]; e < g.row_ptr[p + 1]; ++e) ++sym_ptr[g.nbr[e] + 1];
  }
  for (int64_t p = 0; p < P; ++p) sym_ptr[p + 1] += sym_ptr[p];
  std::vector<int32_t> sym(sym_ptr[P]);
  {
    std::vector<int64_t> fill(sym_ptr.begin(), sym_ptr.end() - 1);
    for (int64_t p = 0; p < P; ++p)
      for (int64_t e = g.row_ptr[p]; e < g.row_ptr[p + 1]; ++e) sym[fill[p]++] = g.nbr[e];
    for (int64_t p = 0; p < P; ++p)
      for (int64_t e = g.row_ptr[p]; e < g.row_ptr[p + 1]; ++e) sym[fill[g.nbr[e]]++] = static_cast<int32_t>(p);
  }

  // Each tracklet is named by one of its points; members form a linked list.
  std::vector<int32_t> owner(P), next(P, -1), tail(P), size(P, 1), span_of(P, -1);
  std::iota(owner.begin(), owner.end(), 0);
  std::iota(tail.begin(), tail.end(), 0);
  std::vector<Span> spans;
  std::vector<int32_t> free_spans;
  auto point_at = [&](int32_t c, int64_t f) -> int32_t {
    if (span_of[c] < 0) return frame_of[c] == f ? c : -1;  // singleton: c is its point
    return spans[span_of[c]].at(f);
  };
  auto frame_range = [&](int32_t c) -> std::pair<int64_t, int64_t> {
    if (span_of[c] < 0) return {frame_of[c], frame_of[c]};
    const Span& s = spans[span_of[c]];
    return {s.lo, s.hi()};
  };
  auto can_merge = [&](int32_t small, int32_t large) {
    const auto [llo, lhi] = frame_range(large);
    for (int32_t x = small; x >= 0; x = next[x]) {
      const int64_t f = frame_of[x];
      if (f + window < llo || f - window > lhi) continue;  // no point of `large` within the window
      if (point_at(large, f) >= 0) return false;
      // The partners y come in ascending frame, hence ascending index: walk
      // x's (ascending) adjacency row alongside instead of searching it.
      const int32_t* row = sym.data() + sym_ptr[x];
      const int32_t* row_end = sym.data() + sym_ptr[x + 1];
      for (int64_t h = std::max(f - window, llo); h <= std::min(f + window, lhi); ++h) {
        const int32_t y = point_at(large, h);
        if (y < 0) continue;
        while (row < row_end && *row < y) ++row;
        if (row == row_end || *row != y) return false;
      }
    }
    return true;
  };

  // Tracklets only grow, so two that cannot merge never can. Each keeps the
  // names of the last two it failed with (a name dies when its tracklet is
  // absorbed and is never reused), so the many edges between two
  // neighbouring markers' tracklets do not each re-run the check.
  std::vector<std::array<int32_t, 2>> failed_with(P, {-1, -1});
  auto known_failure = [&](int32_t a, int32_t b) {
    return failed_with[a][0] == b || failed_with[a][1] == b || failed_with[b][0] == a || failed_with[b][1] == a;
  };
  auto remember_failure = [&](int32_t a, int32_t b) {
    for (const auto [x, y] : {std::pair{a, b}, std::pair{b, a}}) {
      failed_with[x][1] = failed_with[x][0];
      failed_with[x][0] = y;
    }
  };
  // Tracklet a absorbs b (no checks).
  auto absorb = [&](int32_t a, int32_t b) {
    if (span_of[a] < 0) {
      if (free_spans.empty()) { spans.emplace_back(); free_spans.push_back(int32_t(spans.size() - 1)); }
      span_of[a] = free_spans.back();
      free_spans.pop_back();
      Span& s = spans[span_of[a]];
      s.slot.clear();
      s.cover(frame_of[a], frame_of[a]);
      s.slot[0] = a;
    }
    const auto [blo, bhi] = frame_range(b);
    Span& s = spans[span_of[a]];
    s.cover(blo, bhi);
    for (int32_t x = b; x >= 0; x = next[x]) {
      owner[x] = a;
      s.slot[frame_of[x] - s.lo] = x;
    }
    next[tail[a]] = b;
    tail[a] = tail[b];
    size[a] += size[b];
    if (span_of[b] >= 0) {
      std::vector<int32_t>().swap(spans[span_of[b]].slot);
      free_spans.push_back(span_of[b]);
      span_of[b] = -1;
    }
  };
  // Tracklets carried over from earlier frames start whole, and two of them never
  // merge: they were apart when their frames were clustered.
  std::vector<char> fixed(P, 0);
  {
    std::unordered_map<int64_t, int32_t> first_of;  // fixed id -> its first point
    for (int64_t p = 0; p < n_fixed; ++p) {
      const int64_t id = fixed_ids[p];
      if (id < 0 || !is_valid(points + 3 * p)) continue;
      const auto [it, fresh] = first_of.emplace(id, static_cast<int32_t>(p));
      if (!fresh) absorb(owner[it->second], static_cast<int32_t>(p));
      fixed[owner[p]] = 1;
    }
  }
  for (const SortedEdge& e : edges) {
    int32_t a = owner[e.later], b = owner[e.earlier];
    if (a == b || (fixed[a] && fixed[b]) || known_failure(a, b)) continue;
    if (size[a] < size[b]) std::swap(a, b);  // b is the smaller: walk it
    if (!can_merge(b, a)) {
      remember_failure(a, b);
      continue;
    }
    fixed[a] = fixed[a] || fixed[b];
    absorb(a, b);
  }

  // Carried tracklets keep their ids (their first point is a fixed one, as
  // fixed points come first); new ones are numbered in order of first point.
  std::vector<int64_t> ids(P, -1), id_of_owner(P, -1);
  int64_t n_ids = first_new_id;
  for (int64_t p = 0; p < P; ++p) {
    if (!is_valid(points + 3 * p)) continue;
    int64_t& id = id_of_owner[owner[p]];
    if (id < 0) id = p < n_fixed && fixed_ids[p] >= 0 ? fixed_ids[p] : n_ids++;
    ids[p] = id;
  }
  return ids;
}

namespace {

// Members grouped by tracklet: tracklet t holds members[start[t] .. start[t+1])
// in point order (a counting sort).
void group_members(const int64_t* ids, int64_t P, int64_t n_tr, std::vector<int64_t>& start,
                   std::vector<int64_t>& members) {
  start.assign(n_tr + 1, 0);
  members.resize(P);
  for (int64_t p = 0; p < P; ++p)
    if (ids[p] >= 0) ++start[ids[p] + 1];
  for (int64_t t = 0; t < n_tr; ++t) start[t + 1] += start[t];
  std::vector<int64_t> fill(start.begin(), start.end() - 1);
  for (int64_t p = 0; p < P; ++p)
    if (ids[p] >= 0) members[fill[ids[p]]++] = p;
}

}  // namespace

std::vector<double> tracklet_score_sums(const int64_t* ids, int64_t P, const float* conf, int64_t L1, double q,
                                        int64_t n_tr) {
  std::vector<int64_t> start, members;
  group_members(ids, P, n_tr, start, members);
  std::vector<double> sums(static_cast<size_t>(n_tr) * L1, 0.0);
#pragma omp parallel for schedule(dynamic, 64)
  for (int64_t t = 0; t < n_tr; ++t) {
    double* acc = sums.data() + t * L1;
    for (int64_t i = start[t]; i < start[t + 1]; ++i) {
      const float* c = conf + members[i] * L1;
      if (q == 0.0) acc[std::max_element(c, c + L1) - c] += 1.0;
      else if (q == 1.0) for (int64_t l = 0; l < L1; ++l) acc[l] += c[l];
      else if (q == 2.0) for (int64_t l = 0; l < L1; ++l) acc[l] += double(c[l]) * c[l];
      else for (int64_t l = 0; l < L1; ++l) acc[l] += std::pow(double(c[l]), q);
    }
  }
  return sums;
}

void labels_from_candidates(const int64_t* ids, int64_t P, const int64_t* offsets, int64_t T, int64_t n_tr,
                            const int64_t* cand_ptr, const int32_t* cand_label, const float* cand_score, int64_t L,
                            int32_t* point_labels, std::vector<int32_t>& labels_per_tracklet, bool split_conflicts,
                            double share_prior, double q) {
  std::vector<int64_t> start, members;
  group_members(ids, P, n_tr, start, members);
  std::vector<int32_t> frame_of(P);
  for (int64_t t = 0; t < T; ++t)
    for (int64_t p = offsets[t]; p < offsets[t + 1]; ++p) frame_of[p] = static_cast<int32_t>(t);
  // A tracklet's rank is its best candidate's score, or that score's share of its
  // members (share_prior >= 0); one without candidates takes nothing, so where it
  // is visited does not matter.
  std::vector<double> best(n_tr, -1.0);
  for (int64_t t = 0; t < n_tr; ++t)
    for (int64_t c = cand_ptr[t]; c < cand_ptr[t + 1]; ++c) best[t] = std::max(best[t], double(cand_score[c]));
  if (share_prior >= 0) {
    for (int64_t t = 0; t < n_tr; ++t) {
      const double n = double(start[t + 1] - start[t]) + share_prior;
      if (best[t] >= 0 && n > 0) best[t] /= (q == 0.0 || q == 1.0) ? n : std::pow(n, 1.0 / q);
    }
  }
  std::vector<int64_t> visit(n_tr);
  std::iota(visit.begin(), visit.end(), int64_t(0));
  std::stable_sort(visit.begin(), visit.end(), [&](int64_t a, int64_t b) { return best[a] > best[b]; });

  // The labels taken in each frame, as bitsets: the labels still free for a
  // tracklet are the complement of the union over its frames, so each
  // tracklet costs O(length * L / 64 + candidates) whatever the conflicts.
  const int64_t wpf = (L + 63) / 64;
  std::vector<uint64_t> taken(static_cast<size_t>(T) * wpf, 0), busy(wpf);
  labels_per_tracklet.assign(n_tr, -1);
  for (int64_t p = 0; p < P; ++p) point_labels[p] = -1;
  auto is_taken = [&](int64_t p, int64_t c) { return (taken[size_t(frame_of[p]) * wpf + (c >> 6)] >> (c & 63)) & 1; };
  auto take = [&](int64_t p, int64_t c) {
    taken[size_t(frame_of[p]) * wpf + (c >> 6)] |= uint64_t(1) << (c & 63);
    point_labels[p] = static_cast<int32_t>(c);
  };
  std::vector<int64_t> order;
  for (const int64_t t : visit) {
    if (cand_ptr[t] == cand_ptr[t + 1]) continue;  // a ghost
    if (split_conflicts) {
      // Candidates best first (ties: lower label); each goes to the members still
      // unlabeled whose frame has it free.
      order.resize(cand_ptr[t + 1] - cand_ptr[t]);
      std::iota(order.begin(), order.end(), cand_ptr[t]);
      std::sort(order.begin(), order.end(), [&](int64_t a, int64_t b) {
        return cand_score[a] > cand_score[b] || (cand_score[a] == cand_score[b] && cand_label[a] < cand_label[b]);
      });
      int64_t left = start[t + 1] - start[t];
      for (const int64_t k : order) {
        const int64_t c = cand_label[k];
        for (int64_t i = start[t]; i < start[t + 1]; ++i) {
          const int64_t p = members[i];
          if (point_labels[p] >= 0 || is_taken(p, c)) continue;
          take(p, c);
          --left;
          if (labels_per_tracklet[t] < 0) labels_per_tracklet[t] = static_cast<int32_t>(c);
        }
        if (left == 0) break;
      }
      continue;
    }
    std::fill(busy.begin(), busy.end(), 0);
    for (int64_t i = start[t]; i < start[t + 1]; ++i) {
      const uint64_t* row = &taken[size_t(frame_of[members[i]]) * wpf];
      for (int64_t w = 0; w < wpf; ++w) busy[w] |= row[w];
    }
    // The best free candidate (ties: lower label).
    int64_t chosen = -1;
    float chosen_score = 0.f;
    for (int64_t k = cand_ptr[t]; k < cand_ptr[t + 1]; ++k) {
      const int64_t c = cand_label[k];
      if ((busy[c >> 6] >> (c & 63)) & 1) continue;
      if (chosen < 0 || cand_score[k] > chosen_score || (cand_score[k] == chosen_score && c < chosen)) {
        chosen = c;
        chosen_score = cand_score[k];
      }
    }
    if (chosen < 0) continue;  // every candidate taken: a ghost
    for (int64_t i = start[t]; i < start[t + 1]; ++i) take(members[i], chosen);
    labels_per_tracklet[t] = static_cast<int32_t>(chosen);
  }
}

void label_candidates(const double* sums, int64_t n_tr, int64_t L1, double q, std::vector<int64_t>& cand_ptr,
                      std::vector<int32_t>& cand_label, std::vector<float>& cand_score, int64_t max_candidates) {
  const int64_t L = L1 - 1;
  cand_ptr.assign(n_tr + 1, 0);
  cand_label.clear();
  cand_score.clear();
  std::vector<float> s(L1);
  std::vector<int32_t> row;
  for (int64_t t = 0; t < n_tr; ++t) {
    // The 1/q root is kept because tracklets are ordered across each other by these values.
    for (int64_t l = 0; l < L1; ++l) {
      const double x = sums[t * L1 + l];
      s[l] = float(q == 0.0 || q == 1.0 ? x : q == 2.0 ? std::sqrt(x) : std::pow(x, 1.0 / q));
    }
    row.clear();
    for (int64_t l = 0; l < L; ++l)
      if (s[l] > s[L] && s[l] > 0.f) row.push_back(static_cast<int32_t>(l));
    if (max_candidates > 0 && static_cast<int64_t>(row.size()) > max_candidates) {
      // The best ones (ties: lower label), back in label order.
      std::nth_element(row.begin(), row.begin() + max_candidates, row.end(),
                       [&](int32_t a, int32_t b) { return s[a] > s[b] || (s[a] == s[b] && a < b); });
      row.resize(max_candidates);
      std::sort(row.begin(), row.end());
    }
    for (const int32_t l : row) {
      cand_label.push_back(l);
      cand_score.push_back(s[l]);
    }
    cand_ptr[t + 1] = static_cast<int64_t>(cand_label.size());
  }
}

void tracklet_labels(const int64_t* ids, int64_t P, const int64_t* offsets, int64_t T,
                     const float* conf, int64_t L1, double q, int32_t* point_labels,
                     std::vector<int32_t>& labels_per_tracklet, bool split_conflicts, double share_prior) {
  int64_t n_tr = 0;
  for (int64_t p = 0; p < P; ++p) n_tr = std::max(n_tr, ids[p] + 1);
  const std::vector<double> sums = tracklet_score_sums(ids, P, conf, L1, q, n_tr);
  std::vector<int64_t> cand_ptr;
  std::vector<int32_t> cand_label;
  std::vector<float> cand_score;
  label_candidates(sums.data(), n_tr, L1, q, cand_ptr, cand_label, cand_score, 0);
  labels_from_candidates(ids, P, offsets, T, n_tr, cand_ptr.data(), cand_label.data(), cand_score.data(), L1 - 1,
                         point_labels, labels_per_tracklet, split_conflicts, share_prior, q);
}

}  // namespace romo
