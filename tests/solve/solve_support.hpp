#pragma once
// Helpers shared by the FE-solver verification tests (tests/solve/): a fixed FE discretisation
// (mesh, point tables, boundary conditions) driven by meld::StaticSolver.

#include <meld/assemble/point_table.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>
#include <meld/solve/static_solver.hpp>

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

namespace meld_test {

/// Every cell of a mesh, in order.
template <int Dim>
std::vector<meld::Index> all_cells(const meld::Mesh<Dim>& m) {
  std::vector<meld::Index> c(static_cast<std::size_t>(m.num_cells()));
  std::iota(c.begin(), c.end(), meld::Index{0});
  return c;
}

/// Nodes on the boundary of a mesh, sorted and unique.
template <int Dim>
std::vector<meld::Index> boundary_nodes(const meld::Mesh<Dim>& m) {
  std::vector<meld::Index> out;
  for (const auto& cf : meld::boundary_faces(m))
    for (int a : meld::face_corners<Dim>(cf.face))
      out.push_back(m.cells[static_cast<std::size_t>(cf.cell)][static_cast<std::size_t>(a)]);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

/// A mesh with its FE point tables (2 x 2 (x 2) Gauss, F-bar centres optional) and a StaticSolver
/// on them. The tables live here, so the solver's references stay valid while the model lives.
template <int Dim, class Material, class Solver>
struct FeModel {
  meld::Mesh<Dim> mesh;
  meld::PointTable<Dim> points, centres;
  bool fbar = false;
  std::unique_ptr<meld::StaticSolver<Dim, Material, Solver>> solver;

  FeModel(meld::Mesh<Dim> m, bool with_fbar) : mesh(std::move(m)), fbar(with_fbar) {
    mesh.validate();
    meld::add_fe_points<Dim>(mesh, all_cells(mesh), 2, points, fbar ? &centres : nullptr);
    points.shrink();
    centres.shrink();
  }
  FeModel(const FeModel&) = delete;
  FeModel& operator=(const FeModel&) = delete;

  /// Build the solver for the given boundary conditions (call once).
  meld::StaticSolver<Dim, Material, Solver>& build(std::vector<meld::Dirichlet<Dim>> bcs, const Material& mat,
                                                   meld::NewtonParams newton = {}) {
    auto dofs = meld::make_dof_map<Dim>(mesh.num_nodes(), bcs);
    solver = std::make_unique<meld::StaticSolver<Dim, Material, Solver>>(points, fbar ? &centres : nullptr,
                                                                         std::move(dofs), std::move(bcs),
                                                                         mesh.nodes, mat, Solver{}, newton);
    return *solver;
  }
};

/// `a, b, c` as text, for MESSAGE.
inline std::string join(const std::vector<double>& v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  for (std::size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v[i];
  return s.str();
}

/// Observed convergence rates `log(e_i / e_{i+1}) / log(h_i / h_{i+1})`.
inline std::vector<double> rates(const std::vector<double>& e, const std::vector<double>& h) {
  std::vector<double> r;
  for (std::size_t i = 0; i + 1 < e.size(); ++i)
    r.push_back(std::log(e[i] / e[i + 1]) / std::log(h[i] / h[i + 1]));
  return r;
}

}  // namespace meld_test
