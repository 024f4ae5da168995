// Tests of meld::MaxEnt (include/meld/approx/maxent.hpp, DESIGN.md 3.1, docs/theory_maxent.md).
// Every check is a property of the exact max-ent functions (consistency, derivatives by finite
// differences, closed forms, the weak Kronecker delta), never a number the code produced before.
#include <meld/approx/maxent.hpp>

#include <doctest/doctest.h>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace {

using meld::Mat;
using meld::MaxEnt;
using meld::PointMatrix;
using meld::ShapeStatus;
using meld::ShapeValues;
using meld::Vec;

static_assert(meld::ShapeFunctionFamily<MaxEnt<3>>);
static_assert(meld::ShapeFunctionFamily<MaxEnt<2>>);
static_assert(meld::ShapeFunctionFamily<MaxEnt<3, meld::Gaussian>>);
static_assert(meld::ShapeFunctionFamily<MaxEnt<2, meld::QuarticSpline>>);

/// Lattice of (m+1)^Dim nodes, spacing h, origin `o`. With `jitter` > 0 every node moves by up to
/// jitter*h per direction, except that nodes on the box boundary keep their boundary coordinates
/// (so the box faces stay planar hull faces) and corners stay put.
template <int Dim>
PointMatrix<Dim> lattice(int m, double h, double jitter, unsigned seed,
                         const Vec<Dim>& o = Vec<Dim>::Zero()) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-jitter, jitter);
  int total = 1;
  for (int d = 0; d < Dim; ++d) total *= m + 1;
  PointMatrix<Dim> P(Dim, total);
  for (int c = 0; c < total; ++c) {
    int rest = c;
    for (int d = 0; d < Dim; ++d) {
      const int i = rest % (m + 1);
      rest /= m + 1;
      const double shift = (i == 0 || i == m) ? 0.0 : u(rng);
      P(d, c) = o[d] + h * (i + shift);
    }
  }
  return P;
}

/// The support of x: every node with |x - X_I| < d_I, gathered.
template <int Dim>
struct Support {
  PointMatrix<Dim> X;
  Eigen::VectorXd d;
  std::vector<int> ids;
};

template <int Dim>
Support<Dim> support(const PointMatrix<Dim>& P, const Eigen::VectorXd& radii, const Vec<Dim>& x) {
  Support<Dim> s;
  for (int a = 0; a < P.cols(); ++a)
    if ((P.col(a) - x).norm() < radii[a]) s.ids.push_back(a);
  const int n = static_cast<int>(s.ids.size());
  s.X.resize(Dim, n);
  s.d.resize(n);
  for (int a = 0; a < n; ++a) {
    s.X.col(a) = P.col(s.ids[static_cast<std::size_t>(a)]);
    s.d[a] = radii[s.ids[static_cast<std::size_t>(a)]];
  }
  return s;
}

/// Largest violation of the four consistency conditions, each made dimensionless with the
/// spacing h: |sum N - 1|, |sum N X - x| / h, h |sum grad N|, |sum X (x) grad N - I|.
template <int Dim>
struct Consistency {
  double pu = 0, lin = 0, grad_pu = 0, grad_lin = 0;
};

template <int Dim>
void accumulate(Consistency<Dim>& c, const PointMatrix<Dim>& X, const Vec<Dim>& x, const ShapeValues<Dim>& v,
                double h) {
  c.pu = std::max(c.pu, std::abs(v.N().sum() - 1.0));
  c.lin = std::max(c.lin, (X * v.N() - x).norm() / h);
  c.grad_pu = std::max(c.grad_pu, h * v.dN().rowwise().sum().norm());
  c.grad_lin = std::max(c.grad_lin, (X * v.dN().transpose() - Mat<Dim>::Identity()).norm());
}

template <int Dim>
Vec<Dim> random_point(std::mt19937& rng, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  Vec<Dim> x;
  for (int d = 0; d < Dim; ++d) x[d] = u(rng);
  return x;
}

