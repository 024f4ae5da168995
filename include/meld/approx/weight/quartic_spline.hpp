#pragma once
/// @file
/// Quartic-spline weight.

#include <string_view>

namespace meld {

/// Quartic spline kernel @f[ w(r) = 1 - 6r^2 + 8r^3 - 3r^4, \quad r \le 1 @f], 0 beyond; C2 at r = 1.
struct QuarticSpline {
  struct Params {};
  static constexpr std::string_view name = "quartic";

  QuarticSpline() = default;
  explicit QuarticSpline(Params) {}

  /// Evaluated as (1-r)^3 (1+3r): the expanded polynomial cancels near r = 1 and went (slightly)
  /// negative there.
  double value(double r) const noexcept {
    if (r >= 1.0) return 0.0;
    const double s = 1.0 - r;
    return s * s * s * (1.0 + 3.0 * r);
  }
  /// dw/dr = -12 r + 24 r^2 - 12 r^3 = -12 r (1 - r)^2.
  double slope(double r) const noexcept {
    if (r >= 1.0) return 0.0;
    const double s = 1.0 - r;
    return -12.0 * r * s * s;
  }
};

}  // namespace meld
