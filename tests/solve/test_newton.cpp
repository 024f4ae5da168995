// Newton-Raphson on the plate with a hole (DESIGN 10.1): quadratic convergence in a plastic step
// with the consistent F-bar tangent, and the cut-back / failure protocol of StaticSolver::advance.

#include "solve_support.hpp"

#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <string>

namespace {

using Plate = meld_test::FeModel<3, meld::J2FiniteStrain, meld::SparseLU>;
const meld::J2FiniteStrain plate_material({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});
constexpr double plate_stretch = 0.15;  // u_y on y = 1.8 at load factor 1 (15 steps in the example)

// The boundary conditions of examples/plate_with_hole.
meld::StaticSolver<3, meld::J2FiniteStrain, meld::SparseLU>& build_plate(Plate& p,
                                                                         meld::NewtonParams newton = {}) {
  const auto& m = p.mesh;
  return p.build({meld::Dirichlet<3>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
                  meld::Dirichlet<3>::fixed("symmetry_y", m.node_set("symmetry_y"), 1),
                  meld::Dirichlet<3>::fixed("symmetry_z", m.node_set("symmetry_z"), 2),
                  meld::Dirichlet<3>::linear("load", m.node_set("load"), 1, plate_stretch)},
                 plate_material, newton);
}

meld::Index plastic_points(const std::vector<meld::J2FiniteStrain::State>& states) {
  meld::Index n = 0;
  for (const auto& s : states) n += s.eps_p > 0.0;
  return n;
}

// The quadratic tail of a Newton history: the pairs (r_k, r_{k+1}) after the set of plastic points
// has stopped changing (before that the residual is not smooth and Newton need not converge
// quadratically) and with r_{k+1} above the round-off floor.
struct Tail {
  double C = 0.0;  // max r_{k+1} / r_k^2 over the pairs
  int pairs = 0;
  bool full_steps = true;  // the line search took s = 1 for every correction in the tail
};
Tail quadratic_tail(const meld::NewtonReport& r, double floor) {
  Tail t;
  std::size_t settled = r.plastic_points.size() - 1;
  while (settled > 0 && r.plastic_points[settled - 1] == r.plastic_points.back()) --settled;
  for (std::size_t k = settled; k + 1 < r.residuals.size(); ++k) {
    t.full_steps = t.full_steps && r.step_lengths[k + 1] == 1.0;
    if (r.residuals[k + 1] <= floor) continue;
    t.C = std::max(t.C, r.residuals[k + 1] / (r.residuals[k] * r.residuals[k]));
    ++t.pairs;
  }
  return t;
}

// Equilibrium of the current state: prescribed values at the solver's load factor on the
// constrained DOFs, and the free residual within the Newton tolerance of the reactions.
template <class S>
void check_converged_state(const S& solver, const Plate& p) {
  const auto& u = solver.displacement();
  const auto& f = solver.internal_force();
  const auto& dofs = solver.dofs();
  for (meld::Index i : p.mesh.node_set("load"))
    CHECK(u[i * 3 + 1] == doctest::Approx(solver.load_factor() * plate_stretch).epsilon(1e-12));
  double free = 0.0, fixed = 0.0;
  for (meld::Index d = 0; d < dofs.num_dofs(); ++d) (dofs.eq(d) >= 0 ? free : fixed) += f[d] * f[d];
  CHECK(std::sqrt(free) <= 1e-8 * std::sqrt(fixed));
}

}  // namespace

TEST_CASE("plate with a hole: Newton converges quadratically in plastic steps (F-bar, SparseLU)") {
  Plate plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = build_plate(plate);  // default Newton: energy line search on
  int pairs = 0;
  double C = 0.0;
  for (int step = 1; step <= 4; ++step) {
    const meld::Index before = plastic_points(solver.states());
    const auto rep = solver.advance(step / 15.0, step);
    REQUIRE(rep.last.converged);
    const auto& r = rep.last;
    const Tail t = quadratic_tail(r, 1e-11);
    MESSAGE(
        "step " << step << " (u_y = " << step * plate_stretch / 15 << "): " << rep.iterations
                << " iterations, " << rep.cutbacks << " cut-backs, points with eps_p > 0: " << before
                << " -> " << plastic_points(solver.states()) << "; last sub-step: relative residuals "
                << meld_test::join(r.residuals, 2) << "; plastic points per iteration "
                << meld_test::join(std::vector<double>(r.plastic_points.begin(), r.plastic_points.end()), 4)
                << "; line-search steps " << meld_test::join(r.step_lengths, 2) << "; tail: " << t.pairs
                << " pairs, max r_{k+1} / r_k^2 = " << t.C);
    // Plastic steps: points flow plastically at the converged iterate of each.
    CHECK(r.plastic_points.back() > 0);
    CHECK(r.residuals.back() <= 1e-8);
    CHECK(t.full_steps);
    pairs += t.pairs;
    C = std::max(C, t.C);
  }
  CHECK(pairs >= 4);
  CHECK(C <= 10.0);
}

