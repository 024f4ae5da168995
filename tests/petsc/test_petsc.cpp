// meld::Petsc on plate tangents and in Newton runs: each configuration (MUMPS LU, MUMPS LDL^T,
// GMRES + GAMG with the rigid-body near-null space, GMRES + BoomerAMG) gives the direct solution,
// the Newton run through it the direct run's reactions, a failed solve the right status and the
// cut-back path, the options reach PETSc under the solver's prefix, and copies carry Params only.

#include "solve/solve_support.hpp"

#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/solve/eigen_solvers.hpp>
#include <meld/solve/petsc.hpp>
#include <meld/solve/solver_choice.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace {

const meld::J2FiniteStrain plate_material({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});

std::vector<meld::Dirichlet<3>> plate_bcs(const meld::Mesh<3>& m) {
  return {meld::Dirichlet<3>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
          meld::Dirichlet<3>::fixed("symmetry_y", m.node_set("symmetry_y"), 1),
          meld::Dirichlet<3>::fixed("symmetry_z", m.node_set("symmetry_z"), 2),
          meld::Dirichlet<3>::linear("load", m.node_set("load"), 1, 0.15)};
}

// The plate (level 0, the example's boundary conditions) with its FE tables and a StaticSolver
// with the linear solver `S` (Params `p`).
template <class S>
struct Plate {
  meld::Mesh<3> mesh = meld::plate_with_hole_mesh(0);
  meld::PointTable<3> points, centres;
  bool fbar;
  std::unique_ptr<meld::StaticSolver<3, meld::J2FiniteStrain, S>> solver;

  Plate(bool with_fbar, typename S::Params p = {}, meld::NewtonParams newton = {}) : fbar(with_fbar) {
    meld::add_fe_points<3>(mesh, meld_test::all_cells(mesh), 2, points, fbar ? &centres : nullptr);
    points.shrink();
    centres.shrink();
    auto bcs = plate_bcs(mesh);
    auto dofs = meld::make_dof_map<3>(mesh.num_nodes(), bcs);
    solver = std::make_unique<meld::StaticSolver<3, meld::J2FiniteStrain, S>>(
        points, fbar ? &centres : nullptr, std::move(dofs), std::move(bcs), mesh.nodes, plate_material, S(p),
        newton);
  }
  double reaction() const { return solver->reaction(mesh.node_set("load"))[1]; }
};

// A plate tangent at the end of the second load step (just past the peak load, plastic flow at the
// hole), with its DOF layout: F-bar's is unsymmetric, the plain one symmetric.
struct Tangent {
  Eigen::SparseMatrix<double> K;
  meld::DofLayout layout;
  Eigen::VectorXd b;
};

Tangent plate_tangent(bool fbar) {
  Plate<meld::SparseLU> plate(fbar);
  auto& s = *plate.solver;
  REQUIRE(s.advance(1.0 / 15, 1).last.converged);
  REQUIRE(s.advance(2.0 / 15, 2).last.converged);
  Tangent t{s.assembler().matrix(), {}, {}};
  t.layout.dim = 3;
  t.layout.coordinates = plate.mesh.nodes;
  for (meld::Index d = 0; d < s.dofs().num_dofs(); ++d) t.layout.equation.push_back(s.dofs().eq(d));
  t.b = Eigen::VectorXd::LinSpaced(t.K.rows(), -1.0, 2.0);
  return t;
}

const Tangent& fbar_tangent() {
  static const Tangent t = plate_tangent(true);
  return t;
}
const Tangent& plain_tangent() {
  static const Tangent t = plate_tangent(false);
  return t;
}

Eigen::VectorXd direct_solution(const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b) {
  meld::SparseLU lu;
  Eigen::VectorXd x;
  REQUIRE(lu.analyze(K) == meld::SolverStatus::ok);
  REQUIRE(lu.factorize(K) == meld::SolverStatus::ok);
  REQUIRE(lu.solve(b, x) == meld::SolverStatus::ok);
  return x;
}

// The relative difference of the Petsc solution (Params `p`, with the layout or without) from the
// direct one.
double petsc_error(meld::Petsc& s, const Tangent& t, bool with_layout) {
  if (with_layout) s.set_dof_layout(t.layout);
  Eigen::VectorXd x;
  REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
  REQUIRE(s.factorize(t.K) == meld::SolverStatus::ok);
  const auto st = s.solve(t.b, x);
  INFO(s.last_reason());
  REQUIRE(st == meld::SolverStatus::ok);
  const Eigen::VectorXd xd = direct_solution(t.K, t.b);
  return (x - xd).norm() / xd.norm();
}

