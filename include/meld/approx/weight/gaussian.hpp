#pragma once
/// @file
/// Truncated Gaussian weight.

#include <meld/core/error.hpp>

#include <cmath>
#include <string_view>

namespace meld {

/// Truncated Gaussian kernel with shape parameter `alpha` (`r/alpha` is the Gaussian argument).
/// `shifted = true` (default) subtracts the value at r = 1 so the weight is C0 at the support edge:
/// @f[ w(r) = \frac{e^{-(r/\alpha)^2} - e^{-1/\alpha^2}}{1 - e^{-1/\alpha^2}}, \quad r \le 1. @f]
/// `shifted = false` gives @f$ w = e^{-(r/\alpha)^2} @f$ cut at r = 1: as a max-ent prior it is the
/// Gaussian prior of local max-ent (Arroyo & Ortiz 2006) with @f$\beta_a = 1/(\alpha d_a)^2@f$.
struct Gaussian {
  struct Params {
    double alpha = 0.4;
    bool shifted = true;
  };
  static constexpr std::string_view name = "gaussian";

  Gaussian() : Gaussian(Params{}) {}
  explicit Gaussian(Params p) : params_(p) {
    if (!(p.alpha > 0.0) || !std::isfinite(p.alpha))
      raise("Gaussian weight: alpha must be positive and finite, got ", p.alpha);
    inv_a2_ = 1.0 / (p.alpha * p.alpha);
    tail_ = p.shifted ? std::exp(-inv_a2_) : 0.0;
    scale_ = 1.0 / (1.0 - tail_);
  }

  double value(double r) const noexcept {
    if (r >= 1.0) return 0.0;
    return (std::exp(-r * r * inv_a2_) - tail_) * scale_;
  }
  /// dw/dr = -2 r / alpha^2 exp(-(r/alpha)^2) * scale.
  double slope(double r) const noexcept {
    if (r >= 1.0) return 0.0;
    return -2.0 * r * inv_a2_ * std::exp(-r * r * inv_a2_) * scale_;
  }
  const Params& params() const noexcept { return params_; }

 private:
  Params params_;
  double inv_a2_ = 0.0, tail_ = 0.0, scale_ = 1.0;
};

}  // namespace meld
