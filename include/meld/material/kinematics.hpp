#pragma once
/// @file
/// Finite-strain kinematics of a material point: a symmetric 3 x 3 eigensolver that stays accurate
/// and orthonormal at repeated eigenvalues, logarithm and exponential of symmetric matrices, the
/// derivative of the logarithm (with the repeated-eigenvalue limits), and the logarithmic strain
/// measures used for output and error estimation. Everything here is allocation-free and noexcept.

#include <meld/core/material_response.hpp>
#include <meld/core/types.hpp>

#include <Eigen/Core>
#include <Eigen/LU>

#include <cmath>
#include <utility>

namespace meld {

/// Spectral decomposition `S = sum_A values[A] v_A (x) v_A` of a symmetric 3 x 3 matrix; the
/// columns `v_A` of `vectors` are orthonormal to round-off and the values ascend.
struct SymEig3 {
  Vec<3> values = Vec<3>::Zero();
  Mat<3> vectors = Mat<3>::Identity();
  int sweeps = 0;  ///< Jacobi sweeps used (diagnostic)
};

/// Eigen-decomposition of a symmetric 3 x 3 matrix by cyclic Jacobi rotations.
///
/// Jacobi is chosen over closed-form (cubic) solvers because it keeps the eigenvectors orthonormal
/// when eigenvalues coincide or nearly coincide (the equal lateral stretches of uniaxial tension, the
/// undeformed state), and because on a positive definite matrix it gives every eigenvalue to high
/// *relative* accuracy (Demmel & Veselic 1992), which the logarithm of a small stretch needs. A
/// rotation is skipped once `|S_pq| <= 1e-18 sqrt(|S_pp S_qq|)`, so the result is converged to full
/// precision; 3 to 5 sweeps are typical. Only the symmetric part of `S` is used.
inline SymEig3 sym_eig3(const Mat<3>& S) noexcept {
  double a[3][3];
  double v[3][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a[i][j] = 0.5 * (S(i, j) + S(j, i));

  constexpr int pairs[3][3] = {{0, 1, 2}, {0, 2, 1}, {1, 2, 0}};  // (p, q, r)
  SymEig3 out;
  int sweep = 0;
  for (; sweep < 50; ++sweep) {
    bool rotated = false;
    for (const auto& pqr : pairs) {
      const int p = pqr[0], q = pqr[1], r = pqr[2];
      const double apq = a[p][q];
      if (!(std::abs(apq) > 1e-18 * std::sqrt(std::abs(a[p][p] * a[q][q])))) continue;
      rotated = true;
      // Rotation angle that annihilates a_pq (Rutishauser's stable form).
      const double theta = (a[q][q] - a[p][p]) / (2.0 * apq);
      const double t = std::abs(theta) > 1e150
                           ? 0.5 / theta
                           : (theta >= 0.0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
      const double c = 1.0 / std::sqrt(t * t + 1.0);
      const double s = t * c;
      a[p][p] -= t * apq;
      a[q][q] += t * apq;
      a[p][q] = a[q][p] = 0.0;
      const double arp = a[r][p], arq = a[r][q];
      a[r][p] = a[p][r] = c * arp - s * arq;
      a[r][q] = a[q][r] = s * arp + c * arq;
      for (auto& vk : v) {
        const double vkp = vk[p], vkq = vk[q];
        vk[p] = c * vkp - s * vkq;
        vk[q] = s * vkp + c * vkq;
      }
    }
    if (!rotated) break;
  }
  out.sweeps = sweep;
  int order[3] = {0, 1, 2};
  auto less = [&](int i, int j) { return a[i][i] < a[j][j]; };
  if (less(order[1], order[0])) std::swap(order[0], order[1]);
  if (less(order[2], order[1])) std::swap(order[1], order[2]);
  if (less(order[1], order[0])) std::swap(order[0], order[1]);
  for (int A = 0; A < 3; ++A) {
    out.values[A] = a[order[A]][order[A]];
    for (int k = 0; k < 3; ++k) out.vectors(k, A) = v[k][order[A]];
  }
  return out;
}

/// `sum_A f(x_A) v_A (x) v_A` for a spectral decomposition.
template <class Fn>
Mat<3> spectral_function(const SymEig3& e, Fn&& f) {
  Vec<3> fx;
  for (int A = 0; A < 3; ++A) fx[A] = f(e.values[A]);
  return e.vectors * fx.asDiagonal() * e.vectors.transpose();
}

/// Logarithm of a symmetric positive definite matrix; NaN entries if `X` is not positive definite.
inline Mat<3> log_spd(const Mat<3>& X) noexcept {
  return spectral_function(sym_eig3(X), [](double x) { return x > 0.0 ? std::log(x) : std::nan(""); });
}

/// Exponential of a symmetric matrix.
inline Mat<3> exp_sym(const Mat<3>& X) noexcept {
  return spectral_function(sym_eig3(X), [](double x) { return std::exp(x); });
}

/// Divided difference of the logarithm, `(ln x - ln y) / (x - y)` for `x, y > 0`, with its limit
/// `1/x` at `x = y`. Written as `log1p(t) / (x t)`, `t = y/x - 1`, so nearly equal arguments lose no
/// digits (no threshold on `|x - y|` is needed beyond the series for `|t| < 1e-4`).
inline double log_divided_difference(double x, double y) noexcept {
  const double t = y / x - 1.0;
  if (std::abs(t) < 1e-4) return (1.0 + t * (-0.5 + t * (1.0 / 3.0 + t * (-0.25 + t * 0.2)))) / x;
  return std::log1p(t) / (x * t);
}

/// `x / (exp(x) - 1)` (the generating function of the Bernoulli numbers), 1 at `x = 0`. It is the
/// repeated-eigenvalue-safe form of the spin coefficients of the tangent: for stretches
/// `b_A = exp(2 eps_A)`, `(eps_A - eps_B) b_B / (b_A - b_B) = x_over_expm1(2 (eps_A - eps_B)) / 2`.
inline double x_over_expm1(double x) noexcept {
  if (std::abs(x) < 1e-3) return 1.0 + x * (-0.5 + x * (1.0 / 12.0 - x * x / 720.0));
  return x / std::expm1(x);
}

/// Column-major vec of a 3 x 3 matrix as the index used by every 9 x 9 tangent: `i + 3 j`.
constexpr int vec_index(int i, int j) noexcept { return i + 3 * j; }

/// Derivative of the logarithm of a symmetric positive definite matrix, `d(ln X)_ij / dX_kl`, as a
/// 9 x 9 matrix in the flattening `(i + 3 j, k + 3 l)`, symmetrised in `(k, l)` so that
/// `vec(d ln X) = L vec(dX)` for every symmetric `dX`:
/// @f[ \mathbb{L} = \sum_A \frac{1}{x_A} m_A \otimes m_A
///     + \sum_{A<B} 2\,\frac{\ln x_A - \ln x_B}{x_A - x_B}\, M_{AB} \otimes M_{AB}, \quad
///     m_A = v_A \otimes v_A,\ M_{AB} = \mathrm{sym}(v_A \otimes v_B), @f]
/// with the divided difference replaced by its limit `1 / x_A` at repeated eigenvalues
/// (meld::log_divided_difference). Eigenvalues must be positive.
inline Tangent9 log_spd_derivative(const Mat<3>& X) noexcept {
  const SymEig3 e = sym_eig3(X);
  Tangent9 L = Tangent9::Zero();
  Eigen::Matrix<double, 9, 1> m;
  for (int A = 0; A < 3; ++A) {
    const Vec<3> vA = e.vectors.col(A);
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) m[vec_index(i, j)] = vA[i] * vA[j];
    L.noalias() += (1.0 / e.values[A]) * m * m.transpose();
    for (int B = A + 1; B < 3; ++B) {
      const Vec<3> vB = e.vectors.col(B);
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) m[vec_index(i, j)] = 0.5 * (vA[i] * vB[j] + vB[i] * vA[j]);
      L.noalias() += 2.0 * log_divided_difference(e.values[A], e.values[B]) * m * m.transpose();
    }
  }
  return L;
}

/// Spatial logarithmic (Hencky) strain `1/2 ln(F F^T)` (current configuration).
inline Mat<3> log_strain(const Mat<3>& F) noexcept { return 0.5 * log_spd(F * F.transpose()); }

/// Incremental logarithmic strain of a step from `F_n` to `F`: `1/2 ln(f f^T)`, `f = F F_n^{-1}`,
/// a spatial tensor in the configuration at the end of the step, work-conjugate (to first order
/// in the increment) to the Kirchhoff stress there. It is what the Z2 / Chung-Belytschko error
/// estimators of DESIGN section 7 pair with `tau`; they evaluate it once per converged step from
/// the displacement fields of the two steps, so it is not part of the (hot) material update.
inline Mat<3> incremental_log_strain(const Mat<3>& F_n, const Mat<3>& F) noexcept {
  const Mat<3> f = F * F_n.inverse();
  return 0.5 * log_spd(f * f.transpose());
}

}  // namespace meld
