// J2FiniteStrain along load paths: homogeneous uniaxial stress against its closed form (loading,
// elastic unloading, reversed yielding, with and without hardening), plastic incompressibility and
// consistency along a non-proportional path, elastic unloading, idempotence, history transfer.
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/material/stress_measures.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "material_test_support.hpp"

using meld::J2FiniteStrain;
using meld::Mat;
using meld::MaterialResponse;
using meld::MaterialStatus;
using meld::Vec;
using meld::test::rotation;

namespace {

constexpr double E = 1.0e5, nu = 0.3, sigma_y = 1.0e3;

struct UniaxialPoint {
  double lambda_t = 1.0;
  MaterialResponse r;
  J2FiniteStrain::State state;
  std::vector<double> residuals;
};

// F = diag(lambda, lambda_t, lambda_t) with lambda_t such that P_22 = P_33 = 0, by a Newton
// iteration on lambda_t that uses the material tangent: dP_22/dlambda_t = A(4, 4) + A(4, 8).
UniaxialPoint uniaxial_stress(const J2FiniteStrain& m, const J2FiniteStrain::State& old, double lambda,
                              double lambda_t_guess) {
  UniaxialPoint u;
  u.lambda_t = lambda_t_guess;
  for (int it = 0; it < 25; ++it) {
    const Mat<3> F = Vec<3>(lambda, u.lambda_t, u.lambda_t).asDiagonal();
    REQUIRE(m.update(F, old, u.state, u.r) == MaterialStatus::ok);
    const double res = u.r.P(1, 1);
    u.residuals.push_back(std::abs(res));
    if (std::abs(res) < 1e-11 * sigma_y) return u;
    u.lambda_t -= res / (u.r.A(4, 4) + u.r.A(4, 8));
  }
  FAIL("uniaxial Newton did not converge");
  return u;
}

// Closed-form homogeneous uniaxial stress response in log strains (coaxial, so the exponential map
// makes the log strains split additively and the problem is exactly 1D): axial log strain `eps`,
// loading monotonically to `eps_max` and then monotonically back.
struct ClosedForm {
  double tau = 0.0;      // axial Kirchhoff stress
  double eps_p = 0.0;    // accumulated (effective) plastic strain
  double eps_pa = 0.0;   // signed axial plastic log strain; lateral plastic strain is -eps_pa / 2
  double eps_lat = 0.0;  // lateral log strain
};

ClosedForm closed_form(double eps, double eps_max, bool unloading, double H) {
  ClosedForm c;
  auto loading = [&](double e, ClosedForm& out) {
    if (e <= sigma_y / E) {
      out.tau = E * e;
    } else {
      out.eps_p = (e - sigma_y / E) * E / (E + H);  // tau = E (e - eps_p) = sigma_y + H eps_p
      out.eps_pa = out.eps_p;
      out.tau = sigma_y + H * out.eps_p;
    }
  };
  if (!unloading) {
    loading(eps, c);
  } else {
    ClosedForm top;
    loading(eps_max, top);
    const double tau_el = E * (eps - top.eps_pa);
    const double radius = sigma_y + H * top.eps_p;
    if (tau_el >= -radius) {
      c = top;
      c.tau = tau_el;
    } else {  // reversed yielding in compression
      const double d = (-radius - tau_el) / (E + H);
      c.eps_p = top.eps_p + d;
      c.eps_pa = top.eps_pa - d;
      c.tau = -(sigma_y + H * c.eps_p);
    }
  }
  c.eps_lat = -nu * c.tau / E - 0.5 * c.eps_pa;
  return c;
}

}  // namespace

