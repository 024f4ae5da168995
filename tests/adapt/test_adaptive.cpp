// The adaptive procedure end to end (DESIGN.md sections 1, 7, 8): conversion and refinement keep a
// linear solution, the Chung-Belytschko estimate converges under uniform refinement, and the plate
// adapts around the hole.

#include "../efg/efg_support.hpp"

#include <meld/adapt/refinement.hpp>
#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <random>
#include <tuple>

using namespace meld;

namespace {

template <int Dim>
using Elastic = HybridSolver<Dim, CubicSpline, MaxEnt, LinearElastic, SparseLU>;

template <int Dim>
Mesh<Dim> distorted_box(const std::array<int, Dim>& div, unsigned seed) {
  auto m = efg_test::box_with_boundary<Dim>(Vec<Dim>::Zero(), Vec<Dim>::Constant(1.0), div);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  for (Index I = 0; I < m.num_nodes(); ++I) {
    bool interior = true;
    for (int k = 0; k < Dim; ++k) interior = interior && m.nodes(k, I) > 1e-12 && m.nodes(k, I) < 1.0 - 1e-12;
    if (interior)
      for (int k = 0; k < Dim; ++k) m.nodes(k, I) += u(rng) / div[static_cast<std::size_t>(k)];
  }
  return m;
}

template <int Dim>
struct Affine {
  Mat<Dim> G;
  Vec<Dim> c;
  Affine() {
    for (int i = 0; i < Dim; ++i) {
      c[i] = 0.002 * (i + 1);
      for (int j = 0; j < Dim; ++j) G(i, j) = 0.01 * (1 + i + 2 * j) * (i == j ? 2.0 : -0.7);
    }
  }
  Vec<Dim> operator()(const Vec<Dim>& X) const { return G * X + c; }
};

// The largest nodal error of the EFG approximation / FE interpolation against the affine field,
// relative to |G|, at the nodes and at every integration point.
template <int Dim>
double affine_error(const Elastic<Dim>& s, const Affine<Dim>& f) {
  double err = 0.0;
  const auto U = s.nodal_displacements();
  for (Index I = 0; I < s.num_nodes(); ++I) err = std::max(err, (U.col(I) - f(s.mesh().nodes.col(I))).norm());
  const auto& T = s.points();
  for (Index q = 0; q < T.size(); ++q)
    err = std::max(
        err, (efg_test::value_at<Dim>(T, q, s.displacement()) - f(T.X[static_cast<std::size_t>(q)])).norm());
  return err / f.G.norm();
}

// A hand-made estimate marking the given cells (the rest of the adaptive machinery is exercised).
ErrorEstimate marking(Index cells, const std::vector<Index>& marked) {
  ErrorEstimate e;
  e.error2 = Eigen::VectorXd::Zero(cells);
  e.energy2 = Eigen::VectorXd::Zero(cells);
  e.marked = marked;
  return e;
}

template <int Dim>
void conversion_and_refinement_keep_a_linear_solution(const std::array<int, Dim>& div) {
  const auto mesh = distorted_box<Dim>(div, 11);
  Elastic<Dim> s(mesh, typename Elastic<Dim>::Params{.material = {.E = 100.0, .nu = 0.3}});
  const Affine<Dim> f;
  for (int k = 0; k < Dim; ++k)
    s.prescribe("boundary", k, [f, k](double l, const Vec<Dim>& X) { return l * f(X)[k]; });
  REQUIRE(s.solve_to(1.0, 1).last.converged);
  CHECK(affine_error(s, f) < 1e-10);
  const Index dofs = s.displacement().size();
  // Convert a scattered set of FE elements (every third one): same nodes, same DOFs, same solution.
  std::vector<Index> some;
  for (Index c = 0; c < s.mesh().num_cells(); c += 3) some.push_back(c);
  auto rep = s.adapt(marking(s.mesh().num_cells(), some), 1);
  CHECK(rep.changed);
  CHECK(rep.converted == static_cast<Index>(some.size()));
  CHECK(rep.refined == 0);
  CHECK(s.displacement().size() == dofs);
  CHECK(s.num_nodes() == mesh.num_nodes());
  CHECK(s.num_efg_cells() == static_cast<Index>(some.size()) + rep.closure_converted);
  const double after_conversion = affine_error(s, f);
  MESSAGE(Dim, "D: ", some.size(), " of ", mesh.num_cells(), " cells converted, error ", after_conversion,
          ", equilibrium in ", rep.equilibrium.iterations, " iterations");
  CHECK(after_conversion < 1e-10);
  // Refine two of the EFG cells: new nodes, the closure converts the FE neighbours, and the linear
  // field is still reproduced everywhere.
  const std::vector<Index> two{some[1], some[2]};
  rep = s.adapt(marking(s.mesh().num_cells(), two), 1);
  CHECK(rep.refined == 2);
  CHECK(rep.nodes_added > 0);
  CHECK(s.num_nodes() == mesh.num_nodes() + rep.nodes_added);
  CHECK(elements_with_hanging_nodes<Dim>(s.mesh(), s.discretisation().is_efg).empty());
  // New nodes on the boundary of the box joined the constrained node set.
  Index on_boundary = 0;
  const auto& set = s.mesh().node_set("boundary");
  for (Index I = 0; I < s.num_nodes(); ++I) {
    const Vec<Dim> x = s.mesh().nodes.col(I);
    if ((x.array() < 1e-12).any() || (x.array() > 1.0 - 1e-12).any()) {
      ++on_boundary;
      CHECK(std::binary_search(set.begin(), set.end(), I));
    }
  }
  CHECK(static_cast<Index>(set.size()) == on_boundary);
  const double after_refinement = affine_error(s, f);
  MESSAGE(Dim, "D: refined 2 cells, +", rep.nodes_added, " nodes, ", rep.closure_converted,
          " converted by the closure, error ", after_refinement);
  CHECK(after_refinement < 1e-10);
}

}  // namespace

