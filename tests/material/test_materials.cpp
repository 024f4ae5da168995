// Constitutive models: A = dP/dF against central finite differences (elastic and plastic states,
// distinct / two equal / three equal principal stretches, large rotations, hardening on and off),
// symmetry, objectivity, small-strain agreement, parameter validation, failure statuses.
#include <meld/core/concepts.hpp>
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/material/stress_measures.hpp>
#include <meld/material/tangent.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "material_test_support.hpp"

using meld::J2FiniteStrain;
using meld::Mat;
using meld::MaterialResponse;
using meld::MaterialStatus;
using meld::Tangent9;
using meld::Vec;
using meld::test::rotation;
using meld::test::with_stretches;

static_assert(meld::ConstitutiveModel<meld::LinearElastic>);
static_assert(meld::ConstitutiveModel<meld::Hencky>);
static_assert(meld::ConstitutiveModel<meld::J2FiniteStrain>);

namespace {

// The plate of DESIGN 10.1: yield strain sigma_y / E = 1 %.
constexpr double E = 1.0e5, nu = 0.3, sigma_y = 1.0e3, H_on = 1.0e4;
// FD step: P is smooth on the scale of the strains (~1e-2) and of order 1e3; h = 1e-6 keeps both
// the truncation (h^2) and the cancellation (eps |P| / h relative to |A| ~ 1e5) below 1e-9.
constexpr double h_fd = 1e-6;
constexpr double fd_tolerance = 1e-6;

Vec<3> isochoric_uniaxial(double lambda) {
  return Vec<3>(lambda, 1.0 / std::sqrt(lambda), 1.0 / std::sqrt(lambda));
}

struct J2Case {
  std::string name;
  Mat<3> F;
  J2FiniteStrain::State state;
  bool plastic;
};

J2FiniteStrain::State after(const J2FiniteStrain& m, const std::vector<Mat<3>>& path) {
  J2FiniteStrain::State s = m.initial_state();
  MaterialResponse r;
  for (const Mat<3>& F : path) REQUIRE(m.update(F, s, s, r) == MaterialStatus::ok);
  return s;
}

std::vector<J2Case> j2_cases(const J2FiniteStrain& m) {
  const Mat<3> I = Mat<3>::Identity();
  const Mat<3> Q1 = rotation(37.0, Vec<3>(1, 2, 3)), Q2 = rotation(-21.0, Vec<3>(3, -1, 2));
  const Mat<3> Q60 = rotation(60.0, Vec<3>(1, 1, 0)), Q80 = rotation(80.0, Vec<3>(0.3, 1, -0.5));
  const Mat<3> Q90 = rotation(90.0, Vec<3>(0, 0, 1));
  const J2FiniteStrain::State s0 = m.initial_state();
  // Plastic uniaxial history along x (5 % stretch: eps_p about 4 %).
  const J2FiniteStrain::State h_uni = after(m, {with_stretches(I, isochoric_uniaxial(1.05), I)});
  // Non-proportional plastic history: stretch, then shear on top.
  Mat<3> S1 = I, S2 = I;
  S1.diagonal() = isochoric_uniaxial(1.03);
  S2(0, 1) = 0.06;
  const J2FiniteStrain::State h_np = after(m, {S1, S2 * S1});
  // Large plastic strain: 50 % stretch in ten steps (eps_p about 0.4).
  std::vector<Mat<3>> big;
  for (int i = 1; i <= 10; ++i) big.push_back(with_stretches(I, isochoric_uniaxial(1.0 + 0.05 * i), I));
  const J2FiniteStrain::State h_big = after(m, big);
  Mat<3> S3 = I;
  S3(0, 1) = 0.08;
  S3(2, 0) = 0.01;

  return {
      {"virgin elastic, distinct", with_stretches(Q1, Vec<3>(1.002, 0.999, 1.0005), Q2), s0, false},
      {"virgin elastic, two equal", with_stretches(Q1, Vec<3>(1.003, 0.9995, 0.9995), Q2), s0, false},
      {"virgin elastic, three equal", 1.001 * Q1, s0, false},
      {"virgin elastic, identity", I, s0, false},
      {"virgin plastic, two equal", with_stretches(Q1, isochoric_uniaxial(1.04), Q2), s0, true},
      {"virgin plastic, two equal, unrotated", with_stretches(I, Vec<3>(1.04, 0.985, 0.985), I), s0, true},
      {"virgin plastic, distinct", with_stretches(Q1, Vec<3>(1.03, 0.985, 0.99), Q2), s0, true},
      {"history, plastic continued, two equal", with_stretches(I, isochoric_uniaxial(1.06), I), h_uni, true},
      {"history, plastic continued, distinct, 80 deg rotation", Q80 * Vec<3>(1.06, 0.96, 0.985).asDiagonal(),
       h_uni, true},
      {"history, elastic unloading, 90 deg rotation", Q90 * isochoric_uniaxial(1.047).asDiagonal(), h_uni,
       false},
      {"history, three equal stretches (plastic reversal)", 1.002 * Q60, h_uni, true},
      {"history, pure 90 deg rotation (plastic reversal)", Q90, h_uni, true},
      {"non-proportional history, shear increment", S3 * S1, h_np, true},
      {"large-strain history, continued, 75 deg rotation",
       rotation(75.0, Vec<3>(1, 1, 1)) * Vec<3>(1.55, 0.8, 0.81).asDiagonal(), h_big, true},
      {"large-strain history, sheared", S3 * isochoric_uniaxial(1.5).asDiagonal(), h_big, true},
      {"non-proportional history, shear increment, 60 deg rotation", Q60 * S3 * S1, h_np, true},
  };
}

template <class Model>
double check_fd(const Model& m, const Mat<3>& F, const typename Model::State& s, MaterialResponse& r) {
  typename Model::State next;
  REQUIRE(m.update(F, s, next, r) == MaterialStatus::ok);
  Tangent9 A_fd;
  REQUIRE(meld::test::fd_tangent(m, F, s, h_fd, A_fd));
  return meld::test::rel_max_error(r.A, A_fd);
}

}  // namespace

