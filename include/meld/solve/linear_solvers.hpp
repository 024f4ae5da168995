#pragma once
/// @file
/// Linear-solver policies (concept meld::LinearSolver) over Eigen's sparse solvers. Each keeps its
/// symbolic analysis while the sparsity pattern is unchanged and reports a failed factorisation
/// or solve as a status, never by throwing.

#include <meld/core/concepts.hpp>
#include <meld/core/types.hpp>

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include <concepts>
#include <string_view>

#if defined(MELD_HAVE_CHOLMOD)
#include <Eigen/CholmodSupport>
#endif
#if defined(MELD_HAVE_UMFPACK)
#include <Eigen/UmfPackSupport>
#endif
#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace meld {

namespace detail {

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

template <class Eigen_solver>
SolverStatus direct_factorize(Eigen_solver& s, PatternKey& key, const Eigen::SparseMatrix<double>& K) {
  if (!key.same(K)) {
    s.analyzePattern(K);
    key.set(K);
  }
  s.factorize(K);
  return s.info() == Eigen::Success ? SolverStatus::ok : SolverStatus::factorization_failed;
}

/// The OpenMP thread count for a scope, restored at its end: the SuiteSparse policies run their
/// BLAS calls single-threaded (OpenBLAS's OpenMP variant follows the OpenMP thread count; their
/// frontal and supernodal blocks are too small for threaded BLAS to pay, docs/benchmarks.md).
struct BlasThreads {
#if defined(MELD_HAVE_OPENMP)
  int saved = 0;
  explicit BlasThreads(int n) {
    if (n > 0 && !omp_in_parallel()) {
      saved = omp_get_max_threads();
      omp_set_num_threads(n);
    }
  }
  ~BlasThreads() {
    if (saved > 0) omp_set_num_threads(saved);
  }
#else
  explicit BlasThreads(int) {}
#endif
  BlasThreads(const BlasThreads&) = delete;
  BlasThreads& operator=(const BlasThreads&) = delete;
};

/// Shared part of the direct solvers: symbolic analysis kept while the pattern is unchanged, a
/// copy starts without a factorisation, failures are statuses; `blas_threads_` > 0 runs every call
/// with that many OpenMP threads (BlasThreads).
template <class EigenSolver>
class DirectSolver {
 public:
  DirectSolver() = default;
  DirectSolver(const DirectSolver& o) : blas_threads_(o.blas_threads_) {}
  DirectSolver& operator=(const DirectSolver& o) {
    key_ = {};
    factored_ = false;
    blas_threads_ = o.blas_threads_;
    return *this;
  }

  SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    BlasThreads t(blas_threads_);
    s_.analyzePattern(K);
    key_.set(K);
    return SolverStatus::ok;
  }
  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    BlasThreads t(blas_threads_);
    const auto st = direct_factorize(s_, key_, K);
    factored_ = st == SolverStatus::ok;
    return st;
  }
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!factored_ || b.size() != s_.rows()) return SolverStatus::invalid;
    BlasThreads t(blas_threads_);
    x = s_.solve(b);
    return (s_.info() == Eigen::Success && x.allFinite()) ? SolverStatus::ok
                                                          : SolverStatus::factorization_failed;
  }

 protected:
  EigenSolver s_;
  PatternKey key_;
  bool factored_ = false;
  int blas_threads_ = 0;
};

}  // namespace detail

/// Sparse LDL^T (Eigen SimplicialLDLT, AMD ordering): the default. Copes with the symmetric
/// indefinite tangents past a limit point; reports a zero pivot as factorization_failed.
class SimplicialLDLT {
 public:
  struct Params {};
  static constexpr std::string_view name = "ldlt";
  static constexpr bool symmetric_only = true;
  SimplicialLDLT() = default;
  explicit SimplicialLDLT(Params) {}
  SimplicialLDLT(const SimplicialLDLT&) {}
  SimplicialLDLT& operator=(const SimplicialLDLT&) {
    key_ = {};
    return *this;
  }

  SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    s_.analyzePattern(K);
    key_.set(K);
    return SolverStatus::ok;
  }
  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    auto st = detail::direct_factorize(s_, key_, K);
    if (st == SolverStatus::ok) {
      // Eigen reports success with exact zero pivots; treat a vanishing pivot as singular.
      const auto& D = s_.vectorD();
      const double scale = D.cwiseAbs().maxCoeff();
      if (!(D.cwiseAbs().minCoeff() > 1e-14 * scale)) st = SolverStatus::factorization_failed;
    }
    factored_ = st == SolverStatus::ok;
    return st;
  }
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!factored_ || b.size() != s_.rows()) return SolverStatus::invalid;
    x = s_.solve(b);
    return x.allFinite() ? SolverStatus::ok : SolverStatus::factorization_failed;
  }
  /// Number of negative pivots of the last factorisation (the tangent's negative eigenvalues).
  Eigen::Index negative_pivots() const { return factored_ ? (s_.vectorD().array() < 0.0).count() : -1; }

 private:
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>> s_;
  detail::PatternKey key_;
  bool factored_ = false;
};

/// Sparse LU (Eigen SparseLU, COLAMD ordering): for the unsymmetric F-bar and VCI tangents.
class SparseLU
    : public detail::DirectSolver<Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>>> {
 public:
  struct Params {};
  static constexpr std::string_view name = "lu";
  static constexpr bool symmetric_only = false;
  SparseLU() = default;
  explicit SparseLU(Params) {}
};

/// Conjugate gradients with an incomplete-Cholesky preconditioner (Eigen IncompleteCholesky).
/// For symmetric positive-definite tangents (elastic and moderately plastic states).
class ConjugateGradient {
 public:
  struct Params {
    double tolerance = 1e-10;  ///< relative residual
    int max_iterations = 5000;
  };
  static constexpr std::string_view name = "cg";
  static constexpr bool symmetric_only = true;
  ConjugateGradient() : ConjugateGradient(Params{}) {}
  explicit ConjugateGradient(Params p) : p_(p) { configure(); }
  ConjugateGradient(const ConjugateGradient& o) : p_(o.p_) { configure(); }
  ConjugateGradient& operator=(const ConjugateGradient& o) {
    p_ = o.p_;
    key_ = {};
    configure();
    return *this;
  }

  SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    s_.analyzePattern(K);
    key_.set(K);
    return SolverStatus::ok;
  }
  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    if (!key_.same(K)) analyze(K);
    s_.factorize(K);
    factored_ = s_.info() == Eigen::Success;
    return factored_ ? SolverStatus::ok : SolverStatus::factorization_failed;
  }
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!factored_ || b.size() != s_.rows()) return SolverStatus::invalid;
    x = s_.solve(b);
    iterations_ = static_cast<int>(s_.iterations());
    if (s_.info() != Eigen::Success || !x.allFinite()) return SolverStatus::not_converged;
    return SolverStatus::ok;
  }
  int iterations() const { return iterations_; }

 private:
  void configure() {
    s_.setTolerance(p_.tolerance);
    s_.setMaxIterations(p_.max_iterations);
  }
  Params p_;
  Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper,
                           Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::AMDOrdering<int>>>
      s_;
  detail::PatternKey key_;
  bool factored_ = false;
  int iterations_ = 0;
};