TEST_CASE("uniaxial stress: closed form through loading, elastic unloading and reversed yielding") {
  for (const double H : {0.0, 1.0e4}) {
    CAPTURE(H);
    const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H});
    std::vector<double> path;                                       // axial log strain
    for (int i = 1; i <= 25; ++i) path.push_back(0.004 * i);        // to 10 %, yield at 1 %
    for (int i = 1; i <= 30; ++i) path.push_back(0.1 - 0.005 * i);  // back to -5 %
    const double eps_max = 0.1;
    J2FiniteStrain::State s = m.initial_state();
    double lt = 1.0, err_tau = 0.0, err_lat = 0.0, err_ep = 0.0, err_det = 0.0;
    int plastic_steps = 0, max_iters = 0;
    bool saw_reverse = false;
    for (std::size_t n = 0; n < path.size(); ++n) {
      const double eps = path[n];
      const bool unloading = n >= 25;
      const UniaxialPoint u = uniaxial_stress(m, s, std::exp(eps), lt);
      const ClosedForm c = closed_form(eps, eps_max, unloading, H);
      CAPTURE(eps);
      const double tau = u.r.tau(0, 0);
      err_tau = std::max(err_tau, std::abs(tau - c.tau) / sigma_y);
      err_lat = std::max(err_lat, std::abs(std::log(u.lambda_t) - c.eps_lat));
      err_ep = std::max(err_ep, std::abs(u.state.eps_p - c.eps_p));
      err_det = std::max(err_det, std::abs(J2FiniteStrain::plastic_jacobian(u.state) - 1.0));
      CHECK(std::abs(tau - c.tau) <= 1e-11 * sigma_y);
      CHECK(std::abs(std::log(u.lambda_t) - c.eps_lat) <= 1e-13);
      CHECK(std::abs(u.state.eps_p - c.eps_p) <= 1e-13);
      CHECK(std::abs(u.r.tau(1, 1)) <= 1e-10 * sigma_y);
      CHECK(std::abs(u.r.tau(0, 1)) <= 1e-10 * sigma_y);
      CHECK(u.r.P(0, 0) == doctest::Approx(tau / std::exp(eps)).epsilon(1e-13));
      if (H == 0.0 && c.eps_p > 0.0 && !unloading) {
        // Perfect plasticity: the axial Kirchhoff stress is sigma_y, and the log strains split as
        // eps = sigma_y / E + eps_p, eps_lat = -nu sigma_y / E - eps_p / 2.
        CHECK(std::abs(tau - sigma_y) <= 1e-12 * sigma_y);
        CHECK(std::abs(eps - (sigma_y / E + u.state.eps_p)) <= 1e-14);
        CHECK(std::abs(std::log(u.lambda_t) - (-nu * sigma_y / E - 0.5 * u.state.eps_p)) <= 1e-14);
      }
      if (u.r.plastic) {
        ++plastic_steps;
        CHECK(meld::von_mises(u.r.tau) == doctest::Approx(sigma_y + H * u.state.eps_p).epsilon(1e-12));
        // Quadratic convergence of the local Newton loop (the tangent is consistent).
        const auto& rs = u.residuals;
        if (rs.size() >= 3 && rs[rs.size() - 2] > 1e-6 * sigma_y)
          CHECK(rs.back() <= 1e-3 * rs[rs.size() - 2] * rs[rs.size() - 2] / sigma_y + 1e-11 * sigma_y);
      }
      if (unloading && c.tau < 0.0 && c.eps_p > 0.1 * 0.09) saw_reverse = true;
      max_iters = std::max(max_iters, static_cast<int>(u.residuals.size()) - 1);
      s = u.state;
      lt = u.lambda_t;
    }
    CHECK(saw_reverse);
    CHECK(plastic_steps >= 30);
    MESSAGE("uniaxial H=" << H << ": " << path.size() << " steps (" << plastic_steps
                          << " plastic), max |tau - closed form| / sigma_y = " << err_tau
                          << ", max |ln lambda_t - closed form| = " << err_lat
                          << ", max |eps_p error| = " << err_ep << ", max |det F_p - 1| = " << err_det
                          << ", max Newton iterations " << max_iters << ", final eps_p = " << s.eps_p);
  }
}

TEST_CASE("uniaxial stress: Newton residual sequence of the first plastic step") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = 0.0});
  const UniaxialPoint u = uniaxial_stress(m, m.initial_state(), std::exp(0.05), 1.0);
  std::ostringstream seq;
  seq.precision(2);
  for (const double r : u.residuals) seq << " " << std::scientific << r / sigma_y;
  MESSAGE("|P_22| / sigma_y per iteration:" << seq.str());
  REQUIRE(u.residuals.size() >= 4);
  CHECK(u.residuals.size() <= 7);
}

