// Convergence of the EFG zone and of the FE-EFG coupling for linear elasticity with a smooth closed-
// form solution of the homogeneous (body-force free) equations, prescribed on the whole boundary.
// Errors are integrated with each integration point's own N and grad N; the observed orders must be
// those of linear reproduction: about 2 in L2 and 1 in the energy norm.

#include "efg/efg_support.hpp"

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <complex>
#include <functional>
#include <iomanip>
#include <sstream>
#include <string>

namespace {

using cplx = std::complex<double>;

// Plane strain, Kolosov-Muskhelishvili representation with holomorphic potentials phi and psi:
//   2 mu (u_x + i u_y) = kappa phi(z) - z conj(phi'(z)) - conj(psi(z)),  kappa = 3 - 4 nu,
// here phi = A exp(beta z) and psi = B z^3. Every such field satisfies div sigma = 0.
struct KolosovField {
  double E = 1000.0, nu = 0.3;
  cplx A{0.5, 0.2}, beta{1.3, 0.9}, B{-0.3, 0.1};

  double mu() const { return E / (2.0 * (1.0 + nu)); }
  double lambda() const { return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)); }
  double kappa() const { return 3.0 - 4.0 * nu; }

  meld::Vec<2> u(const meld::Vec<2>& X) const {
    const cplx z(X[0], X[1]);
    const cplx phi = A * std::exp(beta * z), dphi = beta * phi, psi = B * z * z * z;
    const cplx U = (kappa() * phi - z * std::conj(dphi) - std::conj(psi)) / (2.0 * mu());
    return {U.real(), U.imag()};
  }
  // H_ij = du_i / dX_j from
  //   2 mu dU/dx = kappa phi' - conj(phi') - z conj(phi'') - conj(psi'),
  //   2 mu dU/dy = i (kappa phi' - conj(phi') + z conj(phi'') + conj(psi')).
  meld::Mat<2> grad(const meld::Vec<2>& X) const {
    const cplx z(X[0], X[1]), i(0.0, 1.0);
    const cplx phi = A * std::exp(beta * z), d1 = beta * phi, d2 = beta * beta * phi, dpsi = 3.0 * B * z * z;
    const cplx Ux = (kappa() * d1 - std::conj(d1) - z * std::conj(d2) - std::conj(dpsi)) / (2.0 * mu());
    const cplx Uy = i * (kappa() * d1 - std::conj(d1) + z * std::conj(d2) + std::conj(dpsi)) / (2.0 * mu());
    meld::Mat<2> H;
    H << Ux.real(), Uy.real(), Ux.imag(), Uy.imag();
    return H;
  }
};

// 3D, Papkovich-Neuber representation with harmonic B = (0, 0, b) and beta:
//   2 mu u = 4 (1 - nu) B - grad(z b + beta),  b = c e^x cos y,  beta = d e^y sin z.
struct PapkovichField {
  double E = 1000.0, nu = 0.3, c = 0.8, d = -0.5;

  double mu() const { return E / (2.0 * (1.0 + nu)); }
  double lambda() const { return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)); }

  meld::Vec<3> u(const meld::Vec<3>& X) const {
    const double x = X[0], y = X[1], z = X[2];
    const double b = c * std::exp(x) * std::cos(y), by = -c * std::exp(x) * std::sin(y);
    const double be = d * std::exp(y) * std::sin(z), bez = d * std::exp(y) * std::cos(z);
    // b_x = b; beta_y = beta
    return meld::Vec<3>(-z * b, -z * by - be, (3.0 - 4.0 * nu) * b - bez) / (2.0 * mu());
  }
  meld::Mat<3> grad(const meld::Vec<3>& X) const {
    const double x = X[0], y = X[1], z = X[2], k = 3.0 - 4.0 * nu;
    const double b = c * std::exp(x) * std::cos(y), by = -c * std::exp(x) * std::sin(y);
    const double be = d * std::exp(y) * std::sin(z), bez = d * std::exp(y) * std::cos(z);
    // b_xx = b, b_xy = b_y, b_yy = -b; beta_yy = beta, beta_yz = beta_z, beta_zz = -beta
    meld::Mat<3> H;
    H << -z * b, -z * by, -b,            //
        -z * by, z * b - be, -by - bez,  //
        k * b, k * by - bez, be;
    return H / (2.0 * mu());
  }
};