TEST_CASE("J2FiniteStrain: A = dP/dF matches central differences in every state") {
  for (const double H : {0.0, H_on}) {
    const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H});
    double worst_el = 0.0, worst_pl = 0.0;
    for (const J2Case& c : j2_cases(m)) {
      CAPTURE(c.name);
      CAPTURE(H);
      MaterialResponse r;
      const double err = check_fd(m, c.F, c.state, r);
      CHECK(r.plastic == c.plastic);
      CHECK(err < fd_tolerance);
      // Associative flow + linear hardening: the algorithmic tangent is major-symmetric.
      CHECK((r.A - r.A.transpose()).cwiseAbs().maxCoeff() <= 1e-12 * r.A.cwiseAbs().maxCoeff());
      (c.plastic ? worst_pl : worst_el) = std::max(c.plastic ? worst_pl : worst_el, err);
      MESSAGE("J2 H=" << H << " | " << c.name << " | rel FD error " << err);
    }
    MESSAGE("J2 H=" << H << ": worst rel FD error elastic " << worst_el << ", plastic " << worst_pl);
  }
}

TEST_CASE("Hencky: A = dP/dF matches central differences, A is major-symmetric, P = dW/dF") {
  const meld::Hencky m({.E = E, .nu = nu});
  const Mat<3> Q1 = rotation(37.0, Vec<3>(1, 2, 3)), Q2 = rotation(-21.0, Vec<3>(3, -1, 2));
  const Mat<3> Q80 = rotation(80.0, Vec<3>(0.3, 1, -0.5));
  struct Case {
    std::string name;
    Mat<3> F;
  };
  const std::vector<Case> cases = {
      {"distinct", with_stretches(Q1, Vec<3>(1.2, 0.9, 1.05), Q2)},
      {"two equal", with_stretches(Q1, Vec<3>(1.1, 0.95, 0.95), Q2)},
      {"three equal", 1.07 * Q1},
      {"identity", Mat<3>::Identity()},
      {"nearly two equal (1e-9)", with_stretches(Q1, Vec<3>(1.1, 1.1 + 1e-9, 0.9), Q2)},
      {"80 deg rotation", Q80 * Vec<3>(1.15, 0.97, 1.02).asDiagonal()},
      {"large stretch", with_stretches(Q2, Vec<3>(2.0, 0.6, 1.3), Q1)},
      {"compression, two equal, 80 deg", Q80 * Vec<3>(0.7, 1.1, 1.1).asDiagonal()},
  };
  double worst = 0.0;
  for (const Case& c : cases) {
    CAPTURE(c.name);
    MaterialResponse r;
    const double err = check_fd(m, c.F, {}, r);
    CHECK(err < fd_tolerance);
    worst = std::max(worst, err);
    CHECK((r.A - r.A.transpose()).cwiseAbs().maxCoeff() <= 1e-12 * r.A.cwiseAbs().maxCoeff());
    // Hyperelastic: P is the derivative of the stored energy.
    Mat<3> P_fd;
    for (int L = 0; L < 3; ++L)
      for (int k = 0; k < 3; ++k) {
        Mat<3> Fp = c.F, Fm = c.F;
        Fp(k, L) += h_fd;
        Fm(k, L) -= h_fd;
        P_fd(k, L) = (m.strain_energy(Fp) - m.strain_energy(Fm)) / (2.0 * h_fd);
      }
    const double scale = std::max(r.P.cwiseAbs().maxCoeff(), 1.0);
    CHECK((r.P - P_fd).cwiseAbs().maxCoeff() < 1e-7 * std::max(scale, E * 1e-3));
    MESSAGE("Hencky | " << c.name << " | rel FD error " << err);
  }
  MESSAGE("Hencky: worst rel FD error " << worst);
}

