#pragma once
// Helpers shared by the material tests: rotations, central finite differences of P(F), error norms.

#include <meld/core/material_response.hpp>
#include <meld/core/types.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace meld::test {

inline constexpr double pi = 3.14159265358979323846;

/// Rotation by `degrees` about `axis` (normalised here).
inline Mat<3> rotation(double degrees, Vec<3> axis) {
  return Eigen::AngleAxisd(degrees * pi / 180.0, axis.normalized()).toRotationMatrix();
}

/// `Q1 diag(s) Q2^T`: a deformation gradient with principal stretches `s`.
inline Mat<3> with_stretches(const Mat<3>& Q1, const Vec<3>& s, const Mat<3>& Q2) {
  return Q1 * s.asDiagonal() * Q2.transpose();
}

/// Central finite differences of `P(F)` at fixed history: `A_fd(i + 3J, k + 3L) = dP_iJ / dF_kL`.
/// Returns false if any perturbed update failed.
template <class Model>
bool fd_tangent(const Model& m, const Mat<3>& F, const typename Model::State& old_state, double h,
                Tangent9& A_fd) {
  MaterialResponse rp, rm;
  typename Model::State scratch;
  for (int L = 0; L < 3; ++L)
    for (int k = 0; k < 3; ++k) {
      Mat<3> Fp = F, Fm = F;
      Fp(k, L) += h;
      Fm(k, L) -= h;
      if (m.update(Fp, old_state, scratch, rp, Tangent::skip) != MaterialStatus::ok) return false;
      if (m.update(Fm, old_state, scratch, rm, Tangent::skip) != MaterialStatus::ok) return false;
      const Mat<3> dP = (rp.P - rm.P) / (2.0 * h);
      for (int J = 0; J < 3; ++J)
        for (int i = 0; i < 3; ++i) A_fd(i + 3 * J, k + 3 * L) = dP(i, J);
    }
  return true;
}

/// Largest entry-wise difference relative to the largest entry of the reference.
template <class DerivedA, class DerivedB>
double rel_max_error(const Eigen::MatrixBase<DerivedA>& a, const Eigen::MatrixBase<DerivedB>& ref) {
  return (a - ref).cwiseAbs().maxCoeff() / std::max(ref.cwiseAbs().maxCoeff(), 1e-300);
}

}  // namespace meld::test
