// Distributed assembly and Newton runs under mpirun (2 and 3 ranks): each rank builds the point tables of its
// own cells (meld::RankDiscretisation) and assembles them; PETSc sums the contributions into one MPIAIJ
// matrix and one residual Vec (COO insertion), which must equal the one-process assembly of the same
// discretisation to 1e-14 (all-FE with F-bar; hybrid with an EFG zone across the partition boundary, VCI and
// cell-mean F-bar), and MUMPS on the distributed matrix must give the one-process solution to 1e-12. A
// load-stepped Newton run over the ranks (StaticSolver::distribute) gives the one-process run's reactions,
// step by step. A rank that hits bad input raises on every rank, none hangs.

#include <meld/approx/maxent.hpp>
#include <meld/assemble/assembler.hpp>
#include <meld/hybrid/discretisation.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/parallel/mpi_collective.hpp>
#include <meld/parallel/partition.hpp>
#include <meld/parallel/petsc_sharing.hpp>
#include <meld/parallel/rank_discretisation.hpp>
#include <meld/solve/eigen_solvers.hpp>
#include <meld/solve/petsc.hpp>
#include <meld/solve/static_solver.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

namespace {

using meld::Index;
using Family = meld::MaxEnt<3, meld::CubicSpline>;

const meld::MpiCollective& world() {
  static const meld::MpiCollective c(PETSC_COMM_WORLD);
  return c;
}
double max_over_ranks(double v) {
  double out = 0.0;
  MPI_Allreduce(&v, &out, 1, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
  return out;
}
Index sum_over_ranks(Index v) {
  long long in = v, out = 0;
  MPI_Allreduce(&in, &out, 1, MPI_LONG_LONG, MPI_SUM, PETSC_COMM_WORLD);
  return static_cast<Index>(out);
}

// What `run` gives on rank 0, on every rank: a one-process reference run once, not once per rank
// (P of them at once on the cores). `T` is copied as bytes. A failure on rank 0 is one on every rank.
template <class T, class Run>
std::vector<T> from_rank_0(Run run) {
  static_assert(std::is_trivially_copyable_v<T>);
  std::vector<T> v;
  long long n = 0;
  std::string failure;
  if (world().rank() == 0) {
    try {
      v = run();
      n = static_cast<long long>(v.size());
    } catch (const meld::Error& e) {
      failure = e.what();
      n = -1;
    }
  }
  MPI_Bcast(&n, 1, MPI_LONG_LONG, 0, PETSC_COMM_WORLD);
  INFO(failure);
  REQUIRE(n >= 0);
  v.resize(static_cast<std::size_t>(n));
  MPI_Bcast(v.data(), static_cast<int>(v.size() * sizeof(T)), MPI_BYTE, 0, PETSC_COMM_WORLD);
  return v;
}

// A unit cube of 4 x 4 x 4 hex8; `hybrid`: the cells with x + y < 1 are EFG background cells, a
// staircase zone that any balanced partition of the cube cuts.
meld::Discretisation<3> cube_layout(bool hybrid) {
  auto d =
      meld::all_fe_discretisation(meld::box_mesh<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {4, 4, 4}));
  if (hybrid)
    for (Index e = 0; e < d.mesh.num_cells(); ++e) {
      const auto c = d.mesh.centroid(e);
      d.is_efg[static_cast<std::size_t>(e)] = c[0] + c[1] < 1.0;
    }
  return d;
}

// The cube: fixed base, the top held in z. The plate: its symmetry planes and the loaded face in y.
meld::DofMap<3> model_dofs(const meld::Mesh<3>& m) {
  meld::DofMap<3> dofs(m.num_nodes());
  if (m.node_sets.count("zmin")) {
    for (Index I : m.node_set("zmin"))
      for (int k = 0; k < 3; ++k) dofs.constrain(I, k);
    for (Index I : m.node_set("zmax")) dofs.constrain(I, 2);
  } else {
    int k = 0;
    for (const char* set : {"symmetry_x", "symmetry_y", "symmetry_z"}) {
      for (Index I : m.node_set(set)) dofs.constrain(I, k);
      ++k;
    }
    for (Index I : m.node_set("load")) dofs.constrain(I, 1);
  }
  dofs.finalize();
  return dofs;
}

// The plate with a hole (level 0) with its corner region next to the hole as EFG cells: the mesh
// is graded, and some supports must widen for the Gauss points to lie in their hulls.
meld::Discretisation<3> plate_layout() {
  auto d = meld::all_fe_discretisation(meld::plate_with_hole_mesh(0));
  meld::Box<3> box;
  box.lo = meld::Vec<3>(0.0, 0.0, -1.0);
  box.hi = meld::Vec<3>(0.8, 0.8, 1.0);
  meld::convert_region_to_efg(d, box);
  return d;
}

// A smooth field with stretch, shear and twist, large enough that J2 yields at some points.
Eigen::VectorXd cube_displacement(const meld::Mesh<3>& m) {
  Eigen::VectorXd u(3 * m.num_nodes());
  for (Index I = 0; I < m.num_nodes(); ++I) {
    const double x = m.nodes(0, I), y = m.nodes(1, I), z = m.nodes(2, I);
    u[3 * I] = 0.03 * std::sin(2.0 * x + y) * z + 0.01 * y * z;
    u[3 * I + 1] = 0.02 * x * z - 0.015 * std::cos(3.0 * y) * z;
    u[3 * I + 2] = -0.04 * z * (1.0 + 0.3 * x * y);
  }
  return u;
}

struct Assembled {
  Eigen::SparseMatrix<double> K;
  Eigen::VectorXd r;  // residual -f_int on the free DOFs
  Index plastic = 0;
};

Assembled assemble(const meld::PointTable<3>& points, const meld::PointTable<3>* centres,
                   const meld::DofMap<3>& dofs, const Eigen::VectorXd& u) {
  const meld::J2FiniteStrain material({.E = 1.0e5, .nu = 0.3, .sigma_y = 300.0});
  meld::Assembler<3> a(points, centres, dofs);
  std::vector<meld::J2FiniteStrain::State> old_states(static_cast<std::size_t>(points.size())),
      new_states = old_states;
  Eigen::VectorXd f;
  const auto report = a.assemble(material, u, old_states, new_states, f);
  REQUIRE(report.ok());
  return {a.matrix(), -dofs.restrict(f), report.plastic_points};
}

struct Agreement {
  double matrix = 1.0, residual = 1.0, solution = 1.0;
  Index pattern_mismatches = -1;
  double off_rank = 0.0;      // fraction of the COO entries that go to rows another rank owns
  Index widened = 0;          // supports widened beyond d_max h_I
  double solution_max = 1.0;  // the largest difference of the solutions relative to the largest entry
};

// Every rank: its own cells' tables and assembly into one distributed PETSc system, compared with
// the one-process assembly of the same layout (which every rank also builds: the mesh is small).
Agreement distributed_against_serial(const meld::Discretisation<3>& layout,
                                     const meld::DiscretisationParams& p, const std::string& name) {
  const auto& comm = world();
  const bool hybrid = std::count(layout.is_efg.begin(), layout.is_efg.end(), char(1)) > 0, fbar = p.fbar;
  auto partition = meld::partition_cells(layout.mesh, comm.size());
  // (One part needs no partitioner: it is the bisection's trivial case.)
  if (comm.size() > 1)
    CHECK(partition.method ==
          (meld::metis_available() ? meld::PartitionMethod::metis : meld::PartitionMethod::bisection));
  const meld::RankDiscretisation<3, Family> mine(layout, partition, Family(), p, comm);
  const meld::HybridDiscretisation<3, Family> serial(mine.layout(), Family(), p, {});
  const auto dofs = model_dofs(mine.mesh());
  // The supports every rank ended with are the one-process build's, widened ones included.
  if (hybrid) {
    const auto& d = mine.efg_zone().supports().radii();
    const auto& ds = serial.efg_zone().supports().radii();
    CHECK(sum_over_ranks(d.size() == ds.size() && d == ds ? 1 : 0) == comm.size());
    CHECK(mine.efg_zone().enlarged_supports() == serial.efg_zone().enlarged_supports());
  }
  const Eigen::VectorXd u = cube_displacement(mine.mesh());

  // The premises: every point is built by exactly one rank; the hybrid zone has points on several.
  CHECK(sum_over_ranks(mine.points().size()) == serial.points().size());
  if (fbar) CHECK(sum_over_ranks(mine.fbar_centres()->size()) == serial.fbar_centres()->size());
  Index efg_points = 0;
  for (Index q = 0; q < mine.points().size(); ++q)
    efg_points +=
        mine.layout().is_efg[static_cast<std::size_t>(mine.points().cell[static_cast<std::size_t>(q)])];
  if (hybrid) {
    CHECK(sum_over_ranks(efg_points > 0 ? 1 : 0) >= std::min(comm.size(), 2));
    // The ghost layer holds every node the rank's points read.
    Index outside = 0;
    for (Index I : mine.points().node) outside += !mine.ghosts().contains(I);
    CHECK(sum_over_ranks(outside) == 0);
  }

  const auto whole = assemble(serial.points(), serial.fbar_centres(), dofs, u);
  const auto part = assemble(mine.points(), mine.fbar_centres(), dofs, u);
  CHECK(sum_over_ranks(part.plastic) == whole.plastic);
  CHECK(whole.plastic > 0);

  const auto [first, last] = meld::owned_equations(dofs, partition, comm.rank());
  meld::Petsc solver(meld::PetscParams{}, {PETSC_COMM_WORLD, first, last});
  const auto st = solver.factorize(part.K);
  INFO(solver.last_reason());
  REQUIRE(st == meld::SolverStatus::ok);
  Eigen::VectorXd x;
  REQUIRE(solver.solve(part.r, x) == meld::SolverStatus::ok);

  Agreement a;
  a.widened = serial.efg_zone().enlarged_supports();
  // The distributed matrix, row by row on the rows this rank owns, against the serial one.
  PetscInt rows = 0, cols = 0, r0 = 0, r1 = 0;
  MatGetSize(solver.matrix(), &rows, &cols);
  MatGetOwnershipRange(solver.matrix(), &r0, &r1);
  CHECK(rows == whole.K.rows());
  CHECK(r0 == first);
  CHECK(r1 == last);
  const Eigen::SparseMatrix<double, Eigen::RowMajor> Ks = whole.K;
  const double kmax =
      max_over_ranks(Eigen::Map<const Eigen::VectorXd>(Ks.valuePtr(), Ks.nonZeros()).cwiseAbs().maxCoeff());
  double dk = 0.0;
  Index mismatches = 0;
  for (PetscInt i = r0; i < r1; ++i) {
    PetscInt n = 0;
    const PetscInt* c = nullptr;
    const PetscScalar* v = nullptr;
    MatGetRow(solver.matrix(), i, &n, &c, &v);
    Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(Ks, i);
    PetscInt k = 0;
    for (; it && k < n; ++it, ++k) {
      mismatches += it.col() != c[k];
      dk = std::max(dk, std::abs(it.value() - v[k]));
    }
    mismatches += (it ? 1 : 0) + (n - k);
    MatRestoreRow(solver.matrix(), i, &n, &c, &v);
  }
  a.pattern_mismatches = sum_over_ranks(mismatches);
  a.matrix = max_over_ranks(dk) / kmax;
  // The residual Vec (the sum of the ranks' contributions) on the owned rows.
  const PetscScalar* b = nullptr;
  VecGetArrayRead(solver.rhs(), &b);
  double dr = 0.0;
  for (PetscInt i = r0; i < r1; ++i) dr = std::max(dr, std::abs(b[i - r0] - whole.r[i]));
  VecRestoreArrayRead(solver.rhs(), &b);
  a.residual = max_over_ranks(dr) / whole.r.cwiseAbs().maxCoeff();
  // MUMPS on the distributed matrix against a one-process LU of the serial one.
  meld::SparseLU lu;
  REQUIRE(lu.factorize(whole.K) == meld::SolverStatus::ok);
  Eigen::VectorXd xs;
  REQUIRE(lu.solve(whole.r, xs) == meld::SolverStatus::ok);
  // x is whole on every rank; the 2-norm of the difference relative to the solution's.
  a.solution = max_over_ranks((x - xs).norm() / xs.norm());
  a.solution_max = max_over_ranks((x - xs).cwiseAbs().maxCoeff() / xs.cwiseAbs().maxCoeff());
  // What COO insertion had to send: entries of this rank's cells in rows owned elsewhere.
  Index off = 0;
  for (Index j = 0; j < part.K.outerSize(); ++j)
    for (Eigen::SparseMatrix<double>::InnerIterator it(part.K, j); it; ++it)
      off += it.row() < first || it.row() >= last;
  a.off_rank =
      static_cast<double>(sum_over_ranks(off)) / static_cast<double>(sum_over_ranks(part.K.nonZeros()));
  MESSAGE(comm.size(), " ranks, ", name, ": ", whole.K.rows(), " equations, ", sum_over_ranks(efg_points),
          " EFG points, ", a.widened,
          " widened supports; largest difference relative to the largest entry: matrix ", a.matrix,
          ", residual ", a.residual, ", MUMPS solution ", a.solution_max, " (2-norm ", a.solution, "); ",
          100.0 * a.off_rank, " % of the entries go to rows of another rank");
  return a;
}

// The same pattern, matrix and residual to 1e-14 of their largest entries, the solution to 1e-12,
// and (with several ranks) entries that PETSc had to send to another rank's rows.
void check_agreement(const Agreement& a) {
  CHECK(a.pattern_mismatches == 0);
  CHECK(a.matrix < 1e-14);
  CHECK(a.residual < 1e-14);
  CHECK(a.solution < 1e-12);
  if (world().size() > 1) CHECK(a.off_rank > 0.0);
}

}  // namespace