TEST_CASE("non-proportional path: det F_p = 1, the state stays on the yield surface, eps_p grows") {
  for (const double H : {0.0, 2.0e4}) {
    CAPTURE(H);
    const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H});
    J2FiniteStrain::State s = m.initial_state();
    MaterialResponse r;
    double worst_det = 0.0, worst_phi = 0.0, worst_p = 0.0;
    int plastic = 0, elastic_after_yield = 0;
    const int steps = 80;
    Mat<3> F_c = Mat<3>::Identity(), eps_e_c = Mat<3>::Zero();
    for (int n = 1; n <= steps; ++n) {
      const double t = 4.0 * n / steps;  // four legs of one unit each
      const double a = std::min(t, 1.0), b = std::clamp(t - 1.0, 0.0, 1.0), c = std::clamp(t - 2.0, 0.0, 1.0),
                   d = std::clamp(t - 3.0, 0.0, 1.0);
      Mat<3> F = Mat<3>::Identity();
      if (d == 0.0) {
        F(0, 0) = 1.0 + 0.08 * a;  // stretch x
        F(1, 1) = 1.0 - 0.03 * a;
        F(0, 1) = 0.15 * b;        // then shear
        F(2, 2) = 1.0 + 0.05 * c;  // then stretch z and shear yz
        F(1, 2) = 0.04 * c;
        F = rotation(90.0 * c, Vec<3>(0, 0, 1)) * F;  // while rotating 90 degrees
      } else {
        // Release: F = exp(-0.3 d eps_e) F_c scales the elastic log strain of the end of leg 3 by
        // (1 - 0.3 d), a strictly elastic unloading.
        F = meld::exp_sym(-0.3 * d * eps_e_c) * F_c;
      }
      const double eps_p_old = s.eps_p;
      REQUIRE(m.update(F, s, s, r) == MaterialStatus::ok);
      CHECK(s.eps_p >= eps_p_old);
      worst_det = std::max(worst_det, std::abs(J2FiniteStrain::plastic_jacobian(s) - 1.0));
      CHECK(std::abs(J2FiniteStrain::plastic_jacobian(s) - 1.0) < 1e-14);
      // Independent of the det-1 normalisation of the stored C_p^{-1}: an isochoric return leaves
      // tr eps_e = ln J, so the Kirchhoff pressure is exactly K ln J.
      const double lnJ = std::log(F.determinant());
      worst_p = std::max(worst_p, std::abs(r.tau.trace() / 3.0 - m.bulk_modulus() * lnJ) / sigma_y);
      CHECK(std::abs(r.tau.trace() / 3.0 - m.bulk_modulus() * lnJ) <= 1e-11 * sigma_y);
      if (r.plastic) {
        ++plastic;
        const double phi = m.yield_function(F, s);
        worst_phi = std::max(worst_phi, std::abs(phi) / sigma_y);
        CHECK(std::abs(phi) <= 1e-11 * sigma_y);
        CHECK(meld::von_mises(r.tau) == doctest::Approx(m.yield_stress(s.eps_p)).epsilon(1e-12));
      } else {
        if (s.eps_p > 0.0) ++elastic_after_yield;
        CHECK(m.yield_function(F, s) <= 1e-11 * sigma_y);
      }
      if (d == 0.0) {
        F_c = F;
        eps_e_c = 0.5 * meld::log_spd(J2FiniteStrain::elastic_left_cauchy_green(F, s));
      }
    }
    CHECK(plastic >= 40);
    CHECK(elastic_after_yield == 20);  // the release leg unloads elastically
    MESSAGE("non-proportional path H="
            << H << ": " << plastic << " plastic of " << steps << " steps, max |det F_p - 1| = " << worst_det
            << ", max |phi| / sigma_y after plastic steps = " << worst_phi
            << ", max |p - K ln J| / sigma_y = " << worst_p << ", final eps_p = " << s.eps_p);
  }
}

TEST_CASE("elastic unloading is elastic: history untouched, stress is Hencky of F_e = F C_p^{-1/2}") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = 5.0e3});
  const meld::Hencky hk({.E = E, .nu = nu});
  Mat<3> F1 = Mat<3>::Identity();
  F1 << 1.06, 0.05, 0.0, 0.0, 0.97, 0.01, 0.0, 0.0, 0.975;
  J2FiniteStrain::State s1;
  MaterialResponse r1;
  REQUIRE(m.update(F1, m.initial_state(), s1, r1) == MaterialStatus::ok);
  REQUIRE(r1.plastic);
  // Idempotence: re-evaluating the converged state at the same F is elastic with the same stress.
  J2FiniteStrain::State s1b;
  MaterialResponse r1b;
  REQUIRE(m.update(F1, s1, s1b, r1b) == MaterialStatus::ok);
  CHECK(!r1b.plastic);
  CHECK((r1b.tau - r1.tau).norm() < 1e-11 * r1.tau.norm());
  CHECK(s1b.Cp_inv == s1.Cp_inv);

  // Unload part of the way back.
  const Mat<3> F2 = 0.9 * F1 + 0.1 * Mat<3>::Identity();
  J2FiniteStrain::State s2;
  MaterialResponse r2;
  REQUIRE(m.update(F2, s1, s2, r2) == MaterialStatus::ok);
  CHECK(!r2.plastic);
  CHECK(s2.Cp_inv == s1.Cp_inv);
  CHECK(s2.eps_p == s1.eps_p);
  // F_e = F U_p^{-1} with U_p^{-1} = sqrt(C_p^{-1}) gives F_e F_e^T = b_e; Hencky at F_e is the stress.
  const meld::SymEig3 e = meld::sym_eig3(J2FiniteStrain::plastic_metric(s1));
  const Mat<3> Up_inv = e.vectors * e.values.cwiseSqrt().asDiagonal() * e.vectors.transpose();
  MaterialResponse rh;
  meld::Hencky::State none;
  REQUIRE(hk.update(F2 * Up_inv, none, none, rh) == MaterialStatus::ok);
  CHECK((rh.tau - r2.tau).norm() < 1e-11 * rh.tau.norm());
  // The tangent of an elastic step is the Hencky tangent pulled back through U_p^{-1}:
  // P = P_h(F U_p^{-1}) U_p^{-1}; only check the stress relation here.
  CHECK((rh.P * Up_inv - r2.P).norm() < 1e-11 * r2.P.norm());
}

