// The linear-solver policies on a plate tangent: the same solution from every solver, symbolic
// analysis reused across factorisations, and an indefinite tangent (past a limit point) handled by
// LDL^T (and CHOLMOD's LDL^T fallback) and reported, not hidden, by the positive-definite solvers.

#include "solve_support.hpp"

#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <doctest/doctest.h>

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace {

// The tangent of the plate (level 0, no F-bar, the example's boundary conditions) at the converged
// end of the first load step: the plastic zone at the hole is contained, so the tangent is
// symmetric positive definite. (A uniform plastic stretch would not do: with perfect plasticity its
// tangent has a negative eigenvalue, the necking mode.)
// The example's boundary conditions of the plate (DESIGN.md 10.1).
std::vector<meld::Dirichlet<3>> plate_conditions(const meld::Mesh<3>& m) {
  return {meld::Dirichlet<3>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
          meld::Dirichlet<3>::fixed("symmetry_y", m.node_set("symmetry_y"), 1),
          meld::Dirichlet<3>::fixed("symmetry_z", m.node_set("symmetry_z"), 2),
          meld::Dirichlet<3>::linear("load", m.node_set("load"), 1, 0.15)};
}

Eigen::SparseMatrix<double> plate_tangent() {
  meld_test::FeModel<3, meld::J2FiniteStrain, meld::SimplicialLDLT> plate(meld::plate_with_hole_mesh(0),
                                                                          false);
  const auto& m = plate.mesh;
  auto& solver =
      plate.build(plate_conditions(m), meld::J2FiniteStrain({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3}));
  const auto rep = solver.advance(1.0 / 15, 1);
  REQUIRE(rep.last.converged);
  REQUIRE(rep.last.plastic_points.back() > 0);
  return solver.assembler().matrix();
}

// analyze, factorize and solve with `s` itself.
template <class Solver>
Eigen::VectorXd solve_in(Solver& s, const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b) {
  Eigen::VectorXd x;
  REQUIRE(s.analyze(K) == meld::SolverStatus::ok);
  REQUIRE(s.factorize(K) == meld::SolverStatus::ok);
  REQUIRE(s.solve(b, x) == meld::SolverStatus::ok);
  return x;
}

// The same with a copy of `s` (a new solver by default).
template <class Solver>
Eigen::VectorXd solve_with(const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b,
                           Solver s = Solver{}) {
  return solve_in(s, K, b);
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

namespace {

// The 5-point Laplacian of an n x n grid (Dirichlet boundary): symmetric positive definite, and
// its incomplete Cholesky factor is not exact, so CG needs several iterations.
Eigen::SparseMatrix<double> grid_laplacian(int n) {
  std::vector<Eigen::Triplet<double>> t;
  const auto id = [n](int i, int j) { return i * n + j; };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      t.emplace_back(id(i, j), id(i, j), 4.0);
      for (const auto& [di, dj] : {std::pair{1, 0}, std::pair{0, 1}}) {
        if (i + di == n || j + dj == n) continue;
        t.emplace_back(id(i, j), id(i + di, j + dj), -1.0);
        t.emplace_back(id(i + di, j + dj), id(i, j), -1.0);
      }
    }
  Eigen::SparseMatrix<double> K(n * n, n * n);
  K.setFromTriplets(t.begin(), t.end());
  return K;
}

// A copy (constructed or assigned) of a factorised solver has no factorisation: it refuses to
// solve until it has factorised, then solves as the original does; the original is unchanged.
template <class Solver>
void check_copies(const Eigen::SparseMatrix<double>& K, Solver s = Solver{}) {
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(K.rows(), 1.0, 2.0);
  Eigen::VectorXd x, y;
  REQUIRE(s.factorize(K) == meld::SolverStatus::ok);
  REQUIRE(s.solve(b, x) == meld::SolverStatus::ok);
  Solver copy(s);
  CHECK(copy.solve(b, y) == meld::SolverStatus::invalid);
  Solver assigned;
  REQUIRE(assigned.factorize(2.0 * K) == meld::SolverStatus::ok);
  assigned = s;
  CHECK(assigned.solve(b, y) == meld::SolverStatus::invalid);
  for (Solver* c : {&copy, &assigned}) {
    REQUIRE(c->factorize(K) == meld::SolverStatus::ok);
    REQUIRE(c->solve(b, y) == meld::SolverStatus::ok);
    CHECK((y - x).norm() <= 1e-9 * x.norm());
  }
  REQUIRE(s.solve(b, y) == meld::SolverStatus::ok);
  CHECK((y - x).norm() == 0.0);
  // A wrong size is refused, not solved.
  CHECK(s.solve(Eigen::VectorXd::Ones(K.rows() + 1), y) == meld::SolverStatus::invalid);
}

}  // namespace

TEST_CASE("a copy of a solver has the same Params and no factorisation") {
  const Eigen::SparseMatrix<double> K = grid_laplacian(12);
  check_copies<meld::SimplicialLDLT>(K);
  check_copies<meld::SparseLU>(K);
  check_copies<meld::ConjugateGradient>(K);
#if defined(MELD_HAVE_CHOLMOD)
  check_copies<meld::Cholmod>(K);
#endif
#if defined(MELD_HAVE_UMFPACK)
  check_copies<meld::Umfpack>(K);
  {
    const meld::Umfpack u({.symmetric_strategy = false, .refinement_steps = 3});
    const meld::Umfpack c(u);
    meld::Umfpack a;
    a = u;
    for (const meld::Umfpack* s : {&c, static_cast<const meld::Umfpack*>(&a)}) {
      CHECK_FALSE(s->params().symmetric_strategy);
      CHECK(s->params().refinement_steps == 3);
      CHECK(s->params().blas_threads == 1);
    }
  }
#endif

  SUBCASE("CG: the iteration limit travels with the copy and is reported as not_converged") {
    const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(K.rows(), 1.0, 2.0);
    Eigen::VectorXd x;
    meld::ConjugateGradient full;
    REQUIRE(full.factorize(K) == meld::SolverStatus::ok);
    REQUIRE(full.solve(b, x) == meld::SolverStatus::ok);
    MESSAGE("CG on the 12 x 12 grid Laplacian: " << full.iterations() << " iterations");
    REQUIRE(full.iterations() > 2);
    const meld::ConjugateGradient limited({.tolerance = 1e-10, .max_iterations = 2});
    meld::ConjugateGradient copy(limited), assigned;
    assigned = limited;
    for (auto* s : {&copy, &assigned}) {
      CHECK(s->params().max_iterations == 2);
      REQUIRE(s->factorize(K) == meld::SolverStatus::ok);
      CHECK(s->solve(b, x) == meld::SolverStatus::not_converged);
      CHECK(s->iterations() == 2);
    }
  }
}

TEST_CASE("LDL^T reports a vanishing pivot that Eigen accepts as a failed factorisation") {
  // diag(1, 1e-20): Eigen's LDL^T succeeds (no pivot is exactly zero); relative to the largest
  // pivot the second vanishes, so the matrix is numerically singular.
  Eigen::SparseMatrix<double> D(2, 2);
  D.insert(0, 0) = 1.0;
  D.insert(1, 1) = 1e-20;
  meld::SimplicialLDLT ldlt;
  Eigen::VectorXd x;
  CHECK(ldlt.factorize(D) == meld::SolverStatus::factorization_failed);
  CHECK(ldlt.solve(Eigen::VectorXd::Ones(2), x) == meld::SolverStatus::invalid);
  CHECK(ldlt.negative_pivots() == -1);
  D.coeffRef(1, 1) = 1e-12;
  REQUIRE(ldlt.factorize(D) == meld::SolverStatus::ok);
  REQUIRE(ldlt.solve(Eigen::VectorXd::Ones(2), x) == meld::SolverStatus::ok);
  CHECK(x(1) == doctest::Approx(1e12));
}

#if defined(MELD_HAVE_CHOLMOD)
TEST_CASE("CHOLMOD: a failed LL^T is a status, and CHOLMOD prints nothing to stdout") {
  // Issue 17: "CHOLMOD warning: matrix not positive definite" reached stdout under --quiet.
  Eigen::SparseMatrix<double> D(3, 3);
  D.insert(0, 0) = 2.0;
  D.insert(1, 1) = -1.0;
  D.insert(2, 2) = 3.0;
  D.makeCompressed();
  const auto capture = std::filesystem::temp_directory_path() / "meld_test_cholmod_stdout.txt";
  std::fflush(stdout);
  const int saved = ::dup(1);
  REQUIRE(saved >= 0);
  const int fd = ::open(capture.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  REQUIRE(fd >= 0);
  ::dup2(fd, 1);
  meld::SolverStatus strict_status{}, fallback_status{};
  {
    meld::Cholmod strict({.indefinite_fallback = false});
    strict_status = strict.factorize(D);
    meld::Cholmod chol;
    fallback_status = chol.factorize(D);
  }
  std::fflush(stdout);
  ::dup2(saved, 1);
  ::close(saved);
  ::close(fd);
  CHECK(strict_status == meld::SolverStatus::factorization_failed);
  CHECK(fallback_status == meld::SolverStatus::ok);
  CHECK(std::filesystem::file_size(capture) == 0);
}

TEST_CASE("CHOLMOD: a copy forgets the LDL^T fallback's factorisation and keeps whether to use it") {
  // diag(2, -1, 3): indefinite, so LL^T fails and LDL^T takes over.
  Eigen::SparseMatrix<double> D(3, 3);
  D.insert(0, 0) = 2.0;
  D.insert(1, 1) = -1.0;
  D.insert(2, 2) = 3.0;
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(3);
  Eigen::VectorXd x;
  meld::Cholmod chol;
  REQUIRE(chol.factorize(D) == meld::SolverStatus::ok);
  CHECK(chol.indefinite());
  REQUIRE(chol.solve(b, x) == meld::SolverStatus::ok);
  CHECK((D * x - b).norm() <= 1e-14);
  meld::Cholmod copy(chol);
  CHECK_FALSE(copy.indefinite());
  CHECK(copy.solve(b, x) == meld::SolverStatus::invalid);
  // Assigned from a solver without the fallback: the same matrix now fails.
  const meld::Cholmod strict({.indefinite_fallback = false});
  chol = strict;
  CHECK_FALSE(chol.indefinite());
  CHECK(chol.solve(b, x) == meld::SolverStatus::invalid);
  CHECK_FALSE(chol.params().indefinite_fallback);
  CHECK(chol.factorize(D) == meld::SolverStatus::factorization_failed);
  CHECK_FALSE(chol.indefinite());
  REQUIRE(copy.factorize(D) == meld::SolverStatus::ok);
  CHECK(copy.indefinite());
}
#endif

#if defined(MELD_HAVE_UMFPACK)

namespace {

// SuiteSparse's allocator (SuiteSparse_config, SuiteSparse 5: a global struct of function
// pointers) limited to blocks of at most `limit` bytes while a Scope lives: UMFPACK's numeric
// factorisation then runs out of memory as it would on a machine without the memory it needs.
struct SuiteSparseAllocationLimit {
  static inline std::size_t limit = 0;
  static void* limited_malloc(std::size_t n) { return n > limit ? nullptr : std::malloc(n); }
  static void* limited_calloc(std::size_t n, std::size_t size) {
    return n * size > limit ? nullptr : std::calloc(n, size);
  }
  static void* limited_realloc(void* p, std::size_t n) { return n > limit ? nullptr : std::realloc(p, n); }
  struct Scope {
    decltype(SuiteSparse_config) saved = SuiteSparse_config;
    explicit Scope(std::size_t bytes) {
      limit = bytes;
      SuiteSparse_config.malloc_func = limited_malloc;
      SuiteSparse_config.calloc_func = limited_calloc;
      SuiteSparse_config.realloc_func = limited_realloc;
    }
    ~Scope() { SuiteSparse_config = saved; }
    Scope(const Scope&) = delete;
    Scope& operator=(const Scope&) = delete;
  };
};

}  // namespace

TEST_CASE("UMFPACK (64-bit): every ordering solves, METIS is kept only when cheaper, failures are named") {
  const Eigen::SparseMatrix<double> K = plate_tangent();
  Eigen::SparseMatrix<double> U = K;  // unsymmetric, on the same pattern
  U += 0.2 * Eigen::SparseMatrix<double>(K.triangularView<Eigen::StrictlyUpper>());
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(K.rows(), -1.0, 2.0);
  const Eigen::VectorXd x = solve_with<meld::SparseLU>(U, b);

  SUBCASE("the orderings") {
    double flops_amd = 0.0, flops_metis = 0.0;
    using O = meld::UmfpackOrdering;
    for (const auto o : {O::amd, O::metis, O::umfpack_default, O::best_of_amd_metis}) {
      meld::Umfpack s({.ordering = o});
      CHECK((solve_with(U, b, s) - x).norm() <= 1e-9 * x.norm());
      REQUIRE(s.analyze(U) == meld::SolverStatus::ok);
      const double flops = s.statistics()[UMFPACK_FLOPS_ESTIMATE];
      const double used = s.statistics()[UMFPACK_ORDERING_USED];
      MESSAGE("ordering " << static_cast<int>(o) << ": UMFPACK used " << used << ", flop estimate " << flops);
      CHECK(flops > 0.0);
      if (o == O::amd) {
        flops_amd = flops;
        CHECK(used == UMFPACK_ORDERING_AMD);
      }
      if (o == O::metis) flops_metis = used == UMFPACK_ORDERING_METIS ? flops : flops_amd;
      if (o == O::best_of_amd_metis) CHECK(flops == std::min(flops_amd, flops_metis));
    }
  }
  SUBCASE("iterative refinement reads the matrix's values again, and agrees") {
    meld::Umfpack s({.refinement_steps = 2});
    CHECK((solve_with(U, b, s) - x).norm() <= 1e-9 * x.norm());
  }
  SUBCASE("a singular matrix is factorization_failed") {
    Eigen::SparseMatrix<double> S = U;
    for (Eigen::SparseMatrix<double>::InnerIterator it(S, 0); it; ++it) it.valueRef() = 0.0;
    for (Eigen::Index j = 0; j < S.outerSize(); ++j)
      for (Eigen::SparseMatrix<double>::InnerIterator it(S, j); it; ++it)
        if (it.row() == 0) it.valueRef() = 0.0;
    meld::Umfpack s;
    REQUIRE(s.analyze(S) == meld::SolverStatus::ok);
    CHECK(s.factorize(S) == meld::SolverStatus::factorization_failed);
    Eigen::VectorXd y;
    CHECK(s.solve(b, y) == meld::SolverStatus::invalid);
  }
  SUBCASE("out of memory is out_of_memory, not a singular matrix, and the next factorisation works") {
    meld::Umfpack s;
    REQUIRE(s.analyze(U) == meld::SolverStatus::ok);
    {
      const SuiteSparseAllocationLimit::Scope limited(64 * 1024);
      CHECK(s.factorize(U) == meld::SolverStatus::out_of_memory);
      CHECK(s.statistics()[UMFPACK_STATUS] == UMFPACK_ERROR_out_of_memory);
    }
    Eigen::VectorXd y;
    CHECK(s.solve(b, y) == meld::SolverStatus::invalid);
    REQUIRE(s.factorize(U) == meld::SolverStatus::ok);
    REQUIRE(s.solve(b, y) == meld::SolverStatus::ok);
    CHECK((y - x).norm() <= 1e-9 * x.norm());
  }
}

TEST_CASE("a linear solver out of memory stops the load step with an error, not with cut-backs") {
  meld_test::FeModel<3, meld::J2FiniteStrain, meld::Umfpack> plate(meld::plate_with_hole_mesh(0), true);
  const auto& m = plate.mesh;
  auto& solver =
      plate.build(plate_conditions(m), meld::J2FiniteStrain({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3}));
  REQUIRE(solver.advance(1.0 / 15, 1).last.converged);
  const Eigen::VectorXd u1 = solver.displacement();
  std::string message;
  {
    const SuiteSparseAllocationLimit::Scope limited(64 * 1024);
    try {
      solver.advance(2.0 / 15, 2);
    } catch (const meld::Error& e) {
      message = e.what();
    }
  }
  MESSAGE(message);
  CHECK(message.find("step 2") != std::string::npos);
  CHECK(message.find("linear solver 'umfpack': out_of_memory") != std::string::npos);
  CHECK(message.find("a smaller step cannot help") != std::string::npos);
  CHECK(message.find("cut-backs") == std::string::npos);
  CHECK(solver.load_factor() == doctest::Approx(1.0 / 15));
  CHECK((solver.displacement() - u1).norm() == 0.0);
  // With the memory back, the same step goes through from the last converged state.
  const auto rep = solver.advance(2.0 / 15, 2);
  CHECK(rep.last.converged);
  CHECK(rep.cutbacks == 0);
}

#endif  // MELD_HAVE_UMFPACK

#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)

namespace {

// The F-bar plate's tangent after two load steps (plastic at the hole): unsymmetric, with a
// positive definite symmetric part.
Eigen::SparseMatrix<double> fbar_plate_tangent() {
  meld_test::FeModel<3, meld::J2FiniteStrain, meld::Umfpack> plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = plate.build(plate_conditions(plate.mesh),
                             meld::J2FiniteStrain({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3}));
  REQUIRE(solver.advance(1.0 / 15, 1).last.converged);
  const auto rep = solver.advance(2.0 / 15, 2);
  REQUIRE(rep.last.converged);
  REQUIRE(rep.last.plastic_points.back() > 0);
  return solver.assembler().matrix();
}

double asymmetry(const Eigen::SparseMatrix<double>& K) {
  const Eigen::SparseMatrix<double> Kt = K.transpose();
  return (K - Kt).norm() / K.norm();
}

}  // namespace

TEST_CASE("CholmodGmres: GMRES on the symmetric part's Cholesky solves the unsymmetric F-bar tangent") {
  const Eigen::SparseMatrix<double> K = fbar_plate_tangent();
  const double skew = asymmetry(K);
  MESSAGE("|K - K^T| / |K| = " << skew);
  REQUIRE(skew > 1e-3);  // unsymmetric: one Cholesky solve alone would not do
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(K.rows(), -1.0, 2.0);
  const Eigen::VectorXd x = solve_with<meld::SparseLU>(K, b);

  SUBCASE("by default to rtol (no forcing): the direct solution, in a few iterations, without the LU") {
    meld::CholmodGmres s;
    const Eigen::VectorXd y = solve_in(s, K, b);
    MESSAGE("GMRES iterations " << s.last_iterations() << ", relative residual " << s.last_residual());
    CHECK((y - x).norm() <= 1e-8 * x.norm());
    CHECK((K * y - b).norm() <= 1e-10 * b.norm());
    CHECK(s.last_residual() <= 1e-10);
    CHECK_FALSE(s.lu());
    CHECK(s.last_iterations() >= 2);
    CHECK(s.last_iterations() <= 15);
    CHECK(s.cholesky_factorizations() == 1);
    CHECK(s.lu_factorizations() == 0);
    CHECK(s.last_reason().empty());
  }
  SUBCASE("a symmetric matrix is its own symmetric part: one iteration") {
    const Eigen::SparseMatrix<double> L = K.triangularView<Eigen::Lower>();
    const Eigen::SparseMatrix<double> Lt = K.triangularView<Eigen::StrictlyLower>().transpose();
    const Eigen::SparseMatrix<double> mirrored = L + Lt;
    meld::CholmodGmres s({.forcing = false});
    const Eigen::VectorXd y = solve_in(s, mirrored, b);
    CHECK((mirrored * y - b).norm() <= 1e-10 * b.norm());
    CHECK(s.last_iterations() == 1);
  }
  SUBCASE("the forcing term: the first solve to rtol_max, then tighter as |b| falls quadratically") {
    meld::CholmodGmres s({.forcing = true});
    Eigen::VectorXd y;
    REQUIRE(s.analyze(K) == meld::SolverStatus::ok);
    REQUIRE(s.factorize(K) == meld::SolverStatus::ok);
    REQUIRE(s.solve(b, y) == meld::SolverStatus::ok);
    CHECK(s.last_rtol() == doctest::Approx(1e-4));
    CHECK(s.last_residual() <= 1e-4);
    CHECK((K * y - b).norm() <= 1e-4 * b.norm());
    const int loose = s.last_iterations();
    const Eigen::VectorXd b2 = 1e-3 * b;  // |b| / |b_prev| = 1e-3: 0.9e-6
    REQUIRE(s.solve(b2, y) == meld::SolverStatus::ok);
    CHECK(s.last_rtol() == doctest::Approx(0.9e-6));
    CHECK((K * y - b2).norm() <= 0.9e-6 * b2.norm());
    const Eigen::VectorXd b3 = 1e-9 * b;  // clamped to rtol
    REQUIRE(s.solve(b3, y) == meld::SolverStatus::ok);
    CHECK(s.last_rtol() == doctest::Approx(1e-10));
    CHECK((K * y - b3).norm() <= 1e-10 * b3.norm());
    CHECK(s.last_iterations() > loose);
  }
  // The solver keys its analysis on the matrix's storage, as the assembler's matrix keeps it: the
  // matrices below are written into one matrix W in place.
  Eigen::SparseMatrix<double> W = K;
  const auto assign = [&W](const Eigen::SparseMatrix<double>& M) {
    REQUIRE(M.nonZeros() == W.nonZeros());
    std::copy(M.valuePtr(), M.valuePtr() + M.nonZeros(), W.valuePtr());
  };
  SUBCASE("a kept factorisation serves a nearby matrix, and is renewed when it stops serving") {
    meld::CholmodGmres s({.forcing = false, .reuse_iterations = 12});
    Eigen::VectorXd y;
    solve_in(s, W, b);
    const int first = s.last_iterations();
    Eigen::SparseMatrix<double> K2 = K;
    for (Eigen::Index k = 0; k < K2.nonZeros(); ++k) K2.valuePtr()[k] *= 1.0 + 0.02 * std::sin(double(k));
    const Eigen::VectorXd x2 = solve_with<meld::SparseLU>(K2, b);
    assign(K2);
    REQUIRE(s.factorize(W) == meld::SolverStatus::ok);
    CHECK(s.cholesky_factorizations() == 1);  // kept
    REQUIRE(s.solve(b, y) == meld::SolverStatus::ok);
    CHECK((y - x2).norm() <= 1e-8 * x2.norm());  // the new matrix's solution
    MESSAGE("kept factorisation on K (1 + 2 %): " << s.last_iterations() << " iterations, against " << first);
    CHECK(s.last_iterations() > first);
    // A new load step: the next factorisation is a new one, whatever the last solve needed.
    s.new_load_step();
    REQUIRE(s.factorize(W) == meld::SolverStatus::ok);
    CHECK(s.cholesky_factorizations() == 2);
    REQUIRE(s.solve(b, y) == meld::SolverStatus::ok);
    meld::CholmodGmres fresh;
    const Eigen::VectorXd y2 = solve_in(fresh, K2, b);
    CHECK(s.last_iterations() == fresh.last_iterations());  // as a new solver on K2
    CHECK(s.last_iterations() < 15);
    CHECK((y - y2).norm() == 0.0);
    // A matrix far from the kept one (D K D, D a diagonal from 1 to 10, whose symmetric part is
    // positive definite too): GMRES with the old factorisation fails within max_iterations, the
    // current matrix is factorised and solved.
    meld::CholmodGmres t({.forcing = false, .max_iterations = 8, .reuse_iterations = 12});
    assign(K);
    solve_in(t, W, b);
    const Eigen::VectorXd d = Eigen::VectorXd::LinSpaced(K.rows(), 0.0, 1.0).unaryExpr([](double v) {
      return 1.0 + 9.0 * std::abs(std::sin(37.0 * v));
    });
    const Eigen::SparseMatrix<double> K3 = d.asDiagonal() * K * d.asDiagonal();
    const Eigen::VectorXd x3 = solve_with<meld::SparseLU>(K3, b);
    assign(K3);
    REQUIRE(t.factorize(W) == meld::SolverStatus::ok);
    CHECK(t.cholesky_factorizations() == 1);  // kept, until the solve shows it does not serve
    REQUIRE(t.solve(b, y) == meld::SolverStatus::ok);
    CHECK((y - x3).norm() <= 1e-8 * x3.norm());
    CHECK(t.cholesky_factorizations() == 2);
    CHECK_FALSE(t.lu());
  }
  SUBCASE("a symmetric part that is not positive definite goes to the LU, for lu_hold factorisations") {
    Eigen::SparseMatrix<double> I(K.rows(), K.cols());
    I.setIdentity();
    const Eigen::SparseMatrix<double> Ks = K - 0.2 * K.diagonal().minCoeff() * I;
    const Eigen::VectorXd xs = solve_with<meld::SparseLU>(Ks, b);
    meld::CholmodGmres s({.lu_hold = 2});
    assign(Ks);
    const Eigen::VectorXd y = solve_in(s, W, b);
    CHECK(s.lu());
    CHECK(s.last_reason().find("not positive definite") != std::string::npos);
    CHECK((y - xs).norm() <= 1e-9 * xs.norm());
    CHECK(s.lu_factorizations() == 1);
    CHECK(s.cholesky_factorizations() == 0);
    // The next two factorisations go to the LU without trying Cholesky, even on K, whose symmetric
    // part is positive definite; the third tries Cholesky again.
    assign(K);
    Eigen::VectorXd z;
    for (int k = 0; k < 2; ++k) {
      REQUIRE(s.factorize(W) == meld::SolverStatus::ok);
      CHECK(s.lu());
    }
    CHECK(s.lu_factorizations() == 3);
    CHECK(s.cholesky_factorizations() == 0);
    REQUIRE(s.factorize(W) == meld::SolverStatus::ok);
    CHECK_FALSE(s.lu());
    CHECK(s.cholesky_factorizations() == 1);
    REQUIRE(s.solve(b, z) == meld::SolverStatus::ok);
    CHECK((K * z - b).norm() <= 1e-4 * b.norm());
  }
  SUBCASE("GMRES that does not converge in max_iterations is redone by the LU, and says so") {
    meld::CholmodGmres s({.forcing = false, .max_iterations = 1});
    const Eigen::VectorXd y = solve_in(s, K, b);
    CHECK(s.lu());
    CHECK(s.last_reason().find("GMRES") != std::string::npos);
    CHECK((y - x).norm() <= 1e-9 * x.norm());
    CHECK(s.lu_factorizations() == 1);
  }
  SUBCASE("a copy has the same Params and no factorisation; wrong sizes are invalid") {
    meld::CholmodGmres s({.rtol = 1e-9, .max_iterations = 7});
    solve_in(s, K, b);
    meld::CholmodGmres c(s);
    CHECK(c.params().max_iterations == 7);
    Eigen::VectorXd y;
    CHECK(c.solve(b, y) == meld::SolverStatus::invalid);
    CHECK(s.solve(Eigen::VectorXd::Ones(3), y) == meld::SolverStatus::invalid);
    c = s;
    CHECK(c.solve(b, y) == meld::SolverStatus::invalid);
    REQUIRE(c.factorize(K) == meld::SolverStatus::ok);
    REQUIRE(c.solve(b, y) == meld::SolverStatus::ok);
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(K.rows());
    REQUIRE(c.solve(zero, y) == meld::SolverStatus::ok);
    CHECK(y.norm() == 0.0);
  }
}

TEST_CASE("CholmodGmres: a Newton run of the F-bar plate gives UMFPACK's reactions and iterations") {
  const meld::J2FiniteStrain mat({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});
  meld_test::FeModel<3, meld::J2FiniteStrain, meld::Umfpack> a(meld::plate_with_hole_mesh(0), true);
  meld_test::FeModel<3, meld::J2FiniteStrain, meld::CholmodGmres> c(meld::plate_with_hole_mesh(0), true);
  auto& sa = a.build(plate_conditions(a.mesh), mat);
  auto& sc = c.build(plate_conditions(c.mesh), mat);
  for (int step = 1; step <= 4; ++step) {
    const auto ra = sa.advance(step / 15.0, step);
    const auto rc = sc.advance(step / 15.0, step);
    REQUIRE(ra.last.converged);
    REQUIRE(rc.last.converged);
    const double fa = sa.reaction(a.mesh.node_set("load"))[1];
    const double fc = sc.reaction(c.mesh.node_set("load"))[1];
    MESSAGE("step " << step << ": reaction " << fa << " / " << fc << ", Newton " << ra.last.iterations
                    << " / " << rc.last.iterations);
    CHECK(std::abs(fc - fa) <= 1e-8 * std::abs(fa));
    CHECK(rc.last.iterations <= ra.last.iterations + 1);
  }
}

#endif  // MELD_HAVE_CHOLMOD && MELD_HAVE_UMFPACK
