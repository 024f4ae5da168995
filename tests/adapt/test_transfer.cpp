// Point-cloud MLS fits and the history transfer of DESIGN.md section 8.

#include <meld/adapt/transfer.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/material/stress_measures.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <random>

using namespace meld;

namespace {

// Gauss points of a distorted box mesh: the kind of cloud the transfer sees.
template <int Dim>
PointMatrix<Dim> gauss_cloud(const std::array<int, Dim>& div, int order, unsigned seed) {
  auto m = box_mesh<Dim>(Vec<Dim>::Zero(), Vec<Dim>::Constant(1.0), div);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  for (Index I = 0; I < m.num_nodes(); ++I)
    for (int k = 0; k < Dim; ++k) {
      const double x = m.nodes(k, I);
      if (x > 1e-12 && x < 1.0 - 1e-12) m.nodes(k, I) += u(rng) / div[static_cast<std::size_t>(k)];
    }
  std::vector<Index> cells(static_cast<std::size_t>(m.num_cells()));
  for (Index e = 0; e < m.num_cells(); ++e) cells[static_cast<std::size_t>(e)] = e;
  PointTable<Dim> t;
  add_fe_points<Dim>(m, cells, order, t);
  PointMatrix<Dim> X(Dim, t.size());
  for (Index q = 0; q < t.size(); ++q) X.col(q) = t.X[static_cast<std::size_t>(q)];
  return X;
}

template <int Dim>
Eigen::MatrixXd linear_fields(const PointMatrix<Dim>& X, const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  // row q: b + A x_q (m components)
  Eigen::MatrixXd v(X.cols(), b.size());
  for (Index q = 0; q < X.cols(); ++q) v.row(q) = (b + A * X.col(q)).transpose();
  return v;
}

template <int Dim>
void check_linear_reproduction(const std::array<int, Dim>& div_old, const std::array<int, Dim>& div_new) {
  const auto Xo = gauss_cloud<Dim>(div_old, 2, 1);
  const auto Xn = gauss_cloud<Dim>(div_new, 3, 2);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int m = 7;
  Eigen::MatrixXd A(m, Dim);
  Eigen::VectorXd b(m);
  for (int i = 0; i < m; ++i) {
    b[i] = u(rng);
    for (int k = 0; k < Dim; ++k) A(i, k) = u(rng);
  }
  const PointCloudFit<Dim> fit(Xo);
  std::vector<FitKind> kinds;
  const Eigen::MatrixXd got = fit.fit_all(Xn, linear_fields<Dim>(Xo, A, b), &kinds);
  const Eigen::MatrixXd want = linear_fields<Dim>(Xn, A, b);
  CHECK((got - want).cwiseAbs().maxCoeff() < 1e-11);
  for (const auto k : kinds) CHECK(k == FitKind::mls);
  // At the samples themselves, with an exact tolerance, the values are copied.
  const Eigen::MatrixXd vo = linear_fields<Dim>(Xo, A, b);
  const Eigen::MatrixXd again = fit.fit_all(Xo, vo, &kinds, 1e-12);
  CHECK((again - vo).cwiseAbs().maxCoeff() == 0.0);
  for (const auto k : kinds) CHECK(k == FitKind::exact);
}

}  // namespace

TEST_CASE("transfer: point-cloud MLS reproduces linear fields on graded Gauss clouds, 2D and 3D") {
  check_linear_reproduction<2>({6, 5}, {11, 9});
  check_linear_reproduction<3>({4, 3, 3}, {6, 5, 4});
}

TEST_CASE("transfer: coplanar samples fall back to the nearest value instead of failing") {
  // Samples on the plane z = 0 only: the 3D linear fit is singular everywhere.
  PointMatrix<3> X(3, 16);
  for (int i = 0; i < 16; ++i) X.col(i) = Vec<3>(i % 4, i / 4, 0.0);
  Eigen::MatrixXd v(16, 1);
  for (int i = 0; i < 16; ++i) v(i, 0) = i;
  const PointCloudFit<3> fit(X);
  PointMatrix<3> at(3, 1);
  at.col(0) = Vec<3>(1.1, 2.05, 0.3);
  std::vector<FitKind> kinds;
  const auto r = fit.fit_all(at, v, &kinds);
  CHECK(kinds[0] == FitKind::nearest);
  CHECK(r(0, 0) == doctest::Approx(9.0));  // nearest sample (1, 2, 0)
}

