#pragma once
/// @file
/// Scalar and tensor stress measures for output (VTU fields) and checks.

#include <meld/core/types.hpp>

#include <Eigen/Core>

#include <cmath>

namespace meld {

/// Deviator `s - (tr s / 3) 1` of a 3 x 3 tensor.
inline Mat<3> deviator(const Mat<3>& s) noexcept { return s - (s.trace() / 3.0) * Mat<3>::Identity(); }

/// von Mises equivalent stress `sqrt(3/2 dev s : dev s)` of a symmetric 3 x 3 stress. Pass the
/// Kirchhoff stress `tau` for the Kirchhoff measure (the one the yield condition uses,
/// `von_mises(tau) = sigma_y` on the yield surface) or the Cauchy stress `tau / J` for the Cauchy
/// measure written to VTU. In plane strain pass the full 3D tensor (`tau_33 != 0`).
inline double von_mises(const Mat<3>& s) noexcept {
  const Mat<3> d = deviator(s);
  return std::sqrt(1.5 * d.squaredNorm());
}

/// Cauchy stress `sigma = tau / J`, `J = det F`.
inline Mat<3> cauchy_stress(const Mat<3>& F, const Mat<3>& tau) noexcept { return tau / F.determinant(); }

/// Mean (hydrostatic) stress `tr s / 3`.
inline double mean_stress(const Mat<3>& s) noexcept { return s.trace() / 3.0; }

}  // namespace meld
