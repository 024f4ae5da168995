#include <meld/material/elastic.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/topology.hpp>
#include <meld/solve/static_solver.hpp>

#include <doctest/doctest.h>

#include <numeric>
#include <random>

namespace {

template <int Dim>
meld::Mesh<Dim> distorted_mesh(int n, unsigned seed) {
  std::array<int, Dim> div;
  div.fill(n);
  auto m = meld::box_mesh<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Ones(), div);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.25 / n, 0.25 / n);
  const auto boundary = meld::boundary_faces(m);
  std::vector<char> on_boundary(static_cast<std::size_t>(m.num_nodes()), 0);
  for (const auto& cf : boundary)
    for (int a : meld::face_corners<Dim>(cf.face))
      on_boundary[static_cast<std::size_t>(m.cells[cf.cell][a])] = 1;
  for (meld::Index i = 0; i < m.num_nodes(); ++i)
    if (!on_boundary[static_cast<std::size_t>(i)])
      for (int k = 0; k < Dim; ++k) m.nodes(k, i) += u(rng);
  m.validate();
  return m;
}

// Impose u = G X + c on every boundary node; check every node and the stress field.
template <int Dim, class Material, class Solver>
void patch_test(const Material& mat, bool fbar, double scale) {
  const auto mesh = distorted_mesh<Dim>(4, 17);
  meld::Mat<Dim> G;
  meld::Vec<Dim> c;
  for (int i = 0; i < Dim; ++i) {
    c[i] = 0.01 * (i + 1) * scale;
    for (int j = 0; j < Dim; ++j) G(i, j) = scale * 0.01 * (1 + i + 2 * j) * (i == j ? 2.0 : -0.7);
  }
  std::vector<meld::Index> bnodes;
  for (const auto& cf : meld::boundary_faces(mesh))
    for (int a : meld::face_corners<Dim>(cf.face)) bnodes.push_back(mesh.cells[cf.cell][a]);
  std::sort(bnodes.begin(), bnodes.end());
  bnodes.erase(std::unique(bnodes.begin(), bnodes.end()), bnodes.end());
  std::vector<meld::Dirichlet<Dim>> bcs;
  for (int k = 0; k < Dim; ++k)
    bcs.push_back({"boundary", bnodes, k,
                   [G, c, k](double l, const meld::Vec<Dim>& X) { return l * (G.row(k).dot(X) + c[k]); }});
  std::vector<meld::Index> cells(static_cast<std::size_t>(mesh.num_cells()));
  std::iota(cells.begin(), cells.end(), meld::Index{0});
  meld::PointTable<Dim> table, centres;
  meld::add_fe_points<Dim>(mesh, cells, 2, table, fbar ? &centres : nullptr);
  meld::StaticSolver<Dim, Material, Solver> solver(
      table, fbar ? &centres : nullptr, meld::make_dof_map<Dim>(mesh.num_nodes(), bcs), bcs, mesh.nodes, mat);
  solver.advance(0.5, 1);
  const auto rep = solver.advance(1.0, 2);
  CHECK(rep.last.converged);
  double err = 0.0;
  for (meld::Index i = 0; i < mesh.num_nodes(); ++i) {
    const meld::Vec<Dim> exact = G * mesh.nodes.col(i) + c;
    err = std::max(err, (solver.displacement().template segment<Dim>(i * Dim) - exact).norm());
  }
  CHECK(err < 1e-10 * scale);
  // Constant stress: every Gauss point's F equals I + G.
  double ferr = 0.0;
  for (meld::Index q = 0; q < table.size(); ++q)
    ferr = std::max(ferr, (meld::Assembler<Dim>::deformation_gradient(table, q, solver.displacement()) -
                           meld::Mat<Dim>::Identity() - G)
                              .norm());
  CHECK(ferr < 1e-10);
  MESSAGE(Dim << "D patch test (" << std::string(Material::name) << std::string(fbar ? ", F-bar" : "")
              << "): max nodal error " << err << ", max |F - (I + G)| " << ferr);
}

}  // namespace

TEST_CASE("FE patch test on a distorted mesh: affine displacement reproduced, constant stress") {
  patch_test<3, meld::LinearElastic, meld::SimplicialLDLT>(meld::LinearElastic({.E = 100.0, .nu = 0.3}),
                                                           false, 1.0);
  patch_test<2, meld::LinearElastic, meld::SimplicialLDLT>(meld::LinearElastic({.E = 100.0, .nu = 0.3}),
                                                           false, 1.0);
  patch_test<3, meld::Hencky, meld::SimplicialLDLT>(meld::Hencky({.E = 100.0, .nu = 0.3}), false, 10.0);
  patch_test<3, meld::Hencky, meld::SparseLU>(meld::Hencky({.E = 100.0, .nu = 0.45}), true, 10.0);
  patch_test<2, meld::Hencky, meld::SparseLU>(meld::Hencky({.E = 100.0, .nu = 0.45}), true, 10.0);
  patch_test<3, meld::LinearElastic, meld::ConjugateGradient>(meld::LinearElastic({.E = 100.0, .nu = 0.3}),
                                                              false, 1.0);
}

TEST_CASE("F-bar with a symmetric-only solver is refused with a clear message") {
  auto mesh = meld::box_mesh<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {1, 1, 1});
  meld::PointTable<3> t, c;
  std::vector<meld::Index> cells{0};
  meld::add_fe_points<3>(mesh, cells, 2, t, &c);
  std::vector<meld::Dirichlet<3>> bcs;
  auto make = [&] {
    meld::StaticSolver<3, meld::Hencky, meld::SimplicialLDLT> s(
        t, &c, meld::DofMap<3>(mesh.num_nodes()), bcs, mesh.nodes, meld::Hencky(meld::Hencky::Params{}));
  };
  CHECK_THROWS_WITH_AS(make(), doctest::Contains("F-bar tangent is unsymmetric"), meld::Error);
}