TEST_CASE("a converged state is converged: the correction it would still need is negligible") {
  // Convergence is declared on the residual and on the energy of the correction the current
  // residual would need (NewtonParams::energy_tolerance); solve for that correction with the
  // tangent of the converged state and check how little is left.
  Plate plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = build_plate(plate);
  for (int step = 1; step <= 4; ++step) {
    const Eigen::VectorXd u_before = solver.displacement();
    const auto rep = solver.advance(step / 15.0, step);
    REQUIRE(rep.last.converged);
    const auto& dofs = solver.dofs();
    const Eigen::VectorXd& f = solver.internal_force();
    Eigen::VectorXd r(dofs.num_equations());
    for (meld::Index d = 0; d < dofs.num_dofs(); ++d)
      if (dofs.eq(d) >= 0) r[dofs.eq(d)] = -f[d];
    meld::SparseLU lu;
    Eigen::VectorXd du;
    REQUIRE(lu.analyze(solver.assembler().matrix()) == meld::SolverStatus::ok);
    REQUIRE(lu.factorize(solver.assembler().matrix()) == meld::SolverStatus::ok);
    REQUIRE(lu.solve(r, du) == meld::SolverStatus::ok);
    const double energy = std::abs(du.dot(r)) / std::abs(f.dot(solver.displacement()));
    const Eigen::VectorXd increment = dofs.restrict(solver.displacement() - u_before);
    const double move = du.norm() / increment.norm();
    MESSAGE("step " << step << ": " << rep.iterations << " iterations, correction left |du| / |du_step| = "
                    << move << ", energy " << energy << " of the internal work");
    CHECK(energy <= 1e-13);
    CHECK(move <= 1e-6);
  }
}

// Newton iterations of one step from the virgin plate to `lambda` with the default controls, which
// take it in one go (no attempt cut back).
static int iterations_in_one_go(double lambda) {
  Plate free_plate(meld::plate_with_hole_mesh(0), true);
  const auto r = build_plate(free_plate, {}).advance(lambda, 1);
  REQUIRE(r.cutbacks == 0);
  CHECK(r.first_failure.failure.empty());
  return r.iterations;
}

TEST_CASE("a step that Newton cannot take in one go is cut back and then converges") {
  // From the virgin state straight to u_y = 0.015 (past the peak load): with one iteration fewer
  // than the whole increment needs, Newton fails on it but succeeds on its parts.
  const double lambda = 0.015 / plate_stretch;
  const int one_go = iterations_in_one_go(lambda);
  const int limit = one_go - 1;
  REQUIRE(limit >= 3);
  Plate plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = build_plate(plate, {.max_iterations = limit});
  const auto rep = solver.advance(lambda, 1);
  MESSAGE("one step to u_y = 0.015: " << one_go << " iterations in one go; with at most " << limit << ": "
                                      << rep.cutbacks << " cut-backs, " << rep.substeps << " sub-steps, "
                                      << rep.iterations << " iterations");
  CHECK(rep.cutbacks > 0);
  CHECK(rep.substeps > 1);
  CHECK(rep.last.converged);
  // The report keeps the attempt that was cut back, with its reason and residuals.
  CHECK(rep.first_failure.failure.find("no convergence in " + std::to_string(limit) + " iterations") !=
        std::string::npos);
  CHECK(rep.first_failure.iterations == limit);
  CHECK(!rep.first_failure.converged);
  CHECK(solver.load_factor() == doctest::Approx(lambda));
  CHECK(plastic_points(solver.states()) > 0);
  check_converged_state(solver, plate);
}

TEST_CASE("an attempt that does not gain enough is given up early and the step cut back") {
  // The same step past the peak. With a demanding progress check (three orders of magnitude
  // within three iterations) the first attempt is given up at its third iteration, where the
  // 25-iteration limit alone would have let it converge.
  const double lambda = 0.015 / plate_stretch;
  const int one_go = iterations_in_one_go(lambda);
  REQUIRE(one_go > 3);
  Plate plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = build_plate(plate, {.stall_iterations = 3, .stall_reduction = 1e-3});
  const auto rep = solver.advance(lambda, 1);
  MESSAGE("stall check at 3 iterations: " << rep.cutbacks << " cut-backs, " << rep.iterations
                                          << " iterations; first failure: " << rep.first_failure.failure);
  CHECK(rep.cutbacks > 0);
  CHECK(rep.first_failure.failure.find("Newton stalls") != std::string::npos);
  CHECK(rep.first_failure.iterations == 3);
  REQUIRE(rep.first_failure.residuals.size() == 3);
  CHECK(rep.first_failure.residuals.back() > 1e-3 * rep.first_failure.residuals.front());
  CHECK(rep.last.converged);
  CHECK(solver.load_factor() == doctest::Approx(lambda));
  check_converged_state(solver, plate);
}