TEST_CASE("distributed assembly: all-FE with F-bar equals the one-process matrix and residual") {
  check_agreement(distributed_against_serial(cube_layout(false), {}, "all-FE cube with F-bar"));
}

TEST_CASE("distributed assembly: hybrid with an EFG zone across the partition boundary (VCI, F-bar)") {
  check_agreement(distributed_against_serial(cube_layout(true), {}, "hybrid cube (VCI, F-bar)"));
}

TEST_CASE("distributed assembly: EFG supports widened on some ranks are widened on all") {
  meld::DiscretisationParams p;
  p.vci = false;  // VCI widens as it goes on one process (docs/design.md#distributed-runs)
  const auto a = distributed_against_serial(plate_layout(), p, "hybrid plate (F-bar, no VCI)");
  check_agreement(a);
  CHECK(a.widened > 0);
}

TEST_CASE(
    "distributed AMG: GAMG on all DOFs (node blocks, rigid-body modes) solves the tangent as LU does, in "
    "fewer iterations than on the reduced system") {
  const auto& comm = world();
  const auto layout = meld::all_fe_discretisation(meld::plate_with_hole_mesh({2, 2}));
  const auto partition = meld::partition_cells(layout.mesh, comm.size());
  const meld::DiscretisationParams p;
  const meld::RankDiscretisation<3, Family> mine(layout, partition, Family(), p, comm);
  const meld::HybridDiscretisation<3, Family> serial(mine.layout(), Family(), p, {});
  const auto dofs = model_dofs(mine.mesh());
  // A tenth of the cube's field: a tangent near the elastic one (on the strongly plastic tangent
  // GAMG on the reduced system does not reach 1e-10 within 1000 iterations).
  const Eigen::VectorXd u = 0.1 * cube_displacement(mine.mesh());
  const auto whole = assemble(serial.points(), serial.fbar_centres(), dofs, u);
  const auto part = assemble(mine.points(), mine.fbar_centres(), dofs, u);
  meld::SparseLU lu;
  REQUIRE(lu.factorize(whole.K) == meld::SolverStatus::ok);
  Eigen::VectorXd xs;
  REQUIRE(lu.solve(whole.r, xs) == meld::SolverStatus::ok);
  // The layout the Newton driver gives (StaticSolver::share_dof_layout).
  meld::DofLayout dl;
  dl.dim = 3;
  dl.coordinates = mine.mesh().nodes;
  for (Index d = 0; d < dofs.num_dofs(); ++d) dl.equation.push_back(dofs.eq(d));
  const auto [first, last] = meld::owned_equations(dofs, partition, comm.rank());
  int its[2] = {0, 0};
  for (const bool with_layout : {false, true}) {
    CAPTURE(with_layout);
    meld::PetscParams params;
    params.method = meld::PetscParams::Method::gamg;
    params.forcing = false;  // the fixed tolerance, 1e-10
    meld::Petsc solver(params, {PETSC_COMM_WORLD, first, last});
    if (with_layout) solver.set_dof_layout(dl);
    REQUIRE(solver.factorize(part.K) == meld::SolverStatus::ok);
    Eigen::VectorXd x;
    const auto st = solver.solve(part.r, x);
    INFO(solver.last_reason());
    REQUIRE(st == meld::SolverStatus::ok);
    CHECK(solver.all_dofs() == with_layout);
    if (with_layout) {  // on all DOFs the rows of a process are its nodes' DOFs, in blocks of 3
      PetscInt r0 = 0, r1 = 0, bs = 0;
      MatGetOwnershipRange(solver.matrix(), &r0, &r1);
      MatGetBlockSize(solver.matrix(), &bs);
      CHECK(bs == 3);
      CHECK(r0 % 3 == 0);
      CHECK(r1 % 3 == 0);
      CHECK(sum_over_ranks(static_cast<Index>(r1 - r0)) == dofs.num_dofs());
    }
    const double err = max_over_ranks((x - xs).norm() / xs.norm());
    its[with_layout ? 1 : 0] = solver.last_iterations();
    MESSAGE(comm.size(), " ranks, GAMG ", std::string(with_layout ? "on all DOFs" : "on the reduced system"),
            ": ", solver.last_iterations(), " iterations, solution within ", err, " of LU's");
    CHECK(err < 1e-8);
  }
  CHECK(its[1] < its[0]);

  // Method::automatic: MUMPS within the budget (every process's share of its machine's memory),
  // GAMG on all DOFs beyond it (a budget of half MUMPS's estimate); the same choice on every rank.
  double estimate = 0.0;
  for (const bool tight : {false, true}) {
    CAPTURE(tight);
    meld::PetscParams params;
    params.method = meld::PetscParams::Method::automatic;
    params.forcing = false;
    params.memory_budget = tight ? 0.5 * estimate : 0.0;
    meld::Petsc solver(params, {PETSC_COMM_WORLD, first, last});
    solver.set_dof_layout(dl);
    REQUIRE(solver.factorize(part.K) == meld::SolverStatus::ok);
    Eigen::VectorXd x;
    REQUIRE(solver.solve(part.r, x) == meld::SolverStatus::ok);
    using M = meld::PetscParams::Method;
    CHECK(solver.method() == (tight ? M::gamg : M::mumps));
    CHECK(solver.all_dofs() == tight);
    CHECK(solver.direct_memory_estimate() > 0.0);
    CHECK(max_over_ranks(solver.direct_memory_estimate()) ==
          -max_over_ranks(-solver.direct_memory_estimate()));
    CHECK(max_over_ranks(solver.memory_budget()) == -max_over_ranks(-solver.memory_budget()));
    if (!tight) estimate = solver.direct_memory_estimate();
    CHECK(max_over_ranks((x - xs).norm() / xs.norm()) < 1e-8);
  }
}

