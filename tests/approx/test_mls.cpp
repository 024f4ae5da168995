// MLS shape functions (DESIGN.md 3.2) and the MLS fit (DESIGN.md 8): consistency, gradients
// against finite differences, failure statuses, and the fit's exactness and convergence.
#include <meld/approx/mls.hpp>
#include <meld/approx/support.hpp>
#include <meld/geometry/kdtree.hpp>

#include <doctest/doctest.h>

#include <Eigen/Geometry>
#include <Eigen/QR>

#include <cmath>
#include <cstdint>
#include <random>
#include <type_traits>
#include <vector>

namespace {

template <int D, class Wt>
struct Bundle {
  static constexpr int dim = D;
  using W = Wt;
};

using meld::CubicSpline;
using meld::Gaussian;
using meld::QuarticSpline;

// A lattice of m^Dim nodes of spacing h starting at `origin`, each node moved by up to
// +-jitter*h in every direction.
template <int Dim>
meld::PointMatrix<Dim> lattice(int m, double h, double jitter, const meld::Vec<Dim>& origin, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int total = 1;
  for (int k = 0; k < Dim; ++k) total *= m;
  meld::PointMatrix<Dim> P(Dim, total);
  for (int i = 0; i < total; ++i) {
    int rest = i;
    for (int k = 0; k < Dim; ++k) {
      P(k, i) = origin[k] + h * ((rest % m) + jitter * u(rng));
      rest /= m;
    }
  }
  return P;
}

// The nodes whose supports (common radius d) contain x, gathered.
template <int Dim>
int gather(const meld::PointMatrix<Dim>& P, double d, const meld::Vec<Dim>& x, meld::PointMatrix<Dim>& X,
           Eigen::VectorXd& radii) {
  int n = 0;
  X.resize(Dim, P.cols());
  for (Eigen::Index i = 0; i < P.cols(); ++i)
    if ((P.col(i) - x).norm() < d) X.col(n++) = P.col(i);
  X.conservativeResize(Dim, n);
  radii = Eigen::VectorXd::Constant(n, d);
  return n;
}

template <int Dim>
meld::Vec<Dim> random_point(std::mt19937& rng, const meld::Vec<Dim>& lo, double width) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  meld::Vec<Dim> x;
  for (int k = 0; k < Dim; ++k) x[k] = lo[k] + width * u(rng);
  return x;
}

// Largest violation of the four linear-consistency conditions, each relative to the size of the
// terms it sums.
template <int Dim>
struct Consistency {
  double pu = 0, lin = 0, grad = 0, lin_grad = 0;
};

template <int Dim>
Consistency<Dim> consistency(const meld::Vec<Dim>& x, const meld::PointMatrix<Dim>& X,
                             const meld::ShapeValues<Dim>& v) {
  const auto N = v.N();
  const auto dN = v.dN();
  Consistency<Dim> c;
  c.pu = std::abs(N.sum() - 1.0) / N.cwiseAbs().sum();
  double scale_lin = 0, scale_grad = 0, scale_lin_grad = 0;
  for (int a = 0; a < v.n; ++a) {
    scale_lin += std::abs(N[a]) * X.col(a).norm();
    scale_grad += dN.col(a).norm();
    scale_lin_grad += X.col(a).norm() * dN.col(a).norm();
  }
  c.lin = (X * N - x).norm() / scale_lin;
  c.grad = dN.rowwise().sum().norm() / scale_grad;
  const meld::Mat<Dim> XdN = X * dN.transpose();  // sum_a X_a (x) grad N_a
  c.lin_grad = (XdN - meld::Mat<Dim>::Identity()).norm() / scale_lin_grad;
  return c;
}

}  // namespace