/// Consistency over many random interior points of a (perturbed) lattice, far from the origin.
template <int Dim>
void check_consistency(double jitter, double dmax, int points, unsigned seed) {
  const double h = 0.37;
  const Vec<Dim> o = Vec<Dim>::Constant(11.0);  // coordinates ~ 30 h: the shift to x matters
  const int m = Dim == 2 ? 8 : 5;
  const PointMatrix<Dim> P = lattice<Dim>(m, h, jitter, seed, o);
  const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), dmax * h);
  const MaxEnt<Dim> me;
  ShapeValues<Dim> v;
  std::mt19937 rng(seed + 1);
  Consistency<Dim> c;
  double min_N = 1.0;
  int failed = 0;
  for (int p = 0; p < points; ++p) {
    const Vec<Dim> x = o + random_point<Dim>(rng, 0.5 * h, (m - 0.5) * h);
    const auto s = support(P, radii, x);
    if (me.evaluate(x, s.X, s.d, v) != ShapeStatus::converged) {
      ++failed;
      continue;
    }
    accumulate(c, s.X, x, v, h);
    min_N = std::min(min_N, v.N().minCoeff());
  }
  CHECK(failed == 0);
  CHECK(c.pu <= 1e-12);
  CHECK(c.lin <= 1e-12);
  CHECK(c.grad_pu <= 1e-12);
  CHECK(c.grad_lin <= 1e-12);
  CHECK(min_N > 0.0);  // non-negative, and positive for every node with a non-zero prior
}

/// Central differences of N along every axis at x (support fixed to the one at x), compared with
/// grad N, relative to the largest gradient entry.
template <int Dim, class Prior>
double fd_error(const MaxEnt<Dim, Prior>& me, const Vec<Dim>& x, const PointMatrix<Dim>& X,
                const Eigen::VectorXd& d, double h) {
  ShapeValues<Dim> v, vp, vm;
  REQUIRE(me.evaluate(x, X, d, v) == ShapeStatus::converged);
  const double eps = 1e-5 * h;
  double err = 0.0;
  for (int k = 0; k < Dim; ++k) {
    const Vec<Dim> e = Vec<Dim>::Unit(k) * eps;
    REQUIRE(me.evaluate_values(x + e, X, d, vp) == ShapeStatus::converged);
    REQUIRE(me.evaluate_values(x - e, X, d, vm) == ShapeStatus::converged);
    const Eigen::VectorXd fd = (vp.N() - vm.N()) / (2.0 * eps);
    err = std::max(err, (fd - v.dN().row(k).transpose()).cwiseAbs().maxCoeff());
  }
  return err / v.dN().cwiseAbs().maxCoeff();
}

template <int Dim, class Prior>
void check_gradients(typename Prior::Params prior, double dmax, unsigned seed) {
  const double h = 1.0;
  const int m = Dim == 2 ? 7 : 4;
  const PointMatrix<Dim> P = lattice<Dim>(m, h, 0.25, seed);
  const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), dmax * h);
  typename MaxEnt<Dim, Prior>::Params params;
  params.prior = prior;
  const MaxEnt<Dim, Prior> me(params);
  std::mt19937 rng(seed + 7);
  double worst = 0.0;
  for (int p = 0; p < 25; ++p) {
    const Vec<Dim> x = random_point<Dim>(rng, 0.6 * h, (m - 0.6) * h);
    const auto s = support(P, radii, x);
    worst = std::max(worst, fd_error(me, x, s.X, s.d, h));
  }
  CHECK(worst < 1e-7);
}

}  // namespace

TEST_CASE("maxent: partition of unity and linear reproduction of N and grad N, 2D and 3D") {
  SUBCASE("2D regular lattice") { check_consistency<2>(0.0, 1.8, 300, 1); }
  SUBCASE("2D perturbed lattice") { check_consistency<2>(0.3, 2.0, 300, 2); }
  SUBCASE("3D regular lattice") { check_consistency<3>(0.0, 1.8, 200, 3); }
  SUBCASE("3D perturbed lattice") { check_consistency<3>(0.3, 2.2, 200, 4); }
  SUBCASE("3D large supports") { check_consistency<3>(0.25, 3.2, 40, 5); }
}