TEST_CASE("distributed runs: bad input on one rank is an error on every rank, not a hang") {
  const auto& comm = world();
  // An inverted FE element: only the rank that owns it meets it while building its FE points.
  auto layout = cube_layout(true);
  Index bad = -1;
  for (Index e = 0; e < layout.mesh.num_cells() && bad < 0; ++e)
    if (!layout.is_efg[static_cast<std::size_t>(e)]) bad = e;
  auto& c = layout.mesh.cells[static_cast<std::size_t>(bad)];
  std::swap(c[0], c[4]);
  std::swap(c[1], c[5]);
  std::swap(c[2], c[6]);
  std::swap(c[3], c[7]);
  const auto partition = meld::partition_cells(layout.mesh, comm.size());
  std::string message;
  try {
    const meld::RankDiscretisation<3, Family> mine(layout, partition, Family(), {}, comm);
  } catch (const meld::Error& e) {
    message = e.what();
  }
  CHECK(sum_over_ranks(message.find("element " + std::to_string(bad)) != std::string::npos ? 1 : 0) ==
        comm.size());
  // Rows that do not tile the equations: every rank refuses the system, with the reason (on one
  // rank the whole system is its own: nothing overlaps).
  if (comm.size() == 1) return;
  const auto good = cube_layout(false);
  const auto p2 = meld::partition_cells(good.mesh, comm.size());
  const meld::RankDiscretisation<3, Family> mine(good, p2, Family(), {}, comm);
  const auto dofs = model_dofs(mine.mesh());
  const auto part = assemble(mine.points(), mine.fbar_centres(), dofs, cube_displacement(mine.mesh()));
  meld::Petsc overlapping(meld::PetscParams{}, {PETSC_COMM_WORLD, 0, part.K.rows()});
  const auto st = overlapping.factorize(part.K);
  CHECK(sum_over_ranks(st == meld::SolverStatus::invalid ? 1 : 0) == comm.size());
  CHECK(overlapping.last_reason().find("rows") != std::string::npos);
}

