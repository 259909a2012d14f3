// Tracklets across frames (RoMo Sec. 3.2, Eq. 2 and 3): a K-partite graph over
// the points of a take, greedy clique clustering in ascending edge weight,
// and per-tracklet labels from L-q pooled confidences.
#pragma once
#include <cstdint>
#include <vector>

namespace romo {

struct TrackletParams {
  int64_t window = 8;   // W: edges join frames i, j with 0 < |i - j| <= W
  float th_pos = 0.05f; // metres: edge only if ||p_m - p_n|| <= th_pos
  float th_fet = 1.0f;  // edge only if w_fet = 1 - cos(f_m, f_n) <= th_fet
  float lambda = 0.1f;  // metres per unit of w_fet in the weight w_pos + lambda * w_fet
  float gap_growth = 0.f;  // an edge over g frames: thresholds times 1 + gap_growth * (g - 1)
};

// Candidate edges in compressed rows over the later point: for point p, its
// neighbours q < p (in earlier frames of the window), ascending in q.
struct TrackletGraph {
  std::vector<int64_t> row_ptr;  // (P + 1,)
  std::vector<int32_t> nbr;      // (E,)
  std::vector<float> weight;     // (E,)
};

// points (P, 3) flat over frames, offsets (T + 1,) with frame t holding points
// [offsets[t], offsets[t+1]); rows with a NaN coordinate take no part.
// features (P, d) or nullptr for positions only (then weight = w_pos).
// Only points p >= first_row get rows (earlier ones are still found as neighbours).
// point_th_pos (P,) metres, or nullptr: per-point distance thresholds replacing
// params.th_pos; two points are joined only within the smaller of theirs.
TrackletGraph tracklet_graph(const float* points, const int64_t* offsets, int64_t T,
                             const float* features, int64_t d, const TrackletParams& params,
                             int64_t first_row = 0, const float* point_th_pos = nullptr);

// Greedy clustering: edges in ascending weight (ties by later point, then
// earlier point); an edge merges its two tracklets when the union has at most
// one point per frame and every pair of its points whose frames are within
// the window is joined by an edge. Returns a tracklet id per point, numbered
// from first_new_id in order of first point, -1 for NaN rows.
// Continuing a take: the first n_fixed points (whole leading frames) carry the
// ids fixed_ids (-1: none) given them before; points sharing an id start as
// one tracklet, which keeps that id, and two such tracklets never merge.
std::vector<int64_t> cluster_tracklets(const TrackletGraph& graph, const float* points,
                                       const int64_t* offsets, int64_t T, int64_t window,
                                       const int64_t* fixed_ids = nullptr, int64_t n_fixed = 0,
                                       int64_t first_new_id = 0);

// Per tracklet, score_l = (sum_m c_ml^q)^(1/q) over its members (q > 0), or
// the number of members whose arg-max is l (q = 0). confidences (P, L + 1),
// column L being the dustbin. Tracklets are visited in descending order of
// their best real-label score (share_prior < 0), or of its share of the n
// members, best / (n + share_prior)^(1/q) (best / (n + share_prior) for q = 0:
// the share of the votes, as if share_prior more members voted for nothing;
// for q > 0 the power mean of the members' confidences shrunk alike), so that
// a long tracklet does not win its conflicts by its length alone; each takes
// its highest-scoring real label that
// scores above its dustbin score and is free in every frame the tracklet
// spans; if there is none it is a ghost (-1). point_labels (P,).
// split_conflicts: instead, each candidate in turn (best first) goes to the
// tracklet's members still unlabeled whose frame has it free, so a conflict in
// a few frames costs those frames only; labels_per_tracklet is then the first
// label the tracklet took (its members may hold several).
void tracklet_labels(const int64_t* ids, int64_t P, const int64_t* offsets, int64_t T,
                     const float* confidences, int64_t L1, double q, int32_t* point_labels,
                     std::vector<int32_t>& labels_per_tracklet, bool split_conflicts = false,
                     double share_prior = -1.0);

// The parts of tracklet_labels, for takes labeled frame batch by frame batch.
// Sums (n_tracklets, L + 1) of f(c) over each tracklet's members: c^q (q > 0) or
// the one-hot arg-max (q = 0); ids in [0, n_tracklets) or -1.
std::vector<double> tracklet_score_sums(const int64_t* ids, int64_t P, const float* confidences,
                                        int64_t L1, double q, int64_t n_tracklets);
// A tracklet's candidates: the real labels whose score (sum^(1/q); the sum for q = 0)
// is above its dustbin score and above 0, the only labels it can take. Compressed
// rows: tracklet t has cand_label / cand_score [cand_ptr[t], cand_ptr[t+1]), in
// label order; max_candidates > 0 keeps only that many of the best.
void label_candidates(const double* sums, int64_t n_tracklets, int64_t L1, double q, std::vector<int64_t>& cand_ptr,
                      std::vector<int32_t>& cand_label, std::vector<float>& cand_score, int64_t max_candidates = 0);
// Conflicts resolved over the take as in tracklet_labels, from the candidates
// (q: the order their scores were pooled with, for the share's root).
void labels_from_candidates(const int64_t* ids, int64_t P, const int64_t* offsets, int64_t T, int64_t n_tracklets,
                            const int64_t* cand_ptr, const int32_t* cand_label, const float* cand_score, int64_t L,
                            int32_t* point_labels, std::vector<int32_t>& labels_per_tracklet,
                            bool split_conflicts = false, double share_prior = -1.0, double q = 0.0);

}  // namespace romo