TEST_CASE(
    "adaptive: conversion keeps nodes, DOFs and a linear solution; refinement keeps the linear solution") {
  conversion_and_refinement_keep_a_linear_solution<2>({6, 5});
  conversion_and_refinement_keep_a_linear_solution<3>({4, 3, 3});
}

TEST_CASE(
    "adaptive: the Chung-Belytschko estimate decreases at the energy-norm rate under uniform refinement") {
  // u = a (x^2 - y^2, -2 x y): harmonic and divergence free, so it solves Navier's equations with no
  // body force for any Lame constants; prescribed on the whole boundary of an all-EFG square.
  const double a = 1e-3;
  std::vector<double> h, est, eff;
  for (int n : {4, 8, 16}) {
    auto mesh = efg_test::box_with_boundary<2>(Vec<2>::Zero(), Vec<2>::Constant(1.0), {n, n});
    Elastic<2> s(mesh, Elastic<2>::Params{.material = {.E = 100.0, .nu = 0.3}});
    std::vector<Index> all(static_cast<std::size_t>(mesh.num_cells()));
    for (Index c = 0; c < mesh.num_cells(); ++c) all[static_cast<std::size_t>(c)] = c;
    s.convert_to_efg(all);
    s.prescribe("boundary", 0,
                [a](double l, const Vec<2>& X) { return l * a * (X[0] * X[0] - X[1] * X[1]); });
    s.prescribe("boundary", 1, [a](double l, const Vec<2>& X) { return l * a * (-2.0 * X[0] * X[1]); });
    REQUIRE(s.solve_to(1.0, 1).last.converged);
    const auto e = s.estimate_error();
    h.push_back(1.0 / n);
    est.push_back(e.error);
    CHECK(e.eta > 0.0);
    MESSAGE("n = ", n, ": ||e|| = ", e.error, ", eta = ", e.eta, " %, ", e.projection.wider_support,
            " points needed the analysis support");
  }
  for (std::size_t i = 1; i < h.size(); ++i) {
    const double rate = std::log(est[i - 1] / est[i]) / std::log(h[i - 1] / h[i]);
    MESSAGE("estimated error rate ", rate);
    CHECK(rate > 0.8);
  }
}