namespace {

struct RunResult {
  std::vector<double> reaction;                // the load face's y reaction after each step
  std::vector<int> iterations;                 // Newton iterations per step
  Index plastic = 0;                           // plastic points in the last iteration
  std::vector<meld::ErrorEstimate> estimates;  // per step (HybridSolver runs)
};

// The plate with a hole pulled in y in equal steps (J2, F-bar, the EFG cells' volume stabilisation
// where there are any): one process on the whole layout, or this rank's share of it.
std::vector<meld::Dirichlet<3>> plate_bcs(const meld::Mesh<3>& mesh) {
  using Bc = meld::Dirichlet<3>;
  return {Bc::fixed("symmetry_x", mesh.node_set("symmetry_x"), 0),
          Bc::fixed("symmetry_y", mesh.node_set("symmetry_y"), 1),
          Bc::fixed("symmetry_z", mesh.node_set("symmetry_z"), 2),
          Bc::linear("load", mesh.node_set("load"), 1, 0.06)};
}

// The same conditions as plain data, for HybridSolver::prescribe: u_y = amplitude * lambda on the load face.
std::vector<meld::BoundaryCondition> plate_conditions(double amplitude) {
  return {{.node_set = "symmetry_x", .component = 0},
          {.node_set = "symmetry_y", .component = 1},
          {.node_set = "symmetry_z", .component = 2},
          {.node_set = "load", .component = 1, .amplitude = amplitude}};
}

RunResult pull_plate(const meld::PointTable<3>& tables, const meld::PointTable<3>* centres,
                     const meld::Mesh<3>& mesh, meld::Petsc solver, bool distributed, int steps,
                     meld::NewtonParams newton = {}) {
  const auto bcs = plate_bcs(mesh);
  const meld::J2FiniteStrain material({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});
  meld::StaticSolver<3, meld::J2FiniteStrain, meld::Petsc> engine(
      tables, centres, meld::make_dof_map<3>(mesh.num_nodes(), bcs), bcs, mesh.nodes, material,
      std::move(solver), newton);
  engine.set_volume_stabilisation(0.0, 0.4 * 1.0e3);
  if (distributed) engine.distribute(world());
  RunResult r;
  for (int step = 1; step <= steps; ++step) {
    const auto rep = engine.advance(static_cast<double>(step) / steps, step);
    r.reaction.push_back(engine.reaction(mesh.node_set("load"))[1]);
    r.iterations.push_back(rep.iterations);
    r.plastic = rep.last.plastic_points.empty() ? 0 : rep.last.plastic_points.back();
  }
  return r;
}

// Every rank runs the one-process reference on the renumbered layout (MUMPS on PETSC_COMM_SELF), then
// its share of the distributed run; the reactions must agree to `tol` relative in every step.
void newton_against_serial(const meld::Discretisation<3>& layout, const std::string& name) {
  const auto& comm = world();
  const meld::DiscretisationParams p;
  const auto partition = meld::partition_cells(layout.mesh, comm.size());
  const meld::RankDiscretisation<3, Family> mine(layout, partition, Family(), p, comm);
  const meld::HybridDiscretisation<3, Family> serial(mine.layout(), Family(), p, {});
  const int steps = 4;
  const auto one =
      pull_plate(serial.points(), serial.fbar_centres(), mine.mesh(), meld::Petsc(), false, steps);
  // The equations this rank owns, from the same boundary conditions' DOF map.
  const auto dofs = meld::make_dof_map<3>(mine.mesh().num_nodes(), plate_bcs(mine.mesh()));
  const auto [first, last] = meld::owned_equations(dofs, partition, comm.rank());
  meld::PetscDistribution dist{PETSC_COMM_WORLD, first, last};
  dist.replicated_rhs = true;
  const auto many = pull_plate(mine.points(), mine.fbar_centres(), mine.mesh(),
                               meld::Petsc(meld::PetscParams{}, dist), true, steps);
  REQUIRE(many.reaction.size() == one.reaction.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < one.reaction.size(); ++k) {
    worst = std::max(worst, std::abs(many.reaction[k] - one.reaction[k]) / std::abs(one.reaction[k]));
    CHECK(many.iterations[k] == one.iterations[k]);
  }
  // The same on every rank (the forces are summed), and the run is in plastic flow.
  CHECK(max_over_ranks(many.reaction.back()) == -max_over_ranks(-many.reaction.back()));
  CHECK(many.plastic == one.plastic);
  CHECK(one.plastic > 0);
  MESSAGE(comm.size(), " ranks, ", name, ": reactions ", one.reaction.front(), " ... ", one.reaction.back(),
          " in ", steps, " steps, ", one.plastic, " plastic points; largest relative difference ", worst);
  CHECK(worst < 1e-8);
}

}  // namespace