template <int Dim, class Field>
meld::Mat<Dim> stress(const Field& f, const meld::Mat<Dim>& H) {
  const meld::Mat<Dim> eps = 0.5 * (H + H.transpose());
  return f.lambda() * eps.trace() * meld::Mat<Dim>::Identity() + 2.0 * f.mu() * eps;
}

// The closed form checks itself: its gradient against central differences of u, and div sigma = 0
// by central differences of sigma(grad u).
template <int Dim, class Field>
void check_exact_solution(const Field& f) {
  const double h = 1e-4;
  for (const double s : {0.13, 0.47, 0.86}) {
    meld::Vec<Dim> X;
    for (int k = 0; k < Dim; ++k) X[k] = std::fmod(s * (k + 1.7), 1.0);
    const meld::Mat<Dim> H = f.grad(X);
    meld::Mat<Dim> Hfd;
    meld::Vec<Dim> div = meld::Vec<Dim>::Zero();
    for (int j = 0; j < Dim; ++j) {
      meld::Vec<Dim> e = meld::Vec<Dim>::Zero();
      e[j] = h;
      Hfd.col(j) = (f.u(X + e) - f.u(X - e)) / (2 * h);
      div += (stress<Dim>(f, f.grad(X + e)).col(j) - stress<Dim>(f, f.grad(X - e)).col(j)) / (2 * h);
    }
    CHECK((Hfd - H).norm() <= 1e-7 * H.norm());
    CHECK(div.norm() <= 1e-6 * stress<Dim>(f, H).norm());
  }
}

struct Errors {
  double h = 0.0, l2 = 0.0, h1 = 0.0, energy = 0.0;  // relative to the exact solution's norms
};

// Solve on the unit box with n cells per direction, the cells whose centroid satisfies `efg` being
// EFG cells (max-ent, VCI, SparseLU).
template <int Dim, class Field>
Errors solve_and_measure(const Field& f, int n, const std::function<bool(const meld::Vec<Dim>&)>& efg) {
  std::array<int, Dim> div;
  div.fill(n);
  const auto mesh = efg_test::box_with_boundary<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Ones(), div);
  using Solver =
      meld::HybridSolver<Dim, meld::CubicSpline, meld::MaxEnt, meld::LinearElastic, meld::SparseLU>;
  typename Solver::Params p;
  p.material = {.E = f.E, .nu = f.nu};
  Solver s(mesh, p);
  s.convert_to_efg(efg_test::cells_where<Dim>(mesh, efg));
  for (int k = 0; k < Dim; ++k)
    s.prescribe("boundary", k, [&f, k](double l, const meld::Vec<Dim>& X) { return l * f.u(X)[k]; });
  const auto rep = s.solve_to(1.0, 1);
  REQUIRE(rep.last.converged);
  const auto& T = s.points();
  const auto& u = s.displacement();
  double e0 = 0, e1 = 0, ee = 0, n0 = 0, n1 = 0, ne = 0;
  for (meld::Index q = 0; q < T.size(); ++q) {
    const double w = T.weight[static_cast<std::size_t>(q)];
    const meld::Vec<Dim>& X = T.X[static_cast<std::size_t>(q)];
    const meld::Vec<Dim> ue = f.u(X);
    const meld::Mat<Dim> He = f.grad(X);
    const meld::Mat<Dim> dH = efg_test::gradient_at<Dim>(T, q, u) - He;
    e0 += w * (efg_test::value_at<Dim>(T, q, u) - ue).squaredNorm();
    n0 += w * ue.squaredNorm();
    e1 += w * dH.squaredNorm();
    n1 += w * He.squaredNorm();
    ee += w * (stress<Dim>(f, dH).cwiseProduct(dH)).sum();  // eps : C : eps, C symmetric
    ne += w * (stress<Dim>(f, He).cwiseProduct(He)).sum();
  }
  return {1.0 / n, std::sqrt(e0 / n0), std::sqrt(e1 / n1), std::sqrt(ee / ne)};
}

