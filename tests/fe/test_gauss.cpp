#include <meld/fe/gauss.hpp>

#include <doctest/doctest.h>

#include <cmath>

TEST_CASE("Gauss-Legendre rules integrate polynomials of degree 2n-1 exactly and no more") {
  for (int n = 1; n <= 10; ++n) {
    const auto g = meld::gauss_legendre(n);
    for (int p = 0; p <= 2 * n; ++p) {
      double q = 0.0;
      for (int i = 0; i < n; ++i) q += g.weights[i] * std::pow(g.points[i], p);
      const double exact = (p % 2) ? 0.0 : 2.0 / (p + 1);
      if (p <= 2 * n - 1)
        CHECK(q == doctest::Approx(exact).epsilon(1e-14));
      else
        CHECK(std::abs(q - exact) > 1e-6);  // degree 2n is not integrated exactly
    }
    for (int i = 1; i < n; ++i) CHECK(g.points[i] > g.points[i - 1]);
  }
  CHECK_THROWS_AS(meld::gauss_legendre(0), meld::Error);
}

TEST_CASE("tensor Gauss rule on the cube integrates x^a y^b z^c") {
  const meld::TensorGauss<3> g(3);
  REQUIRE(g.size() == 27);
  for (int a = 0; a <= 5; ++a)
    for (int b = 0; b <= 5; ++b)
      for (int c = 0; c <= 5; ++c) {
        double q = 0.0;
        for (int i = 0; i < g.size(); ++i)
          q += g.weights[i] * std::pow(g.points[i][0], a) * std::pow(g.points[i][1], b) *
               std::pow(g.points[i][2], c);
        auto m = [](int p) { return (p % 2) ? 0.0 : 2.0 / (p + 1); };
        CHECK(q == doctest::Approx(m(a) * m(b) * m(c)).epsilon(1e-14));
      }
}