TEST_CASE("distributed Newton: the all-FE F-bar plate gives the one-process reactions in every step") {
  newton_against_serial(meld::all_fe_discretisation(meld::plate_with_hole_mesh(0)), "all-FE plate (F-bar)");
}

TEST_CASE(
    "distributed Newton: the coupled plate (EFG cells across the partition) gives the one-process "
    "reactions") {
  newton_against_serial(plate_layout(), "coupled plate (F-bar, VCI, stabilised EFG cells)");
}

TEST_CASE("distributed Newton: a step that fails ends with the same error on every rank, not a hang") {
  const auto& comm = world();
  const auto layout = plate_layout();
  const auto partition = meld::partition_cells(layout.mesh, comm.size());
  const meld::RankDiscretisation<3, Family> mine(layout, partition, Family(), {}, comm);
  const auto dofs = meld::make_dof_map<3>(mine.mesh().num_nodes(), plate_bcs(mine.mesh()));
  const auto [first, last] = meld::owned_equations(dofs, partition, comm.rank());
  meld::PetscDistribution dist{PETSC_COMM_WORLD, first, last};
  dist.replicated_rhs = true;
  // The whole pull in one step, two iterations and no cut-back: Newton cannot converge.
  meld::NewtonParams newton;
  newton.max_iterations = 2;
  newton.max_cutbacks = 0;
  std::string message;
  try {
    pull_plate(mine.points(), mine.fbar_centres(), mine.mesh(), meld::Petsc(meld::PetscParams{}, dist), true,
               1, newton);
  } catch (const meld::Error& e) {
    message = e.what();
  }
  INFO(message);
  CHECK(message.find("step 1") != std::string::npos);
  // Every rank raised, with the same message (its length and its bytes summed over the ranks).
  const auto all = comm.all_gather(std::vector<char>(message.begin(), message.end()));
  CHECK(all.size() == message.size() * static_cast<std::size_t>(comm.size()));
  for (int r = 0; r < comm.size() && all.size() == message.size() * static_cast<std::size_t>(comm.size());
       ++r)
    CHECK(std::string(all.begin() + static_cast<long>(r * message.size()),
                      all.begin() + static_cast<long>((r + 1) * message.size())) == message);
}

