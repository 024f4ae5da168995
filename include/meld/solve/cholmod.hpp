#pragma once
/// @file
/// meld::Cholmod, the linear-solver policy on SuiteSparse CHOLMOD (through Eigen's CholmodSupport).
/// Optional: it is declared where MELD_HAVE_CHOLMOD is defined, which the CMake target
/// meld::cholmod does (`find_package(meld COMPONENTS cholmod)`) along with CHOLMOD's include path
/// and libraries; elsewhere this header is empty, so it may be included unconditionally.

#if defined(MELD_HAVE_CHOLMOD)

#include <meld/core/concepts.hpp>
#include <meld/solve/direct_solver.hpp>

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCore>

#include <string_view>

namespace meld {

/// Parameters of meld::Cholmod.
struct CholmodParams {
  int blas_threads = 1;             ///< OpenMP threads while CHOLMOD runs (0: leave the count alone)
  bool indefinite_fallback = true;  ///< LDL^T when LL^T finds the matrix not positive definite
  /// Order with both AMD and METIS (nested dissection) and keep the one with less fill; false:
  /// CHOLMOD's default (AMD, METIS only when AMD's fill is very large). On the 3905-node plate
  /// METIS wins and each factorisation is about 20 % cheaper, for 35 ms more per analysis.
  bool try_metis = true;
};

/// Supernodal LL^T from SuiteSparse CHOLMOD (through Eigen's CholmodSupport), when present. Past a
/// limit point the tangent is indefinite and LL^T breaks down: with `indefinite_fallback` (default)
/// that factorisation is redone as CHOLMOD's simplicial LDL^T (no square roots, negative pivots
/// allowed; its own symbolic analysis, done the first time it is needed) and `indefinite()` says so;
/// without it, or when LDL^T breaks down too, the failure is reported.
class Cholmod : public detail::DirectSolver<
                    Cholmod, Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower>,
                    CholmodParams, Eigen::CholmodSimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower>> {
 public:
  static constexpr std::string_view name = "cholmod";
  static constexpr bool symmetric_only = true;
  using DirectSolver::DirectSolver;

  /// Whether the last factorisation was the LDL^T of an indefinite matrix.
  bool indefinite() const { return in_fallback(); }

 private:
  friend DirectSolver;
  static bool use_fallback(const Params& p) { return p.indefinite_fallback; }
  static void configure(Engine& s, const Params& p) {
    quiet(s.cholmod());
    if (p.try_metis) {
      // CHOLMOD keeps the ordering with the smallest factor; a method it was built without fails
      // and is skipped.
      s.cholmod().nmethods = 2;
      s.cholmod().method[0].ordering = CHOLMOD_AMD;
      s.cholmod().method[1].ordering = CHOLMOD_METIS;
    }
  }
  template <class F>
  static void configure_fallback(F& s, const Params&) {
    quiet(s.cholmod());
  }
  // CHOLMOD prints its warnings ("matrix not positive definite") to stdout by default; a failure
  // is a status here, and a library prints nothing.
  static void quiet(cholmod_common& c) { c.print = 0; }
};

static_assert(LinearSolver<Cholmod>);

}  // namespace meld

#endif  // MELD_HAVE_CHOLMOD
