// Linear elasticity against Timoshenko & Goodier's end-loaded cantilever (Theory of Elasticity,
// 3rd ed., sec. 21): observed L2 and energy-norm convergence rates of quad4 and hex8.

#include "solve_support.hpp"

#include <meld/fe/element.hpp>
#include <meld/fe/gauss.hpp>
#include <meld/material/elastic.hpp>
#include <meld/material/tangent.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <cmath>

namespace {

// Cantilever 0 <= x <= L, -D/2 <= y <= D/2 (unit thickness), shear load P on the end x = L with the
// parabolic distribution of the exact solution, in plane strain: the plane-stress formulas with
// E' = E / (1 - nu^2), nu' = nu / (1 - nu).
//   u_x = -P y / (6 E' I) [(6L - 3x) x + (2 + nu')(y^2 - D^2/4)]
//   u_y =  P / (6 E' I) [3 nu' y^2 (L - x) + (4 + 5 nu') D^2 x / 4 + (3L - x) x^2]
struct Cantilever {
  double L = 48.0, D = 12.0, P = 1000.0, E = 3.0e7, nu = 0.3;

  double Ep() const { return E / (1.0 - nu * nu); }
  double nup() const { return nu / (1.0 - nu); }
  double c() const { return P / (6.0 * Ep() * D * D * D / 12.0); }  // P / (6 E' I)

  meld::Vec<2> u(const meld::Vec<2>& X) const {
    const double x = X[0], y = X[1], n = nup();
    return {-c() * y * ((6 * L - 3 * x) * x + (2 + n) * (y * y - D * D / 4)),
            c() * (3 * n * y * y * (L - x) + (4 + 5 * n) * D * D * x / 4 + (3 * L - x) * x * x)};
  }
  // grad u (H_ij = du_i / dX_j)
  meld::Mat<2> grad(const meld::Vec<2>& X) const {
    const double x = X[0], y = X[1], n = nup();
    meld::Mat<2> H;
    H(0, 0) = -c() * y * (6 * L - 6 * x);
    H(0, 1) = -c() * ((6 * L - 3 * x) * x + (2 + n) * (3 * y * y - D * D / 4));
    H(1, 0) = c() * (-3 * n * y * y + (4 + 5 * n) * D * D / 4 + 6 * L * x - 3 * x * x);
    H(1, 1) = c() * 6 * n * y * (L - x);
    return H;
  }
};

struct Errors {
  double l2 = 0, energy = 0;            // |u_h - u|_L2, |u_h - u|_E
  double l2_norm = 0, energy_norm = 0;  // |u|_L2, |u|_E
};

// Solve with the exact displacement prescribed on the whole boundary; integrate the errors with a
// 4-point (per direction) Gauss rule.
template <int Dim>
Errors solve_and_measure(const Cantilever& ex, int nx, int ny) {
  using Solver = meld::SimplicialLDLT;
  const meld::LinearElastic mat({.E = ex.E, .nu = ex.nu});
  meld::Vec<Dim> lo, hi;
  std::array<int, Dim> div;
  lo.template head<2>() << 0.0, -ex.D / 2;
  hi.template head<2>() << ex.L, ex.D / 2;
  div[0] = nx;
  div[1] = ny;
  if constexpr (Dim == 3) {
    lo[2] = 0.0;
    hi[2] = 1.0;  // unit thickness, two layers
    div[2] = 2;
  }
  meld_test::FeModel<Dim, meld::LinearElastic, Solver> model(meld::box_mesh<Dim>(lo, hi, div), false);
  const auto bnodes = meld_test::boundary_nodes(model.mesh);
  std::vector<meld::Dirichlet<Dim>> bcs;
  for (int k = 0; k < Dim; ++k)
    bcs.push_back({"boundary", bnodes, k, [ex, k](double l, const meld::Vec<Dim>& X) {
                     return k < 2 ? l * ex.u(X.template head<2>())[k] : 0.0;
                   }});
  auto& solver = model.build(std::move(bcs), mat);
  const auto rep = solver.advance(1.0, 1);
  REQUIRE(rep.last.converged);
  const Eigen::VectorXd& uh = solver.displacement();

  Errors err;
  const meld::TensorGauss<Dim> rule(4);
  Eigen::Matrix<double, meld::corners_per_cell<Dim>, 1> N;
  Eigen::Matrix<double, Dim, meld::corners_per_cell<Dim>> dN;
  for (meld::Index e = 0; e < model.mesh.num_cells(); ++e) {
    const auto Xe = model.mesh.cell_coordinates(e);
    const auto& ids = model.mesh.cells[static_cast<std::size_t>(e)];
    for (int q = 0; q < rule.size(); ++q) {
      const double w = rule.weights[static_cast<std::size_t>(q)] *
                       meld::cell_shape_gradients<Dim>(Xe, rule.points[static_cast<std::size_t>(q)], N, dN);
      const meld::Vec<Dim> X = Xe * N;
      meld::Vec<Dim> u_h = meld::Vec<Dim>::Zero(), u = meld::Vec<Dim>::Zero();
      meld::Mat<Dim> H_h = meld::Mat<Dim>::Zero(), H = meld::Mat<Dim>::Zero();
      for (int a = 0; a < meld::corners_per_cell<Dim>; ++a) {
        const meld::Vec<Dim> ua = uh.template segment<Dim>(ids[static_cast<std::size_t>(a)] * Dim);
        u_h += N[a] * ua;
        H_h += ua * dN.col(a).transpose();
      }
      u.template head<2>() = ex.u(X.template head<2>());
      H.template topLeftCorner<2, 2>() = ex.grad(X.template head<2>());
      // Energy density of the error field: W(I + grad e) = 1/2 eps(e) : C : eps(e).
      const meld::Mat<Dim> I = meld::Mat<Dim>::Identity();
      err.l2 += w * (u_h - u).squaredNorm();
      err.l2_norm += w * u.squaredNorm();
      err.energy += w * 2.0 * mat.strain_energy(meld::embed_deformation_gradient<Dim>(I + H_h - H));
      err.energy_norm += w * 2.0 * mat.strain_energy(meld::embed_deformation_gradient<Dim>(I + H));
    }
  }
  err.l2 = std::sqrt(err.l2);
  err.energy = std::sqrt(err.energy);
  err.l2_norm = std::sqrt(err.l2_norm);
  err.energy_norm = std::sqrt(err.energy_norm);
  return err;
}

}  // namespace