TEST_CASE("maxent: grad N matches central differences of N for every prior") {
  SUBCASE("2D cubic") { check_gradients<2, meld::CubicSpline>({}, 2.0, 10); }
  SUBCASE("2D quartic") { check_gradients<2, meld::QuarticSpline>({}, 2.0, 11); }
  SUBCASE("2D gaussian shifted") {
    check_gradients<2, meld::Gaussian>({.alpha = 0.4, .shifted = true}, 2.2, 12);
  }
  SUBCASE("2D gaussian unshifted") {
    check_gradients<2, meld::Gaussian>({.alpha = 0.35, .shifted = false}, 2.2, 13);
  }
  SUBCASE("3D cubic") { check_gradients<3, meld::CubicSpline>({}, 2.2, 14); }
  SUBCASE("3D quartic") { check_gradients<3, meld::QuarticSpline>({}, 2.2, 15); }
  SUBCASE("3D gaussian shifted") {
    check_gradients<3, meld::Gaussian>({.alpha = 0.4, .shifted = true}, 2.4, 16);
  }
  SUBCASE("3D gaussian unshifted") {
    check_gradients<3, meld::Gaussian>({.alpha = 0.35, .shifted = false}, 2.4, 17);
  }
}

TEST_CASE("maxent: a simplex gives barycentric coordinates and their constant gradients, any prior") {
  // With Dim + 1 nodes, sum N = 1 and sum N X = x are Dim + 1 linear equations for Dim + 1
  // unknowns: N are the barycentric coordinates whatever the prior, N_a = (B^{-1}(x - X_0))_a for
  // a >= 1 with B = [X_1 - X_0, ..., X_Dim - X_0], and grad N_a = row a of B^{-1} (constant).
  const auto check = [](auto dim_tag, auto prior_tag) {
    constexpr int Dim = decltype(dim_tag)::value;
    using Prior = decltype(prior_tag);
    PointMatrix<Dim> X(Dim, Dim + 1);
    if constexpr (Dim == 2)
      X << 0.1, 1.3, 0.4, -0.2, 0.1, 1.1;
    else
      X << 0.1, 1.3, 0.4, 0.2, -0.2, 0.1, 1.1, 0.3, 0.0, 0.2, 0.1, 1.2;
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(Dim + 1, 3.0);
    Mat<Dim> B;
    for (int a = 0; a < Dim; ++a) B.col(a) = X.col(a + 1) - X.col(0);
    const Mat<Dim> Bi = B.inverse();
    const MaxEnt<Dim, Prior> me;
    ShapeValues<Dim> v;
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.05, 1.0);
    for (int p = 0; p < 20; ++p) {
      Eigen::VectorXd bary(Dim + 1);
      for (int a = 0; a <= Dim; ++a) bary[a] = u(rng);
      bary /= bary.sum();
      const Vec<Dim> x = X * bary;
      REQUIRE(me.evaluate(x, X, d, v) == ShapeStatus::converged);
      CHECK((v.N() - bary).cwiseAbs().maxCoeff() < 1e-13);
      for (int a = 1; a <= Dim; ++a) CHECK((v.dN().col(a) - Bi.row(a - 1).transpose()).norm() < 1e-12);
      CHECK((v.dN().col(0) + Bi.colwise().sum().transpose()).norm() < 1e-12);
    }
  };
  check(std::integral_constant<int, 2>{}, meld::CubicSpline{});
  check(std::integral_constant<int, 3>{}, meld::CubicSpline{});
  check(std::integral_constant<int, 3>{}, meld::Gaussian{});
}

