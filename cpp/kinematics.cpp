#include "kinematics.h"

#include <Eigen/SVD>
#include <cmath>
#include <limits>

namespace romo {
namespace {

template <class T>
Mat3<T> skew(const Vec3<T>& v) {
  Mat3<T> K;
  K << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return K;
}

// A unit vector orthogonal to unit a (from the axis a is least aligned with).
template <class T>
Vec3<T> orthogonal(const Vec3<T>& a) {
  Eigen::Index i;
  a.cwiseAbs().minCoeff(&i);
  return a.cross(Vec3<T>::Unit(i)).normalized();
}

}  // namespace

template <class T>
Mat3<T> swing_rotation(const Vec3<T>& a_in, const Vec3<T>& b_in) {
  const T na = a_in.norm(), nb = b_in.norm();
  if (!(na > 0) || !(nb > 0)) return Mat3<T>::Identity();
  const Vec3<T> a = a_in / na, b = b_in / nb;
  const Vec3<T> v = a.cross(b);
  const T c = a.dot(b), s = v.norm();
  if (c >= 0) {  // exact for small angles too: no division by sin
    const Mat3<T> K = skew(v);
    return Mat3<T>::Identity() + K + K * K / (1 + c);
  }
  // Beyond a right angle: R(k, theta) = R(k, pi) R(k, theta - pi), the half
  // turn about the axis k times the small swing from a to -b. k is made
  // orthogonal to b, so R a = b holds to rounding however ill-defined k is
  // (exactly antiparallel vectors: any axis orthogonal to a).
  Vec3<T> k = s > 16 * std::numeric_limits<T>::epsilon() ? Vec3<T>(v / s) : orthogonal(a);
  k = (k - k.dot(b) * b).normalized();
  const Mat3<T> half_turn = 2 * k * k.transpose() - Mat3<T>::Identity();
  return half_turn * swing_rotation<T>(a, -b);
}

template <class T>
Mat3<T> twist_rotation(const Vec3<T>& u_in, T c, T s) {
  const T r = std::hypot(c, s), nu = u_in.norm();
  if (!(r > 0) || !(nu > 0)) return Mat3<T>::Identity();
  c /= r;
  s /= r;
  const Vec3<T> u = u_in / nu;
  return c * Mat3<T>::Identity() + s * skew(u) + (1 - c) * u * u.transpose();
}

template <class T>
Mat3<T> twist_swing(const Mat3<T>& R, const Vec3<T>& u_in, T& c, T& s) {
  const Vec3<T> u = u_in.normalized();
  const Mat3<T> S = swing_rotation<T>(u, R * u);
  const Mat3<T> Tw = S.transpose() * R;  // a rotation about u
  const Vec3<T> e = orthogonal(u);
  const Vec3<T> te = Tw * e;
  const T x = e.dot(te), y = u.dot(e.cross(te));
  const T r = std::hypot(x, y);
  c = r > 0 ? x / r : T(1);
  s = r > 0 ? y / r : T(0);
  return S;
}

template <class T>
Mat3<T> kabsch(const Vec3<T>* src, const Vec3<T>* dst, const T* w, int64_t n) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (int64_t i = 0; i < n; ++i)
    H += (w ? double(w[i]) : 1.0) * src[i].template cast<double>() * dst[i].template cast<double>().transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d U = svd.matrixU(), V = svd.matrixV();
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (V * U.transpose()).determinant() < 0 ? -1.0 : 1.0;
  return (V * D * U.transpose()).cast<T>();
}

Tree::Tree(const int64_t* p, int64_t K) : parents(p, p + K), children(K) {
  for (int64_t k = 1; k < K; ++k) children[p[k]].push_back(k);
}