TEST_CASE("MLS models ShapeFunctionFamily and keeps its parameters") {
  static_assert(meld::ShapeFunctionFamily<meld::MLS<3>>);
  static_assert(meld::ShapeFunctionFamily<meld::MLS<2, meld::QuarticSpline>>);
  static_assert(meld::ShapeFunctionFamily<meld::MLS<3, meld::Gaussian>>);
  static_assert(meld::MLS<3>::name == "mls" && meld::MLS<2>::dim == 2);
  const meld::MLS<3, Gaussian> mls({.weight = {.alpha = 0.3, .shifted = false}, .rcond = 1e-8});
  CHECK(mls.params().rcond == 1e-8);
  CHECK(mls.params().weight.alpha == 0.3);
  CHECK(mls.weight().params().shifted == false);
  CHECK_THROWS_AS(meld::MLS<2>({.rcond = -1.0}), meld::Error);
  CHECK_THROWS_AS(meld::MLS<2>({.rcond = 1.0}), meld::Error);
  CHECK_THROWS_AS((meld::MLS<2, Gaussian>({.weight = {.alpha = 0.0}})), meld::Error);
}

TEST_CASE_TEMPLATE("MLS reproduces linear fields exactly, regular and perturbed nodes", B,
                   Bundle<2, CubicSpline>, Bundle<3, CubicSpline>, Bundle<2, QuarticSpline>,
                   Bundle<3, QuarticSpline>, Bundle<2, Gaussian>, Bundle<3, Gaussian>) {
  constexpr int Dim = B::dim;
  const meld::MLS<Dim, typename B::W> mls;
  const double h = 0.1;
  const int m = Dim == 2 ? 12 : 7;
  const meld::Vec<Dim> origin = meld::Vec<Dim>::LinSpaced(3.0, -2.0);  // away from 0 on purpose
  meld::ShapeValues<Dim> v;
  meld::PointMatrix<Dim> X;
  Eigen::VectorXd d;
  for (const double jitter : {0.0, 0.3}) {
    CAPTURE(jitter);
    const auto P = lattice<Dim>(m, h, jitter, origin, 42u);
    std::mt19937 rng(7);
    const meld::Vec<Dim> lo = origin + meld::Vec<Dim>::Constant(2.0 * h);
    Consistency<Dim> worst;
    int evaluated = 0;
    for (int q = 0; q < 200; ++q) {
      const meld::Vec<Dim> x = random_point<Dim>(rng, lo, (m - 5) * h);
      gather<Dim>(P, 2.2 * h, x, X, d);
      REQUIRE(mls.evaluate(x, X, d, v) == meld::ShapeStatus::converged);
      REQUIRE(v.status == meld::ShapeStatus::converged);
      REQUIRE(v.n == X.cols());
      const auto c = consistency<Dim>(x, X, v);
      worst.pu = std::max(worst.pu, c.pu);
      worst.lin = std::max(worst.lin, c.lin);
      worst.grad = std::max(worst.grad, c.grad);
      worst.lin_grad = std::max(worst.lin_grad, c.lin_grad);
      ++evaluated;
    }
    CHECK(evaluated == 200);
    CHECK(worst.pu < 1e-12);
    CHECK(worst.lin < 1e-12);
    CHECK(worst.grad < 1e-12);
    CHECK(worst.lin_grad < 1e-12);
  }
}

TEST_CASE_TEMPLATE("MLS gradients match central finite differences of N", B, Bundle<2, CubicSpline>,
                   Bundle<3, CubicSpline>, Bundle<2, QuarticSpline>, Bundle<3, QuarticSpline>,
                   Bundle<2, Gaussian>, Bundle<3, Gaussian>) {
  constexpr int Dim = B::dim;
  const meld::MLS<Dim, typename B::W> mls;
  const double h = 0.1;
  const int m = Dim == 2 ? 10 : 6;
  const auto P = lattice<Dim>(m, h, 0.25, meld::Vec<Dim>::Zero(), 3u);
  std::mt19937 rng(11);
  meld::ShapeValues<Dim> v, vp, vm;
  meld::PointMatrix<Dim> X;
  Eigen::VectorXd d;
  const double eps = 1e-6 * h;
  double worst = 0;
  for (int q = 0; q < 50; ++q) {
    const meld::Vec<Dim> x = random_point<Dim>(rng, meld::Vec<Dim>::Constant(2 * h), (m - 5) * h);
    // The support of x, with a margin so the same node set serves x +- eps.
    gather<Dim>(P, 2.3 * h, x, X, d);
    d.setConstant(2.2 * h);
    REQUIRE(mls.evaluate(x, X, d, v) == meld::ShapeStatus::converged);
    const double scale = v.dN().cwiseAbs().maxCoeff();
    for (int k = 0; k < Dim; ++k) {
      meld::Vec<Dim> xp = x, xm = x;
      xp[k] += eps;
      xm[k] -= eps;
      REQUIRE(mls.evaluate_values(xp, X, d, vp) == meld::ShapeStatus::converged);
      REQUIRE(mls.evaluate_values(xm, X, d, vm) == meld::ShapeStatus::converged);
      const Eigen::VectorXd fd = (vp.N() - vm.N()) / (2 * eps);
      worst = std::max(worst, (fd.transpose() - v.dN().row(k)).cwiseAbs().maxCoeff() / scale);
    }
  }
  MESSAGE("largest relative FD deviation ", worst);
  CHECK(worst < 1e-7);
}

