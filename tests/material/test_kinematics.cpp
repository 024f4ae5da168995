// Kinematics helpers: symmetric eigensolver, log/exp of SPD matrices, divided differences, the
// derivative of the logarithm (finite differences, repeated eigenvalues), log strain measures.
#include <meld/material/kinematics.hpp>
#include <meld/material/stress_measures.hpp>
#include <meld/material/tangent.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "material_test_support.hpp"

using meld::Mat;
using meld::Vec;
using meld::test::rotation;

namespace {

std::vector<Mat<3>> spd_samples() {
  const Mat<3> Q = rotation(41.0, Vec<3>(1.0, -2.0, 0.5));
  std::vector<Mat<3>> out;
  out.push_back(Mat<3>::Identity());                                                     // triple
  out.push_back(2.5 * Mat<3>::Identity());                                               // triple, scaled
  out.push_back(Q * Vec<3>(2.0, 2.0, 5.0).asDiagonal() * Q.transpose());                 // double
  out.push_back(Q * Vec<3>(0.3, 1.7, 1.7).asDiagonal() * Q.transpose());                 // double
  out.push_back(Q * Vec<3>(1.0, 1.0 + 1e-10, 1.0 - 1e-9).asDiagonal() * Q.transpose());  // nearly triple
  out.push_back(Q * Vec<3>(1e-6, 1.0, 1e6).asDiagonal() * Q.transpose());                // wide range
  Mat<3> R;
  R << 1.2, 0.3, -0.1, 0.2, 0.9, 0.4, -0.3, 0.1, 1.1;
  out.push_back(R * R.transpose());  // generic
  return out;
}

}  // namespace

TEST_CASE("sym_eig3 reconstructs symmetric matrices with orthonormal vectors, repeated eigenvalues too") {
  for (const Mat<3>& S : spd_samples()) {
    const meld::SymEig3 e = meld::sym_eig3(S);
    const Mat<3> back = e.vectors * e.values.asDiagonal() * e.vectors.transpose();
    CHECK((back - S).norm() <= 4e-16 * 8 * S.norm());
    CHECK((e.vectors.transpose() * e.vectors - Mat<3>::Identity()).norm() < 1e-15);
    CHECK(e.values[0] <= e.values[1]);
    CHECK(e.values[1] <= e.values[2]);
    CHECK(e.sweeps <= 8);
  }
  // High relative accuracy on a graded SPD matrix: the smallest eigenvalue is exact to ~1e-15.
  const Mat<3> Q = rotation(17.0, Vec<3>(0.2, 1.0, -0.7));
  const Mat<3> S = Q * Vec<3>(1e-8, 1.0, 3.0).asDiagonal() * Q.transpose();
  const meld::SymEig3 e = meld::sym_eig3(S);
  CHECK(std::abs(e.values[0] - 1e-8) < 1e-8 * 1e-7);  // limited by the rounding of S itself
  // An indefinite symmetric matrix works too.
  Mat<3> T;
  T << 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -2.0;
  const meld::SymEig3 f = meld::sym_eig3(T);
  CHECK(f.values[0] == doctest::Approx(-2.0).epsilon(1e-15));
  CHECK(f.values[1] == doctest::Approx(-1.0).epsilon(1e-15));
  CHECK(f.values[2] == doctest::Approx(1.0).epsilon(1e-15));
}

TEST_CASE("log_spd and exp_sym are inverse and match the scalar functions on the spectrum") {
  for (const Mat<3>& S : spd_samples()) {
    const Mat<3> L = meld::log_spd(S);
    CHECK((meld::exp_sym(L) - S).norm() <= 1e-14 * S.norm());
    // tr ln S = ln det S (S = Q diag Q^T is built exactly from its spectrum only up to rounding, and
    // det of the 1e-6..1e6 sample is itself inaccurate, so compare with the eigenvalues).
    const meld::SymEig3 e = meld::sym_eig3(S);
    CHECK(L.trace() == doctest::Approx(e.values.array().log().sum()).epsilon(1e-12).scale(1.0));
  }
  CHECK(!meld::log_spd(Vec<3>(1.0, -1.0, 2.0).asDiagonal().toDenseMatrix()).allFinite());
}

TEST_CASE("divided differences: log and x/expm1 against direct formulas and their limits") {
  for (const double x : {0.1, 1.0, 3.0, 1e4})
    for (const double r : {0.5, 0.999, 1.5, 10.0}) {
      const double y = r * x;
      // Reference in extended precision (the double-precision direct formula loses digits at r ~ 1).
      const long double xl = x, yl = y;
      const double direct = static_cast<double>((std::log(xl) - std::log(yl)) / (xl - yl));
      CHECK(meld::log_divided_difference(x, y) == doctest::Approx(direct).epsilon(1e-13));
      CHECK(meld::log_divided_difference(y, x) == doctest::Approx(direct).epsilon(1e-13));
    }
  CHECK(meld::log_divided_difference(2.0, 2.0) == doctest::Approx(0.5).epsilon(1e-16));
  CHECK(meld::log_divided_difference(2.0, 2.0 * (1 + 1e-9)) ==
        doctest::Approx(0.5 * (1 - 0.5e-9)).epsilon(1e-15));
  for (const double x : {-30.0, -1.0, -1e-2, 1e-2, 0.5, 2.0, 40.0}) {
    CHECK(meld::x_over_expm1(x) == doctest::Approx(x / std::expm1(x)).epsilon(1e-14));
  }
  CHECK(meld::x_over_expm1(0.0) == 1.0);
  // Continuity across the series switch at |x| = 1e-3.
  CHECK(meld::x_over_expm1(0.999e-3) == doctest::Approx(meld::x_over_expm1(1.001e-3)).epsilon(2e-6));
  CHECK(meld::x_over_expm1(1e-3 * (1 - 1e-12)) == doctest::Approx(1e-3 / std::expm1(1e-3)).epsilon(1e-15));
  CHECK(meld::x_over_expm1(-800.0) == doctest::Approx(800.0));
  CHECK(meld::x_over_expm1(800.0) == 0.0);
}