TEST_CASE("history transfer: interpolated states are regularised and projected onto the yield surface") {
  for (const double H : {0.0, 1.0e4}) {
    CAPTURE(H);
    const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H});
    Mat<3> Fa = Mat<3>::Identity(), Fb = Mat<3>::Identity();
    Fa.diagonal() << 1.05, 0.975, 0.976;
    Fb << 1.0, 0.08, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0;
    J2FiniteStrain::State sa, sb;
    MaterialResponse r;
    REQUIRE(m.update(Fa, m.initial_state(), sa, r) == MaterialStatus::ok);
    REQUIRE(m.update(Fb, m.initial_state(), sb, r) == MaterialStatus::ok);
    const auto pa = J2FiniteStrain::pack(sa), pb = J2FiniteStrain::pack(sb);
    CHECK(J2FiniteStrain::unpack(pa).Cp_inv == sa.Cp_inv);
    for (const double w : {0.3, 0.5, 1.4, -0.3}) {  // MLS weights may extrapolate
      CAPTURE(w);
      std::array<double, J2FiniteStrain::history_size> p{};
      for (std::size_t i = 0; i < p.size(); ++i) p[i] = (1.0 - w) * pa[i] + w * pb[i];
      J2FiniteStrain::State s = J2FiniteStrain::unpack(p);
      const Mat<3> F = (1.0 - w) * Fa + w * Fb;
      const double eps_p_interp = std::max(s.eps_p, 0.0);
      REQUIRE(m.project_to_yield_surface(F, s) == MaterialStatus::ok);
      CHECK(std::abs(J2FiniteStrain::plastic_jacobian(s) - 1.0) < 1e-14);
      CHECK(s.eps_p == eps_p_interp);  // projection does not invent plastic strain
      CHECK(m.yield_function(F, s) <= 1e-11 * sigma_y);
      // The projected state is a valid history: the next update at F is elastic.
      J2FiniteStrain::State s2;
      REQUIRE(m.update(F, s, s2, r) == MaterialStatus::ok);
      CHECK(!r.plastic);
      CHECK(meld::von_mises(r.tau) <= m.yield_stress(s.eps_p) * (1 + 1e-12));
    }
  }
  // regularize clamps a non-SPD metric and a negative eps_p.
  J2FiniteStrain::State bad;
  bad.Cp_inv = {1.2, 0.9, -0.05, 0.1, 0.0, 0.0};
  bad.eps_p = -1e-3;
  REQUIRE(J2FiniteStrain::regularize(bad) == MaterialStatus::ok);
  CHECK(bad.eps_p == 0.0);
  CHECK(J2FiniteStrain::plastic_metric(bad).determinant() == doctest::Approx(1.0).epsilon(1e-14));
  CHECK(meld::sym_eig3(J2FiniteStrain::plastic_metric(bad)).values[0] > 0.0);
  bad.Cp_inv = {-1.0, -1.0, -1.0, 0.0, 0.0, 0.0};
  CHECK(J2FiniteStrain::regularize(bad) == MaterialStatus::invalid_input);
}

TEST_CASE("update may alias old and new state, and Tangent::skip leaves A alone with the same stress") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = 1.0e3});
  Mat<3> F = Mat<3>::Identity();
  F(0, 1) = 0.05;
  J2FiniteStrain::State a = m.initial_state(), b = a;
  MaterialResponse ra, rb;
  REQUIRE(m.update(F, a, a, ra) == MaterialStatus::ok);  // aliased
  J2FiniteStrain::State b2;
  rb.A.setConstant(7.0);
  REQUIRE(m.update(F, b, b2, rb, meld::Tangent::skip) == MaterialStatus::ok);
  CHECK(a.Cp_inv == b2.Cp_inv);
  CHECK(a.eps_p == b2.eps_p);
  CHECK((ra.P - rb.P).norm() == 0.0);
  CHECK(rb.A(3, 5) == 7.0);
}