TEST_CASE("maxent: the unshifted Gaussian prior gives the Arroyo-Ortiz gradient N_a H^{-1} (X_a - x)") {
  // w_a = exp(-beta |x - X_a|^2), beta = 1/(alpha d)^2, gives g_a = 2 beta Xt_a, A = 2 beta H and
  // gbar = 2 beta r = 0, so the general formula collapses to grad N_a = N_a H^{-1} Xt_a with
  // H = sum N_a Xt_a (x) Xt_a (no r (x) r term at convergence).
  const auto check = [](auto dim_tag) {
    constexpr int Dim = decltype(dim_tag)::value;
    const PointMatrix<Dim> P = lattice<Dim>(Dim == 2 ? 5 : 3, 1.0, 0.25, 21);
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 9.0);  // every node inside
    const MaxEnt<Dim, meld::Gaussian> me({.prior = {.alpha = 0.15, .shifted = false}});
    ShapeValues<Dim> v;
    std::mt19937 rng(22);
    for (int p = 0; p < 20; ++p) {
      const Vec<Dim> x = random_point<Dim>(rng, 0.5, Dim == 2 ? 4.5 : 2.5);
      REQUIRE(me.evaluate(x, P, d, v) == ShapeStatus::converged);
      const PointMatrix<Dim> Xt = P.colwise() - x;
      const Mat<Dim> H = Xt * v.N().asDiagonal() * Xt.transpose();
      const PointMatrix<Dim> ao = H.inverse() * Xt * v.N().asDiagonal();
      CHECK((v.dN() - ao).cwiseAbs().maxCoeff() < 1e-11 * ao.cwiseAbs().maxCoeff());
    }
  };
  check(std::integral_constant<int, 2>{});
  check(std::integral_constant<int, 3>{});
}

TEST_CASE("maxent: Kronecker delta at the vertices of the convex hull") {
  const auto check = [](auto dim_tag) {
    constexpr int Dim = decltype(dim_tag)::value;
    const int m = Dim == 2 ? 5 : 3;
    const PointMatrix<Dim> P = lattice<Dim>(m, 1.0, 0.2, 31);
    const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.5);
    const MaxEnt<Dim> me;
    ShapeValues<Dim> v;
    int corners = 0;
    for (int a = 0; a < P.cols(); ++a) {
      const Vec<Dim> x = P.col(a);
      if (!((x.array() == 0.0) || (x.array() == double(m))).all()) continue;  // box corners only
      ++corners;
      const auto s = support(P, radii, x);
      REQUIRE(me.evaluate(x, s.X, s.d, v) == ShapeStatus::converged);
      for (int b = 0; b < s.X.cols(); ++b) CHECK(v.N()[b] == (s.ids[std::size_t(b)] == a ? 1.0 : 0.0));
    }
    CHECK(corners == (1 << Dim));
  };
  check(std::integral_constant<int, 2>{});
  check(std::integral_constant<int, 3>{});
}