TEST_CASE("distributed HybridSolver: a fixed plate shared among the ranks gives the one-process reactions") {
  using HS = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::Petsc>;
  const auto conditions = plate_conditions(0.06);
  for (const bool coupled : {false, true}) {
    CAPTURE(coupled);
    auto run = [&](bool shared) {
      HS::Params params;
      params.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
      params.adapt.enabled = false;
      params.adapt.error.eta_bar = 5.0;  // low enough that cells are marked (nothing adapts)
      HS solver(coupled ? plate_layout() : meld::all_fe_discretisation(meld::plate_with_hole_mesh(0)),
                params);
      if (shared) solver.share(meld::petsc_sharing<HS>(PETSC_COMM_WORLD));
      solver.prescribe(conditions);
      RunResult r;
      for (int step = 1; step <= 3; ++step) {
        const auto rep = solver.advance(step / 3.0, step);
        CHECK(rep.estimated);
        r.reaction.push_back(solver.reaction("load")[1]);
        r.iterations.push_back(rep.iterations());
        r.estimates.push_back(solver.estimate_error());
      }
      if (shared) {
        CHECK(solver.partition().parts == world().size());
        // Each rank holds the points of its own cells only, and together every point once.
        HS whole(coupled ? plate_layout() : meld::all_fe_discretisation(meld::plate_with_hole_mesh(0)),
                 params);
        whole.prescribe(conditions);
        whole.build();
        CHECK(sum_over_ranks(solver.points().size()) == whole.points().size());
        // What is not shared yet says so.
        CHECK_THROWS_WITH_AS(solver.step_fields(), doctest::Contains("shared among processes"), meld::Error);
      }
      return r;
    };
    const auto one = run(false);
    const auto many = run(true);
    REQUIRE(many.reaction.size() == one.reaction.size());
    double worst = 0.0, worst_cell = 0.0;
    for (std::size_t k = 0; k < one.reaction.size(); ++k) {
      worst = std::max(worst, std::abs(many.reaction[k] - one.reaction[k]) / std::abs(one.reaction[k]));
      CHECK(many.iterations[k] == one.iterations[k]);
      // The error estimate over the ranks (ZZ moments summed, EFG points gathered) is the
      // one-process estimate: every cell's error, eta, and the marked cells in their order.
      const auto &a = one.estimates[k], &b = many.estimates[k];
      REQUIRE(b.error2.size() == a.error2.size());
      worst_cell =
          std::max(worst_cell, (b.error2 - a.error2).cwiseAbs().maxCoeff() / a.error2.cwiseAbs().maxCoeff());
      CHECK(b.eta == doctest::Approx(a.eta).epsilon(1e-8));
      CHECK(b.marked == a.marked);
      CHECK(b.projection.points == a.projection.points);
    }
    CHECK(one.estimates.back().eta > 5.0);
    CHECK(!one.estimates.back().marked.empty());
    if (coupled) CHECK(one.estimates.back().projection.points > 0);
    MESSAGE(world().size(), " ranks, HybridSolver ", std::string(coupled ? "coupled" : "all-FE"),
            " plate shared: reactions ", one.reaction.front(), " ... ", one.reaction.back(),
            "; largest relative difference ", worst, "; eta ", one.estimates.back().eta,
            " %, cell errors within ", worst_cell, " of the largest");
    CHECK(worst < 1e-8);
    CHECK(worst_cell < 1e-8);
  }
}

