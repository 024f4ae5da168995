#pragma once
/// @file
/// The two checks every shape-function family runs (docs/concepts.md#shapefunctionfamily): its
/// input before any arithmetic, and its output before it reports ShapeStatus::converged.

#include <meld/core/shape_values.hpp>
#include <meld/core/types.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>

namespace meld::detail {

/// True when `x`, every node coordinate and every radius is finite and every radius is positive.
/// Runs before any arithmetic on the input, so a NaN never reaches a comparison or a cast.
template <int Dim>
bool valid_shape_input(const Vec<Dim>& x, const Eigen::Ref<const PointMatrix<Dim>>& nodes,
                       const Eigen::Ref<const Eigen::VectorXd>& radii) noexcept {
  // v * 0 is 0 for a finite v and NaN otherwise, so one vectorised sum tests every entry; the
  // radii are known finite before their minimum is taken (a min over NaN is unspecified).
  const Eigen::Index n = nodes.cols();
  if (!x.allFinite() || radii.size() != n) return false;
  double zero = 0.0;
  if (nodes.outerStride() == Dim)
    zero = (Eigen::Map<const Eigen::ArrayXd>(nodes.data(), Dim * n) * 0.0).sum();
  else
    zero = (nodes.array() * 0.0).sum();
  zero += (radii.array() * 0.0).sum();
  return zero == 0.0 && (n == 0 || radii.minCoeff() > 0.0);
}

/// The sums of the consistency check, in any consistent length unit (the families use their
/// scaled coordinates `y_a = (X_a - x) / s` and `s grad N_a`):
/// `sum N_a`, `sum N_a y_a`, `sum grad N_a`, `M = sum y_a (x) grad N_a` (`M(i, j) = sum y_i g_j`).
template <int Dim>
struct ConsistencySums {
  double sum = 0.0;
  Vec<Dim> lin = Vec<Dim>::Zero();
  Vec<Dim> gsum = Vec<Dim>::Zero();
  Mat<Dim> M = Mat<Dim>::Zero();
};

/// The verdict on the sums (docs/concepts.md#shapefunctionfamily). With `R` the largest distance
/// from `x` to a support node of non-zero weight, in the unit of the sums:
///   |sum N_a - 1| <= tol,  |sum N_a (X_a - x)| <= tol R,
/// and with gradients (`Grad`)
///   R |sum grad N_a| <= tol,  |M - I| <= tol,
/// every norm the largest component. On a hull face of max-ent (`face`) grad N is the surface
/// gradient and M is the orthogonal projector onto the face instead of I: then M must be symmetric
/// and idempotent to tol. A sum is finite exactly when every term is (or a product overflowed,
/// which is as bad), so one test of the sums stands for a test of every entry.
/// @return ShapeStatus::converged, ShapeStatus::non_finite (a NaN or an infinity in N or grad N)
///         or ShapeStatus::inaccurate
template <int Dim, bool Grad>
ShapeStatus judge_consistency(const ConsistencySums<Dim>& c, double R, bool face = false,
                              double tol = shape_consistency_tolerance) noexcept {
  bool finite = std::isfinite(c.sum) && c.lin.allFinite();
  if constexpr (Grad) finite = finite && c.gsum.allFinite() && c.M.allFinite();
  if (!finite) return ShapeStatus::non_finite;
  if (!(std::abs(c.sum - 1.0) <= tol) || !(c.lin.cwiseAbs().maxCoeff() <= tol * R))
    return ShapeStatus::inaccurate;
  if constexpr (Grad) {
    if (!(R * c.gsum.cwiseAbs().maxCoeff() <= tol)) return ShapeStatus::inaccurate;
    if (!((c.M - Mat<Dim>::Identity()).cwiseAbs().maxCoeff() <= tol)) {
      if (!face) return ShapeStatus::inaccurate;
      const double asym = (c.M - c.M.transpose()).cwiseAbs().maxCoeff();
      const double idem = (c.M * c.M - c.M).cwiseAbs().maxCoeff();
      if (!(asym <= tol && idem <= tol)) return ShapeStatus::inaccurate;
    }
  }
  return ShapeStatus::converged;
}

/// The consistency check of `out` against the nodes it was computed for, summed afresh in
/// coordinates relative to `x` (a cloud far from the origin is checked as accurately as one
/// around it). The families fuse the sums into their last pass instead and call this only on
/// their rare paths (max-ent on a hull face). `R` as in judge_consistency().
template <int Dim, bool Grad>
ShapeStatus check_shape_functions(const Vec<Dim>& x, const Eigen::Ref<const PointMatrix<Dim>>& nodes,
                                  const ShapeValues<Dim>& out, double R, bool face = false,
                                  double tol = shape_consistency_tolerance) noexcept {
  ConsistencySums<Dim> c;
  const auto N = out.N();
  for (int a = 0; a < out.n; ++a) {
    const Vec<Dim> y = nodes.col(a) - x;
    c.sum += N[a];
    c.lin += N[a] * y;
    if constexpr (Grad) {
      const Vec<Dim> g = out.dN().col(a);
      c.gsum += g;
      c.M.noalias() += y * g.transpose();
    }
  }
  return judge_consistency<Dim, Grad>(c, R, face, tol);
}

}  // namespace meld::detail