TEST_CASE("maxent: weak Kronecker delta on hull faces and edges") {
  // Points on a face of the box (z = 0 in 3D, an edge y = 0 in 2D) and on an edge in 3D: nodes off
  // the face get N = 0 (required: < 1e-10), the face nodes reproduce x, and the values equal the
  // lower-dimensional max-ent functions of the face nodes (computed here by MaxEnt<Dim - 1>
  // through its ordinary interior path). Gradients are the surface gradient: checked by central
  // differences along the face.
  const double h = 1.0;
  std::mt19937 rng(41);
  std::uniform_real_distribution<double> u(0.3, 3.7);

  SUBCASE("3D face z = 0 against MaxEnt<2>") {
    const PointMatrix<3> P = lattice<3>(4, h, 0.25, 42);
    const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.2);
    const MaxEnt<3> me;
    const MaxEnt<2> me2;
    ShapeValues<3> v, vp, vm;
    ShapeValues<2> v2;
    for (int p = 0; p < 30; ++p) {
      const Vec<3> x(u(rng), u(rng), 0.0);
      const auto s = support(P, radii, x);
      REQUIRE(me.evaluate(x, s.X, s.d, v) == ShapeStatus::converged);
      std::vector<int> face;
      for (int a = 0; a < s.X.cols(); ++a) {
        if (s.X(2, a) != 0.0)
          CHECK(v.N()[a] < 1e-10);
        else
          face.push_back(a);
      }
      CHECK(std::abs(v.N().sum() - 1.0) < 1e-13);
      CHECK((s.X * v.N() - x).norm() < 1e-13);
      PointMatrix<2> F(2, face.size());
      Eigen::VectorXd dF(face.size());
      for (std::size_t k = 0; k < face.size(); ++k) {
        F.col(long(k)) = s.X.col(face[k]).head<2>();
        dF[long(k)] = s.d[face[k]];
      }
      REQUIRE(me2.evaluate(x.head<2>(), F, dF, v2) == ShapeStatus::converged);
      for (std::size_t k = 0; k < face.size(); ++k) {
        CHECK(std::abs(v.N()[face[k]] - v2.N()[long(k)]) < 1e-12);
        CHECK((v.dN().col(face[k]).head<2>() - v2.dN().col(long(k))).norm() < 1e-10);
      }
      // Surface gradient along the face by central differences (both points stay on the face).
      const double eps = 1e-5;
      for (int k = 0; k < 2; ++k) {
        const Vec<3> e = Vec<3>::Unit(k) * eps;
        REQUIRE(me.evaluate_values(x + e, s.X, s.d, vp) == ShapeStatus::converged);
        REQUIRE(me.evaluate_values(x - e, s.X, s.d, vm) == ShapeStatus::converged);
        const Eigen::VectorXd fd = (vp.N() - vm.N()) / (2 * eps);
        CHECK((fd - v.dN().row(k).transpose()).cwiseAbs().maxCoeff() < 1e-7);
      }
      CHECK(v.dN().row(2).cwiseAbs().maxCoeff() == 0.0);  // the normal part is not computed
    }
  }

  SUBCASE("3D edge y = z = 0") {
    const PointMatrix<3> P = lattice<3>(4, h, 0.25, 43);
    const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.2);
    const MaxEnt<3> me;
    ShapeValues<3> v;
    for (int p = 0; p < 20; ++p) {
      const Vec<3> x(u(rng), 0.0, 0.0);
      const auto s = support(P, radii, x);
      REQUIRE(me.evaluate(x, s.X, s.d, v) == ShapeStatus::converged);
      for (int a = 0; a < s.X.cols(); ++a)
        if (s.X(1, a) != 0.0 || s.X(2, a) != 0.0) CHECK(v.N()[a] < 1e-10);
      CHECK((s.X * v.N() - x).norm() < 1e-13);
    }
  }

  SUBCASE("2D edge y = 0, and boundary_detection = false still gives N_off < 1e-10") {
    const PointMatrix<2> P = lattice<2>(4, h, 0.25, 44);
    const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.0);
    const MaxEnt<2> me;
    const MaxEnt<2> plain({.boundary_detection = false});
    ShapeValues<2> v, w;
    for (int p = 0; p < 30; ++p) {
      const Vec<2> x(u(rng), 0.0);
      const auto s = support(P, radii, x);
      REQUIRE(me.evaluate(x, s.X, s.d, v) == ShapeStatus::converged);
      for (int a = 0; a < s.X.cols(); ++a)
        if (s.X(1, a) != 0.0) CHECK(v.N()[a] == 0.0);
      CHECK((s.X * v.N() - x).norm() < 1e-13);
      // Without detection Newton creeps along the normal (linear convergence) but gets there.
      REQUIRE(plain.evaluate_values(x, s.X, s.d, w) == ShapeStatus::converged);
      for (int a = 0; a < s.X.cols(); ++a)
        if (s.X(1, a) != 0.0) CHECK(w.N()[a] < 1e-10);
      CHECK(w.iterations > v.iterations);
    }
  }
}

