// Finite-strain J2 plasticity through the EFG zone and the FE-EFG coupling. A homogeneous
// deformation imposed on the whole boundary is the exact discrete solution when the discretisation
// passes the patch test (max-ent with VCI, DESIGN 5), so every integration point must follow the
// single material point driven through the same F history, and the reactions must be P times the
// face areas. Newton must converge quadratically with EFG points (consistent, Petrov-Galerkin
// tangent).

#include "efg/efg_support.hpp"

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/j2_finite_strain.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

namespace {

using Solver3 = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::SparseLU>;

// A non-proportional path F(l) = I + l G1 + l^2 G2 with stretches and shears of about 10 % at
// l = 1, ten times the yield strain sigma_y / E of the default constants.
meld::Mat<3> F_of(double l) {
  meld::Mat<3> G1, G2;
  G1 << 0.12, 0.04, 0.0,  //
      0.0, -0.05, 0.03,   //
      0.02, 0.0, -0.04;
  G2 << -0.03, 0.0, 0.05,  //
      0.02, 0.04, 0.0,     //
      0.0, -0.03, 0.02;
  return meld::Mat<3>::Identity() + l * G1 + l * l * G2;
}

std::string sequence(const std::vector<double>& r) {
  std::ostringstream os;
  os.precision(3);
  for (double v : r) os << ' ' << v;
  return os.str();
}

// Quadratic convergence: r_{k+1} <= C r_k^2 for the last iterations that are above the round-off
// floor (r_{k+1} > floor) and in the asymptotic range (r_k < 1e-2). Returns how many pairs
// were checked.
int check_quadratic(const std::vector<double>& r, double C, double floor = 1e-13) {
  int checked = 0;
  for (std::size_t k = 0; k + 1 < r.size(); ++k) {
    if (r[k + 1] <= floor || r[k] >= 1e-2) continue;
    CHECK_MESSAGE(r[k + 1] <= C * r[k] * r[k],
                  "r_" << k + 1 << " = " << r[k + 1] << " after r_" << k << " = " << r[k]);
    ++checked;
  }
  return checked;
}

struct Homogeneous {
  double tau = 0.0, eps_p = 0.0, u = 0.0, reaction = 0.0;  // largest relative deviations over the steps
  double cells = 0.0;  // of the cell averages (HybridSolver::cell_fields) at the last step
  double eps_p_final = 0.0;
  int plastic_steps = 0;
  double last_residual = 1.0;  // of the last step
  std::string residuals;
};

// Affine boundary displacement u = (F(l) - I) X in `steps` equal steps on the unit cube with n^3
// cells, the cells whose centroid satisfies `efg` being EFG cells; compares every step with the
// single material point.
Homogeneous homogeneous_path(int n, const std::function<bool(const meld::Vec<3>&)>& efg, int steps,
                             bool check_reactions) {
  const auto mesh = efg_test::box_with_boundary<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {n, n, n});
  Solver3::Params p;
  p.newton.tolerance = 1e-11;
  Solver3 s(mesh, p);
  s.convert_to_efg(efg_test::cells_where<3>(mesh, efg));
  for (int k = 0; k < 3; ++k)
    s.prescribe("boundary", k, [k](double l, const meld::Vec<3>& X) {
      return ((F_of(l) - meld::Mat<3>::Identity()) * X)[k];
    });
  const meld::J2FiniteStrain point(p.material);
  auto state = point.initial_state();
  meld::MaterialResponse resp;
  Homogeneous h;
  for (int step = 1; step <= steps; ++step) {
    const double l = static_cast<double>(step) / steps;
    const meld::Mat<3> F = F_of(l);
    auto next = state;
    REQUIRE(point.update(F, state, next, resp) == meld::MaterialStatus::ok);
    state = next;
    h.plastic_steps += resp.plastic;
    const auto rep = s.solve_to(l, step);
    REQUIRE(rep.last.converged);
    CHECK(rep.cutbacks == 0);  // the history must follow the same F path as the single point
    if (step == steps) {
      h.residuals = sequence(rep.last.residuals);
      h.last_residual = rep.last.residuals.back();
    }
    const auto pf = s.point_fields();
    for (meld::Index q = 0; q < s.points().size(); ++q) {
      h.tau = std::max(h.tau, (pf.tau[static_cast<std::size_t>(q)] - resp.tau).norm() / resp.tau.norm());
      h.eps_p =
          std::max(h.eps_p, std::abs(pf.eps_p[q] - meld::J2FiniteStrain::effective_plastic_strain(state)) /
                                meld::J2FiniteStrain::effective_plastic_strain(state));
    }
    if (step == steps) {
      const Eigen::MatrixXd cf = s.cell_fields();
      REQUIRE(cf.rows() == 2);
      REQUIRE(cf.cols() == mesh.num_cells());
      const double ep = meld::J2FiniteStrain::effective_plastic_strain(state);
      const double vm = meld::von_mises(meld::cauchy_stress(F, resp.tau));
      for (meld::Index c = 0; c < cf.cols(); ++c)
        h.cells = std::max({h.cells, std::abs(cf(0, c) - ep) / ep, std::abs(cf(1, c) - vm) / vm});
    }
    const auto& u = s.displacement();
    for (meld::Index I = 0; I < mesh.num_nodes(); ++I) {
      const meld::Vec<3> X = mesh.nodes.col(I);
      h.u = std::max(h.u, (u.segment<3>(I * 3) - (F - meld::Mat<3>::Identity()) * X).norm() /
                              (F - meld::Mat<3>::Identity()).norm());
    }
    // Faces x = 0 and x = 1 (unit area): the reaction is -P e_x and P e_x. The strips next to their
    // edges on the side faces cancel pairwise when the side faces are mirror images of each other.
    if (check_reactions) {
      const meld::Vec<3> Px = resp.P.col(0);
      h.reaction = std::max(h.reaction, (s.reaction("xmax") - Px).norm() / resp.P.norm());
      h.reaction = std::max(h.reaction, (s.reaction("xmin") + Px).norm() / resp.P.norm());
    }
  }
  h.eps_p_final = meld::J2FiniteStrain::effective_plastic_strain(state);
  return h;
}