// The KSP as PETSc describes it (KSPView, through a file).
std::string view(const meld::Petsc& s) {
  const auto file = std::filesystem::temp_directory_path() / "meld_test_petsc_view.txt";
  PetscViewer v = nullptr;
  REQUIRE(PetscViewerASCIIOpen(PETSC_COMM_SELF, file.c_str(), &v) == 0);
  REQUIRE(KSPView(s.ksp(), v) == 0);
  REQUIRE(PetscViewerDestroy(&v) == 0);
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  std::filesystem::remove(file);
  return text.str();
}

// MUMPS's ICNTL(i) in the factor of a MUMPS solver.
PetscInt mumps_icntl(const meld::Petsc& s, PetscInt i) {
  PC pc = nullptr;
  Mat F = nullptr;
  PetscInt v = -1;
  REQUIRE(KSPGetPC(s.ksp(), &pc) == 0);
  REQUIRE(PCFactorGetMatrix(pc, &F) == 0);
  REQUIRE(MatMumpsGetIcntl(F, i, &v) == 0);
  return v;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

bool has_option(const char* name) {
  PetscBool set = PETSC_FALSE;
  PetscOptionsHasName(nullptr, nullptr, name, &set);
  return set;
}

}  // namespace

TEST_CASE("MUMPS LU solves the unsymmetric F-bar plate tangent as SparseLU does") {
  const Tangent& t = fbar_tangent();
  const Eigen::SparseMatrix<double> Kt = t.K.transpose();
  REQUIRE((t.K - Kt).norm() > 1e-6 * t.K.norm());  // F-bar: unsymmetric
  meld::Petsc s;
  const double err = petsc_error(s, t, false);
  MESSAGE("MUMPS LU, ", t.K.rows(), " equations: relative difference from SparseLU ", err);
  CHECK(err <= 1e-8);
  CHECK(s.ksp_type() == "preonly");
  CHECK(s.pc_type() == "lu");
  CHECK(contains(view(s), "mumps"));
  CHECK(s.last_reason().empty());

  // New values on the same pattern: refactorised, the analysis kept.
  const Eigen::SparseMatrix<double> K2 = 2.0 * t.K;
  Eigen::VectorXd x2;
  REQUIRE(s.factorize(K2) == meld::SolverStatus::ok);
  REQUIRE(s.solve(t.b, x2) == meld::SolverStatus::ok);
  const Eigen::VectorXd xd = direct_solution(t.K, t.b);
  CHECK((2.0 * x2 - xd).norm() <= 1e-8 * xd.norm());
}

TEST_CASE("MUMPS LDL^T (symmetric) solves the symmetric plate tangent as SparseLU does") {
  const Tangent& t = plain_tangent();
  const Eigen::SparseMatrix<double> Kt = t.K.transpose();
  REQUIRE((t.K - Kt).norm() <= 1e-12 * t.K.norm());
  meld::Petsc s({.symmetric = true});
  const double err = petsc_error(s, t, false);
  MESSAGE("MUMPS LDL^T, ", t.K.rows(), " equations: relative difference from SparseLU ", err);
  CHECK(err <= 1e-8);
  CHECK(s.pc_type() == "cholesky");
  CHECK(contains(view(s), "mumps"));
}

TEST_CASE("GMRES + GAMG with the rigid-body near-null space solves the F-bar plate tangent") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  meld::Petsc s({.method = M::gamg, .forcing = false});
  const double err = petsc_error(s, t, true);
  const int its = s.last_iterations();
  MESSAGE("GMRES + GAMG on all DOFs: ", its, " iterations, relative difference from SparseLU ", err);
  CHECK(err <= 1e-8);
  CHECK(s.all_dofs());
  CHECK(s.ksp_type() == "gmres");
  CHECK(s.pc_type() == "gamg");
  const std::string v = view(s);
  CHECK(contains(v, "right preconditioning"));
  CHECK(contains(v, "has attached near null space"));

  // The reduced system (no layout): plain AMG, the same solution, more iterations.
  meld::Petsc reduced({.method = M::gamg, .forcing = false});
  const double err_reduced = petsc_error(reduced, t, false);
  MESSAGE("GMRES + GAMG on the reduced system: ", reduced.last_iterations(),
          " iterations, relative difference ", err_reduced);
  CHECK_FALSE(reduced.all_dofs());
  CHECK(err_reduced <= 1e-8);
  CHECK(reduced.last_iterations() > its);

  // A layout that does not number these equations (one equation twice): the reduced system.
  meld::DofLayout wrong = t.layout;
  const auto first =
      std::find_if(wrong.equation.begin(), wrong.equation.end(), [](meld::Index q) { return q >= 0; });
  const auto second = std::find_if(first + 1, wrong.equation.end(), [](meld::Index q) { return q >= 0; });
  *second = *first;
  meld::Petsc mismatched({.method = M::gamg, .forcing = false});
  mismatched.set_dof_layout(wrong);
  CHECK(petsc_error(mismatched, t, false) <= 1e-8);
  CHECK_FALSE(mismatched.all_dofs());
}

