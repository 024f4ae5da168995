// Policy bundles of meld::HybridSolver (DESIGN 9), each compiled and run on a small coupled
// problem: a homogeneous finite deformation imposed on the whole boundary, compared with a single
// material point. These bundles use symmetric linear solvers, so variationally consistent
// integration (VCI) is off: the EFG cells are integrated with plain Gauss rules and nothing
// corrects the FE-EFG interface. The homogeneous state is then not exact:
//  - all-EFG, only quadrature is missing: deviations of order 1e-6 (asserted tightly);
//  - coupled, the interface is non-conforming (test_efg_interface.cpp) and, without VCI's FE trace
//    on it, the discrete divergence identity fails there: deviations of order 1e-3 in u and up to a
//    few per cent in stress next to the interface (asserted loosely), which do not vanish under
//    refinement. Reactions on faces away from the interface stay within 1e-3.
// Also asserted: the symmetry of the assembled tangent that these solvers rely on.

#include "efg/efg_support.hpp"

#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/material/tangent.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

namespace {

struct Outcome {
  double u = 0.0;          // largest nodal |u - (F - I) X| / |F - I|
  double tau = 0.0;        // largest |tau_q - tau| / |tau| over the integration points
  double reaction = 0.0;   // |R(xmax) - P e_x A| / |P|
  double asymmetry = 0.0;  // |K - K^T| / |K| of the last tangent
  double eps_p = 0.0;      // effective plastic strain of the material point at the end
  int iterations = 0;
  meld::Index efg_cells = 0, cells = 0;
  std::string residuals;
};

// F at load factor l along a path F_1, F_2, ... reached at l = 1, 2, ... (F_0 = I), linear between.
meld::Mat<3> along(const std::vector<meld::Mat<3>>& path, double l) {
  const auto k = std::clamp<std::size_t>(static_cast<std::size_t>(std::ceil(l)), 1, path.size());
  const meld::Mat<3> F0 = k == 1 ? meld::Mat<3>::Identity() : path[k - 2];
  return F0 + (l - static_cast<double>(k - 1)) * (path[k - 1] - F0);
}

// Run `Bundle` on the unit box with `n` cells per direction, EFG cells where `efg` holds, with
// u = (F_k - I) X on the whole boundary at step k; compare with one material point.
template <int Dim, class Material, class Bundle>
Outcome run(int n, const std::function<bool(const meld::Vec<Dim>&)>& efg,
            const std::vector<meld::Mat<3>>& path, typename Bundle::Params p = {}) {
  std::array<int, Dim> div;
  div.fill(n);
  const auto mesh = efg_test::box_with_boundary<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Ones(), div);
  Bundle s(mesh, p);
  s.convert_to_efg(efg_test::cells_where<Dim>(mesh, efg));
  for (int k = 0; k < Dim; ++k)
    s.prescribe("boundary", k, [&path, k](double l, const meld::Vec<Dim>& X) {
      const meld::Mat<3> F = along(path, l);
      return ((F.topLeftCorner<Dim, Dim>() - meld::Mat<Dim>::Identity()) * X)[k];
    });
  const Material point(p.material);
  auto state = point.initial_state();
  meld::MaterialResponse resp;
  Outcome o;
  o.cells = mesh.num_cells();
  for (std::size_t step = 0; step < path.size(); ++step) {
    auto next = state;
    REQUIRE(point.update(path[step], state, next, resp) == meld::MaterialStatus::ok);
    state = next;
    const auto rep = s.solve_to(static_cast<double>(step + 1), static_cast<int>(step + 1));
    REQUIRE(rep.last.converged);
    CHECK(rep.cutbacks == 0);
    o.iterations += rep.iterations;
    std::ostringstream os;
    os.precision(2);
    for (double r : rep.last.residuals) os << ' ' << r;
    o.residuals = os.str();
  }
  o.efg_cells = s.num_efg_cells();
  o.eps_p = Material::effective_plastic_strain(state);
  const meld::Mat<Dim> G = path.back().template topLeftCorner<Dim, Dim>() - meld::Mat<Dim>::Identity();
  const auto& u = s.displacement();
  for (meld::Index I = 0; I < mesh.num_nodes(); ++I)
    o.u = std::max(o.u, (u.template segment<Dim>(I * Dim) - G * mesh.nodes.col(I)).norm() / G.norm());
  const auto pf = s.point_fields();
  for (const auto& t : pf.tau) o.tau = std::max(o.tau, (t - resp.tau).norm() / resp.tau.norm());
  meld::Mat<Dim> P;
  Eigen::Matrix<double, Dim * Dim, Dim * Dim> A;
  meld::restrict_response<Dim>(resp, P, A);
  // Face x = 1 has unit area (length in 2D, unit thickness): R = P e_x.
  o.reaction = (s.reaction("xmax") - P.col(0)).norm() / P.norm();
  const auto& K = s.engine().assembler().matrix();
  const Eigen::SparseMatrix<double> Kt = K.transpose();
  o.asymmetry = (K - Kt).norm() / K.norm();
  return o;
}

std::string describe(const Outcome& o) {
  return meld::detail::cat(o.efg_cells, " EFG cells of ", o.cells, ": nodal u ", o.u, ", tau ", o.tau,
                           ", reaction ", o.reaction, ", tangent asymmetry ", o.asymmetry, ", final eps_p ",
                           o.eps_p, ", ", o.iterations, " Newton iterations, last step's residuals",
                           o.residuals);
}