TEST_CASE("adaptive: the marked cells are those over the permissible error, the largest error first") {
  // The harmonic field of the test above on a distorted mesh, half FE and half EFG, with a small
  // permissible error so that many cells are marked: a node budget spent in this order goes where
  // the error is largest (meld::refine_cells takes the cells in the order given).
  const double a = 1e-3;
  const auto mesh = distorted_box<2>({8, 8}, 11);
  auto estimate = [&](double eta_bar) {
    Elastic<2>::Params p{.material = {.E = 100.0, .nu = 0.3}};
    p.adapt.error.eta_bar = eta_bar;
    Elastic<2> s(mesh, p);
    std::vector<Index> left;
    for (Index c = 0; c < mesh.num_cells(); ++c)
      if (mesh.cell_coordinates(c).row(0).mean() < 0.5) left.push_back(c);
    s.convert_to_efg(left);
    s.prescribe("boundary", 0,
                [a](double l, const Vec<2>& X) { return l * a * (X[0] * X[0] - X[1] * X[1]); });
    s.prescribe("boundary", 1, [a](double l, const Vec<2>& X) { return l * a * (-2.0 * X[0] * X[1]); });
    REQUIRE(s.solve_to(1.0, 1).last.converged);
    return s.estimate_error();
  };
  const double eta = estimate(25.0).eta;
  REQUIRE(eta > 0.0);
  // A permissible error just below the estimate: eta > eta_bar, and the cells over their share.
  const auto e = estimate(0.95 * eta);
  MESSAGE("eta ", eta, " %, ", e.marked.size(), " of ", mesh.num_cells(), " cells marked at eta_bar ",
          0.95 * eta);
  Index over = 0;
  for (Index c = 0; c < mesh.num_cells(); ++c) over += e.ratio(c) > 1.0;
  REQUIRE(over > 3);
  CHECK(static_cast<Index>(e.marked.size()) == over);
  CHECK(over < mesh.num_cells());  // the marking selects: not every cell
  for (std::size_t i = 0; i < e.marked.size(); ++i) {
    CHECK(e.ratio(e.marked[i]) > 1.0);
    if (i > 0) CHECK(e.error2[e.marked[i - 1]] >= e.error2[e.marked[i]]);
  }
  // Some marked cell of larger index comes before one of smaller index: the order is the error's.
  bool out_of_index_order = false;
  for (std::size_t i = 1; i < e.marked.size(); ++i) out_of_index_order |= e.marked[i - 1] > e.marked[i];
  CHECK(out_of_index_order);
}

TEST_CASE("adaptive: the plate starts all-FE, converts next to the hole first and refines in the ligament") {
  using Plate = HybridSolver<3, CubicSpline, MaxEnt, J2FiniteStrain, SparseLU>;
  Plate::Params p;
  p.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
  p.fe.fbar = true;
  p.efg.gauss_order = 2;  // as the example runs it (8 points per cell: a third of the test's time)
  p.adapt.limits.max_level = 1;
  p.adapt.limits.max_nodes = 700;  // one refinement stage keeps the test short
  p.adapt.error.eta_bar =
      10.0;  // below the all-FE estimate of the first steps (11-16 %), so the machinery runs
  Plate s(plate_with_hole_mesh(0), p);
  s.fix("symmetry_x", 0);
  s.fix("symmetry_y", 1);
  s.fix("symmetry_z", 2);
  s.prescribe("load", 1, 0.15);
  const int steps = 6;
  Index nodes = s.num_nodes();
  bool converted_first = false, refined = false;
  for (int step = 1; step <= 4; ++step) {
    const auto zones_before = s.zones();
    const auto r = s.advance(static_cast<double>(step) / steps, step);
    CHECK(r.estimated);
    CHECK(s.num_nodes() >= nodes);
    nodes = s.num_nodes();
    if (r.adapt.converted > 0 && !converted_first) {
      CHECK(std::count(zones_before.begin(), zones_before.end(), Zone::efg) == 0);  // it started all-FE
      converted_first = true;
      // The first conversions lie next to the hole, in the net section where the plate yields:
      // cells within 0.35 of the hole are a small part of the plate but most of the converted ones.
      Index near = 0, converted = 0, near_all = 0;
      double d_conv = 0.0, d_all = 0.0;
      for (Index c = 0; c < static_cast<Index>(zones_before.size()); ++c) {
        const Vec<3> x = s.mesh().centroid(c);
        const double d = std::hypot(x[0], x[1]) - 0.5;
        const bool is_near = d < 0.35;
        near_all += is_near;
        d_all += d;
        if (s.zones()[static_cast<std::size_t>(c)] == Zone::efg) {
          ++converted;
          near += is_near;
          d_conv += d;
        }
      }
      MESSAGE("first conversion: ", converted, " cells, ", near, " of them within 0.35 of the hole (",
              near_all, " of ", zones_before.size(), " cells are); mean distance ", d_conv / converted,
              " against ", d_all / static_cast<double>(zones_before.size()));
      CHECK(converted > 0);
      // The mesh is graded towards the hole (84 of its 160 cells lie within 0.35 of it): the
      // converted cells must be nearer still, on average.
      CHECK(d_conv / converted < 0.75 * d_all / static_cast<double>(zones_before.size()));
    }
    refined = refined || r.adapt.refined > 0;
    MESSAGE("step ", step, ": eta ", r.eta, " %, marked ", r.marked, ", nodes ", s.num_nodes(), ", FE ",
            s.num_fe_cells(), ", EFG ", s.num_efg_cells(), ", +", r.adapt.refined, " refined, iterations ",
            r.iterations(), r.adapt.rejected ? ", adaptation rejected: " + r.adapt.failure : std::string());
  }
  CHECK(converted_first);
  CHECK(refined);
  CHECK(s.num_efg_cells() > 0);
  // Refined cells (level 1) lie in the half of the model next to the net section y = 0 (y < 0.9 of
  // its 1.8): the refinement follows the yielding ligament and the hole, not the loaded end. Their
  // centroids reach y = 0.72 and x = 0.43 in this run, so "x in [0.5, 1], y < 0.6" would not hold.
  if (refined)
    for (Index c = 0; c < s.mesh().num_cells(); ++c)
      if (s.levels()[static_cast<std::size_t>(c)] > 0) {
        const Vec<3> x = s.mesh().centroid(c);
        CHECK(x[1] < 0.9);
      }
}