TEST_CASE("LinearElastic: P = C : sym(F - I), A = C exactly") {
  const meld::LinearElastic m({.E = E, .nu = nu});
  const Mat<3> F =
      with_stretches(rotation(5.0, Vec<3>(1, 0, 1)), Vec<3>(1.01, 0.995, 1.002), Mat<3>::Identity());
  MaterialResponse r;
  const double err = check_fd(m, F, {}, r);
  CHECK(err < 1e-8);
  CHECK((r.A - r.A.transpose()).norm() == 0.0);
  // Uniaxial strain check of the moduli: eps = e_11 only.
  Mat<3> F1 = Mat<3>::Identity();
  F1(0, 0) += 1e-3;  // F - I = 1e-3 up to the rounding of 1 + 1e-3
  meld::LinearElastic::State s;
  REQUIRE(m.update(F1, s, s, r) == MaterialStatus::ok);
  const double lambda = E * nu / ((1 + nu) * (1 - 2 * nu)), mu = E / (2 * (1 + nu));
  CHECK(r.P(0, 0) == doctest::Approx((lambda + 2 * mu) * 1e-3).epsilon(1e-12));
  CHECK(r.P(1, 1) == doctest::Approx(lambda * 1e-3).epsilon(1e-12));
  CHECK((r.tau - r.P).norm() == 0.0);
}

TEST_CASE("plane strain: the in-plane block of the 3D tangent is the 2D tangent") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H_on});
  Mat<2> F2;
  F2 << 1.03, 0.04, -0.01, 0.98;  // plastic from the virgin state
  const J2FiniteStrain::State s0 = m.initial_state();
  J2FiniteStrain::State s1;
  MaterialResponse r;
  REQUIRE(m.update(meld::embed_deformation_gradient<2>(F2), s0, s1, r) == MaterialStatus::ok);
  CHECK(r.plastic);
  Mat<2> P2;
  Eigen::Matrix4d A2;
  meld::restrict_response<2>(r, P2, A2);
  CHECK(r.tau(2, 2) != 0.0);  // the out-of-plane reaction stress
  CHECK(std::abs(r.P(0, 2)) + std::abs(r.P(2, 0)) + std::abs(r.P(1, 2)) < 1e-10 * r.P.norm());
  Eigen::Matrix4d A_fd;
  for (int L = 0; L < 2; ++L)
    for (int k = 0; k < 2; ++k) {
      Mat<2> Fp = F2, Fm = F2;
      Fp(k, L) += h_fd;
      Fm(k, L) -= h_fd;
      MaterialResponse rp, rm;
      J2FiniteStrain::State t;
      REQUIRE(m.update(meld::embed_deformation_gradient<2>(Fp), s0, t, rp, meld::Tangent::skip) ==
              MaterialStatus::ok);
      REQUIRE(m.update(meld::embed_deformation_gradient<2>(Fm), s0, t, rm, meld::Tangent::skip) ==
              MaterialStatus::ok);
      const Mat<3> dP = (rp.P - rm.P) / (2 * h_fd);
      for (int J = 0; J < 2; ++J)
        for (int i = 0; i < 2; ++i) A_fd(i + 2 * J, k + 2 * L) = dP(i, J);
    }
  CHECK(meld::test::rel_max_error(A2, A_fd) < fd_tolerance);
  CHECK((P2 - r.P.topLeftCorner<2, 2>()).norm() == 0.0);
}

