// Weight functions (DESIGN.md section 2): slopes against finite differences, continuity where each
// weight documents it, compact support, the Dim-dimensional gradient, parameter checks, and the
// packet (vectorised) forms used by the MLS kernel.
#include <meld/approx/detail/weight_packet.hpp>
#include <meld/approx/weight.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <type_traits>

namespace {

// One weight as the tests see it: how to make it, w(0), and what it promises at the support edge.
struct Cubic {
  using W = meld::CubicSpline;
  static W make() { return W{}; }
  static constexpr double w0 = 2.0 / 3.0;
  static constexpr bool c1_at_edge = true;  // w and w' vanish at r = 1
};
struct Quartic {
  using W = meld::QuarticSpline;
  static W make() { return W{}; }
  static constexpr double w0 = 1.0;
  static constexpr bool c1_at_edge = true;
};
struct GaussianShifted {
  using W = meld::Gaussian;
  static W make() { return W({.alpha = 0.4, .shifted = true}); }
  static constexpr double w0 = 1.0;
  static constexpr bool c1_at_edge = false;  // C0: w -> 0 at r = 1, w' does not
};
struct GaussianUnshifted {
  using W = meld::Gaussian;
  static W make() { return W({.alpha = 0.4, .shifted = false}); }
  static constexpr double w0 = 1.0;
  static constexpr bool c1_at_edge = false;  // cut at r = 1: w jumps by exp(-1/alpha^2)
};

#define MELD_ALL_WEIGHTS Cubic, Quartic, GaussianShifted, GaussianUnshifted

}  // namespace

TEST_CASE_TEMPLATE("weight: value at 0, zero slope at 0, non-negative, slope matches finite differences", T,
                   MELD_ALL_WEIGHTS) {
  const auto w = T::make();
  static_assert(meld::WeightFunction<typename T::W>);
  CHECK(w.value(0.0) == doctest::Approx(T::w0).epsilon(1e-15));
  CHECK(w.slope(0.0) == 0.0);
  const double h = 1e-6;
  double worst = 0.0;
  for (int i = 1; i < 1000; ++i) {
    const double r = 0.999 * i / 1000.0;  // keep r + h inside the support
    CHECK(w.value(r) >= 0.0);
    const double fd = (w.value(r + h) - w.value(r - h)) / (2 * h);
    worst = std::max(worst, std::abs(fd - w.slope(r)));
  }
  CHECK(worst < 1e-8);
}

TEST_CASE_TEMPLATE("weight: compact support, exactly zero value and slope for r >= 1", T, MELD_ALL_WEIGHTS) {
  const auto w = T::make();
  for (const double r : {1.0, std::nextafter(1.0, 2.0), 1.0 + 1e-12, 1.5, 2.0, 10.0, 1e300,
                         std::numeric_limits<double>::infinity()}) {
    CAPTURE(r);
    CHECK(w.value(r) == 0.0);
    CHECK(w.slope(r) == 0.0);
  }
}

TEST_CASE_TEMPLATE("weight: behaviour at the support edge r = 1 is what the weight documents", T,
                   MELD_ALL_WEIGHTS) {
  const auto w = T::make();
  const double below = std::nextafter(1.0, 0.0);
  if constexpr (std::is_same_v<T, GaussianUnshifted>) {
    // Discontinuous by design: the value just inside is exp(-1/alpha^2), at and beyond 0.
    CHECK(w.value(below) == doctest::Approx(std::exp(-1.0 / (0.4 * 0.4))).epsilon(1e-12));
    CHECK(w.value(1.0) == 0.0);
  } else {
    CHECK(w.value(below) < 1e-14);  // continuous
    // ... and never negative on the way there (the expanded spline polynomials cancel near r = 1).
    for (double e = 1e-2; e > 1e-17; e *= 0.5) CHECK(w.value(1.0 - e) >= 0.0);
    CHECK(w.value(1.0 - 1e-5) > 0.0);
  }
  if constexpr (T::c1_at_edge) {
    CHECK(std::abs(w.slope(below)) < 1e-14);
    // C2: the one-sided second difference of w' tends to 0 as well.
    const double h = 1e-5;
    CHECK(std::abs((w.slope(1.0) - w.slope(1.0 - h)) / h) < 20 * h);
  } else if constexpr (std::is_same_v<T, GaussianShifted>) {
    // C0 only: the slope just inside is -2/alpha^2 exp(-1/alpha^2) / (1 - exp(-1/alpha^2)).
    const double k = 1.0 / (0.4 * 0.4), e = std::exp(-k);
    CHECK(w.slope(below) == doctest::Approx(-2.0 * k * e / (1.0 - e)).epsilon(1e-10));
  }
}

TEST_CASE("cubic spline: value, slope and curvature are continuous at r = 1/2") {
  const meld::CubicSpline w;
  const double above = std::nextafter(0.5, 1.0);
  // The two branches meet: w(1/2) = 1/6, w'(1/2) = -1.
  CHECK(w.value(0.5) == doctest::Approx(1.0 / 6.0).epsilon(1e-15));
  CHECK(w.value(above) == doctest::Approx(1.0 / 6.0).epsilon(1e-14));
  CHECK(w.slope(0.5) == doctest::Approx(-1.0).epsilon(1e-15));
  CHECK(w.slope(above) == doctest::Approx(-1.0).epsilon(1e-14));
  // w'' = 4 from both sides.
  const double h = 1e-6;
  CHECK((w.slope(0.5) - w.slope(0.5 - h)) / h == doctest::Approx(4.0).epsilon(1e-5));
  CHECK((w.slope(0.5 + h) - w.slope(0.5)) / h == doctest::Approx(4.0).epsilon(1e-5));
  // The DESIGN.md formulas on each branch.
  for (const double r : {0.1, 0.3, 0.45})
    CHECK(w.value(r) == doctest::Approx(2.0 / 3 - 4 * r * r + 4 * r * r * r));
  for (const double r : {0.55, 0.7, 0.95})
    CHECK(w.value(r) == doctest::Approx(4.0 / 3 - 4 * r + 4 * r * r - 4.0 / 3 * r * r * r));
}