TEST_CASE_TEMPLATE("MLS gives zero N and grad N to nodes outside their support, in input order", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const meld::MLS<Dim> mls;
  const double h = 0.1;
  const auto P = lattice<Dim>(6, h, 0.2, meld::Vec<Dim>::Zero(), 5u);
  const meld::Vec<Dim> x = meld::Vec<Dim>::Constant(0.23);
  const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 1.9 * h);
  meld::ShapeValues<Dim> all, some;
  REQUIRE(mls.evaluate(x, P, d, all) == meld::ShapeStatus::converged);
  meld::PointMatrix<Dim> X;
  Eigen::VectorXd dX;
  const int n = gather<Dim>(P, 1.9 * h, x, X, dX);
  REQUIRE(n < P.cols());
  REQUIRE(mls.evaluate(x, X, dX, some) == meld::ShapeStatus::converged);
  int b = 0;
  for (Eigen::Index a = 0; a < P.cols(); ++a) {
    if ((P.col(a) - x).norm() < 1.9 * h) {
      CHECK(all.N()[a] == doctest::Approx(some.N()[b]).epsilon(1e-12));
      CHECK((all.dN().col(a) - some.dN().col(b)).norm() <= 1e-12 * some.dN().col(b).norm() + 1e-300);
      ++b;
    } else {
      CHECK(all.N()[a] == 0.0);
      CHECK(all.dN().col(a).isZero(0.0));
    }
  }
  CHECK(b == n);

  // The same nodes reversed give the same functions, reversed.
  const meld::PointMatrix<Dim> Xr = X.rowwise().reverse();
  meld::ShapeValues<Dim> rev;
  REQUIRE(mls.evaluate(x, Xr, dX, rev) == meld::ShapeStatus::converged);
  CHECK((rev.N().reverse() - some.N()).cwiseAbs().maxCoeff() < 1e-14);
  CHECK((rev.dN().rowwise().reverse() - some.dN()).cwiseAbs().maxCoeff() <
        1e-12 * some.dN().cwiseAbs().maxCoeff());

  // evaluate_values computes the same N.
  meld::ShapeValues<Dim> vals;
  REQUIRE(mls.evaluate_values(x, X, dX, vals) == meld::ShapeStatus::converged);
  CHECK((vals.N() - some.N()).cwiseAbs().maxCoeff() == 0.0);
}

TEST_CASE("MLS reuses the storage of ShapeValues once it has grown") {
  const meld::MLS<3> mls;
  const auto P = lattice<3>(6, 1.0, 0.2, meld::Vec<3>::Zero(), 9u);
  meld::ShapeValues<3> v;
  meld::PointMatrix<3> X;
  Eigen::VectorXd d;
  gather<3>(P, 2.0, meld::Vec<3>::Constant(2.5), X, d);
  REQUIRE(mls.evaluate(meld::Vec<3>::Constant(2.5), X, d, v) == meld::ShapeStatus::converged);
  const double* values = v.N().data();
  const double* grads = v.dN().data();
  const double* scratch = v.scratch_m.data();
  std::mt19937 rng(1);
  for (int q = 0; q < 20; ++q) {
    const meld::Vec<3> x = random_point<3>(rng, meld::Vec<3>::Constant(2.0), 1.0);
    const int n = gather<3>(P, 1.6, x, X, d);
    REQUIRE(n <= v.capacity());
    REQUIRE(mls.evaluate(x, X, d, v) == meld::ShapeStatus::converged);
    CHECK(v.N().data() == values);
    CHECK(v.dN().data() == grads);
    CHECK(v.scratch_m.data() == scratch);
  }
}

