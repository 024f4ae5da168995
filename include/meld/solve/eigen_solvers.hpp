#pragma once
/// @file
/// The linear-solver policies on Eigen's own sparse solvers, always available: SimplicialLDLT (the
/// default), SparseLU and ConjugateGradient (concept meld::LinearSolver).

#include <meld/core/concepts.hpp>
#include <meld/solve/direct_solver.hpp>

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include <string_view>

namespace meld {

/// Sparse LDL^T (Eigen SimplicialLDLT, AMD ordering): the default. Copes with the symmetric
/// indefinite tangents past a limit point; reports a zero pivot as factorization_failed.
class SimplicialLDLT
    : public detail::DirectSolver<
          SimplicialLDLT,
          Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>>> {
 public:
  static constexpr std::string_view name = "ldlt";
  static constexpr bool symmetric_only = true;
  using DirectSolver::DirectSolver;

  /// Number of negative pivots of the last factorisation (the tangent's negative eigenvalues).
  Eigen::Index negative_pivots() const {
    return factored() ? (engine().vectorD().array() < 0.0).count() : -1;
  }

 private:
  friend DirectSolver;
  // Eigen reports success with exact zero pivots; treat a vanishing pivot as singular.
  static SolverStatus factorization_status(const Engine& s) {
    if (s.info() != Eigen::Success) return SolverStatus::factorization_failed;
    const Eigen::VectorXd D = s.vectorD().cwiseAbs();  // vectorD() returns a copy: keep it
    return D.minCoeff() > 1e-14 * D.maxCoeff() ? SolverStatus::ok : SolverStatus::factorization_failed;
  }
};

/// Sparse LU (Eigen SparseLU, COLAMD ordering): for the unsymmetric F-bar and VCI tangents.
class SparseLU
    : public detail::DirectSolver<SparseLU,
                                  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>>> {
 public:
  static constexpr std::string_view name = "lu";
  static constexpr bool symmetric_only = false;
  using DirectSolver::DirectSolver;
};

/// Parameters of meld::ConjugateGradient.
struct ConjugateGradientParams {
  double tolerance = 1e-10;  ///< relative residual
  int max_iterations = 5000;
};

/// Conjugate gradients with an incomplete-Cholesky preconditioner (Eigen IncompleteCholesky).
/// For symmetric positive-definite tangents (elastic and moderately plastic states). Its
/// "factorisation" is the preconditioner's; a solve that does not reach the tolerance within
/// `max_iterations` is `not_converged`.
class ConjugateGradient
    : public detail::DirectSolver<
          ConjugateGradient,
          Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper,
                                   Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::AMDOrdering<int>>>,
          ConjugateGradientParams> {
 public:
  static constexpr std::string_view name = "cg";
  static constexpr bool symmetric_only = true;
  using DirectSolver::DirectSolver;

  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    const auto st = DirectSolver::solve(b, x);
    if (st != SolverStatus::invalid) iterations_ = static_cast<int>(engine().iterations());
    return st;
  }
  /// Iterations of the last solve.
  int iterations() const { return iterations_; }

 private:
  friend DirectSolver;
  static constexpr SolverStatus failed_solve = SolverStatus::not_converged;
  static void configure(Engine& s, const Params& p) {
    s.setTolerance(p.tolerance);
    s.setMaxIterations(p.max_iterations);
  }
  int iterations_ = 0;
};

static_assert(LinearSolver<SimplicialLDLT>);
static_assert(LinearSolver<SparseLU>);
static_assert(LinearSolver<ConjugateGradient>);

}  // namespace meld