TEST_CASE("maxent: closed form for three collinear nodes (a point on a hull edge)") {
  // On the edge y = 0 of this 2D node set only the edge nodes X = -1, 0, 1 (along x) survive and
  // max-ent is 1D. With t = exp(-lambda) and Xt_a = X_a - x the common factor exp(lambda x)
  // cancels: N_a ~ w_a t^{X_a}, i.e. (w_-/t, w_0, w_+ t) / Z. sum N X = x gives
  //   w_+ (1 - x) t^2 - x w_0 t - w_- (1 + x) = 0,
  //   t = [x w_0 + sqrt(x^2 w_0^2 + 4 w_+ w_- (1 - x^2))] / (2 w_+ (1 - x))   (the positive root).
  PointMatrix<2> X(2, 6);
  X << -1, 0, 1, -1.2, 0.1, 0.9, 0, 0, 0, 1.0, 0.8, 1.1;
  Eigen::VectorXd d(6);
  d << 2.5, 2.0, 2.2, 3.0, 3.0, 3.0;
  const MaxEnt<2> me;
  const meld::CubicSpline w;
  ShapeValues<2> v;
  for (double xi : {-0.8, -0.3, 0.0, 0.25, 0.7}) {
    REQUIRE(me.evaluate(Vec<2>(xi, 0.0), X, d, v) == ShapeStatus::converged);
    const double wm = w.value(std::abs(xi + 1) / d[0]), w0 = w.value(std::abs(xi) / d[1]),
                 wp = w.value(std::abs(xi - 1) / d[2]);
    const double t =
        (xi * w0 + std::sqrt(xi * xi * w0 * w0 + 4 * wp * wm * (1 - xi * xi))) / (2 * wp * (1 - xi));
    const double Z = wm / t + w0 + wp * t;
    CHECK(v.N()[0] == doctest::Approx(wm / t / Z).epsilon(1e-13));
    CHECK(v.N()[1] == doctest::Approx(w0 / Z).epsilon(1e-13));
    CHECK(v.N()[2] == doctest::Approx(wp * t / Z).epsilon(1e-13));
    CHECK(v.N().tail<3>().cwiseAbs().maxCoeff() == 0.0);
  }
}

TEST_CASE("maxent: with a loose tolerance consistency still holds to round-off") {
  // Newton stops at |r| <= tol s. The values then get one linearised Newton step (sum N X = x to
  // round-off, N within O(|r|^2) of the max-ent N), and the gradient is that of the functions with
  // sum N (X - x) = r held fixed (both gradient identities hold for any r): docs/theory_maxent.md.
  const PointMatrix<3> P = lattice<3>(4, 1.0, 0.25, 55);
  const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.2);
  const MaxEnt<3> tight;
  const MaxEnt<3> loose({.tolerance = 1e-4});
  ShapeValues<3> a, b;
  std::mt19937 rng(56);
  Consistency<3> c;
  int fewer = 0;
  for (int p = 0; p < 40; ++p) {
    const Vec<3> x = random_point<3>(rng, 0.7, 3.3);
    const auto s = support(P, radii, x);
    REQUIRE(tight.evaluate(x, s.X, s.d, a) == ShapeStatus::converged);
    REQUIRE(loose.evaluate(x, s.X, s.d, b) == ShapeStatus::converged);
    fewer += b.iterations < a.iterations;
    accumulate(c, s.X, x, b, 1.0);
    CHECK((b.N() - a.N()).cwiseAbs().maxCoeff() < 1e-7);
    CHECK((b.dN() - a.dN()).cwiseAbs().maxCoeff() < 1e-3 * a.dN().cwiseAbs().maxCoeff());
  }
  CHECK(fewer > 10);  // the loose solve really stopped early
  CHECK(c.pu <= 1e-13);
  CHECK(c.lin <= 1e-13);
  CHECK(c.grad_pu <= 1e-12);
  CHECK(c.grad_lin <= 1e-12);
}

TEST_CASE("maxent: nodes with zero prior keep their place with N = 0 and grad N = 0") {
  const PointMatrix<3> P = lattice<3>(3, 1.0, 0.2, 51);
  Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 2.4);
  const Vec<3> x(1.4, 1.6, 1.3);
  // Shrink a few radii below the distance: those priors vanish.
  std::vector<int> dead;
  for (int a = 0; a < P.cols(); a += 5) {
    d[a] = 0.5 * (P.col(a) - x).norm();
    dead.push_back(a);
  }
  const MaxEnt<3> me;
  ShapeValues<3> v;
  REQUIRE(me.evaluate(x, P, d, v) == ShapeStatus::converged);
  for (int a : dead) {
    CHECK(v.N()[a] == 0.0);
    CHECK(v.dN().col(a).cwiseAbs().maxCoeff() == 0.0);
  }
  Consistency<3> c;
  accumulate(c, P, x, v, 1.0);
  CHECK(c.lin < 1e-12);
  CHECK(c.grad_lin < 1e-12);
}