void report(const std::string& what, const Homogeneous& h) {
  MESSAGE(what << ": largest relative deviation from the single material point over the steps: tau " << h.tau
               << ", eps_p " << h.eps_p << " (final eps_p " << h.eps_p_final << "), nodal u " << h.u
               << ", reactions " << h.reaction << "; last step's Newton residuals" << h.residuals
               << " (the tangent predictor already lands on the homogeneous solution)");
}

}  // namespace

TEST_CASE(
    "homogeneous finite-strain J2 path: all-EFG and coupled discretisations follow the material point") {
  const int steps = 6;
  const auto all = homogeneous_path(
      3, [](const meld::Vec<3>&) { return true; }, steps, true);
  report("all-EFG 3x3x3", all);
  const auto planar = homogeneous_path(
      4, [](const meld::Vec<3>& x) { return x[0] < 0.5; }, steps, true);
  report("coupled 4x4x4, planar interface", planar);
  const auto stair = homogeneous_path(
      4, [](const meld::Vec<3>& x) { return x.sum() < 1.5; }, steps, false);
  report("coupled 4x4x4, staircase interface", stair);
  for (const auto* h : {&all, &planar, &stair}) {
    CHECK(h->plastic_steps == steps);
    CHECK(h->eps_p_final > 0.05);
    CHECK(h->tau < 1e-10);
    CHECK(h->eps_p < 1e-10);
    CHECK(h->u < 1e-10);
    CHECK(h->reaction < 1e-10);
    CHECK(h->cells < 1e-10);
    CHECK(h->last_residual < 1e-12);
  }
}

TEST_CASE("Newton converges quadratically on an inhomogeneous plastic problem with EFG points") {
  // A block fixed at its base, sheared and compressed non-uniformly at its top, the rest free; the
  // residual after the tangent predictor is far from round-off, so the iterations show the rate.
  const auto mesh = efg_test::box_with_boundary<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {4, 4, 4});
  for (const bool all_efg : {false, true}) {
    Solver3::Params p;
    p.newton.tolerance = 1e-11;
    Solver3 s(mesh, p);
    const auto cells =
        efg_test::cells_where<3>(mesh, [all_efg](const meld::Vec<3>& x) { return all_efg || x.sum() < 1.6; });
    s.convert_to_efg(cells);
    for (int k = 0; k < 3; ++k) s.fix("zmin", k);
    s.prescribe("zmax", 0, [](double l, const meld::Vec<3>& X) { return 0.04 * l * (1.0 + X[1]); });
    s.prescribe("zmax", 1, 0.0);
    s.prescribe("zmax", 2,
                [](double l, const meld::Vec<3>& X) { return -0.05 * l * (1.0 + 0.5 * X[0] * X[1]); });
    std::string seqs;
    int checked = 0;
    meld::Index plastic = 0;
    for (int step = 1; step <= 4; ++step) {
      const auto rep = s.solve_to(0.25 * step, step);
      REQUIRE(rep.last.converged);
      seqs += meld::detail::cat("\n  step ", step, " (", rep.last.plastic_points.back(),
                                " plastic points):", sequence(rep.last.residuals));
      plastic = rep.last.plastic_points.back();
      if (step >= 2) checked += check_quadratic(rep.last.residuals, 30.0);
    }
    MESSAGE("Newton residuals, block with " << cells.size() << " EFG cells of " << mesh.num_cells()
                                            << " (staircase interface unless all EFG):" << seqs);
    CHECK(plastic > s.points().size() / 2);
    CHECK(checked >= 4);
  }
}