TEST_CASE("Timoshenko cantilever on quad4 (plane strain): L2 rate 2 and energy rate 1") {
  const Cantilever ex;
  std::vector<double> h, l2, en;
  for (int n : {2, 4, 8, 16, 32}) {
    const Errors e = solve_and_measure<2>(ex, 4 * n, n);
    h.push_back(ex.D / n);
    l2.push_back(e.l2 / e.l2_norm);
    en.push_back(e.energy / e.energy_norm);
  }
  const auto r_l2 = meld_test::rates(l2, h), r_en = meld_test::rates(en, h);
  MESSAGE("quad4 cantilever, meshes 8x2 .. 128x32: relative L2 errors " << meld_test::join(l2) << "; rates "
                                                                        << meld_test::join(r_l2));
  MESSAGE("quad4 cantilever: relative energy errors " << meld_test::join(en) << "; rates "
                                                      << meld_test::join(r_en));
  // The errors fall on every refinement, and the finest pairs are in the asymptotic range.
  for (std::size_t i = 0; i < r_l2.size(); ++i) {
    CHECK(r_l2[i] > 1.0);
    CHECK(r_en[i] > 0.5);
  }
  CHECK(r_l2.back() == doctest::Approx(2.0).epsilon(0.05));
  CHECK_MESSAGE(std::abs(r_en.back() - 1.0) < 0.05, "r_en.back() = " << r_en.back());
}

TEST_CASE("Timoshenko cantilever on a hex8 slab: rates 2 and 1, and exactly the quad4 errors") {
  // Two layers with u_z = 0 on the faces: the discrete solution is the quad4 one extruded (the
  // plane-strain field with u_z = 0 satisfies the mid-layer equations), so the errors over a slab
  // of unit thickness equal the quad4 errors.
  const Cantilever ex;
  std::vector<double> h, l2, en;
  for (int n : {2, 4, 8, 16}) {
    const Errors e3 = solve_and_measure<3>(ex, 4 * n, n);
    const Errors e2 = solve_and_measure<2>(ex, 4 * n, n);
    CHECK(e3.l2 == doctest::Approx(e2.l2).epsilon(1e-8));
    CHECK(e3.energy == doctest::Approx(e2.energy).epsilon(1e-8));
    h.push_back(ex.D / n);
    l2.push_back(e3.l2 / e3.l2_norm);
    en.push_back(e3.energy / e3.energy_norm);
  }
  const auto r_l2 = meld_test::rates(l2, h), r_en = meld_test::rates(en, h);
  MESSAGE("hex8 cantilever slab, meshes 8x2x2 .. 64x16x2: relative L2 errors "
          << meld_test::join(l2) << "; rates " << meld_test::join(r_l2) << "; energy errors "
          << meld_test::join(en) << "; rates " << meld_test::join(r_en));
  CHECK(r_l2.back() == doctest::Approx(2.0).epsilon(0.08));
  CHECK_MESSAGE(std::abs(r_en.back() - 1.0) < 0.08, "r_en.back() = " << r_en.back());
}