TEST_CASE("maxent: translation and scale invariance") {
  const PointMatrix<3> P = lattice<3>(3, 1.0, 0.25, 61);
  const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 2.3);
  const Vec<3> x(1.3, 1.45, 1.7);
  const MaxEnt<3> me;
  ShapeValues<3> ref, v;
  REQUIRE(me.evaluate(x, P, d, ref) == ShapeStatus::converged);
  for (double scale : {1e-4, 1e3}) {
    const Vec<3> o(1e3 * scale, -2e3 * scale, 5e2 * scale);
    const PointMatrix<3> Q = (scale * P).colwise() + o;
    REQUIRE(me.evaluate(scale * x + o, Q, scale * d, v) == ShapeStatus::converged);
    CHECK((v.N() - ref.N()).cwiseAbs().maxCoeff() < 1e-11);
    CHECK((scale * v.dN() - ref.dN()).cwiseAbs().maxCoeff() < 1e-9);
  }
}

TEST_CASE("maxent: every failure is a status, never a crash") {
  ShapeValues<3> v;
  const MaxEnt<3> me;
  SUBCASE("too few nodes") {
    PointMatrix<3> X(3, 3);
    X << 0, 1, 0, 0, 0, 1, 0, 0, 0;
    CHECK(me.evaluate(Vec<3>(0.2, 0.2, 0.0), X, Eigen::VectorXd::Constant(3, 2.0), v) ==
          ShapeStatus::too_few_nodes);
    CHECK(v.status == ShapeStatus::too_few_nodes);
    // Four nodes, but one outside its support: only three non-zero priors.
    PointMatrix<3> Y(3, 4);
    Y << 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1;
    Eigen::VectorXd d(4);
    d << 2.0, 2.0, 2.0, 0.5;
    CHECK(me.evaluate(Vec<3>(0.2, 0.2, 0.1), Y, d, v) == ShapeStatus::too_few_nodes);
    CHECK(me.evaluate(Vec<3>(0.2, 0.2, 0.1), PointMatrix<3>(3, 0), Eigen::VectorXd(0), v) ==
          ShapeStatus::too_few_nodes);
  }
  SUBCASE("point outside the hull") {
    const PointMatrix<3> P = lattice<3>(2, 1.0, 0.0, 71);
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 4.0);
    for (const Vec<3>& x : {Vec<3>(2.3, 1.0, 1.0), Vec<3>(-0.05, 0.5, 0.5), Vec<3>(3.0, 3.0, 3.0)}) {
      CHECK(me.evaluate(x, P, d, v) == ShapeStatus::outside_hull);
      CHECK(v.N().cwiseAbs().maxCoeff() == 0.0);
      CHECK(v.dN().cwiseAbs().maxCoeff() == 0.0);
    }
    // Without face detection too.
    const MaxEnt<3> plain({.boundary_detection = false});
    CHECK(plain.evaluate(Vec<3>(2.3, 1.0, 1.0), P, d, v) == ShapeStatus::outside_hull);
  }
  SUBCASE("coplanar and collinear nodes") {
    PointMatrix<3> P = lattice<3>(2, 1.0, 0.0, 72);
    P.row(2).setConstant(0.5);  // every node in the plane z = 0.5
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 4.0);
    CHECK(me.evaluate(Vec<3>(0.7, 1.2, 0.5), P, d, v) == ShapeStatus::singular);
    PointMatrix<2> L(2, 5);
    L << 0, 1, 2, 3, 4, 0, 0.5, 1, 1.5, 2;  // a line
    ShapeValues<2> v2;
    CHECK(MaxEnt<2>().evaluate(Vec<2>(1.5, 0.75), L, Eigen::VectorXd::Constant(5, 9.0), v2) ==
          ShapeStatus::singular);
  }
  SUBCASE("iteration limit") {
    const PointMatrix<3> P = lattice<3>(3, 1.0, 0.25, 73);
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 2.5);
    const MaxEnt<3> one({.max_iterations = 1});
    CHECK(one.evaluate(Vec<3>(1.3, 1.7, 1.4), P, d, v) == ShapeStatus::not_converged);
    CHECK(v.iterations == 1);
  }
  SUBCASE("non-finite point") {
    const PointMatrix<3> P = lattice<3>(2, 1.0, 0.0, 74);
    const Eigen::VectorXd d = Eigen::VectorXd::Constant(P.cols(), 4.0);
    CHECK(me.evaluate(Vec<3>::Constant(std::nan("")), P, d, v) != ShapeStatus::converged);
  }
}

