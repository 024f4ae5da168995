// Thick-walled cylinder under internal pressure, plane strain, elastic-perfectly plastic von Mises:
// the elastic pressure against Lame's solution and the fully plastic pressure against
// (2 / sqrt(3)) sigma_y ln(b / a) (Hill, The Mathematical Theory of Plasticity, ch. V).

#include "solve_support.hpp"

#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <numbers>

TEST_CASE("thick-walled cylinder (plane strain, quad4, F-bar): fully plastic pressure within 3%") {
  using Solver = meld::SparseLU;
  const double a = 1.0, b = 2.0, E = 2.0e5, nu = 0.3, sigma_y = 200.0;
  const int n_r = 16, n_theta = 16;
  const meld::J2FiniteStrain steel({.E = E, .nu = nu, .sigma_y = sigma_y});
  meld_test::FeModel<2, meld::J2FiniteStrain, Solver> model(
      meld::ring_sector_mesh_2d(a, b, n_r, n_theta, std::numbers::pi / 2, 2.0), true);
  const auto& m = model.mesh;
  // No pressure loads: the inner radial displacement is prescribed, u = u_a X / |X| on r = a.
  const double u_a = 0.008 * a;
  std::vector<meld::Dirichlet<2>> bcs{meld::Dirichlet<2>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
                                      meld::Dirichlet<2>::fixed("symmetry_y", m.node_set("symmetry_y"), 1)};
  for (int k = 0; k < 2; ++k)
    bcs.push_back({"inner", m.node_set("inner"), k,
                   [u_a, k](double l, const meld::Vec<2>& X) { return l * u_a * X[k] / X.norm(); }});
  auto& solver = model.build(std::move(bcs), steel);

  // Pressure from the reaction: consistent nodal forces of a uniform pressure p on the n_theta
  // chords of the inner polygon sum, in the radial directions of their nodes, to
  // p n_theta a sin(dtheta) (per unit thickness).
  const double dtheta = std::numbers::pi / 2 / n_theta;
  const auto& inner = m.node_set("inner");
  auto pressure = [&] {
    double s = 0.0;
    for (meld::Index i : inner) s += solver.reaction({i}).dot(m.nodes.col(i).normalized());
    return s / (n_theta * a * std::sin(dtheta));
  };

  const int steps = 20;
  std::vector<double> p;
  for (int step = 1; step <= steps; ++step) {
    REQUIRE(solver.advance(static_cast<double>(step) / steps, step).last.converged);
    p.push_back(pressure());
  }
  // Elastic first step against Lame: u = A r + B / r with sigma_r(b) = 0 gives
  // p = 2 (lambda + mu) A (b^2 / a^2 - 1), A = u_a / (a + (lambda + mu) b^2 / (mu a)).
  const double mu = E / (2 * (1 + nu)), lm = E / (2 * (1 + nu) * (1 - 2 * nu));  // lambda + mu
  const double u1 = u_a / steps, A = u1 / (a + lm * b * b / (mu * a));
  const double p_lame = 2 * lm * A * (b * b / (a * a) - 1);
  const double p_limit = 2 / std::sqrt(3.0) * sigma_y * std::log(b / a);
  // The same with the current radii (finite strain): the wall thins a little as it expands.
  const Eigen::VectorXd& u = solver.displacement();
  const meld::Index i_a = inner.front();
  double u_b = 0.0;
  for (meld::Index i : m.node_set("outer")) u_b += u.segment<2>(i * 2).dot(m.nodes.col(i).normalized());
  u_b /= static_cast<double>(m.node_set("outer").size());
  const double a_now = a + u.segment<2>(i_a * 2).norm(), b_now = b + u_b;
  const double p_limit_now = 2 / std::sqrt(3.0) * sigma_y * std::log(b_now / a_now);
  MESSAGE("thick cylinder b/a = 2, " << m.num_cells() << " quad4: p(step 1) / p_Lame = " << p.front() / p_lame
                                     << "; p / p_limit over the steps: "
                                     << meld_test::join(
                                            [&] {
                                              std::vector<double> r;
                                              for (double v : p) r.push_back(v / p_limit);
                                              return r;
                                            }(),
                                            4));
  MESSAGE("fully plastic: p / p_limit = " << p.back() / p_limit << " (reference radii), Cauchy p / p_limit = "
                                          << p.back() * a / a_now / p_limit_now << " (current radii)");
  CHECK_MESSAGE(std::abs(p.front() / p_lame - 1.0) < 0.01, "p.front() / p_lame = " << p.front() / p_lame);
  CHECK_MESSAGE(std::abs(p.back() / p_limit - 1.0) < 0.03, "p.back() / p_limit = " << p.back() / p_limit);
  // The response has flattened onto the limit.
  CHECK(std::abs(p.back() / p[3 * steps / 4 - 1] - 1.0) < 0.01);
}
