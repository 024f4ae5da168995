// Plane-strain strip footing on a von Mises (undrained, Tresca-like in plane strain) soil: the limit
// pressure of a smooth rigid footing against Prandtl's (2 + pi) c, c = sigma_y / sqrt(3).

#include "solve_support.hpp"

#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <numbers>

namespace {

// Coordinates 0 .. b (footing half-width) graded towards the footing edge, then b .. width graded
// away from it.
std::vector<double> footing_x(double b, double width, int n_in, int n_out) {
  auto x = meld::graded_coordinates(0.0, b, n_in, 0.15);
  const auto out = meld::graded_coordinates(b, width, n_out, 15.0);
  x.insert(x.end(), out.begin() + 1, out.end());
  return x;
}

}  // namespace

TEST_CASE("strip footing on a von Mises slab (F-bar): limit pressure within 5% of (2 + pi) c") {
  using Solver = meld::SparseLU;  // F-bar: unsymmetric tangent
  // Half of the footing by symmetry (x >= 0); soil 0 <= x <= 5 b, -5 b <= y <= 0 (ground y = 0),
  // one element through the thickness z, u_z = 0 on both faces.
  const double b = 1.0, width = 5.0 * b, depth = 5.0 * b, t = 0.1 * b;
  const double sigma_y = 10.0 * std::sqrt(3.0), c = sigma_y / std::sqrt(3.0);
  // Stiff (E / c = 1e4): the limit is reached at a settlement well below 1% of b, where the change
  // of geometry adds little (about 0.4% per 0.15% of b here).
  const double E = 1.0e4 * c;
  const meld::J2FiniteStrain soil({.E = E, .nu = 0.3, .sigma_y = sigma_y});

  auto mesh =
      meld::tensor_mesh<3>({footing_x(b, width, 10, 14), meld::graded_coordinates(-depth, 0.0, 18, 0.05),
                            std::vector<double>{0.0, t}});
  const double tol = 1e-9 * b;
  auto& footing = mesh.node_sets["footing"];
  for (meld::Index i : mesh.node_set("ymax"))
    if (mesh.nodes(0, i) <= b + tol) footing.push_back(i);
  meld_test::FeModel<3, meld::J2FiniteStrain, Solver> model(std::move(mesh), true);
  const auto& m = model.mesh;
  const double settlement = 0.006 * b;
  auto& solver = model.build({meld::Dirichlet<3>::fixed("symmetry", m.node_set("xmin"), 0),
                              meld::Dirichlet<3>::fixed("roller", m.node_set("xmax"), 0),
                              meld::Dirichlet<3>::fixed("base", m.node_set("ymin"), 0),
                              meld::Dirichlet<3>::fixed("base", m.node_set("ymin"), 1),
                              meld::Dirichlet<3>::fixed("front", m.node_set("zmin"), 2),
                              meld::Dirichlet<3>::fixed("back", m.node_set("zmax"), 2),
                              meld::Dirichlet<3>::linear("footing", m.node_set("footing"), 1, -settlement)},
                             soil);
  const int steps = 4;
  std::vector<double> q;
  int iterations = 0, cutbacks = 0;
  for (int step = 1; step <= steps; ++step) {
    const auto rep = solver.advance(static_cast<double>(step) / steps, step);
    iterations += rep.iterations;
    cutbacks += rep.cutbacks;
    // Footing pressure: total vertical reaction on the footing nodes over the half-width b (times t).
    q.push_back(-solver.reaction(m.node_set("footing"))[1] / (b * t) / c);
  }
  const double prandtl = 2.0 + std::numbers::pi;
  MESSAGE("footing, " << m.num_cells() << " hex8, " << steps << " steps to settlement " << settlement
                      << " b (" << iterations << " Newton iterations, " << cutbacks
                      << " cut-backs): q / c = " << meld_test::join(q, 4));
  MESSAGE("limit pressure q / ((2 + pi) c) = " << q.back() / prandtl);
  CHECK_MESSAGE(std::abs(q.back() / prandtl - 1.0) < 0.05, "q.back() / prandtl = " << q.back() / prandtl);
  // The curve rises to the limit and flattens there: the last quarter of the settlement adds little.
  CHECK(q.front() < 0.9 * prandtl);
  CHECK(q.back() / q[q.size() - 2] - 1.0 < 0.01);
}
