#pragma once
/// @file
/// Cubic-spline weight (the default prior of max-ent and the default MLS weight).

#include <string_view>

namespace meld {

/// Cubic spline kernel on `r in [0, 1]`:
/// @f[ w(r) = \begin{cases} 2/3 - 4r^2 + 4r^3 & r \le 1/2
///     \\ 4/3 - 4r + 4r^2 - (4/3) r^3 & 1/2 < r \le 1 \\ 0 & r > 1 \end{cases} @f]
/// C2 at r = 1/2 and r = 1. Belytschko, Lu & Gu (1994).
struct CubicSpline {
  struct Params {};
  static constexpr std::string_view name = "cubic";

  CubicSpline() = default;
  explicit CubicSpline(Params) {}

  // The outer branch is evaluated in its factored form 4/3 (1-r)^3: the expanded polynomial
  // cancels near r = 1 and went (slightly) negative there.
  double value(double r) const noexcept {
    if (r <= 0.5) return 2.0 / 3.0 + r * r * (-4.0 + 4.0 * r);
    if (r < 1.0) {
      const double s = 1.0 - r;
      return (4.0 / 3.0) * s * s * s;
    }
    return 0.0;
  }
  /// dw/dr; the outer branch is -4 (1-r)^2.
  double slope(double r) const noexcept {
    if (r <= 0.5) return r * (-8.0 + 12.0 * r);
    if (r < 1.0) {
      const double s = 1.0 - r;
      return -4.0 * s * s;
    }
    return 0.0;
  }
};

}  // namespace meld