template <class T>
void forward_kinematics(const T* local_rot, const T* root_trans, const T* offsets, const Tree& tree,
                        int64_t F, T* global_rot, T* global_pos) {
  const int64_t K = static_cast<int64_t>(tree.parents.size());
  using MMat = Eigen::Map<Mat3<T>>;
  using CMat = Eigen::Map<const Mat3<T>>;
  using MVec = Eigen::Map<Vec3<T>>;
  using CVec = Eigen::Map<const Vec3<T>>;
#pragma omp parallel for schedule(static)
  for (int64_t f = 0; f < F; ++f) {
    const T* R = local_rot + f * K * 9;
    T* G = global_rot + f * K * 9;
    T* X = global_pos + f * K * 3;
    MMat(G + 0) = CMat(R);
    MVec(X + 0) = CVec(root_trans + f * 3) + CVec(offsets);
    for (int64_t k = 1; k < K; ++k) {
      const int64_t p = tree.parents[k];
      MMat(G + 9 * k).noalias() = CMat(G + 9 * p) * CMat(R + 9 * k);
      MVec(X + 3 * k) = CVec(X + 3 * p) + CMat(G + 9 * p) * CVec(offsets + 3 * k);
    }
  }
}

template <class T>
void inverse_kinematics(const T* joints, const T* twist, const T* offsets, const T* child_weights,
                        const Tree& tree, int64_t F, bool hybrid, T* local_rot, T* root_trans) {
  const int64_t K = static_cast<int64_t>(tree.parents.size());
  using CVec = Eigen::Map<const Vec3<T>>;
#pragma omp parallel for schedule(static)
  for (int64_t f = 0; f < F; ++f) {
    const T* J = joints + f * K * 3;
    const T* tw = twist + f * K * 2;
    std::vector<Mat3<T>> G(K);
    std::vector<Vec3<T>> X(K);  // J': positions of what is solved so far
    std::vector<Vec3<T>> src, dst;
    std::vector<T> w;
    for (int64_t k = 0; k < K; ++k) {
      const int64_t p = tree.parents[k];
      const Mat3<T> Gp = p < 0 ? Mat3<T>::Identity() : G[p];
      X[k] = p < 0 ? Vec3<T>(CVec(J)) : Vec3<T>(X[p] + Gp * CVec(offsets + 3 * k));
      const Vec3<T> base = hybrid ? X[k] : Vec3<T>(CVec(J + 3 * k));
      const auto& ch = tree.children[k];
      Mat3<T> R;
      if (ch.empty()) {
        R = twist_rotation<T>(CVec(offsets + 3 * k), tw[2 * k], tw[2 * k + 1]);
      } else if (ch.size() == 1) {
        const Vec3<T> o = CVec(offsets + 3 * ch[0]);
        const Vec3<T> target = Gp.transpose() * (CVec(J + 3 * ch[0]) - base);
        R = swing_rotation<T>(o, target) * twist_rotation<T>(o, tw[2 * k], tw[2 * k + 1]);
      } else {
        src.clear();
        dst.clear();
        w.clear();
        for (const int64_t c : ch) {
          src.push_back(Vec3<T>(CVec(offsets + 3 * c)).normalized());
          const Vec3<T> d = Gp.transpose() * (CVec(J + 3 * c) - base);
          const T nd = d.norm();
          dst.push_back(nd > 0 ? Vec3<T>(d / nd) : Vec3<T>::Zero());
          w.push_back(child_weights[c]);
        }
        R = kabsch<T>(src.data(), dst.data(), w.data(), static_cast<int64_t>(src.size()));
      }
      G[k] = Gp * R;
      Eigen::Map<Mat3<T>>(local_rot + (f * K + k) * 9) = R;
    }
    Eigen::Map<Vec3<T>>(root_trans + 3 * f) = CVec(J) - CVec(offsets);
  }
}

#define ROMO_KIN_INSTANTIATE(T)                                                                    \
  template Mat3<T> swing_rotation<T>(const Vec3<T>&, const Vec3<T>&);                              \
  template Mat3<T> twist_rotation<T>(const Vec3<T>&, T, T);                                        \
  template Mat3<T> twist_swing<T>(const Mat3<T>&, const Vec3<T>&, T&, T&);                         \
  template Mat3<T> kabsch<T>(const Vec3<T>*, const Vec3<T>*, const T*, int64_t);                   \
  template void forward_kinematics<T>(const T*, const T*, const T*, const Tree&, int64_t, T*, T*); \
  template void inverse_kinematics<T>(const T*, const T*, const T*, const T*, const Tree&, int64_t, \
                                      bool, T*, T*);
ROMO_KIN_INSTANTIATE(float)
ROMO_KIN_INSTANTIATE(double)

}  // namespace romo
