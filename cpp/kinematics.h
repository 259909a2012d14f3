// Forward kinematics, Rodrigues swing, twist-swing, Kabsch and the hybrid IK
// of RoMo Sec. 3.3 (Eq. 4). Rotations act on column vectors (x' = R x) and
// are stored row-major as numpy (..., 3, 3) arrays. A joint's local rotation
// R_k maps its frame to its parent's; G_k = G_parent R_k is global.
#pragma once
#include <Eigen/Dense>
#include <cstdint>
#include <vector>

namespace romo {

template <class T>
using Mat3 = Eigen::Matrix<T, 3, 3, Eigen::RowMajor>;
template <class T>
using Vec3 = Eigen::Matrix<T, 3, 1>;

// Minimal rotation taking direction a to direction b (both any non-zero
// length): R = I + [v]x + [v]x^2 / (1 + c), v = a x b, c = a . b (unit a, b).
// For c < 0 the equivalent (1 - c) [k]x^2, k = v / |v|, keeps precision near
// pi; exactly antiparallel vectors turn by pi about an axis orthogonal to a.
// A zero vector gives the identity.
template <class T>
Mat3<T> swing_rotation(const Vec3<T>& a, const Vec3<T>& b);

// Rotation by the angle (c, s) = (cos, sin) about the unit axis u:
// R = c I + s [u]x + (1 - c) u u^T. (c, s) is normalised first; (0, 0) is the identity.
template <class T>
Mat3<T> twist_rotation(const Vec3<T>& u, T c, T s);

// R = swing * twist(u, theta), twist first (about u in R's own frame).
// Returns swing and writes (cos theta, sin theta).
template <class T>
Mat3<T> twist_swing(const Mat3<T>& R, const Vec3<T>& u, T& c, T& s);

// Rotation minimising sum_i w_i |R src_i - dst_i|^2 over the vectors as given
// (no centring), with the reflection fix det(R) = +1. Computed in double.
template <class T>
Mat3<T> kabsch(const Vec3<T>* src, const Vec3<T>* dst, const T* w, int64_t n);

// parents (K,): parents[0] = -1, 0 <= parents[k] < k.
struct Tree {
  std::vector<int64_t> parents;
  std::vector<std::vector<int64_t>> children;
  explicit Tree(const int64_t* parents, int64_t K);
};

// local_rot (F, K, 3, 3), root_trans (F, 3), offsets (K, 3) rest offset of each
// joint in its parent's frame (offsets[0]: rest position of the root).
// pos_0 = root_trans + offsets_0; pos_k = pos_parent + G_parent offsets_k.
template <class T>
void forward_kinematics(const T* local_rot, const T* root_trans, const T* offsets, const Tree& tree,
                        int64_t F, T* global_rot, T* global_pos);

// joints (F, K, 3), twist (F, K, 2) as (cos, sin), child_weights (K,) -> local
// rotations (F, K, 3, 3) and root translation (F, 3). A joint with one child c
// gets swing(o_c, G_parent^T (J_c - J'_k)) * twist(o_c); several children a
// weighted Kabsch over them; a leaf its twist about its own offset o_k.
// hybrid: J' is FK of the rotations solved so far (RoMo); else J' = J (naive).
template <class T>
void inverse_kinematics(const T* joints, const T* twist, const T* offsets, const T* child_weights,
                        const Tree& tree, int64_t F, bool hybrid, T* local_rot, T* root_trans);

}  // namespace romo