TEST_CASE("MLS reports too few nodes and singular moment matrices as statuses") {
  meld::ShapeValues<2> v2;
  meld::ShapeValues<3> v3;
  const meld::MLS<2> mls2;
  const meld::MLS<3> mls3;

  SUBCASE("no nodes, or fewer than Dim + 1") {
    CHECK(mls2.evaluate(meld::Vec<2>::Zero(), meld::PointMatrix<2>(2, 0), Eigen::VectorXd(0), v2) ==
          meld::ShapeStatus::too_few_nodes);
    CHECK(v2.status == meld::ShapeStatus::too_few_nodes);
    meld::PointMatrix<3> X(3, 3);
    X << 0, 1, 0, 0, 0, 1, 0, 0, 0;
    CHECK(mls3.evaluate(meld::Vec<3>(0.2, 0.2, 0.0), X, Eigen::VectorXd::Constant(3, 2.0), v3) ==
          meld::ShapeStatus::too_few_nodes);
    CHECK(mls3.evaluate_values(meld::Vec<3>(0.2, 0.2, 0.0), X, Eigen::VectorXd::Constant(3, 2.0), v3) ==
          meld::ShapeStatus::too_few_nodes);
  }
  SUBCASE("enough nodes, but fewer than Dim + 1 of them with a non-zero weight") {
    meld::PointMatrix<2> X(2, 5);
    X << 0, 1, 0, 5, 6, 0, 0, 1, 5, 6;
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(5, 1.2);
    CHECK(mls2.evaluate(meld::Vec<2>(0.1, 0.1), X, d, v2) == meld::ShapeStatus::converged);
    CHECK(mls2.evaluate(meld::Vec<2>(0.8, 0.1), X, d, v2) == meld::ShapeStatus::too_few_nodes);
    CHECK(v2.N().isZero(0.0));
  }
  SUBCASE("collinear nodes in 2D, on and off their line") {
    meld::PointMatrix<2> X(2, 6);
    for (int a = 0; a < 6; ++a) X.col(a) = meld::Vec<2>(0.3 * a, 0.15 * a);
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(6, 1.0);
    CHECK(mls2.evaluate(meld::Vec<2>(0.6, 0.3), X, d, v2) == meld::ShapeStatus::singular);
    CHECK(mls2.evaluate(meld::Vec<2>(0.6, 0.4), X, d, v2) == meld::ShapeStatus::singular);
    CHECK(mls2.evaluate_values(meld::Vec<2>(0.7, 0.35), X, d, v2) == meld::ShapeStatus::singular);
    CHECK(v2.N().isZero(0.0));
    CHECK(v2.status == meld::ShapeStatus::singular);
  }
  SUBCASE("coplanar nodes in 3D") {
    const auto P = lattice<2>(4, 0.5, 0.2, meld::Vec<2>::Zero(), 13u);
    meld::PointMatrix<3> X(3, P.cols());
    const meld::Vec<3> e1 = meld::Vec<3>(1, 2, 0.5).normalized();
    const meld::Vec<3> e2 = e1.cross(meld::Vec<3>(0, 0, 1)).normalized();
    for (Eigen::Index a = 0; a < P.cols(); ++a)
      X.col(a) = meld::Vec<3>(1, 1, 1) + P(0, a) * e1 + P(1, a) * e2;
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(X.cols(), 1.5);
    const meld::Vec<3> x = meld::Vec<3>(1, 1, 1) + 0.7 * e1 + 0.8 * e2;
    CHECK(mls3.evaluate(x, X, d, v3) == meld::ShapeStatus::singular);
    CHECK(mls3.evaluate(x + 0.1 * e1.cross(e2), X, d, v3) == meld::ShapeStatus::singular);
    CHECK(v3.dN().isZero(0.0));
  }
  SUBCASE("coincident nodes") {
    const meld::PointMatrix<3> X = meld::Vec<3>(0.5, 0.5, 0.5).replicate(1, 8);
    CHECK(mls3.evaluate(meld::Vec<3>(0.4, 0.5, 0.6), X, Eigen::VectorXd::Constant(8, 1.0), v3) ==
          meld::ShapeStatus::singular);
  }
  SUBCASE("nearly coplanar nodes: the threshold is Params::rcond") {
    const auto P = lattice<3>(3, 0.5, 0.0, meld::Vec<3>::Zero(), 1u);
    meld::PointMatrix<3> X = P;
    X.row(2) *= 1e-6;  // a slab 1e-6 thick: rcond of the scaled moment matrix about 1e-12
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(X.cols(), 1.6);
    const meld::Vec<3> x(0.4, 0.6, 0.5e-6);
    CHECK(mls3.evaluate(x, X, d, v3) == meld::ShapeStatus::singular);
    const meld::MLS<3> lax({.rcond = 1e-14});
    CHECK(lax.evaluate(x, X, d, v3) == meld::ShapeStatus::converged);
    CHECK(std::abs(v3.N().sum() - 1.0) < 1e-9);
  }
}