TEST_CASE("log_spd_derivative against central differences, including repeated eigenvalues") {
  const double h = 1e-6;
  double worst = 0.0;
  for (const Mat<3>& X : spd_samples()) {
    const double scale = X.norm();
    if (scale > 1e3) continue;  // the 1e-6..1e6 sample is too stiff for a fixed FD step
    const meld::Tangent9 L = meld::log_spd_derivative(X);
    meld::Tangent9 L_fd;
    for (int l = 0; l < 3; ++l)
      for (int k = 0; k < 3; ++k) {
        // Symmetric perturbation: the derivative is defined on symmetric matrices.
        Mat<3> E = Mat<3>::Zero();
        E(k, l) += 0.5 * h;
        E(l, k) += 0.5 * h;
        const Mat<3> dL = (meld::log_spd(X + E) - meld::log_spd(X - E)) / (2.0 * h);
        for (int j = 0; j < 3; ++j)
          for (int i = 0; i < 3; ++i) L_fd(meld::vec_index(i, j), meld::vec_index(k, l)) = dL(i, j);
      }
    const double err = meld::test::rel_max_error(L, L_fd);
    worst = std::max(worst, err);
    CHECK(err < 1e-7);
    CHECK((L - L.transpose()).norm() < 1e-14 * L.norm());
  }
  MESSAGE("log_spd_derivative: worst relative FD error " << worst);
  // At the identity d ln X / dX is the symmetric identity.
  const meld::Tangent9 L = meld::log_spd_derivative(Mat<3>::Identity());
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i)
      CHECK(L(meld::vec_index(i, j), meld::vec_index(i, j)) == doctest::Approx(i == j ? 1.0 : 0.5));
}

TEST_CASE("logarithmic strain measures") {
  const Mat<3> Q = rotation(70.0, Vec<3>(1.0, 1.0, 0.0));
  const Vec<3> lam(1.3, 0.8, 1.1);
  const Mat<3> F = Q * lam.asDiagonal();  // V = Q diag(lam) Q^T
  const Mat<3> expected = Q * lam.array().log().matrix().asDiagonal() * Q.transpose();
  CHECK((meld::log_strain(F) - expected).norm() < 1e-14);

  // Coaxial steps: the incremental log strain is the difference of the total log strains.
  const Vec<3> lam_n(1.1, 0.9, 1.05);
  const Mat<3> F_n = Q * lam_n.asDiagonal();
  const Mat<3> deps = meld::incremental_log_strain(F_n, F);
  CHECK((deps - (meld::log_strain(F) - meld::log_strain(F_n))).norm() < 1e-14);
  // A superposed rigid rotation in the step produces no incremental strain.
  CHECK(meld::incremental_log_strain(F_n, rotation(33.0, Vec<3>(0, 0, 1)) * F_n).norm() < 1e-14);
}

TEST_CASE("von Mises stress and deviator") {
  Mat<3> s = Mat<3>::Zero();
  s(0, 0) = 250.0;  // uniaxial
  CHECK(meld::von_mises(s) == doctest::Approx(250.0).epsilon(1e-15));
  s = Mat<3>::Zero();
  s(0, 1) = s(1, 0) = 10.0;  // pure shear
  CHECK(meld::von_mises(s) == doctest::Approx(10.0 * std::sqrt(3.0)).epsilon(1e-15));
  CHECK(meld::von_mises(7.0 * Mat<3>::Identity()) == doctest::Approx(0.0).scale(1.0));
  CHECK(meld::deviator(s + 3.0 * Mat<3>::Identity()).trace() == doctest::Approx(0.0).scale(1.0));
}

TEST_CASE("embed_deformation_gradient puts a 2D F into plane strain") {
  Mat<2> F2;
  F2 << 1.1, 0.2, -0.1, 0.95;
  const Mat<3> F3 = meld::embed_deformation_gradient<2>(F2);
  CHECK(F3(2, 2) == 1.0);
  CHECK(F3(0, 2) == 0.0);
  CHECK(F3(2, 1) == 0.0);
  CHECK((F3.topLeftCorner<2, 2>() - F2).norm() == 0.0);
  CHECK((meld::embed_deformation_gradient<3>(F3) - F3).norm() == 0.0);
}
