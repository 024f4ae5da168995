// Properties of the assembled system the linear solvers rely on: the result of the parallel assembly
// does not depend on the thread count, and the tangent is symmetric without F-bar (DESIGN 9: check
// it before relying on a symmetric solver) and unsymmetric with it.

#include "solve_support.hpp"

#include <meld/assemble/assembler.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <cstring>
#include <random>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace {

const meld::J2FiniteStrain steel({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});

// A displacement that stretches the plate 3% along y (three times the yield strain, so most points
// return plastically from the virgin state) with a small random part that breaks every symmetry.
Eigen::VectorXd plastic_displacement(const meld::Mesh<3>& m, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> r(-1.0, 1.0);
  Eigen::VectorXd u(3 * m.num_nodes());
  for (meld::Index i = 0; i < m.num_nodes(); ++i) {
    const meld::Vec<3> X = m.nodes.col(i);
    u.segment<3>(3 * i) =
        meld::Vec<3>(-0.01 * X[0], 0.03 * X[1], -0.01 * X[2]) +
        2e-3 * meld::Vec<3>(r(rng), r(rng), r(rng)).cwiseProduct(meld::Vec<3>(0.05, 0.05, 0.02));
  }
  return u;
}

struct Assembled {
  Eigen::VectorXd f;
  Eigen::SparseMatrix<double> K;
  std::vector<meld::J2FiniteStrain::State> states;
  meld::AssemblyReport report;
};

Assembled assemble(meld::Assembler<3>& asmb, const Eigen::VectorXd& u, meld::Index n_points) {
  Assembled a;
  const std::vector<meld::J2FiniteStrain::State> old(static_cast<std::size_t>(n_points),
                                                     steel.initial_state());
  a.states = old;
  a.report = asmb.assemble(steel, u, old, a.states, a.f);
  a.K = asmb.matrix();
  return a;
}

bool same_bits(const double* a, const double* b, std::size_t n) {
  return std::memcmp(a, b, n * sizeof(double)) == 0;
}

}  // namespace

TEST_CASE("parallel assembly: 1 and 2 threads give bitwise identical f_int, K and states") {
#if defined(MELD_HAVE_OPENMP)
  const auto mesh = meld::plate_with_hole_mesh(1);  // 1280 hex8: colours large enough to run in parallel
  meld::PointTable<3> points, centres;
  meld::add_fe_points<3>(mesh, meld_test::all_cells(mesh), 2, points, &centres);
  meld::DofMap<3> dofs(mesh.num_nodes());
  for (meld::Index i : mesh.node_set("symmetry_y")) dofs.constrain(i, 1);
  dofs.finalize();
  meld::Assembler<3> asmb(points, &centres, dofs);
  std::size_t largest = 0;
  for (const auto& c : asmb.colours()) largest = std::max(largest, c.size());
  REQUIRE(largest > 64);  // the threshold of the parallel loop
  const Eigen::VectorXd u = plastic_displacement(mesh, 11);

  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const Assembled one = assemble(asmb, u, points.size());
  omp_set_num_threads(2);
  REQUIRE(omp_get_max_threads() == 2);
  const Assembled two = assemble(asmb, u, points.size());
  omp_set_num_threads(saved);

  REQUIRE(one.report.ok());
  MESSAGE("plate level 1: " << asmb.num_cells() << " cells in " << asmb.colours().size()
                            << " colours (largest " << largest << "), " << one.report.plastic_points << " of "
                            << points.size() << " points plastic, " << one.K.nonZeros() << " non-zeros");
  CHECK(one.report.plastic_points > points.size() / 2);
  CHECK(one.report.plastic_points == two.report.plastic_points);
  REQUIRE(one.f.size() == two.f.size());
  CHECK(same_bits(one.f.data(), two.f.data(), static_cast<std::size_t>(one.f.size())));
  REQUIRE(one.K.nonZeros() == two.K.nonZeros());
  CHECK(same_bits(one.K.valuePtr(), two.K.valuePtr(), static_cast<std::size_t>(one.K.nonZeros())));
  bool states_same = true;
  for (std::size_t q = 0; q < one.states.size(); ++q)
    states_same = states_same && std::memcmp(&one.states[q], &two.states[q], sizeof(one.states[q])) == 0;
  CHECK(states_same);
#else
  MESSAGE("built without OpenMP: the assembly is serial, nothing to compare");
#endif
}

TEST_CASE("tangent symmetry: symmetric to round-off without F-bar, unsymmetric with F-bar") {
  const auto mesh = meld::plate_with_hole_mesh(0);
  const Eigen::VectorXd u = plastic_displacement(mesh, 5);
  auto asymmetry = [&](bool fbar) {
    meld::PointTable<3> points, centres;
    meld::add_fe_points<3>(mesh, meld_test::all_cells(mesh), 2, points, fbar ? &centres : nullptr);
    meld::DofMap<3> dofs(mesh.num_nodes());
    for (meld::Index i : mesh.node_set("symmetry_x")) dofs.constrain(i, 0);
    for (meld::Index i : mesh.node_set("load")) dofs.constrain(i, 1);
    dofs.finalize();
    meld::Assembler<3> asmb(points, fbar ? &centres : nullptr, dofs);
    const Assembled a = assemble(asmb, u, points.size());
    REQUIRE(a.report.ok());
    CHECK(a.report.plastic_points > points.size() / 2);
    const Eigen::SparseMatrix<double> Kt = a.K.transpose();
    const Eigen::SparseMatrix<double> D = a.K - Kt;
    const double skew = D.nonZeros() ? D.coeffs().cwiseAbs().maxCoeff() : 0.0;
    return skew / a.K.coeffs().cwiseAbs().maxCoeff();
  };
  const double plain = asymmetry(false), fbar = asymmetry(true);
  MESSAGE("plastic plate tangent: max |K - K^T| / max |K| = " << plain << " (full integration), " << fbar
                                                              << " (F-bar)");
  CHECK(plain < 1e-13);
  CHECK(fbar > 1e-3);
}