TEST_CASE(
    "adaptive: where the material stays elastic, the transferred state is the new discretisation's own") {
  // J2 with a yield stress never reached: an elastic body has no memory, so after a refinement the
  // equilibrium at the same load must be the solution of the refined discretisation solved from
  // scratch. Both transfers carry C_p^{-1} = I exactly where no point has yielded; before, the
  // spatial one (the default) carried the old discretisation's strain there and froze the
  // difference in as plastic strain (0.9 % in the reaction, 1.9 % in u).
  using Solver = HybridSolver<3, CubicSpline, MaxEnt, J2FiniteStrain, SparseLU>;
  const auto mesh = box_mesh<3>(Vec<3>::Zero(), Vec<3>(2.0, 1.0, 1.0), {4, 2, 2});
  auto setup = [](Solver& s) {
    for (int k = 0; k < 3; ++k) s.fix("xmin", k);
    s.fix("xmax", 0);
    s.fix("xmax", 2);
    s.prescribe("xmax", 1, 0.02);  // a shear load: the strain varies across the cells
  };
  auto deviation = [&](HistoryTransfer how) {
    Solver::Params p;
    p.material = {.E = 1000.0, .nu = 0.3, .sigma_y = 1.0e9};
    p.adapt.enabled = false;
    p.adapt.transfer = how;
    Solver s(mesh, p);
    std::vector<Index> all(static_cast<std::size_t>(mesh.num_cells()));
    for (Index c = 0; c < mesh.num_cells(); ++c) all[static_cast<std::size_t>(c)] = c;
    s.convert_to_efg(all);
    setup(s);
    REQUIRE(s.solve_to(1.0, 1).last.converged);
    std::vector<Index> half;
    for (Index c = 0; c < mesh.num_cells(); ++c)
      if (mesh.centroid(c)[0] < 1.0) half.push_back(c);
    const auto rep = s.adapt(marking(mesh.num_cells(), half), 1);
    REQUIRE(rep.refined == static_cast<Index>(half.size()));
    REQUIRE_FALSE(rep.rejected);
    Solver fresh(s.discretisation(), p);
    setup(fresh);
    REQUIRE(fresh.solve_to(1.0, 1).last.converged);
    const double r = s.reaction("xmax")[1], r_fresh = fresh.reaction("xmax")[1];
    const double du = (s.displacement() - fresh.displacement()).norm() / fresh.displacement().norm();
    MESSAGE(s.num_nodes(), " nodes after refining ", half.size(), " of ", mesh.num_cells(),
            " EFG cells: reaction ", r, " against ", r_fresh, " solved from scratch, |du| / |u| = ", du);
    return std::max(std::abs(r / r_fresh - 1.0), du);
  };
  CHECK(Solver::Params{}.adapt.transfer == HistoryTransfer::spatial);
  CHECK(deviation(HistoryTransfer::spatial) < 1e-8);
  CHECK(deviation(HistoryTransfer::referential) < 1e-8);
}

