#pragma once
/// @file
/// meld::SolverStatus: the outcome of a linear-solver call (concept meld::LinearSolver).

#include <string>
#include <string_view>

namespace meld {

/// Outcome of a linear-solver call.
enum class SolverStatus {
  ok,
  factorization_failed,  ///< singular or (for a Cholesky-type solver) indefinite matrix
  not_converged,         ///< an iterative solver hit its iteration limit
  invalid,               ///< wrong sizes or a call before factorize()
  /// the backend ran out of memory (or of its integer workspace): not a property of the matrix,
  /// so a smaller load step cannot help; the Newton driver stops with an error instead of cutting back
  out_of_memory,
};

/// Whether a failure with status `s` may go away with a smaller load step (a singular or
/// indefinite tangent, an iterative solve that did not converge): false for out_of_memory and
/// invalid, which a cut-back would only repeat.
constexpr bool cut_back_may_help(SolverStatus s) noexcept {
  return s == SolverStatus::factorization_failed || s == SolverStatus::not_converged;
}

namespace detail {
/// The name of a status and what it means, one place for both.
struct SolverStatusText {
  std::string_view name, meaning;
};
constexpr SolverStatusText solver_status_text(SolverStatus s) noexcept {
  switch (s) {
    case SolverStatus::ok:
      return {"ok", ""};
    case SolverStatus::factorization_failed:
      return {"factorization_failed", "the tangent is singular, or indefinite for a Cholesky-type solver"};
    case SolverStatus::not_converged:
      return {"not_converged", "the iterative solve reached its iteration limit or diverged"};
    case SolverStatus::invalid:
      return {"invalid", "a solve before a successful factorisation, or vectors of the wrong size"};
    case SolverStatus::out_of_memory:
      return {"out_of_memory", "the factorisation needs more memory than the backend could get"};
  }
  return {"unknown", ""};
}
}  // namespace detail

constexpr std::string_view to_string(SolverStatus s) noexcept { return detail::solver_status_text(s).name; }

/// `to_string(s)` followed by what it means, in parentheses, for failure messages.
inline std::string describe(SolverStatus s) {
  const auto t = detail::solver_status_text(s);
  std::string text(t.name);
  if (!t.meaning.empty()) text.append(" (").append(t.meaning).append(")");
  return text;
}

}  // namespace meld
