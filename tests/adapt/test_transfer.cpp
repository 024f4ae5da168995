// Point-cloud MLS fits and the history transfer of DESIGN.md section 8.

#include <meld/adapt/transfer.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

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
