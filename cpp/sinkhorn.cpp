#include "sinkhorn.h"

#include <Eigen/Core>
#include <cmath>
#include <limits>

namespace romo {
namespace {

template <class T>
using RowArray = Eigen::Array<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using Vec = Eigen::Array<T, Eigen::Dynamic, 1>;
template <class T>
using RowVec = Eigen::Array<T, 1, Eigen::Dynamic>;

// Writes the (m+1) x (c+1) log assignment `logP` of one item into its
// (n+1) x (N+1) slot: padding -inf, the dustbins at row n and column N.
template <class T, class Fn>
void write_item(int64_t m, int64_t c, int64_t n, int64_t N, T* out, Fn&& logP) {
  const int64_t W = N + 1;
  for (int64_t i = 0; i < (n + 1) * W; ++i) out[i] = -std::numeric_limits<T>::infinity();
  for (int64_t i = 0; i <= m; ++i) {
    T* row = out + (i == m ? n : i) * W;
    for (int64_t j = 0; j <= c; ++j) row[j == c ? N : j] = static_cast<T>(logP(i, j));
  }
}

// Target marginals divided by m + c (SuperGlue's normalisation: better
// conditioned; the result is scaled back by `norm` at the end).
struct Marginals {
  double norm;
  double row_dust, col_dust;  // log masses of the dustbin row / column (may be -inf)
  Marginals(int64_t m, int64_t c)
      : norm(-std::log(double(m + c))),
        row_dust(c > 0 ? std::log(double(c)) + norm : -std::numeric_limits<double>::infinity()),
        col_dust(m > 0 ? std::log(double(m)) + norm : -std::numeric_limits<double>::infinity()) {}
};

// The iterations in log domain: u_i = log mu_i - LSE_j(Z_ij + v_j), then
// v_j = log nu_j - LSE_i(Z_ij + u_i). Used when the scores span too wide a
// range for the scaled path below.
// Floor for exp arguments in the log-sum-exps: below it a term adds less than
// 1e-34 relative, and flooring keeps exp out of the (very slow) denormals.
template <class T>
constexpr T exp_floor() { return sizeof(T) == 4 ? T(-80) : T(-700); }

template <class T>
void sinkhorn_item_log(const RowArray<T>& Z, int iters, T* out, int64_t n, int64_t N) {
  const T inf = std::numeric_limits<T>::infinity();
  const int64_t m = Z.rows() - 1, c = Z.cols() - 1;
  const Marginals mg(m, c);
  Vec<T> log_mu = Vec<T>::Constant(m + 1, T(mg.norm));
  RowVec<T> log_nu = RowVec<T>::Constant(c + 1, T(mg.norm));
  log_mu(m) = T(mg.row_dust);
  log_nu(c) = T(mg.col_dust);
  Vec<T> u = Vec<T>::Zero(m + 1);
  RowVec<T> v = RowVec<T>::Zero(c + 1);
  RowVec<T> tmp(c + 1), colmax(c + 1), colsum(c + 1);
  for (int it = 0; it < iters; ++it) {
    for (int64_t i = 0; i <= m; ++i) {
      if (log_mu(i) == -inf) { u(i) = -inf; continue; }  // zero mass: no inf - inf
      tmp = Z.row(i) + v;
      const T mx = tmp.maxCoeff();
      u(i) = log_mu(i) - (mx + std::log((tmp - mx).max(exp_floor<T>()).exp().sum()));
    }
    colmax.setConstant(-inf);
    for (int64_t i = 0; i <= m; ++i)
      if (u(i) != -inf) colmax = colmax.max(Z.row(i) + u(i));
    colsum.setZero();
    for (int64_t i = 0; i <= m; ++i)
      if (u(i) != -inf) colsum += (Z.row(i) + (u(i) - colmax)).max(exp_floor<T>()).exp();
    for (int64_t j = 0; j <= c; ++j)
      v(j) = log_nu(j) == -inf ? -inf : log_nu(j) - (colmax(j) + std::log(colsum(j)));
  }
  write_item(m, c, n, N, out, [&](int64_t i, int64_t j) {
    return (u(i) == -inf || v(j) == -inf) ? -double(inf) : double(Z(i, j)) + u(i) + v(j) - mg.norm;
  });
}

// The same iterations with the potentials exponentiated: a_i = exp(u_i + zmax),
// b_j = exp(v_j), K_ij = exp(Z_ij - zmax), so each half-step is one
// matrix-vector product (Sinkhorn-Knopp) instead of a pass of exp and log.
// (iters >= 1). In double, exact in exact arithmetic to the log-domain steps as long as the
// potentials stay far from double's exponent range: guaranteed here because
// the scores span at most kMaxSpread (the potentials then span about as much).
constexpr double kMaxSpread = 200.0;

template <class T>
void sinkhorn_item_scaled(const RowArray<T>& Z, double zmax, int iters, T* out, int64_t n, int64_t N) {
  using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int64_t m = Z.rows() - 1, c = Z.cols() - 1;
  const Marginals mg(m, c);
  const MatD K = (Z.template cast<double>() - zmax).exp().matrix();
  Eigen::VectorXd mu = Eigen::VectorXd::Constant(m + 1, std::exp(mg.norm));
  Eigen::VectorXd nu = Eigen::VectorXd::Constant(c + 1, std::exp(mg.norm));
  mu(m) = std::exp(mg.row_dust);
  nu(c) = std::exp(mg.col_dust);
  Eigen::VectorXd a(m + 1), b = Eigen::VectorXd::Ones(c + 1);
  for (int it = 0; it < iters; ++it) {
    a.noalias() = K * b;
    a = mu.cwiseQuotient(a);
    b.noalias() = K.transpose() * a;
    b = nu.cwiseQuotient(b);
  }
  const Eigen::ArrayXd la = a.array().log(), lb = b.array().log();  // log 0 = -inf: zero-mass dustbins
  write_item(m, c, n, N, out, [&](int64_t i, int64_t j) { return double(Z(i, j)) - zmax + la(i) + lb(j) - mg.norm; });
}

}  // namespace

template <class T>
void sinkhorn_log(const T* scores, int64_t B, int64_t n, int64_t N,
                  const int64_t* row_counts, const int64_t* col_counts,
                  T dustbin, int iters, T* out) {
#pragma omp parallel for schedule(dynamic, 8)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t m = row_counts[b], c = col_counts[b];
    T* out_b = out + b * (n + 1) * (N + 1);
    if (m + c == 0) {
      for (int64_t i = 0; i < (n + 1) * (N + 1); ++i) out_b[i] = -std::numeric_limits<T>::infinity();
      continue;
    }
    RowArray<T> Z(m + 1, c + 1);
    const T* s = scores + b * n * N;
    for (int64_t i = 0; i < m; ++i) {
      for (int64_t j = 0; j < c; ++j) Z(i, j) = s[i * N + j];
      Z(i, c) = dustbin;
    }
    Z.row(m).setConstant(dustbin);
    const double zmax = Z.maxCoeff(), zmin = Z.minCoeff();
    if (zmax - zmin <= kMaxSpread && iters > 0) sinkhorn_item_scaled<T>(Z, zmax, iters, out_b, n, N);
    else sinkhorn_item_log<T>(Z, iters, out_b, n, N);
  }
}

template void sinkhorn_log<float>(const float*, int64_t, int64_t, int64_t, const int64_t*,
                                  const int64_t*, float, int, float*);
template void sinkhorn_log<double>(const double*, int64_t, int64_t, int64_t, const int64_t*,
                                   const int64_t*, double, int, double*);

}  // namespace romo
