#pragma once
/// @file
/// meld::detail::DirectSolver, the shared part of the linear-solver policies built on an Eigen
/// sparse solver (Eigen's own, and SuiteSparse's through Eigen's support modules): the Params and
/// their copy semantics, the symbolic analysis kept while the sparsity pattern is unchanged, the
/// BLAS thread guard, and failures reported as SolverStatus values, never by throwing. A policy
/// derives from it (CRTP) and customises it with a few static hooks (see DirectSolver). The
/// building blocks PatternKey and BlasThreads serve policies on other engines too.

#include <meld/core/solver_status.hpp>

#include <Eigen/SparseCore>

#include <type_traits>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace meld::detail {

/// Symbolic analysis once per pattern: re-analyse only when the pattern (sizes, nnz) changes.
struct PatternKey {
  Eigen::Index rows = -1, nnz = -1;
  const void* outer = nullptr;
  bool same(const Eigen::SparseMatrix<double>& K) const {
    return rows == K.rows() && nnz == K.nonZeros() && outer == static_cast<const void*>(K.outerIndexPtr());
  }
  void set(const Eigen::SparseMatrix<double>& K) {
    rows = K.rows();
    nnz = K.nonZeros();
    outer = K.outerIndexPtr();
  }
};

/// The OpenMP thread count for a scope, restored at its end: the SuiteSparse policies run their
/// BLAS calls single-threaded (OpenBLAS's OpenMP variant follows the OpenMP thread count; their
/// frontal and supernodal blocks are too small for threaded BLAS to pay, docs/benchmarks.md).
///
/// One thread also makes every OpenMP region inside the scope inactive (max-active-levels 0):
/// CHOLMOD's supernodal factorisation asks for 4 threads by its own `num_threads` clause, which
/// the thread count does not limit; on the 2-core machine with another job running, those threads
/// waited on each other for a third of the factorisation's wall time.
struct BlasThreads {
#if defined(MELD_HAVE_OPENMP)
  int saved = 0, saved_levels = -1;
  explicit BlasThreads(int n) {
    if (n > 0 && !omp_in_parallel()) {
      saved = omp_get_max_threads();
      omp_set_num_threads(n);
      if (n == 1) {
        saved_levels = omp_get_max_active_levels();
        omp_set_max_active_levels(0);
      }
    }
  }
  ~BlasThreads() {
    if (saved > 0) omp_set_num_threads(saved);
    if (saved_levels >= 0) omp_set_max_active_levels(saved_levels);
  }
#else
  explicit BlasThreads(int) {}
#endif
  BlasThreads(const BlasThreads&) = delete;
  BlasThreads& operator=(const BlasThreads&) = delete;
};

/// The Params of a policy that has nothing to set.
struct NoParams {};

/// The shared part of a linear-solver policy on an Eigen sparse solver `E` (analyzePattern /
/// factorize / solve / info), optionally with a second solver `Fallback` that takes over when the
/// first factorisation fails (CHOLMOD's LDL^T behind its LL^T).
///
/// - Params: held here; `params()` reads them. A member `blas_threads` (> 0) runs every call with
///   that many OpenMP threads (BlasThreads).
/// - Copies: a copy, by construction or assignment, has the same Params and no factorisation (the
///   Newton driver and HybridSolver copy solvers; a factorisation belongs to one matrix).
/// - Symbolic analysis: `analyze` always analyses; `factorize` re-analyses only when the pattern
///   changed (PatternKey).
/// - Statuses: a failed factorisation is `factorization_failed`, a solve before a successful
///   factorisation or with the wrong size `invalid`, a failed or non-finite solve
///   `Derived::failed_solve`.
///
/// Customisation points, static members of `Derived` that hide the defaults here (declare
/// `friend Base;` when they are private):
/// - `static void configure(Engine&, const Params&)`: apply the Params to the engine (at
///   construction and assignment); `static void configure_fallback(F&, const Params&)` the same
///   for the Fallback `F`.
/// - `static SolverStatus factorization_status(const Engine&)`: the status of the factorisation
///   just computed (default: `info_status`, the engine's `info()`; SimplicialLDLT adds a test for
///   zero pivots, a backend may tell a lack of memory from a singular matrix).
/// - `static bool use_fallback(const Params&)`: whether a failed factorisation is redone by the
///   Fallback (default: whenever there is one).
/// - `static constexpr SolverStatus failed_solve`: the status of a failed solve (an iterative
///   engine reports `not_converged`).
///
/// @tparam Derived  the policy (CRTP)
/// @tparam E        the Eigen sparse solver (`Engine` in the hooks)
/// @tparam P        the policy's Params (NoParams when there is nothing to set)
/// @tparam Fallback an Eigen sparse solver used when E's factorisation fails, or void
template <class Derived, class E, class P = NoParams, class Fallback = void>
class DirectSolver {
 public:
  using Params = P;