TEST_CASE(
    "distributed HybridSolver: an adaptive plate shared among the ranks converts and refines as one process "
    "does") {
  using HS = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::Petsc>;
  // Past the peak load, where the refined zone's VCI widens supports: the shared stages are
  // renumbered for the ranks, and the supports must widen as on one process all the same (before
  // the VCI face order followed the one-process ids, 3 ranks differed by 0.6 % here).
  const auto conditions = plate_conditions(0.06);
  struct Step {
    double reaction, eta;
    Index nodes, efg_cells, converted, refined, points;
    int iterations;
    meld::TransferReport transfer;
  };
  auto run = [&](bool shared, meld::AfterAdaptation after) {
    HS::Params params;
    params.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
    params.adapt.error.eta_bar = 8.0;  // the plate adapts in its first steps
    params.adapt.limits.max_level = 1;
    params.adapt.after = after;
    HS solver(meld::all_fe_discretisation(meld::plate_with_hole_mesh(0)), params);
    if (shared) solver.share(meld::petsc_sharing<HS>(PETSC_COMM_WORLD));
    solver.prescribe(conditions);
    std::vector<Step> steps;
    for (int step = 1; step <= 3; ++step) {
      const auto rep = solver.advance(step / 3.0, step);
      INFO("step ", step, ": ", rep.adapt.failure);
      CHECK(!rep.adapt.rejected);
      const Index points = shared ? sum_over_ranks(solver.points().size()) : solver.points().size();
      steps.push_back({solver.reaction("load")[1], rep.eta, solver.num_nodes(), solver.num_efg_cells(),
                       rep.adapt.converted + rep.adapt.closure_converted, rep.adapt.refined, points,
                       rep.iterations(), rep.adapt.transfer});
    }
    if (shared) {
      // The partition is the new stage's, and each rank holds the points of its own cells.
      CHECK(solver.partition().parts == world().size());
      CHECK(solver.partition().num_cells() == solver.mesh().num_cells());
    }
    return steps;
  };
  // On one rank the partition is the identity: nothing to renumber (the other cases run there).
  if (world().size() == 1) return;
  // One mode per rank count (the suite runs 2 and 3 ranks; each mode costs as much as the other):
  // equilibrate, the default, on 2 ranks, resolve on 3, both on other counts.
  std::vector<meld::AfterAdaptation> modes;
  if (world().size() != 3) modes.push_back(meld::AfterAdaptation::equilibrate);
  if (world().size() != 2) modes.push_back(meld::AfterAdaptation::resolve);
  for (const auto after : modes) {
    CAPTURE(static_cast<int>(after));
    const auto one = from_rank_0<Step>([&] { return run(false, after); });
    const auto many = run(true, after);
    REQUIRE(many.size() == one.size());
    double worst = 0.0;
    for (std::size_t k = 0; k < one.size(); ++k) {
      CAPTURE(k);
      CHECK(many[k].nodes == one[k].nodes);
      CHECK(many[k].efg_cells == one[k].efg_cells);
      CHECK(many[k].converted == one[k].converted);
      CHECK(many[k].refined == one[k].refined);
      CHECK(many[k].points == one[k].points);
      CHECK(many[k].iterations == one[k].iterations);
      // The history of every new point comes from the old points of all ranks, as on one process.
      CHECK(many[k].transfer.copied == one[k].transfer.copied);
      CHECK(many[k].transfer.fitted == one[k].transfer.fitted);
      CHECK(many[k].transfer.spatial == one[k].transfer.spatial);
      CHECK(many[k].eta == doctest::Approx(one[k].eta).epsilon(1e-8));
      worst = std::max(worst, std::abs(many[k].reaction - one[k].reaction) / std::abs(one[k].reaction));
    }
    // The run did convert and refine, and the fitted history mattered (points in plastic flow).
    CHECK(one.back().efg_cells > 0);
    Index refined = 0, converted = 0, fitted = 0;
    for (const auto& s : one) {
      refined += s.refined;
      converted += s.converted;
      fitted += s.transfer.fitted;
    }
    CHECK(converted > 0);
    CHECK(refined > 0);
    CHECK(fitted > 0);
    MESSAGE(world().size(), " ranks, adaptive plate (",
            std::string(after == meld::AfterAdaptation::resolve ? "resolve" : "equilibrate"),
            "): ", one.front().nodes, " -> ", one.back().nodes, " nodes, ", one.back().efg_cells,
            " EFG cells, ", converted, " converted, ", refined, " refined; reactions ", one.front().reaction,
            " ... ", one.back().reaction, "; largest relative difference ", worst);
    CHECK(worst < 1e-8);
  }
}