TEST_CASE("transfer: a linear plastic-strain field with an isotropic plastic metric is transferred exactly") {
  using M = J2FiniteStrain;
  const M mat(M::Params{});
  const auto Xo = gauss_cloud<3>({4, 4, 3}, 2, 3);
  const auto Xn = gauss_cloud<3>({5, 4, 4}, 3, 4);
  std::vector<M::State> old(static_cast<std::size_t>(Xo.cols()));
  auto eps = [](const Vec<3>& x) { return 0.01 + 0.02 * x[0] - 0.005 * x[1] + 0.03 * x[2]; };
  for (Index q = 0; q < Xo.cols(); ++q) old[static_cast<std::size_t>(q)].eps_p = eps(Xo.col(q));
  const std::vector<Mat<3>> F(static_cast<std::size_t>(Xn.cols()), Mat<3>::Identity());
  TransferReport rep;
  const auto s =
      transfer_history<3>(mat, Xo, std::span<const M::State>(old), Xn, std::span<const Mat<3>>(F), 0.0, &rep);
  CHECK(rep.fitted == Xn.cols());
  CHECK(rep.nearest == 0);
  double err = 0.0, metric = 0.0;
  for (Index q = 0; q < Xn.cols(); ++q) {
    err = std::max(err, std::abs(s[static_cast<std::size_t>(q)].eps_p - eps(Xn.col(q))));
    metric =
        std::max(metric, (M::plastic_metric(s[static_cast<std::size_t>(q)]) - Mat<3>::Identity()).norm());
  }
  CHECK(err < 1e-13);
  CHECK(metric < 1e-13);
}

TEST_CASE("transfer: transferred plastic states never lie outside the yield surface") {
  using M = J2FiniteStrain;
  const M mat(M::Params{.E = 1e5, .nu = 0.3, .sigma_y = 1e3, .H = 0.0});
  // Old points: a plastic shear band (strain varying strongly across x), integrated at each point.
  const auto Xo = gauss_cloud<3>({6, 3, 3}, 2, 5);
  auto F_at = [](const Vec<3>& x, double scale) {
    Mat<3> F = Mat<3>::Identity();
    const double g = scale * 0.08 * std::exp(-20.0 * (x[0] - 0.5) * (x[0] - 0.5));
    F(0, 1) = g;
    F(1, 1) += 0.01 * scale * x[2];
    F(2, 2) -= 0.004 * scale;
    return F;
  };
  std::vector<M::State> old(static_cast<std::size_t>(Xo.cols()));
  MaterialResponse r;
  Index plastic = 0;
  for (Index q = 0; q < Xo.cols(); ++q) {
    M::State s0, s1;
    // Two increments so that the states are plastic with history.
    REQUIRE(mat.update(F_at(Xo.col(q), 0.5), s0, s1, r, Tangent::skip) == MaterialStatus::ok);
    REQUIRE(mat.update(F_at(Xo.col(q), 1.0), s1, old[static_cast<std::size_t>(q)], r, Tangent::skip) ==
            MaterialStatus::ok);
    plastic += old[static_cast<std::size_t>(q)].eps_p > 0.0;
  }
  REQUIRE(plastic > Xo.cols() / 4);
  // New points see a slightly different deformation (the new displacement field), which pushes
  // interpolated states across the yield surface unless they are projected.
  const auto Xn = gauss_cloud<3>({9, 4, 4}, 3, 6);
  std::vector<Mat<3>> F(static_cast<std::size_t>(Xn.cols()));
  for (Index q = 0; q < Xn.cols(); ++q) F[static_cast<std::size_t>(q)] = F_at(Xn.col(q), 1.02);
  TransferReport rep;
  const auto s =
      transfer_history<3>(mat, Xo, std::span<const M::State>(old), Xn, std::span<const Mat<3>>(F), 0.0, &rep);
  CHECK(rep.projected > 0);
  const double radius = std::sqrt(2.0 / 3.0) * 1e3;
  double worst = -1e300, det_err = 0.0;
  for (Index q = 0; q < Xn.cols(); ++q) {
    const auto& st = s[static_cast<std::size_t>(q)];
    worst = std::max(worst, mat.yield_function(F[static_cast<std::size_t>(q)], st) / radius);
    det_err = std::max(det_err, std::abs(M::plastic_metric(st).determinant() - 1.0));
    CHECK(st.eps_p >= 0.0);
  }
  MESSAGE("transfer to ", Xn.cols(), " points: ", rep.fitted, " fitted, ", rep.projected,
          " projected; max phi / radius = ", worst, ", max |det Cp^-1 - 1| = ", det_err);
  CHECK(worst <= 1e-10);
  CHECK(det_err < 1e-12);
}

TEST_CASE("transfer: points that coincide with old ones keep their state bit for bit") {
  using M = J2FiniteStrain;
  const M mat(M::Params{});
  const auto Xo = gauss_cloud<2>({4, 4}, 2, 8);
  std::vector<M::State> old(static_cast<std::size_t>(Xo.cols()));
  for (Index q = 0; q < Xo.cols(); ++q) {
    auto& s = old[static_cast<std::size_t>(q)];
    s.eps_p = 0.1 * q;
    s.Cp_inv = {1.0 + 1e-3 * q, 1.0, 1.0 / (1.0 + 1e-3 * q), 0.0, 0.0, 0.0};
  }
  const std::vector<Mat<3>> F(static_cast<std::size_t>(Xo.cols()), Mat<3>::Identity());
  TransferReport rep;
  const auto s = transfer_history<2>(mat, Xo, std::span<const M::State>(old), Xo, std::span<const Mat<3>>(F),
                                     1e-12, &rep);
  CHECK(rep.copied == Xo.cols());
  for (Index q = 0; q < Xo.cols(); ++q) {
    CHECK(s[static_cast<std::size_t>(q)].eps_p == old[static_cast<std::size_t>(q)].eps_p);
    CHECK(s[static_cast<std::size_t>(q)].Cp_inv == old[static_cast<std::size_t>(q)].Cp_inv);
  }
}