TEST_CASE("adaptive: a handful of marked cells near eta_bar waits for a larger batch") {
  SUBCASE("the rule") {
    ErrorEstimate est;
    est.error2 = Eigen::VectorXd::Ones(200);
    est.marked = {7, 8, 9};
    AdaptParams p;
    p.error.eta_bar = 25.0;
    est.eta = 26.0;
    CHECK(adaptation_deferred(est, 1, p));  // 1 of 200 cells < 1 %, eta within 10 % of eta_bar
    est.eta = 27.4;
    CHECK(adaptation_deferred(est, 1, p));
    est.eta = 27.6;
    CHECK_FALSE(adaptation_deferred(est, 1, p));  // eta more than 10 % over eta_bar: adapt
    est.eta = 26.0;
    CHECK_FALSE(adaptation_deferred(est, 2, p));  // 2 of 200 = 1 %: a batch
    CHECK_FALSE(adaptation_deferred(est, 0, p));  // nothing to change, nothing deferred
    p.min_batch = 0.0;
    CHECK_FALSE(adaptation_deferred(est, 1, p));  // DESIGN.md 7 as written
  }
  SUBCASE("the cells of a rejected adaptation are left out, the others keep their order") {
    ErrorEstimate est;
    est.error2 = Eigen::VectorXd::Ones(12);
    est.marked = {9, 2, 11, 5, 0};
    std::vector<char> refused;
    flag_cells(refused, {2, 5});
    CHECK(refused.size() == 6);
    CHECK(without_cells(est, refused).marked == std::vector<Index>{9, 11, 0});
    flag_cells(refused, {11});  // grows to the new cell
    CHECK(without_cells(est, refused).marked == std::vector<Index>{9, 0});
    CHECK(without_cells(est, {}).marked == est.marked);
  }
  SUBCASE("a marked cell at the deepest level is not actionable") {
    Discretisation<2> layout;
    layout.is_efg = {0, 1, 1, 1};
    layout.level = {0, 0, 1, 2};
    ErrorEstimate est;
    est.error2 = Eigen::VectorXd::Ones(4);
    est.marked = {0, 1, 2, 3};
    CHECK(actionable_cells(est, layout, {.max_level = 2}) == 3);
    CHECK(actionable_cells(est, layout, {.max_level = 1}) == 2);
    est.marked = {3};
    CHECK(actionable_cells(est, layout, {.max_level = 2}) == 0);
  }
  SUBCASE("advance() defers, and adapts without the batch") {
    using Plate = HybridSolver<3, CubicSpline, MaxEnt, J2FiniteStrain, SparseLU>;
    const auto run_first_step = [](double min_batch) {
      Plate::Params p;
      p.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
      p.adapt.limits.max_level = 1;
      p.adapt.error.eta_bar = 5.0;    // below the first step's estimate, so cells are marked
      p.adapt.min_batch = min_batch;  // 1: every marking is "too small"
      p.adapt.batch_margin = 1.0e6;   // and eta is always "near" eta_bar
      Plate s(plate_with_hole_mesh(0), p);
      s.fix("symmetry_x", 0);
      s.fix("symmetry_y", 1);
      s.fix("symmetry_z", 2);
      s.prescribe("load", 1, 0.15);
      const Index nodes = s.num_nodes();
      const auto r = s.advance(1.0 / 15, 1);
      REQUIRE(r.estimated);
      REQUIRE(r.eta > 5.0);
      REQUIRE(r.marked > 0);
      return std::tuple{r, nodes, s.num_nodes(), s.num_efg_cells()};
    };
    const auto [deferred, n0, n1, efg1] = run_first_step(1.0);
    MESSAGE("eta ", deferred.eta, " %, ", deferred.marked, " marked");
    CHECK(deferred.deferred == deferred.marked);
    CHECK_FALSE(deferred.adapt.changed);
    CHECK(n1 == n0);
    CHECK(efg1 == 0);
    const auto [adapted, m0, m1, efg2] = run_first_step(0.0);
    CHECK(adapted.deferred == 0);
    CHECK(adapted.adapt.changed);
    CHECK(efg2 > 0);
    CHECK(adapted.eta == doctest::Approx(deferred.eta).epsilon(1e-12));
  }
}