TEST_CASE(
    "Method::automatic: MUMPS while its own estimate fits the memory budget, GAMG on all DOFs beyond it") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  // The default budget: half of this machine's memory, far more than this tangent's factor needs.
  meld::Petsc roomy({.method = M::automatic});
  CHECK(petsc_error(roomy, t, true) <= 1e-12);
  CHECK(roomy.method() == M::mumps);
  CHECK_FALSE(roomy.all_dofs());
  CHECK(roomy.pc_type() == "lu");
  const double estimate = roomy.direct_memory_estimate();
  MESSAGE("MUMPS's estimate of its factorisation: ", estimate / 1e6, " MB; budget ",
          roomy.memory_budget() / 1e9, " GB");
  CHECK(estimate > 8.0 * static_cast<double>(t.K.nonZeros()));  // at least the matrix's values
  CHECK(estimate < roomy.memory_budget());
  CHECK(roomy.memory_budget() > 1e8);
  // The same pattern again: no new decision, no new analysis.
  Eigen::VectorXd x;
  REQUIRE(roomy.factorize(t.K) == meld::SolverStatus::ok);
  REQUIRE(roomy.solve(t.b, x) == meld::SolverStatus::ok);
  CHECK(roomy.method() == M::mumps);

  // A budget below the estimate: GMRES + GAMG on all DOFs, with the rigid-body modes.
  meld::Petsc tight({.method = M::automatic, .memory_budget = 0.5 * estimate, .forcing = false});
  CHECK(petsc_error(tight, t, true) <= 1e-8);
  CHECK(tight.method() == M::gamg);
  CHECK(tight.all_dofs());
  CHECK(tight.pc_type() == "gamg");
  CHECK(tight.direct_memory_estimate() == doctest::Approx(estimate));
  CHECK(contains(view(tight), "has attached near null space"));

  // The option -method auto chooses it too.
  meld::Petsc by_option({.options = "-method auto"});
  CHECK(petsc_error(by_option, t, true) <= 1e-12);
  CHECK(by_option.method() == M::mumps);
  CHECK(by_option.direct_memory_estimate() == doctest::Approx(estimate));
}

TEST_CASE("auto: petsc (its automatic method) from auto_petsc_equations on, while PETSc runs") {
  const meld::Index large = meld::auto_petsc_equations;
  CHECK(meld::auto_linear_solver({.unsymmetric = true, .equations = large}) == "petsc");
  CHECK(meld::auto_linear_solver({.unsymmetric = false, .equations = 10 * large}) == "petsc");
  // Below it, or of unknown size, the one-process rule.
  const std::string_view small = meld::auto_linear_solver({.unsymmetric = true, .equations = large - 1});
  CHECK(small == meld::auto_linear_solver({.unsymmetric = true}));
  CHECK(small != "petsc");
  CHECK(meld::resolve_linear_solver("auto", {.unsymmetric = true, .equations = large}) == "petsc");
}

TEST_CASE("GMRES + BoomerAMG (HMIS, ext+i) solves the F-bar plate tangent") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  meld::Petsc s({.method = M::hypre, .forcing = false});
  const double err = petsc_error(s, t, true);
  MESSAGE("GMRES + BoomerAMG on all DOFs: ", s.last_iterations(),
          " iterations, relative difference from SparseLU ", err);
  CHECK(err <= 1e-8);
  CHECK(s.pc_type() == "hypre");
  const std::string v = view(s);
  CHECK(contains(v, "BoomerAMG"));
  CHECK(contains(v, "HMIS"));
  CHECK(contains(v, "ext+i"));
  // The method's defaults are scoped to the solver: nothing is left in the options database.
  CHECK_FALSE(has_option("-meld_pc_hypre_boomeramg_coarsen_type"));
}