TEST_CASE("a step that cannot converge raises meld::Error naming the step and keeps the converged state") {
  Plate plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = build_plate(plate);
  REQUIRE(solver.advance(1.0 / 15, 1).last.converged);
  const double lambda = solver.load_factor();
  const Eigen::VectorXd u = solver.displacement(), f = solver.internal_force();
  const auto states = solver.states();

  SUBCASE("an absurd compression inverts elements at every cut-back") {
    // u_y = -750 on a plate 1.8 long: even after 8 bisections the increment inverts elements.
    try {
      solver.advance(-5000.0, 2);
      FAIL("the step should have failed");
    } catch (const meld::Error& e) {
      const std::string what = e.what();
      MESSAGE("error: " << what);
      CHECK(what.find("step 2") != std::string::npos);
      CHECK(what.find("inverted") != std::string::npos);
      CHECK(what.find("cut-backs") != std::string::npos);
    }
  }
  SUBCASE("one iteration per attempt is never enough") {
    solver.newton_params().max_iterations = 1;
    try {
      solver.advance(2.0 / 15, 7);
      FAIL("the step should have failed");
    } catch (const meld::Error& e) {
      const std::string what = e.what();
      MESSAGE("error: " << what);
      CHECK(what.find("step 7") != std::string::npos);
      CHECK(what.find("no convergence in 1 iterations") != std::string::npos);
    }
  }
  // Nothing of the failed attempts is left behind: the displacements and histories are the
  // converged ones, bit for bit; the internal forces are re-evaluated there (from the converged
  // history instead of the history at the start of the step, so equal to round-off).
  CHECK(solver.load_factor() == lambda);
  CHECK((solver.displacement() - u).cwiseAbs().maxCoeff() == 0.0);
  CHECK((solver.internal_force() - f).norm() <= 1e-12 * f.norm());
  bool same = true;
  for (std::size_t q = 0; q < states.size(); ++q)
    same =
        same && states[q].eps_p == solver.states()[q].eps_p && states[q].Cp_inv == solver.states()[q].Cp_inv;
  CHECK(same);
  check_converged_state(solver, plate);
  // And the solver carries on from there.
  solver.newton_params().max_iterations = 25;
  CHECK(solver.advance(2.0 / 15, 2).last.converged);
}

TEST_CASE("unloading is a step like any other: a small unloading from a plastic state is elastic") {
  Plate plate(meld::plate_with_hole_mesh(0), true);
  auto& solver = build_plate(plate);
  for (int step = 1; step <= 2; ++step) REQUIRE(solver.advance(step / 15.0, step).last.converged);
  const auto loaded = solver.states();
  const double r_loaded = solver.reaction(plate.mesh.node_set("load"))[1];
  const auto rep = solver.advance(1.8 / 15.0, 3);  // back by 10% of the stretch
  CHECK(rep.last.converged);
  CHECK(rep.lambda_end < rep.lambda_begin);
  CHECK(solver.load_factor() == doctest::Approx(1.8 / 15.0));
  const double r_unloaded = solver.reaction(plate.mesh.node_set("load"))[1];
  MESSAGE("reaction " << r_loaded << " -> " << r_unloaded << " after unloading by 10%");
  CHECK(r_unloaded < r_loaded);
  // No point flows plastically while unloading: the histories are those of the loaded state.
  bool same = true;
  for (std::size_t q = 0; q < loaded.size(); ++q)
    same =
        same && loaded[q].eps_p == solver.states()[q].eps_p && loaded[q].Cp_inv == solver.states()[q].Cp_inv;
  CHECK(same);
  check_converged_state(solver, plate);
}

TEST_CASE("linear extrapolation of the last increment: the same equilibrium states in fewer iterations") {
  Plate a(meld::plate_with_hole_mesh(0), true), b(meld::plate_with_hole_mesh(0), true);
  auto& extrapolating = build_plate(a);
  auto& tangent = build_plate(b, {.extrapolate = false});
  int its_extrapolated = 0, its_tangent = 0;
  // Steps 1-3 (past the peak load, the plastic zone flowing): neither run cuts a step back, so both
  // solve the same incremental problems and must reach the same states.
  for (int step = 1; step <= 3; ++step) {
    const auto ra = extrapolating.advance(step / 15.0, step);
    const auto rb = tangent.advance(step / 15.0, step);
    REQUIRE(ra.cutbacks == 0);
    REQUIRE(rb.cutbacks == 0);
    MESSAGE("step " << step << ": " << ra.iterations << " iterations extrapolated, " << rb.iterations
                    << " from the tangent predictor");
    if (step > 1) its_extrapolated += ra.iterations, its_tangent += rb.iterations;
    const double fa = extrapolating.reaction(a.mesh.node_set("load"))[1];
    const double fb = tangent.reaction(b.mesh.node_set("load"))[1];
    CHECK(fa == doctest::Approx(fb).epsilon(1e-8));
    CHECK((extrapolating.displacement() - tangent.displacement()).norm() <=
          1e-8 * tangent.displacement().norm());
  }
  // Step 1 has no previous increment: both use the tangent predictor.
  CHECK(its_extrapolated < its_tangent);
  check_converged_state(extrapolating, a);
}