// Stretch with shear into plasticity (strains up to about 8 %, eight times sigma_y / E).
std::vector<meld::Mat<3>> plastic_path() {
  std::vector<meld::Mat<3>> path;
  for (int k = 1; k <= 3; ++k) {
    const double l = k / 3.0;
    meld::Mat<3> F = meld::Mat<3>::Identity();
    F(0, 0) += 0.08 * l;
    F(1, 1) -= 0.03 * l;
    F(2, 2) -= 0.03 * l * l;
    F(0, 1) = 0.04 * l;
    F(1, 2) = -0.02 * l * l;
    path.push_back(F);
  }
  return path;
}

template <int Dim>
bool interior_block(const meld::Vec<Dim>& x) {
  return ((x.array() - 0.5).abs() < 0.3).all();
}

// The symmetric bundles run the plain discretisation: F-bar (the default) has an unsymmetric tangent.
template <class Bundle>
typename Bundle::Params without_fbar() {
  typename Bundle::Params p;
  p.fe.fbar = false;
  p.efg.fbar = false;
  return p;
}

}  // namespace

TEST_CASE("policy bundle (3, CubicSpline, MaxEnt, J2FiniteStrain, SimplicialLDLT)") {
  using Bundle =
      meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::SimplicialLDLT>;
  CHECK_FALSE(Bundle::Params{}.efg.vci);
  const auto all = run<3, meld::J2FiniteStrain, Bundle>(
      3, [](const meld::Vec<3>&) { return true; }, plastic_path(), without_fbar<Bundle>());
  MESSAGE("max-ent + J2 + LDLT, all-EFG: " << describe(all));
  CHECK(all.eps_p > 0.03);
  CHECK(all.asymmetry < 1e-12);
  CHECK(all.u < 1e-7);
  CHECK(all.tau < 1e-6);
  CHECK(all.reaction < 1e-7);
  // Planar interface x = 0.5: the EFG zone meets the boundary, where max-ent's weak Kronecker delta
  // makes the nodal essential conditions exact.
  const auto o = run<3, meld::J2FiniteStrain, Bundle>(
      4, [](const meld::Vec<3>& x) { return x[0] < 0.5; }, plastic_path(), without_fbar<Bundle>());
  MESSAGE("max-ent + J2 + LDLT, planar interface: " << describe(o));
  CHECK(o.efg_cells == 32);
  CHECK(o.eps_p > 0.03);
  CHECK(o.asymmetry < 1e-12);
  CHECK(o.u < 1e-3);
  CHECK(o.tau < 2e-2);
  CHECK(o.reaction < 1e-3);
}

TEST_CASE("policy bundle (3, CubicSpline, MLS, J2FiniteStrain, ConjugateGradient)") {
  using Bundle =
      meld::HybridSolver<3, meld::CubicSpline, meld::MLS, meld::J2FiniteStrain, meld::ConjugateGradient>;
  CHECK_FALSE(Bundle::Params{}.efg.vci);
  // MLS lacks the weak Kronecker delta: the EFG zone is an interior block that does not touch the
  // boundary where the essential conditions are imposed on nodal values.
  Bundle::Params p = without_fbar<Bundle>();
  p.solver.tolerance = 1e-12;
  const auto o = run<3, meld::J2FiniteStrain, Bundle>(4, interior_block<3>, plastic_path(), p);
  MESSAGE("MLS + J2 + CG, interior EFG block: " << describe(o));
  CHECK(o.efg_cells == 8);
  CHECK(o.eps_p > 0.03);
  CHECK(o.asymmetry < 1e-12);
  CHECK(o.u < 1e-3);
  CHECK(o.tau < 2e-2);
  CHECK(o.reaction < 2e-4);
}

TEST_CASE("policy bundle (2, CubicSpline, MaxEnt, Hencky, SimplicialLDLT)") {
  using Bundle = meld::HybridSolver<2, meld::CubicSpline, meld::MaxEnt, meld::Hencky, meld::SimplicialLDLT>;
  CHECK_FALSE(Bundle::Params{}.efg.vci);
  // Plane strain, 30 % stretch with shear in two steps.
  std::vector<meld::Mat<3>> path;
  for (int k = 1; k <= 2; ++k) {
    meld::Mat<3> F = meld::Mat<3>::Identity();
    F(0, 0) += 0.15 * k;
    F(1, 1) -= 0.08 * k;
    F(0, 1) = 0.1 * k;
    F(1, 0) = -0.05 * k;
    path.push_back(F);
  }
  const auto all = run<2, meld::Hencky, Bundle>(
      8, [](const meld::Vec<2>&) { return true; }, path, without_fbar<Bundle>());
  MESSAGE("max-ent + Hencky + LDLT (2D), all-EFG: " << describe(all));
  CHECK(all.asymmetry < 1e-12);
  CHECK(all.u < 1e-5);
  CHECK(all.tau < 1e-4);
  CHECK(all.reaction < 1e-5);
  // Staircase interface x + y = 1.
  const auto o = run<2, meld::Hencky, Bundle>(
      8, [](const meld::Vec<2>& x) { return x.sum() < 1.0; }, path, without_fbar<Bundle>());
  MESSAGE("max-ent + Hencky + LDLT (2D), staircase interface: " << describe(o));
  CHECK(o.efg_cells == 28);
  CHECK(o.asymmetry < 1e-12);
  CHECK(o.u < 1e-2);
  CHECK(o.tau < 0.1);
  CHECK(o.reaction < 2e-3);
}
