#pragma once
/// @file
/// Crisfield's energy line search along one Newton correction, with a bracket against step
/// lengths at which the material fails. The caller assembles; the search only chooses step lengths.

#include <algorithm>
#include <cmath>
#include <optional>

namespace meld {

/// Energy line search along a Newton correction `step` from the iterate `u_base` (Crisfield 1991,
/// Non-linear Finite Element Analysis of Solids and Structures, vol. 1): the out-of-balance work
/// @f[ G(s) = \mathrm{step} \cdot r(u_\mathrm{base} + s\,\mathrm{step}), \qquad r = f_\mathrm{ext} -
/// f_\mathrm{int} \text{ on the free DOFs}, @f] vanishes at the minimum of the potential energy along the
/// correction. A step length is accepted when @f$ |G(s)| \le \mathrm{ratio}\,|G(0)| @f$. Otherwise the next
/// one is the root of the secant through @f$ (0, G(0)) @f$ and @f$ (s, G(s)) @f$,
/// @f[ s' = s\,\frac{G(0)}{G(0) - G(s)}, @f]
/// clamped to @f$ [0.1\,s, 1] @f$; a step length at which a material point fails (or G is not
/// finite) is halved instead. The search keeps a bracket: the smallest failing step length and the
/// last working one. It never returns to a failing length (it bisects towards it), accepts a secant
/// step that would move the length by at most 5 %, and tries at most `max_trials` lengths per
/// correction; out of trials on a failing length it falls back to the last working one.
///
/// Use: restart() after each correction with G(0), assemble at `u_base + length() * step`, then ask
/// next() with the outcome; assemble again at the length it returns until it returns nothing.
class EnergyLineSearch {
 public:
  /// @param max_trials step lengths tried per correction after the full step (0: plain Newton,
  ///                   the full step always)
  /// @param ratio      accept a step length when |G(s)| <= ratio |G(0)|
  EnergyLineSearch(int max_trials, double ratio) : max_trials_(max_trials), ratio_(ratio) {}

  /// Start the search along a new correction at the full step s = 1; `g0` is G(0), the work of the
  /// residual the correction was solved for.
  void restart(double g0) {
    g0_ = g0;
    s_ = 1.0;
    s_fail_ = 2.0;
    s_ok_ = 0.0;
    trials_ = 0;
  }

  /// The current step length s (1 before any search).
  double length() const { return s_; }
  /// Step lengths tried after the full step along the current correction (the fall-back to the
  /// last working length not counted).
  int trials() const { return trials_; }

  /// After an assembly at length(): `admissible` when every material point succeeded there, `g`
  /// the work G(length()) (ignored when not admissible). Returns the step length to assemble at
  /// next, or nothing when the current one is accepted (by the energy criterion, because the secant
  /// would hardly move it, or because the trials are used up; the caller then deals with a failed
  /// assembly itself).
  std::optional<double> next(bool admissible, double g) {
    if (trials_ >= max_trials_) {
      // Out of trials on a failing step length: fall back to the last one that worked.
      if (!admissible && s_ok_ > 0.0 && s_ != s_ok_) return s_ = s_ok_;
      return std::nullopt;
    }
    const bool failed = !admissible || !std::isfinite(g);
    if (failed)
      s_fail_ = std::min(s_fail_, s_);
    else
      s_ok_ = s_;
    if (failed || std::abs(g) > ratio_ * std::abs(g0_)) {
      double s_new = failed ? 0.5 * s_ : s_ * g0_ / (g0_ - g);
      if (!std::isfinite(s_new) || s_new < 0.1 * s_ || s_new > 1.0)
        s_new = failed ? 0.5 * s_ : std::clamp(s_new, 0.1 * s_, 1.0);
      // Never return to a step length known to fail: bisect towards it instead.
      if (s_new >= s_fail_) s_new = 0.5 * (s_ + s_fail_);
      if (failed || std::abs(s_new - s_) > 0.05 * s_) {
        ++trials_;
        return s_ = s_new;
      }
    }
    return std::nullopt;
  }

 private:
  int max_trials_;
  double ratio_;
  double g0_ = 0.0;
  double s_ = 1.0;
  double s_fail_ = 2.0;  ///< smallest step length at which a material point failed (2: none yet)
  double s_ok_ = 0.0;    ///< last step length at which none did (0: none yet)
  int trials_ = 0;
};

}  // namespace meld