TEST_CASE("equilibrate removes a large out-of-balance force in stages when one Newton solve cannot") {
  // Elastic (sigma_y out of reach), so equilibrium at a load factor is unique: from a displaced
  // state the solver must return to the displacement of the converged step.
  Plate plate(meld::plate_with_hole_mesh(0), true);
  const meld::J2FiniteStrain elastic({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e9});
  const auto& m = plate.mesh;
  auto& solver = plate.build({meld::Dirichlet<3>::fixed("symmetry_x", m.node_set("symmetry_x"), 0),
                              meld::Dirichlet<3>::fixed("symmetry_y", m.node_set("symmetry_y"), 1),
                              meld::Dirichlet<3>::fixed("symmetry_z", m.node_set("symmetry_z"), 2),
                              meld::Dirichlet<3>::linear("load", m.node_set("load"), 1, plate_stretch)},
                             elastic);
  REQUIRE(solver.advance(1.0 / 15, 1).last.converged);
  const Eigen::VectorXd u_eq = solver.displacement();
  Eigen::VectorXd u = u_eq;
  for (meld::Index i = 0; i < m.num_nodes(); ++i)
    for (int k = 0; k < 3; ++k)
      if (solver.dofs().eq(i * 3 + k) >= 0)
        u[i * 3 + k] += 0.004 * std::sin(3.0 * m.nodes(0, i) + k) * std::cos(2.0 * m.nodes(1, i));
  const auto states = solver.states();
  SUBCASE("in one Newton solve") {
    solver.set_state(u, states, solver.load_factor());
    const auto r = solver.equilibrate();
    MESSAGE("one stage: " << r.iterations << " iterations, |u - u_eq| / |u_eq| = "
                          << (solver.displacement() - u_eq).norm() / u_eq.norm()
                          << " (perturbed: " << (u - u_eq).norm() / u_eq.norm() << ")");
    CHECK(r.converged);
    CHECK((solver.displacement() - u_eq).norm() <= 1e-7 * u_eq.norm());
  }
  SUBCASE("in stages, one iteration fewer than one solve needs") {
    // Half of the out-of-balance force needs fewer iterations than all of it.
    solver.set_state(u, states, solver.load_factor());
    const int one_solve = solver.equilibrate().iterations;
    const int limit = one_solve - 1;
    REQUIRE(limit >= 2);
    solver.newton_params().max_iterations = limit;
    solver.set_state(u, states, solver.load_factor());
    const auto r = solver.equilibrate();
    MESSAGE("one solve: " << one_solve << " iterations; stages of at most " << limit << ": " << r.iterations
                          << " iterations in all");
    CHECK(r.converged);
    CHECK(r.iterations > limit);  // more than one stage was needed
    CHECK((solver.displacement() - u_eq).norm() <= 1e-7 * u_eq.norm());
    check_converged_state(solver, plate);
  }
  SUBCASE("a failure keeps the state that was set") {
    solver.newton_params().max_iterations = 1;
    solver.newton_params().max_cutbacks = 2;
    solver.set_state(u, states, solver.load_factor());
    const auto r = solver.equilibrate();
    MESSAGE("error: " << r.failure);
    CHECK_FALSE(r.converged);
    CHECK(r.failure.find("equilibrium not restored") != std::string::npos);
    CHECK((solver.displacement() - u).cwiseAbs().maxCoeff() == 0.0);
  }
  SUBCASE("equilibrium_cutbacks bounds the bisections below max_cutbacks") {
    // Stages of one iteration each fail: two bisections (three attempts), not eight.
    solver.newton_params().max_iterations = 1;
    solver.newton_params().max_cutbacks = 8;
    solver.newton_params().equilibrium_cutbacks = 2;
    solver.set_state(u, states, solver.load_factor());
    const auto r = solver.equilibrate();
    MESSAGE("error: " << r.failure);
    CHECK_FALSE(r.converged);
    CHECK(r.iterations == 3);
    CHECK(r.failure.find("after 2 bisections") != std::string::npos);
    CHECK((solver.displacement() - u).cwiseAbs().maxCoeff() == 0.0);
  }
}