TEST_CASE("the AMG hierarchy is reused across factorisations and the forcing term follows |b|") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  meld::Petsc s({.method = M::gamg});
  s.set_dof_layout(t.layout);
  const Eigen::VectorXd xd = direct_solution(t.K, t.b);
  Eigen::VectorXd x;
  REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
  REQUIRE(s.factorize(t.K) == meld::SolverStatus::ok);
  REQUIRE(s.solve(t.b, x) == meld::SolverStatus::ok);
  // The first solve: the upper bound of the forcing term.
  CHECK(s.last_rtol() == doctest::Approx(s.params().rtol_max));
  CHECK((t.K * x - t.b).norm() <= s.params().rtol_max * t.b.norm() * (1 + 1e-9));
  // A Newton-like sequence: each right-hand side 1e-3 of the last, the same matrix values.
  Eigen::VectorXd b = t.b;
  for (int k = 0; k < 2; ++k) {
    b *= 1e-3;
    REQUIRE(s.factorize(t.K) == meld::SolverStatus::ok);
    REQUIRE(s.solve(b, x) == meld::SolverStatus::ok);
    // 0.9 (|b_k| / |b_{k-1}|)^2 = 9e-7, within [rtol, rtol_max]
    CHECK(s.last_rtol() == doctest::Approx(0.9e-6));
    CHECK((t.K * x - b).norm() <= 0.9e-6 * b.norm() * (1 + 1e-9));
  }
  MESSAGE("3 factorisations, ", s.setups(), " AMG setup(s); last solve ", s.last_iterations(), " iterations");
  CHECK(s.setups() == 1);
  // Still the solution of the matrix given: new values with the old hierarchy.
  const Eigen::SparseMatrix<double> K2 = 1.5 * t.K;
  REQUIRE(s.factorize(K2) == meld::SolverStatus::ok);
  REQUIRE(s.solve(t.b, x) == meld::SolverStatus::ok);
  CHECK((K2 * x - t.b).norm() <= s.last_rtol() * t.b.norm() * (1 + 1e-9));
  CHECK((1.5 * x - xd).norm() <= 1e-2 * xd.norm());
}

TEST_CASE("a Newton run through Petsc gives the direct run's reactions in every step") {
  using M = meld::PetscParams::Method;
  constexpr int steps = 3;
  // Converged far below the default tolerance (1e-8, at which the step-3 residual of the direct run
  // is 6e-9): the reactions of two runs then differ by the linear solver's error, not Newton's.
  const meld::NewtonParams newton{.tolerance = 1e-11};
  Plate<meld::SparseLU> direct(true, {}, newton);
  std::vector<double> ref;
  std::vector<int> direct_iterations;
  for (int k = 1; k <= steps; ++k) {
    const auto rep = direct.solver->advance(k / 15.0, k);
    REQUIRE(rep.last.converged);
    direct_iterations.push_back(rep.iterations);
    ref.push_back(direct.reaction());
  }
  REQUIRE(direct.solver->states().size() > 0);

  for (const auto method : {M::mumps, M::gamg, M::hypre}) {
    CAPTURE(static_cast<int>(method));
    Plate<meld::Petsc> plate(true, {.method = method}, newton);
    double worst = 0.0;
    int iterations = 0;
    for (int k = 1; k <= steps; ++k) {
      const auto rep = plate.solver->advance(k / 15.0, k);
      REQUIRE(rep.last.converged);
      iterations += rep.iterations;
      CHECK(rep.iterations == direct_iterations[static_cast<std::size_t>(k - 1)]);  // the quadratic tail kept
      const double rel = std::abs(plate.reaction() - ref[static_cast<std::size_t>(k - 1)]) /
                         std::abs(ref[static_cast<std::size_t>(k - 1)]);
      worst = std::max(worst, rel);
      CHECK(rel <= 1e-10);
    }
    auto& s = plate.solver->linear_solver();
    MESSAGE("method ", static_cast<int>(method), ": reactions within ", worst, " of SparseLU's over ", steps,
            " steps, ", iterations, " Newton iterations, ", plate.solver->timings().factorizations,
            " factorisations, ", s.setups(), " preconditioner setups, all DOFs ", s.all_dofs());
    CHECK(s.all_dofs() == (method != M::mumps));  // the StaticSolver gave its layout
  }
}

