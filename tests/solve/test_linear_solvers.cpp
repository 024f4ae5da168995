// The linear-solver policies on a plate tangent: the same solution from every solver, symbolic
// analysis reused across factorisations, and an indefinite tangent (past a limit point) handled by
// LDL^T (and CHOLMOD's LDL^T fallback) and reported, not hidden, by the positive-definite solvers.

#include "solve_support.hpp"

#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <doctest/doctest.h>

namespace {

// The tangent of the plate (level 0, no F-bar, the example's boundary conditions) at the converged
// end of the first load step: the plastic zone at the hole is contained, so the tangent is
// symmetric positive definite. (A uniform plastic stretch would not do: with perfect plasticity its
// tangent has a negative eigenvalue, the necking mode.)
Eigen::SparseMatrix<double> plate_tangent() {
  meld_test::FeModel<3, meld::J2FiniteStrain, meld::SimplicialLDLT> plate(meld::plate_with_hole_mesh(0),
                                                                          false);
  const auto& m = plate.mesh;
  auto& solver = plate.build({meld::Dirichlet<3>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
                              meld::Dirichlet<3>::fixed("symmetry_y", m.node_set("symmetry_y"), 1),
                              meld::Dirichlet<3>::fixed("symmetry_z", m.node_set("symmetry_z"), 2),
                              meld::Dirichlet<3>::linear("load", m.node_set("load"), 1, 0.15)},
                             meld::J2FiniteStrain({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3}));
  const auto rep = solver.advance(1.0 / 15, 1);
  REQUIRE(rep.last.converged);
  REQUIRE(rep.last.plastic_points.back() > 0);
  return solver.assembler().matrix();
}

template <class Solver>
Eigen::VectorXd solve_with(const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b,
                           Solver s = Solver{}) {
  Eigen::VectorXd x;
  REQUIRE(s.analyze(K) == meld::SolverStatus::ok);
  REQUIRE(s.factorize(K) == meld::SolverStatus::ok);
  REQUIRE(s.solve(b, x) == meld::SolverStatus::ok);
  return x;
}

}  // namespace

TEST_CASE("linear solvers agree on a plastic plate tangent and reuse their analysis") {
  const Eigen::SparseMatrix<double> K = plate_tangent();
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(K.rows(), -1.0, 2.0);
  const Eigen::VectorXd x = solve_with<meld::SparseLU>(K, b);
  const double scale = x.norm();
  CHECK((K * x - b).norm() <= 1e-12 * K.norm() * scale);
  CHECK((solve_with<meld::SimplicialLDLT>(K, b) - x).norm() <= 1e-9 * scale);
  CHECK((solve_with<meld::ConjugateGradient>(K, b) - x).norm() <= 1e-6 * scale);
#if defined(MELD_HAVE_CHOLMOD)
  CHECK((solve_with<meld::Cholmod>(K, b) - x).norm() <= 1e-9 * scale);
  MESSAGE("CHOLMOD present: checked against SparseLU");
#endif
#if defined(MELD_HAVE_UMFPACK)
  CHECK((solve_with<meld::Umfpack>(K, b) - x).norm() <= 1e-9 * scale);
  {
    // An unsymmetric matrix on the same pattern (as F-bar and VCI tangents are).
    Eigen::SparseMatrix<double> U = K;
    const Eigen::SparseMatrix<double> upper = K.triangularView<Eigen::StrictlyUpper>();
    U += 0.2 * upper;
    const Eigen::VectorXd xu = solve_with<meld::SparseLU>(U, b);
    CHECK((solve_with<meld::Umfpack>(U, b) - xu).norm() <= 1e-9 * xu.norm());
    CHECK((U * xu - b).norm() <= 1e-12 * U.norm() * xu.norm());
  }
  MESSAGE("UMFPACK present: checked against SparseLU, symmetric and unsymmetric");
#endif
  // New values on the same pattern: the factorisation uses them (and keeps the analysis).
  meld::SimplicialLDLT ldlt;
  meld::SparseLU lu;
  REQUIRE(ldlt.analyze(K) == meld::SolverStatus::ok);
  REQUIRE(lu.analyze(K) == meld::SolverStatus::ok);
  const Eigen::SparseMatrix<double> K2 = 2.0 * K;
  Eigen::VectorXd y;
  for (auto* M : {&K, &K2}) {
    const double f = M == &K ? 1.0 : 0.5;
    REQUIRE(ldlt.factorize(*M) == meld::SolverStatus::ok);
    REQUIRE(ldlt.solve(b, y) == meld::SolverStatus::ok);
    CHECK((y - f * x).norm() <= 1e-9 * scale);
    REQUIRE(lu.factorize(*M) == meld::SolverStatus::ok);
    REQUIRE(lu.solve(b, y) == meld::SolverStatus::ok);
    CHECK((y - f * x).norm() <= 1e-9 * scale);
  }
}

TEST_CASE("an indefinite tangent: LDL^T solves it and counts the negative pivots") {
  // Shift the tangent by its smallest few eigenvalues' worth: K - sigma I has negative eigenvalues.
  const Eigen::SparseMatrix<double> K = plate_tangent();
  Eigen::SparseMatrix<double> I(K.rows(), K.cols());
  I.setIdentity();
  const double sigma = 0.2 * K.diagonal().minCoeff();
  const Eigen::SparseMatrix<double> Ks = K - sigma * I;
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(K.rows());
  meld::SimplicialLDLT ldlt;
  Eigen::VectorXd x;
  REQUIRE(ldlt.analyze(Ks) == meld::SolverStatus::ok);
  REQUIRE(ldlt.factorize(Ks) == meld::SolverStatus::ok);
  REQUIRE(ldlt.solve(b, x) == meld::SolverStatus::ok);
  CHECK((Ks * x - b).norm() <= 1e-10 * Ks.norm() * x.norm());
  const auto negative = ldlt.negative_pivots();
  MESSAGE("shifted plate tangent: " << negative << " negative pivots of " << Ks.rows());
  CHECK(negative > 0);
  REQUIRE(ldlt.factorize(K) == meld::SolverStatus::ok);
  CHECK(ldlt.negative_pivots() == 0);
#if defined(MELD_HAVE_CHOLMOD)
  {
    // Without the fallback, LL^T reports the indefinite matrix.
    meld::Cholmod chol({.indefinite_fallback = false});
    REQUIRE(chol.analyze(Ks) == meld::SolverStatus::ok);
    CHECK(chol.factorize(Ks) == meld::SolverStatus::factorization_failed);
    CHECK(chol.solve(b, x) == meld::SolverStatus::invalid);
  }
  {
    // With it (the default), the same matrix is solved by CHOLMOD's LDL^T; a positive-definite one
    // on the same pattern goes back to LL^T.
    meld::Cholmod chol;
    REQUIRE(chol.analyze(Ks) == meld::SolverStatus::ok);
    REQUIRE(chol.factorize(Ks) == meld::SolverStatus::ok);
    CHECK(chol.indefinite());
    Eigen::VectorXd y;
    REQUIRE(chol.solve(b, y) == meld::SolverStatus::ok);
    CHECK((Ks * y - b).norm() <= 1e-10 * Ks.norm() * y.norm());
    CHECK((y - x).norm() <= 1e-9 * x.norm());
    REQUIRE(chol.factorize(K) == meld::SolverStatus::ok);
    CHECK_FALSE(chol.indefinite());
    REQUIRE(chol.solve(b, y) == meld::SolverStatus::ok);
    CHECK((K * y - b).norm() <= 1e-10 * K.norm() * y.norm());
  }
#endif
}