TEST_CASE_TEMPLATE("mls_fit reproduces a linear field exactly", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const meld::MLS<Dim> mls;
  const double h = 0.2;
  const int m = Dim == 2 ? 10 : 6;
  const auto P = lattice<Dim>(m, h, 0.35, meld::Vec<Dim>::Constant(-0.5), 21u);
  // Three components f(X) = f0 + B X, one row per sample point.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Vector3d f0;
  Eigen::Matrix<double, 3, Dim> B;
  for (auto& c : f0.reshaped()) c = u(rng);
  for (auto& c : B.reshaped()) c = u(rng);
  meld::ShapeValues<Dim> work;
  meld::PointMatrix<Dim> X;
  Eigen::VectorXd d;
  Eigen::MatrixXd F;
  Eigen::MatrixXd out(4, 3);  // fits written into rows: a strided destination
  for (int q = 0; q < 100; ++q) {
    const meld::Vec<Dim> x = random_point<Dim>(rng, meld::Vec<Dim>::Constant(-0.5 + 2 * h), (m - 5) * h);
    const int n = gather<Dim>(P, 2.5 * h, x, X, d);
    F.resize(n, 3);
    for (int a = 0; a < n; ++a) F.row(a) = (f0 + B * X.col(a)).transpose();
    REQUIRE(meld::mls_fit(mls, x, X, d, F, out.row(q % 4), work) == meld::ShapeStatus::converged);
    const Eigen::Vector3d exact = f0 + B * x;
    CHECK((out.row(q % 4).transpose() - exact).norm() < 1e-12 * (f0.norm() + B.norm() * x.norm()));
    // And into a plain vector, with the samples given as a block of a wider matrix.
    Eigen::MatrixXd wide(n, 5);
    wide.middleCols(1, 3) = F;
    Eigen::Vector3d col;
    REQUIRE(meld::mls_fit(mls, x, X, d, wide.middleCols(1, 3), col, work) == meld::ShapeStatus::converged);
    CHECK((col - exact).norm() < 1e-12 * (f0.norm() + B.norm() * x.norm()));
  }
}