TEST_CASE("objectivity: a superposed rotation rotates tau and P and leaves the history unchanged") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H_on});
  const meld::Hencky hk({.E = E, .nu = nu});
  Mat<3> F1 = Mat<3>::Identity(), F2 = Mat<3>::Identity();
  F1.diagonal() = isochoric_uniaxial(1.04);
  F2(0, 1) = 0.05;
  F2(1, 2) = -0.02;
  F2 = F2 * F1;
  const J2FiniteStrain::State h = after(m, {F1});
  for (const Mat<3>& Q : {rotation(60.0, Vec<3>(1, 0, 0)), rotation(75.0, Vec<3>(1, -1, 2)),
                          rotation(90.0, Vec<3>(0, 1, 1)), rotation(180.0, Vec<3>(0, 0, 1))}) {
    J2FiniteStrain::State a, b;
    MaterialResponse ra, rb;
    REQUIRE(m.update(F2, h, a, ra) == MaterialStatus::ok);
    REQUIRE(m.update(Q * F2, h, b, rb) == MaterialStatus::ok);
    CHECK(ra.plastic);
    CHECK(rb.plastic);
    CHECK((rb.tau - Q * ra.tau * Q.transpose()).norm() < 1e-12 * ra.tau.norm());
    CHECK((rb.P - Q * ra.P).norm() < 1e-12 * ra.P.norm());
    CHECK(b.eps_p == doctest::Approx(a.eps_p).epsilon(1e-12));
    CHECK((J2FiniteStrain::plastic_metric(b) - J2FiniteStrain::plastic_metric(a)).norm() < 1e-13);
    // A rotates on its spatial indices: A'(iJ, kL) = Q_ia Q_kc A(aJ, cL).
    Tangent9 QQ = Tangent9::Zero();
    for (int J = 0; J < 3; ++J) QQ.block<3, 3>(3 * J, 3 * J) = Q;
    CHECK((rb.A - QQ * ra.A * QQ.transpose()).norm() < 1e-11 * ra.A.norm());

    meld::Hencky::State e;
    REQUIRE(hk.update(F2, e, e, ra) == MaterialStatus::ok);
    REQUIRE(hk.update(Q * F2, e, e, rb) == MaterialStatus::ok);
    CHECK((rb.tau - Q * ra.tau * Q.transpose()).norm() < 1e-12 * ra.tau.norm());
    CHECK((rb.P - Q * ra.P).norm() < 1e-12 * ra.P.norm());
  }
}

TEST_CASE("objectivity along a path: a time-varying rotation does not change the plastic history") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H_on});
  J2FiniteStrain::State a = m.initial_state(), b = a;
  MaterialResponse ra, rb;
  const int steps = 30;
  for (int n = 1; n <= steps; ++n) {
    const double t = static_cast<double>(n) / steps;
    Mat<3> U = Mat<3>::Identity();
    U.diagonal() = isochoric_uniaxial(1.0 + 0.08 * t);
    U(0, 1) = 0.1 * t * t;
    const Mat<3> Q = rotation(120.0 * t, Vec<3>(1.0, 2.0 * t, -1.0));
    REQUIRE(m.update(U, a, a, ra) == MaterialStatus::ok);
    REQUIRE(m.update(Q * U, b, b, rb) == MaterialStatus::ok);
    CHECK(ra.plastic == rb.plastic);
    CHECK((rb.tau - Q * ra.tau * Q.transpose()).norm() < 1e-11 * ra.tau.norm());
  }
  CHECK(a.eps_p > 0.05);
  CHECK(b.eps_p == doctest::Approx(a.eps_p).epsilon(1e-12));
  CHECK((J2FiniteStrain::plastic_metric(b) - J2FiniteStrain::plastic_metric(a)).norm() < 1e-12);
}

