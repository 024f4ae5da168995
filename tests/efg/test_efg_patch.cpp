// Linear patch tests of the EFG zone and the FE-EFG coupling: an affine displacement imposed on the
// boundary nodes is reproduced at every node to round-off (variationally consistent integration).

#include <meld/adapt/refinement.hpp>
#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/topology.hpp>

#include <doctest/doctest.h>

#include <functional>
#include <numeric>
#include <random>
#include <string>

namespace {

template <int Dim>
meld::Mesh<Dim> patch_mesh(int n, bool distort, unsigned seed = 3) {
  std::array<int, Dim> div;
  div.fill(n);
  auto m = meld::box_mesh<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Ones(), div);
  std::vector<char> on_boundary(static_cast<std::size_t>(m.num_nodes()), 0);
  for (const auto& cf : meld::boundary_faces(m))
    for (int a : meld::face_corners<Dim>(cf.face))
      on_boundary[static_cast<std::size_t>(m.cells[cf.cell][a])] = 1;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.2 / n, 0.2 / n);
  std::vector<meld::Index> boundary;
  for (meld::Index i = 0; i < m.num_nodes(); ++i) {
    if (on_boundary[static_cast<std::size_t>(i)])
      boundary.push_back(i);
    else if (distort)
      for (int k = 0; k < Dim; ++k) m.nodes(k, i) += u(rng);
  }
  m.node_sets["boundary"] = boundary;
  return m;
}

// Solve with u = G X + c on the boundary; returns the largest nodal error relative to |G|.
template <int Dim, template <int, class> class Shape>
double patch_error(const meld::Mesh<Dim>& mesh, const std::function<bool(const meld::Vec<Dim>&)>& efg_region,
                   meld::Index* efg_cells = nullptr) {
  using Solver = meld::HybridSolver<Dim, meld::CubicSpline, Shape, meld::LinearElastic, meld::SparseLU>;
  typename Solver::Params p;
  p.material = {.E = 100.0, .nu = 0.3};
  Solver s(mesh, p);
  std::vector<meld::Index> cells;
  for (meld::Index c = 0; c < mesh.num_cells(); ++c)
    if (efg_region(mesh.centroid(c))) cells.push_back(c);
  s.convert_to_efg(cells);
  meld::Mat<Dim> G;
  meld::Vec<Dim> c;
  for (int i = 0; i < Dim; ++i) {
    c[i] = 0.003 * (i + 1);
    for (int j = 0; j < Dim; ++j) G(i, j) = 0.01 * (1 + i + 2 * j) * (i == j ? 2.0 : -0.7);
  }
  for (int k = 0; k < Dim; ++k)
    s.prescribe("boundary", k,
                [G, c, k](double l, const meld::Vec<Dim>& X) { return l * (G.row(k).dot(X) + c[k]); });
  const auto rep = s.solve_to(1.0, 1);
  REQUIRE(rep.last.converged);
  if (efg_cells) *efg_cells = s.num_efg_cells();
  double err = 0.0;
  for (meld::Index i = 0; i < mesh.num_nodes(); ++i)
    err = std::max(err, (s.displacement().template segment<Dim>(i * Dim) - G * mesh.nodes.col(i) - c).norm());
  return err / G.norm();
}

template <int Dim>
bool everywhere(const meld::Vec<Dim>&) {
  return true;
}
template <int Dim>
bool half_planar(const meld::Vec<Dim>& x) {
  return x[0] < 0.5;
}
template <int Dim>
bool staircase(const meld::Vec<Dim>& x) {
  return x.sum() < 0.5 * Dim;
}
template <int Dim>
bool interior_block(const meld::Vec<Dim>& x) {
  return ((x.array() - 0.5).abs() < 0.3).all();
}

}  // namespace

TEST_CASE_TEMPLATE("EFG patch tests with max-ent: all-EFG and coupled, planar and staircase interfaces", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const int n = Dim == 2 ? 8 : 4;
  for (bool distort : {false, true}) {
    const auto mesh = patch_mesh<Dim>(n, distort);
    meld::Index ne = 0;
    const double e_all = patch_error<Dim, meld::MaxEnt>(mesh, everywhere<Dim>, &ne);
    CHECK(ne == mesh.num_cells());
    const double e_planar = patch_error<Dim, meld::MaxEnt>(mesh, half_planar<Dim>, &ne);
    CHECK(ne == mesh.num_cells() / 2);
    const double e_stair = patch_error<Dim, meld::MaxEnt>(mesh, staircase<Dim>, &ne);
    CHECK(ne > 0);
    CHECK(ne < mesh.num_cells());
    MESSAGE(Dim << "D max-ent patch test" << std::string(distort ? " (distorted mesh)" : "") << ": all-EFG "
                << e_all << ", planar interface " << e_planar << ", staircase interface " << e_stair);
    CHECK(e_all < 1e-10);
    CHECK(e_planar < 1e-10);
    CHECK(e_stair < 1e-10);
  }
}

