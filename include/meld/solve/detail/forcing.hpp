#pragma once
/// @file
/// meld::detail::ForcingTerm: the Eisenstat-Walker tolerance of the inexact Newton solves that the
/// Krylov-based linear-solver policies (meld::Petsc's gamg and hypre, meld::CholmodGmres) use, so
/// that an early Newton iteration is not solved to more digits than it needs and the quadratic tail
/// still is (docs/design.md#petsc).

#include <algorithm>

namespace meld::detail {

/// The tolerance of the k-th solve: `clamp(0.9 (|b_k| / |b_{k-1}|)^2, rtol, rtol_max)` (Eisenstat and
/// Walker 1996, choice 2 with gamma 0.9 and alpha 2), `rtol_max` for the first solve after a reset
/// (nothing to compare with), `rtol` without forcing. `b_{k-1}` is the right-hand side of the last
/// solve that succeeded.
struct ForcingTerm {
  double previous = 0.0;  ///< |b| of the last successful solve; 0: none since the last reset

  double tolerance(double bnorm, double rtol, double rtol_max, bool forcing) const {
    if (!forcing) return rtol;
    if (!(previous > 0.0)) return std::max(rtol, rtol_max);
    const double ratio = bnorm / previous;
    return std::clamp(0.9 * ratio * ratio, rtol, std::max(rtol, rtol_max));
  }
  void accepted(double bnorm) { previous = bnorm; }
  void reset() { previous = 0.0; }
};

}  // namespace meld::detail