TEST_CASE_TEMPLATE("weight_gradient matches finite differences of the Dim-dimensional weight", T,
                   MELD_ALL_WEIGHTS) {
  const auto w = T::make();
  auto check_dim = [&]<int Dim>(std::integral_constant<int, Dim>) {
    CAPTURE(Dim);
    std::mt19937 rng(100 + Dim);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    auto W_of = [&](const meld::Vec<Dim>& X, const meld::Vec<Dim>& XI, double d) {
      return w.value((X - XI).norm() / d);
    };
    double worst = 0.0;
    int inside = 0;
    for (int q = 0; q < 300; ++q) {
      const double d = 0.5 + 0.5 * (u(rng) + 1.0);
      meld::Vec<Dim> XI, X;
      for (int k = 0; k < Dim; ++k) {
        XI[k] = u(rng);
        X[k] = XI[k] + 0.7 * d * u(rng);
      }
      const double r = (X - XI).norm() / d;
      if (std::is_same_v<T, GaussianUnshifted> && std::abs(r - 1.0) < 1e-4) continue;  // the jump
      meld::Vec<Dim> grad;
      const double value = meld::weight_gradient<Dim>(w, meld::Vec<Dim>(X - XI), d, grad);
      CHECK(value == w.value(r));
      inside += r < 1.0;
      const double h = 1e-6 * d;
      for (int k = 0; k < Dim; ++k) {
        meld::Vec<Dim> Xp = X, Xm = X;
        Xp[k] += h;
        Xm[k] -= h;
        const double fd = (W_of(Xp, XI, d) - W_of(Xm, XI, d)) / (2 * h);
        worst = std::max(worst, std::abs(fd - grad[k]) * d);
      }
    }
    CHECK(inside > 200);
    CHECK(worst < 1e-7);

    // At the node itself the gradient is 0 (the limit), the value w(0).
    const meld::Vec<Dim> zero = meld::Vec<Dim>::Zero();
    meld::Vec<Dim> grad = meld::Vec<Dim>::Constant(7.0);
    CHECK(meld::weight_gradient<Dim>(w, zero, 0.8, grad) == w.value(0.0));
    CHECK(grad.isZero(0.0));
    // Arbitrarily close to the node it stays finite and small.
    meld::Vec<Dim> tiny = meld::Vec<Dim>::Zero();
    tiny[0] = 1e-300;
    meld::weight_gradient<Dim>(w, tiny, 0.8, grad);
    CHECK(grad.allFinite());
    CHECK(grad.norm() < 1e-280);
    // Outside the support: value and gradient 0.
    meld::Vec<Dim> far = meld::Vec<Dim>::Zero();
    far[Dim - 1] = 0.9;
    CHECK(meld::weight_gradient<Dim>(w, far, 0.8, grad) == 0.0);
    CHECK(grad.isZero(0.0));
  };
  check_dim(std::integral_constant<int, 2>{});
  check_dim(std::integral_constant<int, 3>{});
}

TEST_CASE("Gaussian rejects alpha <= 0 and non-finite alpha with meld::Error") {
  for (const double alpha :
       {0.0, -0.4, -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
        std::numeric_limits<double>::quiet_NaN()}) {
    CAPTURE(alpha);
    CHECK_THROWS_AS(meld::Gaussian({.alpha = alpha}), meld::Error);
    try {
      meld::Gaussian g({.alpha = alpha, .shifted = false});
      FAIL("no exception");
    } catch (const meld::Error& e) {
      CHECK(std::string(e.what()).find("alpha") != std::string::npos);
    }
  }
  CHECK_NOTHROW(meld::Gaussian({.alpha = 1e-3}));
  CHECK(meld::Gaussian().params().alpha == 0.4);
  CHECK(meld::Gaussian().params().shifted);
}

TEST_CASE_TEMPLATE("WeightPacket (the vectorised form) agrees with value() and slope()", T,
                   MELD_ALL_WEIGHTS) {
  const auto w = T::make();
  constexpr int L = 4;
  using P = Eigen::Array<double, L, 1>;
  double worst_w = 0.0, worst_dw = 0.0;
  for (int i = 0; i < 400; i += L) {
    P r, pw, pdw;
    for (int l = 0; l < L; ++l) r[l] = 1.3 * (i + l) / 400.0;
    if (i == 0) r.head<3>() << 0.0, 0.5, 1.0;
    meld::detail::WeightPacket<typename T::W>::eval(w, r, pw, pdw);
    for (int l = 0; l < L; ++l) {
      worst_w = std::max(worst_w, std::abs(pw[l] - w.value(r[l])));
      worst_dw = std::max(worst_dw, std::abs(pdw[l] - w.slope(r[l])));
      if (r[l] >= 1.0) {
        CHECK(pw[l] == 0.0);
        CHECK(pdw[l] == 0.0);
      }
    }
  }
  CHECK(worst_w < 1e-14);
  CHECK(worst_dw < 1e-13);
}
