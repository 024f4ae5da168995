#pragma once
/// @file
/// Weights evaluated on a packet of radii (an Eigen fixed-size array, one SIMD register), for the
/// vectorised per-node loops of the shape-function kernels. The default goes lane by lane through
/// the scalar WeightFunction interface; the splines have branch-free forms (Eigen 3.4's select()
/// is not vectorised, max() is) that equal their piecewise definitions:
///   cubic:   w = 4/3 (1-r)_+^3 - 2/3 (1-2r)_+^3,  w' = -4 (1-r)_+^2 + 4 (1-2r)_+^2
///   quartic: w = (1-r)_+^3 (1+3r),               w' = -12 r (1-r)_+^2
/// tests/approx/test_weight.cpp checks them against value() and slope().

#include <meld/approx/weight/cubic_spline.hpp>
#include <meld/approx/weight/quartic_spline.hpp>
#include <meld/core/concepts.hpp>

#include <Eigen/Core>

namespace meld::detail {

/// `w(r)` and `w'(r)` for every lane of `r` (radii >= 0).
template <WeightFunction W>
struct WeightPacket {
  template <int L>
  static void eval(const W& weight, const Eigen::Array<double, L, 1>& r, Eigen::Array<double, L, 1>& w,
                   Eigen::Array<double, L, 1>& dw) noexcept {
    for (int l = 0; l < L; ++l) {
      w[l] = weight.value(r[l]);
      dw[l] = weight.slope(r[l]);
    }
  }
};

template <>
struct WeightPacket<CubicSpline> {
  template <int L>
  static void eval(const CubicSpline&, const Eigen::Array<double, L, 1>& r, Eigen::Array<double, L, 1>& w,
                   Eigen::Array<double, L, 1>& dw) noexcept {
    const Eigen::Array<double, L, 1> a = (1.0 - r).max(0.0), b = (1.0 - 2.0 * r).max(0.0);
    const Eigen::Array<double, L, 1> a2 = a * a, b2 = b * b;
    w = (4.0 / 3.0) * a2 * a - (2.0 / 3.0) * b2 * b;
    dw = 4.0 * (b2 - a2);
  }
};

template <>
struct WeightPacket<QuarticSpline> {
  template <int L>
  static void eval(const QuarticSpline&, const Eigen::Array<double, L, 1>& r, Eigen::Array<double, L, 1>& w,
                   Eigen::Array<double, L, 1>& dw) noexcept {
    const Eigen::Array<double, L, 1> a = (1.0 - r).max(0.0);
    const Eigen::Array<double, L, 1> a2 = a * a;
    w = a2 * a * (1.0 + 3.0 * r);
    dw = -12.0 * r * a2;
  }
};

}  // namespace meld::detail