TEST_CASE("transfer: with the old deformation, a changed displacement field keeps the deviatoric stress") {
  // A plastic state reached at F_old, seen by a new discretisation whose field gives F_new at the
  // same point (a plastic strain of 0.3 against a yield strain of 0.01: a referential C_p^-1 under
  // F_new would move the stress far off the yield surface, the spatial transfer keeps dev tau).
  J2FiniteStrain mat({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3});
  Mat<3> F_old;
  F_old << 1.35, 0.08, 0.0, 0.02, 0.80, 0.01, 0.0, -0.03, 0.93;
  const Eigen::AngleAxisd R(0.4, Vec<3>(1.0, 2.0, -0.5).normalized());
  F_old = R.toRotationMatrix() * F_old;
  J2FiniteStrain::State s0, s_old;
  MaterialResponse r_old, r_ref, r_sp;
  const int n_sub = 20;
  for (int i = 1; i <= n_sub; ++i) {
    const Mat<3> F = Mat<3>::Identity() + (static_cast<double>(i) / n_sub) * (F_old - Mat<3>::Identity());
    REQUIRE(mat.update(F, s0, s_old, r_old, Tangent::skip) == MaterialStatus::ok);
    s0 = s_old;
  }
  REQUIRE(s_old.eps_p > 0.1);
  Mat<3> dF;
  dF << 0.012, -0.004, 0.003, 0.006, -0.009, 0.002, -0.001, 0.004, 0.007;
  const Mat<3> F_new = F_old + dF;

  // One old point, one new point at the same place: the F changes, so the state is rebuilt.
  PointMatrix<3> X(3, 1);
  X.col(0) = Vec<3>(0.1, 0.2, 0.3);
  const std::vector<Mat<3>> Fo{F_old}, Fn{F_new};
  const std::vector<J2FiniteStrain::State> old{s_old};
  TransferReport rep;
  const auto spatial =
      transfer_history<3>(mat, X, std::span<const J2FiniteStrain::State>(old), std::span<const Mat<3>>(Fo), X,
                          std::span<const Mat<3>>(Fn), 1e-12, &rep);
  const auto referential = transfer_history<3>(mat, X, std::span<const J2FiniteStrain::State>(old), X,
                                               std::span<const Mat<3>>(Fn), 1e-12);
  CHECK(rep.copied == 0);
  J2FiniteStrain::State tmp;
  auto st = spatial[0];
  REQUIRE(mat.update(F_new, st, tmp, r_sp, Tangent::skip) == MaterialStatus::ok);
  st = referential[0];
  REQUIRE(mat.update(F_new, st, tmp, r_ref, Tangent::skip) == MaterialStatus::ok);
  // Deviatoric Kirchhoff stress carried over (the elastic strain is the old one); pressure from the
  // new volume change; plastic incompressibility and eps_p kept.
  const double err_sp = (deviator(r_sp.tau) - deviator(r_old.tau)).norm() / deviator(r_old.tau).norm();
  const double err_ref = (deviator(r_ref.tau) - deviator(r_old.tau)).norm() / deviator(r_old.tau).norm();
  MESSAGE("relative change of dev tau: spatial transfer " << err_sp << ", referential " << err_ref);
  CHECK(err_sp < 1e-10);
  CHECK(err_ref > 0.1);
  CHECK(std::abs(J2FiniteStrain::plastic_metric(spatial[0]).determinant() - 1.0) < 1e-12);
  CHECK(spatial[0].eps_p == doctest::Approx(s_old.eps_p).epsilon(1e-15));
  const double J_new = F_new.determinant(), J_old = F_old.determinant();
  const double K = 1.0e5 / (3.0 * (1.0 - 2.0 * 0.3));
  CHECK((r_sp.tau.trace() - r_old.tau.trace()) / 3.0 ==
        doctest::Approx(K * std::log(J_new / J_old)).epsilon(1e-9));

  // Unchanged F at a coincident point: the state itself, bit for bit.
  TransferReport rep2;
  const auto same =
      transfer_history<3>(mat, X, std::span<const J2FiniteStrain::State>(old), std::span<const Mat<3>>(Fo), X,
                          std::span<const Mat<3>>(Fo), 1e-12, &rep2);
  CHECK(rep2.copied == 1);
  CHECK(same[0].Cp_inv == s_old.Cp_inv);
}