struct Study {
  std::vector<Errors> levels;
  double rate(std::size_t i, double Errors::*e) const {
    return std::log(levels[i - 1].*e / levels[i].*e) / std::log(levels[i - 1].h / levels[i].h);
  }
  std::string table() const {
    std::ostringstream os;
    os << "\n      h        L2 error  rate   H1 error  rate   energy    rate";
    for (std::size_t i = 0; i < levels.size(); ++i) {
      const auto& l = levels[i];
      os << "\n  " << std::setw(8) << l.h << "  " << std::setprecision(3) << std::scientific << l.l2 << "  ";
      os << std::fixed << std::setprecision(2) << (i ? rate(i, &Errors::l2) : 0.0) << "   " << std::scientific
         << std::setprecision(3) << l.h1 << "  " << std::fixed << std::setprecision(2)
         << (i ? rate(i, &Errors::h1) : 0.0) << "   " << std::scientific << std::setprecision(3) << l.energy
         << "  " << std::fixed << std::setprecision(2) << (i ? rate(i, &Errors::energy) : 0.0)
         << std::defaultfloat << std::setprecision(6);
    }
    return os.str();
  }
};

template <int Dim, class Field>
Study study(const Field& f, const std::vector<int>& ns,
            const std::function<bool(const meld::Vec<Dim>&)>& efg) {
  Study s;
  for (int n : ns) s.levels.push_back(solve_and_measure<Dim>(f, n, efg));
  return s;
}

// The observed orders over the two finest refinements, and errors that fall at every level.
void check_rates(const Study& s) {
  for (std::size_t i = 1; i < s.levels.size(); ++i) {
    CHECK(s.levels[i].l2 < s.levels[i - 1].l2);
    CHECK(s.levels[i].energy < s.levels[i - 1].energy);
  }
  for (std::size_t i = s.levels.size() - 2; i < s.levels.size(); ++i) {
    CHECK(s.rate(i, &Errors::l2) >= 1.8);
    CHECK(s.rate(i, &Errors::energy) >= 0.9);
    CHECK(s.rate(i, &Errors::h1) >= 0.9);
  }
}

template <int Dim>
bool everywhere(const meld::Vec<Dim>&) {
  return true;
}
template <int Dim>
bool half(const meld::Vec<Dim>& x) {
  return x[0] < 0.5;
}
template <int Dim>
bool staircase(const meld::Vec<Dim>& x) {
  return x.sum() < 0.5 * Dim;
}

}  // namespace

TEST_CASE("the closed-form elasticity solutions used for the convergence studies are exact") {
  check_exact_solution<2>(KolosovField{});
  check_exact_solution<3>(PapkovichField{});
}

TEST_CASE("2D convergence with max-ent: all-EFG and coupled (planar and staircase interfaces)") {
  const KolosovField f;
  const std::vector<int> ns{4, 8, 16, 32};
  const auto all = study<2>(f, ns, everywhere<2>);
  MESSAGE("2D all-EFG (max-ent, d_max = 2, 4x4 Gauss, VCI):" << all.table());
  check_rates(all);
  const auto planar = study<2>(f, ns, half<2>);
  MESSAGE("2D coupled, planar interface x = 0.5:" << planar.table());
  check_rates(planar);
  const auto stair = study<2>(f, ns, staircase<2>);
  MESSAGE("2D coupled, staircase interface x + y = 1:" << stair.table());
  check_rates(stair);
  const auto fe = study<2>(f, ns, [](const meld::Vec<2>&) { return false; });
  MESSAGE("2D all-FE (quad4), for comparison:" << fe.table());
  check_rates(fe);
}

TEST_CASE("3D convergence with max-ent: all-EFG and coupled (planar and staircase interfaces)") {
  const PapkovichField f;
  const std::vector<int> ns{2, 4, 8};
  const auto all = study<3>(f, ns, everywhere<3>);
  MESSAGE("3D all-EFG (max-ent, d_max = 1.5, 3x3x3 Gauss, VCI):" << all.table());
  check_rates(all);
  const auto planar = study<3>(f, ns, half<3>);
  MESSAGE("3D coupled, planar interface x = 0.5:" << planar.table());
  check_rates(planar);
  const auto stair = study<3>(f, ns, staircase<3>);
  MESSAGE("3D coupled, staircase interface x + y + z = 1.5:" << stair.table());
  check_rates(stair);
}
