#pragma once
/// @file
/// What the tensor-product cells [-1, 1]^Dim (meld::Line2, meld::Quad4, meld::Hex8) share: 2^Dim
/// corners, the multilinear shape functions of their corners, the Gauss-Legendre product rule and
/// the test for a reference point inside.

#include <meld/core/types.hpp>
#include <meld/fe/gauss.hpp>

#include <array>
#include <cstddef>

namespace meld::detail {

/// Base of a tensor-product cell model: `Model` adds `corner(c)` (each coordinate -1 or +1), its
/// faces, name and file-format ids (meld::ReferenceCell).
template <class Model, int Dim>
struct TensorCell {
  static constexpr int dim = Dim;
  static constexpr int num_corners = 1 << Dim;
  static constexpr bool tensor_product = true;

  /// `N_c = prod_k (1 + s_k xi_k) / 2` with `s = Model::corner(c)`; `dN` is `Dim x 2^Dim`, column c
  /// the gradient of N_c.
  static void shape(const Vec<Dim>& xi, Eigen::Matrix<double, num_corners, 1>& N,
                    Eigen::Matrix<double, Dim, num_corners>& dN) {
    for (int c = 0; c < num_corners; ++c) {
      const std::array<double, Dim> s = Model::corner(c);
      double f[Dim];
      for (int k = 0; k < Dim; ++k) f[k] = 0.5 * (1.0 + s[static_cast<std::size_t>(k)] * xi[k]);
      double n = 1.0;
      for (int k = 0; k < Dim; ++k) n *= f[k];
      N[c] = n;
      for (int k = 0; k < Dim; ++k) {
        double g = 0.5 * s[static_cast<std::size_t>(k)];
        for (int l = 0; l < Dim; ++l)
          if (l != k) g *= f[l];
        dN(k, c) = g;
      }
    }
  }
  /// The Gauss-Legendre product rule with `order` points per direction (meld::TensorGauss).
  static QuadratureRule<Dim> gauss(int order) { return TensorGauss<Dim>(order); }
  /// Whether `xi` lies in [-1, 1]^Dim within `tolerance`.
  static bool contains(const Vec<Dim>& xi, double tolerance) {
    return xi.cwiseAbs().maxCoeff() <= 1.0 + tolerance;
  }
};

}  // namespace meld::detail