TEST_CASE("a failed PETSc solve returns its status and, through StaticSolver, takes the cut-back path") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  const meld::PetscParams one_iteration{.method = M::gamg,
                                        .options = "-pc_type none -ksp_max_it 1 -ksp_rtol 1e-12"};

  SUBCASE("GMRES without a preconditioner, one iteration: not_converged, KSP_DIVERGED_ITS") {
    meld::Petsc s(one_iteration);
    Eigen::VectorXd x;
    REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
    REQUIRE(s.factorize(t.K) == meld::SolverStatus::ok);
    CHECK(s.pc_type() == "none");
    CHECK(s.solve(t.b, x) == meld::SolverStatus::not_converged);
    MESSAGE(s.last_reason());
    CHECK(contains(s.last_reason(), "DIVERGED_ITS"));
    CHECK(s.last_iterations() == 1);
  }

  SUBCASE("a singular matrix: MUMPS reports factorization_failed with its INFOG(1)") {
    // The last equation's row and column zeroed (explicit zeros: the pattern is K's): an exactly
    // zero pivot.
    Eigen::SparseMatrix<double> singular = t.K;
    const meld::Index last = singular.rows() - 1;
    for (meld::Index c = 0; c < singular.outerSize(); ++c)
      for (Eigen::SparseMatrix<double>::InnerIterator it(singular, c); it; ++it)
        if (it.row() == last || it.col() == last) it.valueRef() = 0.0;
    meld::Petsc s;
    Eigen::VectorXd x;
    REQUIRE(s.analyze(singular) == meld::SolverStatus::ok);
    const auto st = s.factorize(singular);
    MESSAGE(s.last_reason());
    CHECK(st == meld::SolverStatus::factorization_failed);
    CHECK(contains(s.last_reason(), "MUMPS INFOG(1) = -10"));
    CHECK(s.solve(t.b, x) == meld::SolverStatus::invalid);
  }

  SUBCASE("MUMPS short of memory (ICNTL(23): at most 1 MB): out_of_memory, not a singular matrix") {
    meld::Petsc s({.options = "-mat_mumps_icntl_23 1"});
    Eigen::VectorXd x;
    REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
    const auto st = s.factorize(t.K);
    MESSAGE(s.last_reason());
    CHECK(st == meld::SolverStatus::out_of_memory);
    CHECK(contains(s.last_reason(), "MUMPS INFOG(1) = -19"));
    CHECK_FALSE(meld::cut_back_may_help(st));
    // Through StaticSolver: no cut-back, an error at once.
    Plate<meld::Petsc> plate(true, {.options = "-mat_mumps_icntl_23 1"});
    std::string what;
    try {
      plate.solver->advance(1.0 / 15, 1);
    } catch (const meld::Error& e) {
      what = e.what();
    }
    MESSAGE(what);
    CHECK(contains(what, "linear solver 'petsc': out_of_memory"));
    CHECK(contains(what, "INFOG(1) = -19"));
    CHECK(contains(what, "a smaller step cannot help"));
  }

  SUBCASE("through StaticSolver: cut back, then the error names the status") {
    Plate<meld::Petsc> plate(true, one_iteration, {.max_cutbacks = 2});
    std::string what;
    try {
      plate.solver->advance(1.0 / 15, 1);
    } catch (const meld::Error& e) {
      what = e.what();
    }
    MESSAGE(what);
    CHECK(contains(what, "no convergence after 2 cut-backs"));
    CHECK(contains(what, "linear solver 'petsc': not_converged"));
    CHECK(contains(what, "DIVERGED_ITS"));  // PETSc's reason reaches the message
    CHECK(contains(plate.solver->linear_solver().last_reason(), "DIVERGED_ITS"));
    CHECK(plate.solver->load_factor() == 0.0);
  }
}

TEST_CASE("copies carry the Params and no factorisation, moves carry everything") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  meld::Petsc s({.method = M::gamg, .options = "-ksp_gmres_restart 40"});
  s.set_dof_layout(t.layout);
  Eigen::VectorXd x, y;
  REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
  REQUIRE(s.factorize(t.K) == meld::SolverStatus::ok);

  meld::Petsc copy(s);
  CHECK(copy.params().method == M::gamg);
  CHECK(copy.params().options == "-ksp_gmres_restart 40");
  CHECK(copy.solve(t.b, y) == meld::SolverStatus::invalid);
  CHECK(copy.ksp_type().empty());
  meld::Petsc assigned;
  assigned = s;
  CHECK(assigned.params().method == M::gamg);
  CHECK(assigned.solve(t.b, y) == meld::SolverStatus::invalid);
  // The copy works on its own once it has a factorisation (on the reduced system: no layout).
  REQUIRE(copy.analyze(t.K) == meld::SolverStatus::ok);
  REQUIRE(copy.factorize(t.K) == meld::SolverStatus::ok);
  REQUIRE(copy.solve(t.b, y) == meld::SolverStatus::ok);
  CHECK_FALSE(copy.all_dofs());

  meld::Petsc moved(std::move(s));
  REQUIRE(moved.solve(t.b, x) == meld::SolverStatus::ok);
  CHECK(moved.all_dofs());
  CHECK((t.K * x - t.b).norm() <= moved.last_rtol() * t.b.norm() * (1 + 1e-9));
  CHECK(contains(view(moved), "restart=40"));
}