TEST_CASE_TEMPLATE("mls_fit of a quadratic is its weighted least-squares linear fit and converges as h^2", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const meld::MLS<Dim, QuarticSpline> mls;
  // f(X) = 1 + X^T H X / 2 + g . X
  // H positive definite, so the fit error -1/2 sum_a N_a (X_a - x)^T H (X_a - x) keeps its sign.
  meld::Mat<Dim> H = meld::Vec<Dim>::LinSpaced(1.0, 2.0).asDiagonal();
  H(0, Dim - 1) = H(Dim - 1, 0) = 0.5;
  const meld::Vec<Dim> g = meld::Vec<Dim>::LinSpaced(0.3, 0.9);
  auto f = [&](const meld::Vec<Dim>& X) { return 1.0 + 0.5 * X.dot(H * X) + g.dot(X); };

  meld::ShapeValues<Dim> work;
  meld::PointMatrix<Dim> X;
  Eigen::VectorXd d;
  Eigen::MatrixXd F;
  Eigen::VectorXd fit(1);
  std::vector<double> errors;
  const int m = Dim == 2 ? 16 : 10;
  std::mt19937 rng(5);
  unsigned seed = 17;
  for (const double h : {0.1, 0.05, 0.025}) {
    CAPTURE(h);
    // A new perturbed lattice per level, centred on 0; the evaluation points fill [-0.1, 0.1]^Dim
    // at every level, so every one of them sees a full support.
    const auto P = lattice<Dim>(m, h, 0.3, meld::Vec<Dim>::Constant(-h * (m - 1) / 2), seed++);
    double mean = 0;
    const int points = 100;
    for (int q = 0; q < points; ++q) {
      const meld::Vec<Dim> x = random_point<Dim>(rng, meld::Vec<Dim>::Constant(-0.1), 0.2);
      const int n = gather<Dim>(P, 2.5 * h, x, X, d);
      F.resize(n, 1);
      for (int a = 0; a < n; ++a) F(a, 0) = f(X.col(a));
      REQUIRE(meld::mls_fit(mls, x, X, d, F, fit, work) == meld::ShapeStatus::converged);

      // Independent weighted least squares: minimise sum_a w_a (c0 + c.X_a - f_a)^2 by QR.
      Eigen::MatrixXd M(n, Dim + 1);
      Eigen::VectorXd rhs(n);
      for (int a = 0; a < n; ++a) {
        const double sw = std::sqrt(mls.weight().value((X.col(a) - x).norm() / d[a]));
        M(a, 0) = sw;
        M.row(a).tail(Dim) = sw * X.col(a).transpose();
        rhs[a] = sw * F(a, 0);
      }
      const Eigen::VectorXd coef = M.colPivHouseholderQr().solve(rhs);
      const double ls = coef[0] + coef.tail(Dim).dot(x);
      CHECK(fit[0] == doctest::Approx(ls).epsilon(1e-11));
      mean += std::abs(fit[0] - f(x)) / points;
    }
    errors.push_back(mean);
  }
  MESSAGE("mean |fit - f| for h = 0.1, 0.05, 0.025: ", errors[0], " ", errors[1], " ", errors[2]);
  CHECK(errors[0] > 1e-4);  // a quadratic is not reproduced...
  // ... but the error falls like h^2: observed rate over the two halvings
  const double rate = std::log2(errors[0] / errors[2]) / 2;
  CHECK(rate > 1.8);
  CHECK(rate < 2.2);
  CHECK(errors[1] < errors[0]);
  CHECK(errors[2] < errors[1]);
}

TEST_CASE("mls_fit leaves the fit alone when the samples cannot carry a linear fit") {
  const meld::MLS<2> mls;
  meld::PointMatrix<2> X(2, 4);
  X << 0, 1, 2, 3, 0, 1, 2, 3;  // collinear
  const Eigen::MatrixXd F = Eigen::MatrixXd::Ones(4, 2);
  Eigen::Vector2d fit(7.0, 8.0);
  meld::ShapeValues<2> work;
  CHECK(meld::mls_fit(mls, meld::Vec<2>(1.5, 1.5), X, Eigen::VectorXd::Constant(4, 3.0), F, fit, work) ==
        meld::ShapeStatus::singular);
  CHECK(fit == Eigen::Vector2d(7.0, 8.0));
  CHECK(meld::mls_fit(mls, meld::Vec<2>(10, 10), X, Eigen::VectorXd::Constant(4, 2.0), F, fit, work) ==
        meld::ShapeStatus::too_few_nodes);
  CHECK(fit == Eigen::Vector2d(7.0, 8.0));
}

