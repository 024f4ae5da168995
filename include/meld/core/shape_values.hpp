#pragma once
/// @file
/// Result (and per-thread workspace) of one shape-function evaluation, shared by every
/// ShapeFunctionFamily. Storage grows to the largest support seen and is then reused, so a loop
/// over many evaluation points allocates nothing after the first few points.

#include <meld/core/types.hpp>

#include <algorithm>
#include <string_view>

namespace meld {

/// Outcome of a shape-function evaluation. Anything but `converged` means N and grad N must not be
/// used; the caller decides (cut back, refine, or raise meld::Error with the point's location).
enum class ShapeStatus {
  converged,      ///< N and grad N are valid.
  too_few_nodes,  ///< fewer than Dim + 1 nodes with a non-zero weight/prior.
  outside_hull,   ///< the point lies outside the convex hull of the support (max-ent diverges).
  singular,       ///< singular moment matrix / Hessian: collinear or coplanar support nodes.
  not_converged,  ///< the iteration hit its limit without meeting the tolerance.
  invalid_input,  ///< a non-finite coordinate or radius, or a support radius <= 0 (nothing was computed).
  non_finite,     ///< the computed N or grad N holds a NaN or an infinity.
  inaccurate,     ///< N or grad N misses partition of unity or linear reproduction by more than
                  ///< shape_consistency_tolerance (docs/concepts.md#shapefunctionfamily).
};

/// Tolerance of the consistency check that every family runs before it reports `converged`:
/// with `R` the largest distance from the point to a node with `N_a != 0`,
/// `|sum N_a - 1|`, `|sum N_a (X_a - x)| / R`, `R |sum grad N_a|` and
/// `|sum (X_a - x) (x) grad N_a - I|` (max norms) must all be at most this
/// (docs/concepts.md#shapefunctionfamily says why this value).
inline constexpr double shape_consistency_tolerance = 1e-10;

/// Human-readable name of a status, as written to CSV files and error messages.
constexpr std::string_view to_string(ShapeStatus s) noexcept {
  switch (s) {
    case ShapeStatus::converged:
      return "converged";
    case ShapeStatus::too_few_nodes:
      return "too_few_nodes";
    case ShapeStatus::outside_hull:
      return "outside_hull";
    case ShapeStatus::singular:
      return "singular";
    case ShapeStatus::not_converged:
      return "not_converged";
    case ShapeStatus::invalid_input:
      return "invalid_input";
    case ShapeStatus::non_finite:
      return "non_finite";
    case ShapeStatus::inaccurate:
      return "inaccurate";
  }
  return "unknown";
}

/// Shape-function values `N` (n) and gradients `grad N` (Dim x n, column a = grad N_a) at one
/// point, plus diagnostics. The scratch members belong to the family that fills the object; users
/// read `N()`, `dN()`, `status`, `iterations` and `lambda`.
template <int Dim>
struct ShapeValues {
  ShapeStatus status = ShapeStatus::not_converged;
  int n = 0;                           ///< number of support nodes of the last evaluation
  int iterations = 0;                  ///< Newton iterations (max-ent); 0 for MLS
  Vec<Dim> lambda = Vec<Dim>::Zero();  ///< max-ent Lagrange multipliers at the solution

  /// `N_a`, a = 0..n-1.
  auto N() { return values_.head(n); }
  auto N() const { return values_.head(n); }
  /// `grad N_a` as column a of a `Dim x n` block.
  auto dN() { return grads_.leftCols(n); }
  auto dN() const { return grads_.leftCols(n); }

  /// Make room for supports of up to `cap` nodes (never shrinks) and set `n`.
  void resize(int n_nodes) {
    n = n_nodes;
    if (values_.size() < n_nodes) {
      const Eigen::Index cap = std::max<Eigen::Index>(n_nodes, 2 * values_.size());
      values_.resize(cap);
      grads_.resize(Dim, cap);
      scratch_v.resize(cap, 4);
      scratch_m.resize(Dim, 3 * cap);
    }
  }
  Eigen::Index capacity() const { return values_.size(); }

  // Family-owned scratch: n x 4 scalars and Dim x 3n vectors, valid after resize().
  Eigen::Matrix<double, Eigen::Dynamic, 4> scratch_v;
  PointMatrix<Dim> scratch_m;

 private:
  Eigen::VectorXd values_;
  PointMatrix<Dim> grads_;
};

}  // namespace meld