TEST_CASE("the options reach PETSc: Params::options, the prefix, and the plain global options") {
  using M = meld::PetscParams::Method;
  const Tangent& t = fbar_tangent();
  const auto kind = [&](const meld::PetscParams& p) {
    meld::Petsc s(p);
    REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
    return s.ksp_type() + " " + s.pc_type();
  };
  CHECK(kind({.method = M::gamg}) == "gmres gamg");
  CHECK(kind({.method = M::gamg, .options = "-ksp_type bcgs -pc_type jacobi"}) == "bcgs jacobi");
  CHECK_FALSE(has_option("-meld_ksp_type"));  // Params::options are this solver's only

  // A plain option, as a PETSc program's command line gives it.
  REQUIRE(PetscOptionsSetValue(nullptr, "-ksp_type", "fgmres") == 0);
  CHECK(kind({.method = M::gamg}) == "fgmres gamg");
  CHECK(kind({.method = M::gamg, .global_options = false}) == "gmres gamg");
  // The prefixed option wins over the plain one, Params::options over both.
  REQUIRE(PetscOptionsSetValue(nullptr, "-meld_ksp_type", "bcgs") == 0);
  CHECK(kind({.method = M::gamg}) == "bcgs gamg");
  CHECK(kind({.method = M::gamg, .options = "-ksp_type cgs"}) == "cgs gamg");
  CHECK(has_option("-meld_ksp_type"));  // restored after the solver's own options
  // Another prefix reads other options.
  CHECK(kind({.method = M::gamg, .prefix = "other_", .global_options = false}) == "gmres gamg");
  REQUIRE(PetscOptionsClearValue(nullptr, "-meld_ksp_type") == 0);
  REQUIRE(PetscOptionsClearValue(nullptr, "-ksp_type") == 0);
  // The plain options of the factor reach it too, and the prefixed ones win.
  REQUIRE(PetscOptionsSetValue(nullptr, "-mat_mumps_icntl_14", "77") == 0);
  {
    meld::Petsc s;
    Eigen::VectorXd x;
    REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
    REQUIRE(s.factorize(t.K) == meld::SolverStatus::ok);
    CHECK(mumps_icntl(s, 14) == 77);
    REQUIRE(PetscOptionsSetValue(nullptr, "-meld_mat_mumps_icntl_14", "66") == 0);
    meld::Petsc p;
    REQUIRE(p.analyze(t.K) == meld::SolverStatus::ok);
    REQUIRE(p.factorize(t.K) == meld::SolverStatus::ok);
    CHECK(mumps_icntl(p, 14) == 66);
  }
  REQUIRE(PetscOptionsClearValue(nullptr, "-mat_mumps_icntl_14") == 0);
  REQUIRE(PetscOptionsClearValue(nullptr, "-meld_mat_mumps_icntl_14") == 0);

  // The method by option: -meld_method (or -method in Params::options) overrides Params::method.
  REQUIRE(PetscOptionsSetValue(nullptr, "-meld_method", "hypre") == 0);
  {
    meld::Petsc s;
    REQUIRE(s.analyze(t.K) == meld::SolverStatus::ok);
    CHECK(s.method() == M::hypre);
    CHECK(s.pc_type() == "hypre");
  }
  REQUIRE(PetscOptionsClearValue(nullptr, "-meld_method") == 0);
  CHECK(kind({.options = "-method gamg"}) == "gmres gamg");
  CHECK(meld::Petsc({.options = "-method superlu"}).analyze(t.K) == meld::SolverStatus::invalid);

  // An unknown type: a status and PETSc's message, no abort.
  meld::Petsc bad({.options = "-pc_type no_such_pc"});
  CHECK(bad.analyze(t.K) == meld::SolverStatus::invalid);
  MESSAGE(bad.last_reason());
  CHECK(contains(bad.last_reason(), "no_such_pc"));
}