  DirectSolver() : DirectSolver(Params{}) {}
  explicit DirectSolver(const Params& p) : p_(p) { configure_all(); }
  DirectSolver(const DirectSolver& o) : DirectSolver(o.p_) {}
  DirectSolver& operator=(const DirectSolver& o) {
    p_ = o.p_;
    key_ = {};
    if constexpr (has_fallback) fallback_.key = {};
    factored_ = false;
    in_fallback_ = false;
    configure_all();
    return *this;
  }
  ~DirectSolver() = default;

  const Params& params() const { return p_; }

  SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    BlasThreads t(blas_threads());
    s_.analyzePattern(K);
    key_.set(K);
    return SolverStatus::ok;
  }
  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    BlasThreads t(blas_threads());
    in_fallback_ = false;
    factorize_with(s_, key_, K);
    auto st = Derived::factorization_status(s_);
    if constexpr (has_fallback) {
      if (st != SolverStatus::ok && Derived::use_fallback(p_)) {
        factorize_with(fallback_.solver, fallback_.key, K);
        st = info_status(fallback_.solver);
        in_fallback_ = st == SolverStatus::ok;
      }
    }
    factored_ = st == SolverStatus::ok;
    return st;
  }
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!factored_) return SolverStatus::invalid;
    BlasThreads t(blas_threads());
    if constexpr (has_fallback) {
      if (in_fallback_) return solve_with(fallback_.solver, b, x);
    }
    return solve_with(s_, b, x);
  }

 protected:
  using Engine = E;
  static constexpr bool has_fallback = !std::is_void_v<Fallback>;

  /// Whether the last factorisation succeeded (solve may be called).
  bool factored() const { return factored_; }
  /// Whether the last factorisation is the Fallback's.
  bool in_fallback() const { return in_fallback_; }
  const Engine& engine() const { return s_; }

  // The defaults of the customisation points.
  static void configure(Engine&, const Params&) {}
  template <class F>
  static void configure_fallback(F&, const Params&) {}
  static SolverStatus factorization_status(const Engine& s) { return info_status(s); }
  static bool use_fallback(const Params&) { return true; }
  static constexpr SolverStatus failed_solve = SolverStatus::factorization_failed;

  /// What the engine's `info()` says of its last factorisation.
  template <class S>
  static SolverStatus info_status(const S& s) {
    return s.info() == Eigen::Success ? SolverStatus::ok : SolverStatus::factorization_failed;
  }

 private:
  void configure_all() {
    Derived::configure(s_, p_);
    if constexpr (has_fallback) Derived::configure_fallback(fallback_.solver, p_);
  }
  int blas_threads() const {
    if constexpr (requires(const Params& q) { q.blas_threads; })
      return p_.blas_threads;
    else
      return 0;
  }
  template <class S>
  static void factorize_with(S& s, PatternKey& key, const Eigen::SparseMatrix<double>& K) {
    if (!key.same(K)) {
      s.analyzePattern(K);
      key.set(K);
    }
    s.factorize(K);
  }
  template <class S>
  static SolverStatus solve_with(S& s, const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (b.size() != s.rows()) return SolverStatus::invalid;
    x = s.solve(b);
    return (s.info() == Eigen::Success && x.allFinite()) ? SolverStatus::ok : Derived::failed_solve;
  }

  struct NoFallback {};
  template <class S>
  struct FallbackSolver {
    S solver;
    PatternKey key;  // its own symbolic analysis, done the first time it is needed
  };

  Params p_;
  Engine s_;
  PatternKey key_;
  [[no_unique_address]] std::conditional_t<has_fallback, FallbackSolver<Fallback>, NoFallback> fallback_;
  bool factored_ = false;
  bool in_fallback_ = false;
};

}  // namespace meld::detail