TEST_CASE("VCI on a refined mapped mesh: faces against finer cells are interior") {
  // The plate's mapped mesh (curved, so its coordinates are not exact in binary), all EFG, with the
  // ligament's cells refined once: coarse cell faces lie against four finer faces each. VCI must
  // treat them as interior faces. It once took some of them for the zone's boundary and added their
  // boundary integrals: the correction then spoilt the refined zone (1 % too soft elastically, a
  // plastic limit load 3 % low). (No patch test here: the hole is concave, so max-ent has no weak
  // Kronecker delta on it and nodal values prescribed there are not the field's.)
  meld::Discretisation<3> d;
  d.mesh = meld::plate_with_hole_mesh(0);
  d.is_efg.assign(static_cast<std::size_t>(d.mesh.num_cells()), 1);
  d.level.assign(static_cast<std::size_t>(d.mesh.num_cells()), 0);
  std::vector<meld::Index> ligament;
  for (meld::Index c = 0; c < d.mesh.num_cells(); ++c)
    if (d.mesh.centroid(c)[0] > 0.5 && d.mesh.centroid(c)[1] < 0.6) ligament.push_back(c);
  const auto rep = meld::refine_cells(d.mesh, d.is_efg, d.level, std::span<const meld::Index>(ligament));
  REQUIRE(rep.cells_refined == static_cast<meld::Index>(ligament.size()));
  REQUIRE(rep.cells_refined < 160);

  // The corrected gradients of the partition of unity integrate to the closed boundary's normal
  // integral, which is zero: sum_q w_q sum_a grad~N_a(x_q) = sum_faces int n dS = 0. A face counted
  // as boundary that is not adds its area vector.
  const meld::MaxEnt<3, meld::CubicSpline> family{};
  meld::DiscretisationParams dp;
  dp.efg_order = 2;
  const meld::HybridDiscretisation<3, meld::MaxEnt<3, meld::CubicSpline>> hd(d, family, dp, {});
  const auto& t = hd.points();
  meld::Vec<3> total = meld::Vec<3>::Zero();
  double scale = 0.0;
  for (meld::Index q = 0; q < t.size(); ++q) {
    const auto G = t.test_grads(q);
    for (Eigen::Index a = 0; a < G.cols(); ++a) {
      total += t.weight[static_cast<std::size_t>(q)] * G.col(a);
      scale += t.weight[static_cast<std::size_t>(q)] * G.col(a).norm();
    }
  }
  MESSAGE("refined plate, all EFG: |sum w grad~N| = " << total.norm()
                                                      << " against sum w |grad~N| = " << scale);
  CHECK(total.norm() < 1e-12 * scale);
}

TEST_CASE_TEMPLATE("EFG patch tests with MLS: coupled zones pass exactly, all-EFG only approximately", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const auto mesh = patch_mesh<Dim>(Dim == 2 ? 10 : 5, true);
  const double e_interior = patch_error<Dim, meld::MLS>(mesh, interior_block<Dim>);
  const double e_planar_inner = patch_error<Dim, meld::MLS>(mesh, [](const meld::Vec<Dim>& x) {
    return x[0] > 0.3 && x[0] < 0.7 && ((x.array() - 0.5).abs() < 0.35).all();
  });
  // MLS lacks the weak Kronecker delta: interior nodes' shape functions reach the boundary, so
  // essential conditions imposed on nodal values are not exact where the EFG zone meets it.
  const double e_all = patch_error<Dim, meld::MLS>(mesh, everywhere<Dim>);
  MESSAGE(Dim << "D MLS patch test (distorted): interior EFG block " << e_interior << ", slab "
              << e_planar_inner << ", all-EFG (nodal imposition, not exact for MLS) " << e_all);
  CHECK(e_interior < 1e-10);
  CHECK(e_planar_inner < 1e-10);
  CHECK(e_all < 1e-2);
  CHECK(e_all > 1e-12);  // documents that direct imposition is not exact with MLS
}

TEST_CASE("without variationally consistent integration the Gauss-integrated EFG patch test is not exact") {
  const auto mesh = patch_mesh<2>(8, true);
  using Solver =
      meld::HybridSolver<2, meld::CubicSpline, meld::MaxEnt, meld::LinearElastic, meld::SimplicialLDLT>;
  typename Solver::Params p;
  p.material = {.E = 100.0, .nu = 0.3};
  CHECK_FALSE(p.efg.vci);          // off by default with a symmetric solver
  p.fe.fbar = p.efg.fbar = false;  // the plain discretisation, whose tangent is symmetric
  Solver s(mesh, p);
  std::vector<meld::Index> all(static_cast<std::size_t>(mesh.num_cells()));
  std::iota(all.begin(), all.end(), meld::Index{0});
  s.convert_to_efg(all);
  for (int k = 0; k < 2; ++k)
    s.prescribe("boundary", k, [k](double l, const meld::Vec<2>& X) { return l * 0.01 * (k + 1) * X[0]; });
  s.solve_to(1.0, 1);
  double err = 0.0;
  for (meld::Index i = 0; i < mesh.num_nodes(); ++i)
    for (int k = 0; k < 2; ++k)
      err = std::max(err, std::abs(s.displacement()[i * 2 + k] - 0.01 * (k + 1) * mesh.nodes(0, i)));
  MESSAGE("2D max-ent patch test with plain Gauss integration (distorted): " << err);
  CHECK(err > 1e-8);
  CHECK(err < 1e-2);
}

TEST_CASE("a symmetric solver with variationally consistent integration is refused") {
  const auto mesh = patch_mesh<2>(4, false);
  using Solver =
      meld::HybridSolver<2, meld::CubicSpline, meld::MaxEnt, meld::LinearElastic, meld::SimplicialLDLT>;
  typename Solver::Params p;
  p.efg.vci = true;
  p.fe.fbar = p.efg.fbar = false;
  for (const bool fbar : {false, true}) {
    p.efg.fbar = fbar;  // F-bar EFG cells are refused too, naming F-bar
    Solver s(mesh, p);
    std::vector<meld::Index> cells{0, 1};
    s.convert_to_efg(cells);
    s.fix("boundary", 0);
    s.fix("boundary", 1);
    CHECK_THROWS_WITH_AS(s.solve_to(1.0, 1), doctest::Contains(fbar ? "F-bar" : "variationally consistent"),
                         meld::Error);
  }
}