TEST_CASE("maxent: a warm start from a nearby point's lambda needs fewer iterations") {
  // Newton converges quadratically (r_{k+1} ~ 0.3 r_k^2 here), so a start saves an iteration only
  // once its residual is ~1e-3: true for points ~1e-3 h apart; at 0.05 h it must never cost more.
  const PointMatrix<3> P = lattice<3>(4, 1.0, 0.25, 81);
  const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.2);
  const MaxEnt<3> me;
  ShapeValues<3> a, cold, warm;
  std::mt19937 rng(82);
  for (double step : {1e-3, 0.05}) {
    int cold_total = 0, warm_total = 0;
    for (int p = 0; p < 40; ++p) {
      const Vec<3> x = random_point<3>(rng, 1.0, 3.0);
      const Vec<3> y = x + step * Vec<3>(0.6, -0.48, 0.64);
      const auto s = support(P, radii, x);
      REQUIRE(me.evaluate(x, s.X, s.d, a) == ShapeStatus::converged);
      REQUIRE(me.evaluate(y, s.X, s.d, cold) == ShapeStatus::converged);
      REQUIRE(me.evaluate(y, s.X, s.d, warm, a.lambda) == ShapeStatus::converged);
      if (step < 0.01)
        CHECK(warm.iterations < cold.iterations);
      else
        CHECK(warm.iterations <= cold.iterations);
      CHECK((warm.N() - cold.N()).cwiseAbs().maxCoeff() < 1e-13);
      CHECK((warm.dN() - cold.dN()).cwiseAbs().maxCoeff() < 1e-11);
      cold_total += cold.iterations;
      warm_total += warm.iterations;
    }
    CHECK(warm_total < cold_total);
    MESSAGE("step ", step, " h: Newton iterations over 40 points: cold ", cold_total, ", warm ", warm_total);
  }
}

TEST_CASE("maxent: evaluate_values gives the same N and leaves dN alone; storage is reused") {
  const PointMatrix<2> P = lattice<2>(6, 1.0, 0.25, 91);
  const Eigen::VectorXd radii = Eigen::VectorXd::Constant(P.cols(), 2.0);
  const MaxEnt<2> me;
  ShapeValues<2> full, values;
  const Vec<2> x(2.3, 3.6);
  const auto s = support(P, radii, x);
  REQUIRE(me.evaluate(x, s.X, s.d, full) == ShapeStatus::converged);
  REQUIRE(me.evaluate_values(x, s.X, s.d, values) == ShapeStatus::converged);  // grows the storage
  values.dN().setConstant(7.0);
  REQUIRE(me.evaluate_values(x, s.X, s.d, values) == ShapeStatus::converged);
  CHECK((values.N() - full.N()).cwiseAbs().maxCoeff() < 1e-15);
  CHECK((values.dN().array() == 7.0).all());
  const auto cap = full.capacity();
  std::mt19937 rng(92);
  for (int p = 0; p < 50; ++p) {
    const Vec<2> y = x + random_point<2>(rng, -0.3, 0.3);
    const auto t = support(P, radii, y);
    if (t.X.cols() <= s.X.cols()) me.evaluate(y, t.X, t.d, full);
  }
  CHECK(full.capacity() == cap);
}

TEST_CASE("maxent: parameters and misuse") {
  CHECK_THROWS_AS(MaxEnt<3>({.tolerance = 0.0}), meld::Error);
  CHECK_THROWS_AS(MaxEnt<3>({.max_iterations = 0}), meld::Error);
  CHECK(MaxEnt<3>().params().tolerance == 1e-12);
  ShapeValues<3> v;
  const PointMatrix<3> P = lattice<3>(1, 1.0, 0.0, 1);
  CHECK_THROWS_AS(MaxEnt<3>().evaluate(Vec<3>::Constant(0.5), P, Eigen::VectorXd::Ones(3), v),
                  meld::AssertionError);
}