TEST_CASE(
    "distributed HybridSolver: the checkpoint of a shared adaptive run is whole, and continues on the ranks "
    "or "
    "on one process") {
  using HS = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::Petsc>;
  const auto conditions = plate_conditions(0.015);
  HS::Params params;
  params.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
  params.adapt.error.eta_bar = 8.0;
  params.adapt.limits.max_level = 1;
  auto solver = [&](bool shared) {
    auto s = std::make_unique<HS>(meld::all_fe_discretisation(meld::plate_with_hole_mesh(0)), params);
    if (shared) s->share(meld::petsc_sharing<HS>(PETSC_COMM_WORLD));
    s->prescribe(conditions);
    return s;
  };
  // Uninterrupted, shared and on one process (on rank 0 only: one reference, not one per rank on
  // the cores); the checkpoints after step 2 (an adapted stage).
  const bool root = world().rank() == 0;
  auto one = root ? solver(false) : nullptr;
  auto many = solver(true);
  meld::Checkpoint<3> c_one, c_many;
  for (int step = 1; step <= 3; ++step) {
    if (one) one->advance(step / 3.0, step);
    many->advance(step / 3.0, step);
    if (step == 2) {
      if (one) c_one = one->checkpoint();
      c_many = many->checkpoint();
    }
  }
  // The one-process figures, on every rank.
  double r_one = one ? one->reaction("load")[1] : 0.0;
  long long counts[2] = {one ? static_cast<long long>(one->num_nodes()) : 0,
                         one ? static_cast<long long>(one->num_efg_cells()) : 0};
  MPI_Bcast(&r_one, 1, MPI_DOUBLE, 0, PETSC_COMM_WORLD);
  MPI_Bcast(counts, 2, MPI_LONG_LONG, 0, PETSC_COMM_WORLD);
  const double r_many = many->reaction("load")[1];  // collective: on every rank
  CHECK(count_efg_cells(c_many.layout) > 0);
  CHECK(c_many.load_factor == doctest::Approx(2.0 / 3.0));
  if (root) {
    REQUIRE(c_many.layout.is_efg.size() == c_one.layout.is_efg.size());
    CHECK(c_many.layout.is_efg == c_one.layout.is_efg);  // cells keep their indices
    // The layout and the displacements in the one-process numbering: the one-process checkpoint.
    CHECK(c_many.layout.mesh.cells == c_one.layout.mesh.cells);
    CHECK(c_many.layout.mesh.nodes == c_one.layout.mesh.nodes);
    CHECK(c_many.layout.mesh.node_sets == c_one.layout.mesh.node_sets);
    REQUIRE(c_many.displacement.size() == c_one.displacement.size());
    CHECK((c_many.displacement - c_one.displacement).cwiseAbs().maxCoeff() <=
          1e-10 * c_one.displacement.cwiseAbs().maxCoeff());
    // The history of every point, in one-process order, whatever the ranks.
    REQUIRE(c_many.history.size() == c_one.history.size());
    double worst = 0.0, size = 0.0;
    for (std::size_t i = 0; i < c_one.history.size(); ++i) {
      worst = std::max(worst, std::abs(c_many.history[i] - c_one.history[i]));
      size = std::max(size, std::abs(c_one.history[i]));
    }
    CHECK(worst <= 1e-10 * size);
  }
  // Continued from the shared checkpoint on the ranks, and on one process (rank 0).
  for (const bool shared : {true, false}) {
    if (!shared && !root) continue;
    CAPTURE(shared);
    auto again = solver(shared);
    again->restore(c_many);
    const auto rep = again->advance(1.0, 3);
    CHECK(!rep.adapt.rejected);
    CHECK(again->num_nodes() == counts[0]);
    CHECK(again->num_efg_cells() == counts[1]);
    const double r = again->reaction("load")[1];
    MESSAGE(world().size(), " ranks, restored ", std::string(shared ? "shared" : "on one process"),
            ": step 3 reaction ", r, " against ", r_one, " (one process) and ", r_many, " (shared)");
    CHECK(std::abs(r - r_one) <= 1e-8 * std::abs(r_one));
    CHECK(std::abs(r - r_many) <= 1e-8 * std::abs(r_one));
  }
}
