#pragma once
/// @file
/// Axis-aligned bounding boxes in `Dim` dimensions.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>

#include <cmath>

namespace meld {

/// An axis-aligned box `[lo, hi]` in `Dim` dimensions. A box is valid when `lo < hi` in every
/// coordinate; `volume()` is its area in 2D.
/// @tparam Dim 2 or 3
template <int Dim>
struct Box {
  static_assert(is_supported_dim<Dim>, "meld::Box: Dim must be 2 or 3");

  Vec<Dim> lo = Vec<Dim>::Zero();  ///< lower corner
  Vec<Dim> hi = Vec<Dim>::Ones();  ///< upper corner

  /// `hi - lo`.
  Vec<Dim> extent() const { return hi - lo; }
  /// Length of the diagonal, `|hi - lo|`.
  double diagonal() const { return (hi - lo).norm(); }
  /// Centre `(lo + hi) / 2`.
  Vec<Dim> center() const { return 0.5 * (lo + hi); }
  /// Volume (area in 2D), `prod(hi - lo)`; not meaningful for an invalid box.
  double volume() const { return (hi - lo).prod(); }
  /// True when `lo < hi` in every coordinate and both corners are finite.
  bool valid() const { return lo.allFinite() && hi.allFinite() && (lo.array() < hi.array()).all(); }

  /// True when `x` lies in the box grown by `tol` on every side (`tol = 0`: the closed box).
  bool contains(const Vec<Dim>& x, double tol = 0.0) const {
    return (x.array() >= lo.array() - tol).all() && (x.array() <= hi.array() + tol).all();
  }

  /// The smallest box around the columns of `pts` (`Dim x n`, n >= 1), grown on every side by
  /// `relative_pad` times the diagonal of that tight box. A flat or single-point cloud gives an
  /// invalid box unless padded; a zero-diagonal cloud stays a point whatever the pad.
  static Box around(const PointMatrix<Dim>& pts, double relative_pad = 0.0) {
    if (pts.cols() == 0) raise("Box::around: the point set is empty");
    if (!(relative_pad >= 0.0) || !std::isfinite(relative_pad))
      raise("Box::around: relative_pad is ", relative_pad, ", expected a finite number >= 0");
    Box b;
    b.lo = pts.rowwise().minCoeff();
    b.hi = pts.rowwise().maxCoeff();
    const double pad = relative_pad * b.diagonal();
    b.lo.array() -= pad;
    b.hi.array() += pad;
    return b;
  }
};

}  // namespace meld
