#pragma once
/// @file
/// Internals shared by the constitutive models: parameter validation and the principal trial state.

#include <meld/core/error.hpp>
#include <meld/core/material_response.hpp>
#include <meld/core/types.hpp>
#include <meld/material/kinematics.hpp>

#include <Eigen/Core>
#include <Eigen/LU>

#include <cmath>
#include <string_view>

namespace meld::detail {

/// Raise meld::Error naming the model, the parameter, its value and what was expected, unless `ok`
/// holds and the value is finite.
inline void check_parameter(std::string_view model, std::string_view name, double value, bool ok,
                            std::string_view expected) {
  if (!ok || !std::isfinite(value))
    raise(model, ": invalid parameter ", name, " = ", value, " (expected ", expected, ")");
}

/// Isotropic elastic constants derived from Young's modulus and Poisson's ratio.
struct ElasticModuli {
  double K = 0.0;       ///< bulk modulus `E / (3 (1 - 2 nu))`
  double G = 0.0;       ///< shear modulus `mu = E / (2 (1 + nu))`
  double lambda = 0.0;  ///< Lame's first parameter `E nu / ((1 + nu) (1 - 2 nu))`
};

/// Validate `E > 0`, `-1 < nu < 1/2` (both finite) and return the derived moduli.
inline ElasticModuli elastic_moduli(std::string_view model, double E, double nu) {
  check_parameter(model, "E", E, E > 0.0, "E > 0");
  check_parameter(model, "nu", nu, nu > -1.0 && nu < 0.5, "-1 < nu < 0.5");
  ElasticModuli m;
  m.K = E / (3.0 * (1.0 - 2.0 * nu));
  m.G = E / (2.0 * (1.0 + nu));
  m.lambda = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
  return m;
}

/// Checks common to every update: `F` finite and `J = det F > 0`.
inline MaterialStatus check_deformation(const Mat<3>& F, double& J) noexcept {
  if (!F.allFinite()) return MaterialStatus::invalid_input;
  J = F.determinant();
  if (!(J > 0.0)) return MaterialStatus::inverted;
  return MaterialStatus::ok;
}

/// Principal trial state of `b = F M F^T` (`M` = C_p^{-1}, or the identity for hyperelasticity):
/// eigenvectors `n` and elastic log strains `eps_A = 1/2 ln b_A`. `inverted` when `b` is not
/// numerically positive definite (a nearly singular `F`).
inline MaterialStatus principal_log_strain(const Mat<3>& F, const Mat<3>& M, Mat<3>& n,
                                           Vec<3>& eps) noexcept {
  const Mat<3> FM = F * M;
  Mat<3> b;
  for (int j = 0; j < 3; ++j)
    for (int i = j; i < 3; ++i) b(i, j) = b(j, i) = FM.row(i).dot(F.row(j));
  const SymEig3 e = sym_eig3(b);
  if (!(e.values[0] > 0.0) || !std::isfinite(e.values[2])) return MaterialStatus::inverted;
  n = e.vectors;
  for (int A = 0; A < 3; ++A) eps[A] = 0.5 * std::log(e.values[A]);
  return MaterialStatus::ok;
}

/// Final guard of an update: every output that was formed must be finite.
inline bool response_finite(const MaterialResponse& r, Tangent tangent) noexcept {
  return r.P.allFinite() && r.tau.allFinite() && (tangent == Tangent::skip || r.A.allFinite());
}

}  // namespace meld::detail
