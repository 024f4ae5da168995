#pragma once
/// @file
/// Quadrature rules on reference cells: Gauss-Legendre rules on [-1, 1] and their tensor products
/// on [-1, 1]^Dim.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>

#include <array>
#include <cmath>
#include <numbers>
#include <vector>

namespace meld {

/// Points and weights of an n-point Gauss-Legendre rule on [-1, 1] (exact for degree 2n - 1).
struct GaussRule1D {
  std::vector<double> points, weights;
};

/// n-point Gauss-Legendre rule, n >= 1, by Newton iteration on the Legendre polynomial.
inline GaussRule1D gauss_legendre(int n) {
  if (n < 1 || n > 64) raise("gauss_legendre: order must be 1..64, got ", n);
  GaussRule1D r;
  r.points.resize(static_cast<std::size_t>(n));
  r.weights.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    double x = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5));  // Tricomi's initial guess
    // Legendre P_n(x) and its derivative by the three-term recurrence.
    auto legendre = [n](double t, double& dpn) {
      double p0 = 1.0, p1 = t;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * t * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      const double pn = n == 1 ? t : p1, pnm1 = n == 1 ? 1.0 : p0;
      dpn = n * (t * pn - pnm1) / (t * t - 1.0);
      return pn;
    };
    double dp = 1.0;
    for (int it = 0; it < 100; ++it) {
      const double dx = legendre(x, dp) / dp;
      x -= dx;
      if (std::abs(dx) < 1e-16) break;
    }
    legendre(x, dp);
    r.points[static_cast<std::size_t>(n - 1 - i)] = x;
    r.weights[static_cast<std::size_t>(n - 1 - i)] = 2.0 / ((1.0 - x * x) * dp * dp);
  }
  return r;
}

/// A quadrature rule on a reference cell of dimension `Dim`: `sum_q weights[q] f(points[q])`
/// approximates the integral of `f` over the cell (what a meld::ReferenceCell's `gauss` returns).
template <int Dim>
struct QuadratureRule {
  std::vector<Vec<Dim>> points;
  std::vector<double> weights;
  int size() const { return static_cast<int>(points.size()); }
};

/// Tensor-product Gauss rule on [-1, 1]^Dim with `n` points per direction; points ordered with the
/// first coordinate fastest.
template <int Dim>
struct TensorGauss : QuadratureRule<Dim> {
  explicit TensorGauss(int n) {
    auto& x = this->points;
    auto& w_q = this->weights;
    const auto g = gauss_legendre(n);
    int total = 1;
    for (int k = 0; k < Dim; ++k) total *= n;
    x.resize(static_cast<std::size_t>(total));
    w_q.resize(static_cast<std::size_t>(total));
    for (int q = 0; q < total; ++q) {
      int r = q;
      double w = 1.0;
      for (int k = 0; k < Dim; ++k) {
        const auto i = static_cast<std::size_t>(r % n);
        x[static_cast<std::size_t>(q)][k] = g.points[i];
        w *= g.weights[i];
        r /= n;
      }
      w_q[static_cast<std::size_t>(q)] = w;
    }
  }
};

}  // namespace meld