TEST_CASE_TEMPLATE("MLS at a node position and with gathered supports from SupportSearch", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const meld::MLS<Dim> mls;
  const double h = 0.25;
  const auto P = lattice<Dim>(Dim == 2 ? 9 : 6, h, 0.3, meld::Vec<Dim>::Zero(), 31u);
  Eigen::VectorXd radii(P.cols());
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(2.0, 2.6);
  for (Eigen::Index i = 0; i < radii.size(); ++i) radii[i] = u(rng) * h;  // variable radii
  const meld::KdTree<Dim> tree(P);
  const meld::SupportSearch<Dim> search(tree, radii);
  meld::Support<Dim> sup;
  meld::ShapeValues<Dim> v;
  // Evaluation points: interior node positions (r_a = 0 for that node) and random points.
  std::vector<meld::Vec<Dim>> points;
  for (Eigen::Index i = 0; i < P.cols(); ++i)
    if ((P.col(i).array() > 2 * h).all() && (P.col(i).array() < P.maxCoeff() - 2 * h).all())
      points.push_back(P.col(i));
  REQUIRE(points.size() >= 2);
  for (int q = 0; q < 20; ++q) points.push_back(random_point<Dim>(rng, meld::Vec<Dim>::Constant(2 * h), h));
  for (const auto& x : points) {
    search.query(x, sup);
    REQUIRE(mls.evaluate(x, sup.X(), sup.d(), v) == meld::ShapeStatus::converged);
    REQUIRE(v.dN().allFinite());
    const meld::PointMatrix<Dim> X = sup.X();
    const auto c = consistency<Dim>(x, X, v);
    CHECK(c.pu < 1e-12);
    CHECK(c.lin < 1e-12);
    CHECK(c.grad < 1e-12);
    CHECK(c.lin_grad < 1e-12);
    // Gradient by central differences on the same node set.
    meld::ShapeValues<Dim> vp, vm;
    const double eps = 1e-6 * h;
    for (int k = 0; k < Dim; ++k) {
      meld::Vec<Dim> xp = x, xm = x;
      xp[k] += eps;
      xm[k] -= eps;
      REQUIRE(mls.evaluate_values(xp, sup.X(), sup.d(), vp) == meld::ShapeStatus::converged);
      REQUIRE(mls.evaluate_values(xm, sup.X(), sup.d(), vm) == meld::ShapeStatus::converged);
      const Eigen::VectorXd fd = (vp.N() - vm.N()) / (2 * eps);
      CHECK((fd.transpose() - v.dN().row(k)).cwiseAbs().maxCoeff() < 1e-6 * v.dN().cwiseAbs().maxCoeff());
    }
  }
}

TEST_CASE_TEMPLATE("SupportSearch finds the supports of scale 1 at scales 1e-200 and 1e300", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // Squared radii underflow (no support holds anything) or overflow (every support holds
  // everything) at extreme scales; the search works in coordinates scaled by a power of two.
  constexpr int Dim = T::value;
  const auto P = lattice<Dim>(6, 0.2, 0.3, meld::Vec<Dim>::Zero(), 5u);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Eigen::VectorXd d(P.cols());
  for (Eigen::Index i = 0; i < d.size(); ++i) d[i] = 0.25 + 0.2 * u(rng);
  std::vector<meld::Vec<Dim>> xs;
  for (int q = 0; q < 40; ++q) xs.push_back(meld::Vec<Dim>::NullaryExpr([&] { return u(rng); }));
  const meld::KdTree<Dim> tree(P);
  const meld::SupportSearch<Dim> ref(tree, d);
  CHECK(ref.scale_exponent() == 0);
  for (const double scale : {1e-200, 1e300}) {
    CAPTURE(scale);
    const meld::KdTree<Dim> ts(P * scale);
    const meld::SupportSearch<Dim> search(ts, d * scale);
    CHECK(search.scale_exponent() != 0);
    CHECK(search.max_radius() == doctest::Approx(ref.max_radius() * scale).epsilon(1e-15));
    meld::Support<Dim> a, b;
    meld::SupportCandidates<Dim> ca, cb;
    std::vector<std::uint64_t> ba, bb;
    for (const auto& x : xs) {
      ref.query(x, a);
      search.query(x * scale, b);
      REQUIRE(a.n > 0);
      CHECK(a.nodes == b.nodes);
      CHECK(b.X().isApprox(a.X() * scale, 1e-15));
      CHECK(b.d().isApprox(a.d() * scale, 1e-15));
      ref.candidates(x, 0.1, ca);
      search.candidates(x * scale, 0.1 * scale, cb);
      CHECK(ca.nodes == cb.nodes);
      ba.assign(static_cast<std::size_t>(ca.words()), 0);
      bb.assign(static_cast<std::size_t>(cb.words()), 0);
      CHECK(ref.mask(x, ca, ba.data()) == search.mask(x * scale, cb, bb.data()));
      CHECK(ba == bb);
    }
  }
}