TEST_CASE("LinearElastic and Hencky agree to O(strain^2) at small strain") {
  const meld::LinearElastic lin({.E = E, .nu = nu});
  const meld::Hencky hk({.E = E, .nu = nu});
  Mat<3> G;
  G << 0.7, -0.3, 0.5, 0.2, -0.4, 0.1, -0.6, 0.9, 0.3;  // includes a rotation (skew) part
  MaterialResponse rl, rh;
  meld::Hencky::State sh;
  meld::LinearElastic::State sl;
  // At F = I the Hencky tangent is exactly the small-strain moduli.
  REQUIRE(lin.update(Mat<3>::Identity(), sl, sl, rl) == MaterialStatus::ok);
  REQUIRE(hk.update(Mat<3>::Identity(), sh, sh, rh) == MaterialStatus::ok);
  CHECK((rh.A - rl.A).norm() < 1e-12 * rl.A.norm());
  std::vector<double> dP, dA;
  for (const double delta : {1e-2, 1e-3, 1e-4}) {
    const Mat<3> F = Mat<3>::Identity() + delta * G;
    REQUIRE(lin.update(F, sl, sl, rl) == MaterialStatus::ok);
    REQUIRE(hk.update(F, sh, sh, rh) == MaterialStatus::ok);
    dP.push_back((rh.P - rl.P).norm() / (E * delta));  // relative to the stress scale
    dA.push_back((rh.A - rl.A).norm() / rl.A.norm());
    CHECK(dP.back() < 5.0 * delta);
    CHECK(dA.back() < 10.0 * delta);
  }
  // Difference of P is O(delta^2): relative O(delta), falling tenfold per decade.
  CHECK(dP[1] / dP[2] == doctest::Approx(10.0).epsilon(0.05));
  CHECK(dA[1] / dA[2] == doctest::Approx(10.0).epsilon(0.05));
  MESSAGE("|P_hencky - P_lin| / (E delta) at delta = 1e-2, 1e-3, 1e-4: " << dP[0] << ", " << dP[1] << ", "
                                                                         << dP[2]);
}

namespace {

template <class Model, class Params>
void check_rejects(Params p, const std::string& expected_fragment) {
  CAPTURE(expected_fragment);
  try {
    const Model m(p);
    FAIL("constructor accepted bad parameters");
  } catch (const meld::Error& e) {
    const std::string what = e.what();
    CAPTURE(what);
    CHECK(what.find(expected_fragment) != std::string::npos);
  }
}

}  // namespace

