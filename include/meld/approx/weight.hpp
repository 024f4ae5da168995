#pragma once
/// @file
/// All weight functions, and the gradient of a radial weight in `Dim` dimensions.

#include <meld/approx/weight/cubic_spline.hpp>
#include <meld/approx/weight/gaussian.hpp>
#include <meld/approx/weight/quartic_spline.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/types.hpp>

namespace meld {

/// Weight and its gradient with respect to the evaluation point X, for a node at `X_I`:
/// @f[ r = |X - X_I| / d_I, \quad \nabla w = \frac{w'(r)}{r d_I^2} (X - X_I) @f]
/// At r = 0 the gradient is 0 (the limit; all meld weights have w'(0) = 0).
/// @param dx `X - X_I`; @param d the support radius `d_I > 0`; @param grad receives `grad w`.
template <int Dim, WeightFunction W>
double weight_gradient(const W& w, const Vec<Dim>& dx, double d, Vec<Dim>& grad) noexcept {
  const double dist = dx.norm();
  const double r = dist / d;
  if (r >= 1.0) {
    grad.setZero();
    return 0.0;
  }
  if (dist > 0.0)
    grad = (w.slope(r) / (dist * d)) * dx;
  else
    grad.setZero();
  return w.value(r);
}

}  // namespace meld
