#pragma once
/// @file
/// meld::SolverStatus: the outcome of a linear-solver call (concept meld::LinearSolver).

#include <string_view>

namespace meld {

/// Outcome of a linear-solver call.
enum class SolverStatus {
  ok,
  factorization_failed,  ///< singular or (for a Cholesky-type solver) indefinite matrix
  not_converged,         ///< an iterative solver hit its iteration limit
  invalid,               ///< wrong sizes or a call before factorize()
};

constexpr std::string_view to_string(SolverStatus s) noexcept {
  switch (s) {
    case SolverStatus::ok:
      return "ok";
    case SolverStatus::factorization_failed:
      return "factorization_failed";
    case SolverStatus::not_converged:
      return "not_converged";
    case SolverStatus::invalid:
      return "invalid";
  }
  return "unknown";
}

}  // namespace meld
