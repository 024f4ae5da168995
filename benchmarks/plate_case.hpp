#pragma once
// The plate with a hole (DESIGN 10.1) as a benchmark case: mesh, FE point tables and a converged
// plastic state after two of the example's 15 steps (u_y = 0.02, just past the peak load), built
// once per (divisions, F-bar) and shared by the benchmarks of a program.

#include <meld/assemble/assembler.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/solve/linear_solvers.hpp>
#include <meld/solve/static_solver.hpp>

#include <map>
#include <memory>
#include <numeric>
#include <tuple>
#include <vector>

namespace bench {

inline const meld::J2FiniteStrain plate_material({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});

/// The solver that brings a case to its state: UMFPACK where present (it takes the 151k-equation
/// F-bar tangents in seconds), else SparseLU; either takes the unsymmetric F-bar tangent.
#if defined(MELD_HAVE_UMFPACK)
using CaseSolver = meld::Umfpack;
#else
using CaseSolver = meld::SparseLU;
#endif

struct PlateCase {
  meld::Mesh<3> mesh;
  meld::PointTable<3> points, centres;
  bool fbar = false;
  std::unique_ptr<meld::StaticSolver<3, meld::J2FiniteStrain, CaseSolver>> solver;
  /// An iterate of the third step: the converged displacement extrapolated by the last increment,
  /// so the plastic zone flows (a representative Newton iterate, not an equilibrium state).
  Eigen::VectorXd u_iterate;

  const meld::DofMap<3>& dofs() const { return solver->dofs(); }
  const std::vector<meld::J2FiniteStrain::State>& states() const { return solver->states(); }
  const meld::PointTable<3>* fbar_centres() const { return fbar ? &centres : nullptr; }
};

/// The case for the given divisions, solved on first use (with CaseSolver).
inline PlateCase& plate_case(meld::PlateWithHoleDivisions d, bool fbar) {
  static std::map<std::tuple<int, int, bool>, std::unique_ptr<PlateCase>> cache;
  auto& slot = cache[{d.in_plane, d.layers, fbar}];
  if (slot) return *slot;
  slot = std::make_unique<PlateCase>();
  PlateCase& c = *slot;
  c.mesh = meld::plate_with_hole_mesh(d);
  c.fbar = fbar;
  std::vector<meld::Index> cells(static_cast<std::size_t>(c.mesh.num_cells()));
  std::iota(cells.begin(), cells.end(), meld::Index{0});
  meld::add_fe_points<3>(c.mesh, cells, 2, c.points, fbar ? &c.centres : nullptr);
  c.points.shrink();
  c.centres.shrink();
  const auto& m = c.mesh;
  std::vector<meld::Dirichlet<3>> bcs{meld::Dirichlet<3>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
                                      meld::Dirichlet<3>::fixed("symmetry_y", m.node_set("symmetry_y"), 1),
                                      meld::Dirichlet<3>::fixed("symmetry_z", m.node_set("symmetry_z"), 2),
                                      meld::Dirichlet<3>::linear("load", m.node_set("load"), 1, 0.15)};
  auto dofs = meld::make_dof_map<3>(m.num_nodes(), bcs);
  c.solver = std::make_unique<meld::StaticSolver<3, meld::J2FiniteStrain, CaseSolver>>(
      c.points, c.fbar_centres(), std::move(dofs), std::move(bcs), m.nodes, plate_material);
  c.solver->advance(1.0 / 15, 1);
  const Eigen::VectorXd u1 = c.solver->displacement();
  c.solver->advance(2.0 / 15, 2);
  c.u_iterate = 2.0 * c.solver->displacement() - u1;
  return c;
}

}  // namespace bench