TEST_CASE("bad material constants raise meld::Error naming the parameter and its value") {
  const double inf = std::numeric_limits<double>::infinity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  using P = J2FiniteStrain::Params;
  check_rejects<J2FiniteStrain>(P{.E = 0.0}, "parameter E = 0");
  check_rejects<J2FiniteStrain>(P{.E = -2.0e5}, "parameter E = -200000");
  check_rejects<J2FiniteStrain>(P{.E = inf}, "parameter E = inf");
  check_rejects<J2FiniteStrain>(P{.E = nan}, "parameter E = nan");
  check_rejects<J2FiniteStrain>(P{.nu = 0.5}, "parameter nu = 0.5");
  check_rejects<J2FiniteStrain>(P{.nu = -1.0}, "parameter nu = -1");
  check_rejects<J2FiniteStrain>(P{.nu = 0.7}, "parameter nu = 0.7");
  check_rejects<J2FiniteStrain>(P{.sigma_y = 0.0}, "parameter sigma_y = 0");
  check_rejects<J2FiniteStrain>(P{.sigma_y = -5.0}, "parameter sigma_y = -5");
  check_rejects<J2FiniteStrain>(P{.sigma_y = nan}, "parameter sigma_y = nan");
  check_rejects<J2FiniteStrain>(P{.H = -1.0}, "parameter H = -1");
  check_rejects<J2FiniteStrain>(P{.H = inf}, "parameter H = inf");
  check_rejects<meld::Hencky>(meld::Hencky::Params{.E = -1.0}, "Hencky: invalid parameter E = -1");
  check_rejects<meld::Hencky>(meld::Hencky::Params{.nu = 0.5}, "Hencky: invalid parameter nu = 0.5");
  check_rejects<meld::LinearElastic>(meld::LinearElastic::Params{.nu = -1.5},
                                     "LinearElastic: invalid parameter nu = -1.5");
  // The expected range is part of the message.
  check_rejects<J2FiniteStrain>(P{.nu = 0.5},
                                "J2FiniteStrain: invalid parameter nu = 0.5 (expected -1 < nu < 0.5)");
  // Edge values that are valid.
  CHECK_NOTHROW(J2FiniteStrain(P{.nu = -0.999, .H = 0.0}));
  CHECK_NOTHROW(J2FiniteStrain(P{.nu = 0.4999}));
}

TEST_CASE("inverted or non-finite F gives a status, never a crash, and leaves the state alone") {
  const J2FiniteStrain m({.E = E, .nu = nu, .sigma_y = sigma_y, .H = H_on});
  const meld::Hencky hk({.E = E, .nu = nu});
  const meld::LinearElastic lin({.E = E, .nu = nu});
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Mat<3> F_nan = Mat<3>::Identity();
  F_nan(1, 2) = nan;
  Mat<3> F_inf = Mat<3>::Identity();
  F_inf(0, 0) = std::numeric_limits<double>::infinity();
  const std::vector<Mat<3>> inverted = {Vec<3>(1.0, 1.0, -1.0).asDiagonal().toDenseMatrix(), Mat<3>::Zero(),
                                        Vec<3>(1.2, 0.0, 1.0).asDiagonal().toDenseMatrix(),
                                        -rotation(30.0, Vec<3>(1, 2, 0))};
  const J2FiniteStrain::State h =
      after(m, {with_stretches(Mat<3>::Identity(), isochoric_uniaxial(1.05), Mat<3>::Identity())});
  for (const Mat<3>& F : inverted) {
    J2FiniteStrain::State s = h;
    MaterialResponse r;
    CHECK(m.update(F, h, s, r) == MaterialStatus::inverted);
    CHECK(s.eps_p == h.eps_p);
    CHECK(s.Cp_inv == h.Cp_inv);
    meld::Hencky::State e;
    CHECK(hk.update(F, e, e, r) == MaterialStatus::inverted);
    meld::LinearElastic::State l;
    CHECK(lin.update(F, l, l, r) == MaterialStatus::inverted);
  }
  for (const Mat<3>& F : {F_nan, F_inf}) {
    J2FiniteStrain::State s = h;
    MaterialResponse r;
    CHECK(m.update(F, h, s, r) == MaterialStatus::invalid_input);
    meld::Hencky::State e;
    CHECK(hk.update(F, e, e, r) == MaterialStatus::invalid_input);
    meld::LinearElastic::State l;
    CHECK(lin.update(F, l, l, r) == MaterialStatus::invalid_input);
  }
  // A corrupted history is reported, not used.
  J2FiniteStrain::State bad = h;
  bad.Cp_inv[4] = nan;
  MaterialResponse r;
  J2FiniteStrain::State out = h;
  CHECK(m.update(Mat<3>::Identity(), bad, out, r) == MaterialStatus::invalid_input);
  bad = h;
  bad.eps_p = -0.1;
  CHECK(m.update(Mat<3>::Identity(), bad, out, r) == MaterialStatus::invalid_input);
  CHECK(meld::to_string(MaterialStatus::inverted) == "inverted");
  CHECK(meld::to_string(MaterialStatus::return_mapping_failed) == "return_mapping_failed");
}
