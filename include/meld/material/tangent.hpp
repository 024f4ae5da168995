#pragma once
/// @file
/// Tangent utilities: the first-Piola stress and tangent `A = dP/dF` of an isotropic model written
/// in principal logarithmic strains (Hencky, J2 with the exponential map), and the restriction of a
/// 3D response to plane strain. docs/theory_material.md derives the formulas.

#include <meld/core/material_response.hpp>
#include <meld/core/types.hpp>
#include <meld/material/kinematics.hpp>

#include <Eigen/Core>

namespace meld {

/// Principal description of an isotropic response at one point, the input of
/// meld::assemble_principal_response. `b = F C_p^{-1} F^T = sum_A exp(2 eps_A) n_A (x) n_A` is the
/// (trial) elastic left Cauchy-Green tensor the stress is a function of.
struct PrincipalResponse {
  Mat<3> n = Mat<3>::Identity();  ///< eigenvectors `n_A` of `b` (columns)
  Vec<3> eps = Vec<3>::Zero();    ///< principal (trial) elastic log strains `eps_A = 1/2 ln b_A`
  Vec<3> beta = Vec<3>::Zero();   ///< principal Kirchhoff stresses `beta_A`
  Mat<3> D = Mat<3>::Zero();      ///< `D_AB = d beta_A / d eps_B` (algorithmic when plastic)
  /// Spin secants `k_AB = (beta_A - beta_B) / (eps_A - eps_B)` for the pairs (0,1), (0,2), (1,2),
  /// given in closed form by the model (their limit at `eps_A = eps_B` is `D_AA - D_AB`).
  Vec<3> k = Vec<3>::Zero();
};

/// `tau`, `P` and (when asked) `A = dP/dF` from a principal description.
///
/// With `g_A = F^{-1} n_A` and the two-point basis `E_AB = n_A (x) g_B`:
/// @f[ P = \sum_A \beta_A E_{AA},\qquad
///     \mathsf{A} = \sum_{A,B} (D_{AB} - \beta_A\delta_{AB})\, E_{AA}\otimes E_{BB}
///     + \sum_{A\ne B} \Big[\tfrac{k_{AB}}{2} h(2\delta_{AB})\, E_{AB}\otimes E_{AB}
///       + \big(\tfrac{k_{AB}}{2} h(-2\delta_{AB}) - \beta_A\big) E_{AB}\otimes E_{BA}\Big], @f]
/// `delta_AB = eps_A - eps_B`, `h(x) = x / (e^x - 1)`. The spin terms are the derivative of the
/// eigenprojections of `b`; written with `h` they are exact and finite at repeated eigenvalues, so
/// no perturbation of coincident stretches is needed. `A` is major-symmetric whenever `D` is.
/// Cost: one 9 x 9 x 9 product.
/// @param Finv `F^{-1}`. @param pr the principal description. @param out receives P, A, tau.
inline void assemble_principal_response(const Mat<3>& Finv, const PrincipalResponse& pr,
                                        MaterialResponse& out, Tangent tangent) noexcept {
  const Mat<3>& n = pr.n;
  const Mat<3> g = Finv * n;  // g_A = F^{-1} n_A, referential
  out.tau.noalias() = n * pr.beta.asDiagonal() * n.transpose();
  out.P.noalias() = n * pr.beta.asDiagonal() * g.transpose();
  if (tangent == Tangent::skip) return;

  // V(i + 3J, A + 3B) = n_iA g_JB: column A + 3B of V is vec(E_AB).
  Tangent9 V;
  for (int B = 0; B < 3; ++B)
    for (int A = 0; A < 3; ++A)
      for (int J = 0; J < 3; ++J)
        for (int i = 0; i < 3; ++i) V(i + 3 * J, A + 3 * B) = n(i, A) * g(J, B);

  // Coefficients in the E basis: a 3 x 3 block on the E_AA and a 2 x 2 block per pair, so every
  // column of C has at most three non-zeros; VC = V C is formed column by column from them.
  Tangent9 VC;
  for (int B = 0; B < 3; ++B) {
    VC.col(4 * B) = V.col(0) * pr.D(0, B) + V.col(4) * pr.D(1, B) + V.col(8) * pr.D(2, B);
    VC.col(4 * B) -= pr.beta[B] * V.col(4 * B);
  }
  constexpr int pair_a[3] = {0, 0, 1}, pair_b[3] = {1, 2, 2};
  for (int p = 0; p < 3; ++p) {
    const int A = pair_a[p], B = pair_b[p];
    const int AB = A + 3 * B, BA = B + 3 * A;
    const double x = 2.0 * (pr.eps[A] - pr.eps[B]);
    const double half_k = 0.5 * pr.k[p];
    const double c_ab = half_k * x_over_expm1(x);   // theta_AB b_B
    const double c_ba = half_k * x_over_expm1(-x);  // theta_AB b_A
    const double c_x = c_ba - pr.beta[A];           // = theta_AB b_B - beta_B
    VC.col(AB) = c_ab * V.col(AB) + c_x * V.col(BA);
    VC.col(BA) = c_x * V.col(AB) + c_ba * V.col(BA);
  }
  out.A.noalias() = VC * V.transpose();
}

/// The deformation gradient a 3D model sees: `F` itself in 3D; in 2D (plane strain) `F` with
/// `F_33 = 1` and zero out-of-plane components.
template <int Dim>
Mat<3> embed_deformation_gradient(const Mat<Dim>& F) noexcept {
  static_assert(is_supported_dim<Dim>, "meld supports Dim = 2 and Dim = 3");
  if constexpr (Dim == 3) {
    return F;
  } else {
    Mat<3> F3 = Mat<3>::Identity();
    F3.template topLeftCorner<2, 2>() = F;
    return F3;
  }
}

/// In-plane part of a 3D response: `P` (`Dim x Dim`) and `A` (`Dim^2 x Dim^2`, flattening
/// `A(i + Dim J, k + Dim L) = dP_iJ / dF_kL`). For `Dim = 3` a copy. For plane strain this is exact:
/// the out-of-plane components of `F` are fixed, so the in-plane block of the 3D tangent is the
/// derivative of the in-plane `P` with respect to the in-plane `F` (`P_33` is a reaction stress and
/// is read from `r.P` / `r.tau` when needed).
template <int Dim>
void restrict_response(const MaterialResponse& r, Mat<Dim>& P,
                       Eigen::Matrix<double, Dim * Dim, Dim * Dim>& A) noexcept {
  static_assert(is_supported_dim<Dim>, "meld supports Dim = 2 and Dim = 3");
  if constexpr (Dim == 3) {
    P = r.P;
    A = r.A;
  } else {
    P = r.P.topLeftCorner<2, 2>();
    constexpr int map[4] = {0, 1, 3, 4};  // i + 2J -> i + 3J
    for (int c = 0; c < 4; ++c)
      for (int rr = 0; rr < 4; ++rr) A(rr, c) = r.A(map[rr], map[c]);
  }
}

}  // namespace meld