#if defined(MELD_HAVE_CHOLMOD)
/// Supernodal LL^T from SuiteSparse CHOLMOD (through Eigen's CholmodSupport), when present. Past a
/// limit point the tangent is indefinite and LL^T breaks down: with `indefinite_fallback` (default)
/// that factorisation is redone as CHOLMOD's simplicial LDL^T (no square roots, negative pivots
/// allowed; its own symbolic analysis, done the first time it is needed) and `indefinite()` says so;
/// without it, or when LDL^T breaks down too, the failure is reported.
class Cholmod
    : public detail::DirectSolver<Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower>> {
 public:
  struct Params {
    int blas_threads = 1;             ///< OpenMP threads while CHOLMOD runs (0: leave the count alone)
    bool indefinite_fallback = true;  ///< LDL^T when LL^T finds the matrix not positive definite
    /// Order with both AMD and METIS (nested dissection) and keep the one with less fill; false:
    /// CHOLMOD's default (AMD, METIS only when AMD's fill is very large). On the 3905-node plate
    /// METIS wins and each factorisation is about 20 % cheaper, for 35 ms more per analysis.
    bool try_metis = true;
  };
  static constexpr std::string_view name = "cholmod";
  static constexpr bool symmetric_only = true;
  Cholmod() : Cholmod(Params{}) {}
  explicit Cholmod(Params p) : p_(p) { configure(); }
  Cholmod(const Cholmod& o) : DirectSolver(o), p_(o.p_) { configure(); }
  Cholmod& operator=(const Cholmod& o) {
    DirectSolver::operator=(o);
    p_ = o.p_;
    ldlt_key_ = {};
    indefinite_ = false;
    configure();
    return *this;
  }

  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    indefinite_ = false;
    auto st = DirectSolver::factorize(K);
    if (st == SolverStatus::ok || !p_.indefinite_fallback) return st;
    detail::BlasThreads t(blas_threads_);
    st = detail::direct_factorize(ldlt_, ldlt_key_, K);
    indefinite_ = st == SolverStatus::ok;
    return st;
  }
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!indefinite_) return DirectSolver::solve(b, x);
    if (b.size() != ldlt_.rows()) return SolverStatus::invalid;
    detail::BlasThreads t(blas_threads_);
    x = ldlt_.solve(b);
    return (ldlt_.info() == Eigen::Success && x.allFinite()) ? SolverStatus::ok
                                                             : SolverStatus::factorization_failed;
  }
  /// Whether the last factorisation was the LDL^T of an indefinite matrix.
  bool indefinite() const { return indefinite_; }

 private:
  void configure() {
    blas_threads_ = p_.blas_threads;
    if (p_.try_metis) {
      // CHOLMOD keeps the ordering with the smallest factor; a method it was built without fails
      // and is skipped.
      s_.cholmod().nmethods = 2;
      s_.cholmod().method[0].ordering = CHOLMOD_AMD;
      s_.cholmod().method[1].ordering = CHOLMOD_METIS;
    }
  }
  Params p_;
  Eigen::CholmodSimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower> ldlt_;
  detail::PatternKey ldlt_key_;
  bool indefinite_ = false;
};
#endif

#if defined(MELD_HAVE_UMFPACK)
/// Multifrontal sparse LU from SuiteSparse UMFPACK (through Eigen's UmfPackSupport), when present:
/// the same systems as meld::SparseLU (unsymmetric, indefinite); its dense frontal kernels run on
/// BLAS. The tangents are structurally symmetric with a non-zero diagonal, so the symmetric strategy
/// (AMD on A + A^T, diagonal pivots preferred) is the default; UMFPACK's automatic choice may take
/// the unsymmetric one (COLAMD) on the VCI tangent of an EFG zone, with several times the fill.
/// With OpenMP, UMFPACK runs with `blas_threads` OpenMP threads (detail::BlasThreads): on the 2-core
/// machine two BLAS threads made the factorisation of the plate's refined stage 2-3 times slower.
class Umfpack : public detail::DirectSolver<Eigen::UmfPackLU<Eigen::SparseMatrix<double>>> {
 public:
  struct Params {
    bool symmetric_strategy = true;  ///< false: UMFPACK_STRATEGY_AUTO
    int blas_threads = 1;            ///< OpenMP threads while UMFPACK runs (0: leave the count alone)
    /// UMFPACK's iterative refinement steps per solve (its own default is 2). Newton corrects an
    /// inexact solve in its next iteration, and on the footing's refined EFG tangent (5,579
    /// equations) the solve is accurate to 1e-15 without refinement, which made it 5 times slower.
    int refinement_steps = 0;
  };
  static constexpr std::string_view name = "umfpack";
  static constexpr bool symmetric_only = false;
  Umfpack() : Umfpack(Params{}) {}
  explicit Umfpack(Params p) : p_(p) { configure(); }
  Umfpack(const Umfpack& o) : DirectSolver(o), p_(o.p_) { configure(); }
  Umfpack& operator=(const Umfpack& o) {
    DirectSolver::operator=(o);
    p_ = o.p_;
    configure();
    return *this;
  }

 private:
  void configure() {
    blas_threads_ = p_.blas_threads;
    s_.umfpackControl()(UMFPACK_STRATEGY) =
        p_.symmetric_strategy ? UMFPACK_STRATEGY_SYMMETRIC : UMFPACK_STRATEGY_AUTO;
    s_.umfpackControl()(UMFPACK_IRSTEP) = p_.refinement_steps;
  }
  Params p_;
};
static_assert(LinearSolver<Umfpack>);
#endif

static_assert(LinearSolver<SimplicialLDLT>);
static_assert(LinearSolver<SparseLU>);
static_assert(LinearSolver<ConjugateGradient>);

}  // namespace meld
