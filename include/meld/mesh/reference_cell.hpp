#pragma once
/// @file
/// The reference quadrilateral / hexahedron [-1, 1]^Dim: corner numbering (VTK and Gmsh order),
/// local faces, and the trilinear (bilinear) shape functions.

#include <meld/core/types.hpp>

#include <array>

namespace meld {

/// Corners of a cell: 4 (quad4) in 2D, 8 (hex8) in 3D.
template <int Dim>
inline constexpr int corners_per_cell = 1 << Dim;
/// Faces of a cell: 4 edges in 2D, 6 quadrilaterals in 3D.
template <int Dim>
inline constexpr int faces_per_cell = 2 * Dim;
/// Corners of a face: 2 in 2D, 4 in 3D.
template <int Dim>
inline constexpr int corners_per_face = 1 << (Dim - 1);

/// Node ids of one cell, in VTK / Gmsh order: counter-clockwise bottom (z = -1) then top.
template <int Dim>
using CellNodes = std::array<Index, corners_per_cell<Dim>>;

/// Reference coordinates (each -1 or +1) of corner `c` in VTK order.
template <int Dim>
constexpr std::array<int, Dim> reference_corner(int c) {
  constexpr int x[8] = {-1, 1, 1, -1, -1, 1, 1, -1};
  constexpr int y[8] = {-1, -1, 1, 1, -1, -1, 1, 1};
  constexpr int z[8] = {-1, -1, -1, -1, 1, 1, 1, 1};
  if constexpr (Dim == 2)
    return {x[c], y[c]};
  else
    return {x[c], y[c], z[c]};
}

/// Local corners of face `f`. Face `f` lies at reference coordinate `xi_(f/2) = (f % 2 ? +1 : -1)`;
/// corners are ordered counter-clockwise seen from outside (outward normal by the right-hand rule).
template <int Dim>
constexpr std::array<int, corners_per_face<Dim>> face_corners(int f) {
  if constexpr (Dim == 2) {
    constexpr int t[4][2] = {{3, 0}, {1, 2}, {0, 1}, {2, 3}};
    return {t[f][0], t[f][1]};
  } else {
    constexpr int t[6][4] = {{0, 4, 7, 3}, {1, 2, 6, 5}, {0, 1, 5, 4},
                             {3, 7, 6, 2}, {0, 3, 2, 1}, {4, 5, 6, 7}};
    return {t[f][0], t[f][1], t[f][2], t[f][3]};
  }
}

/// Trilinear (bilinear) shape functions at reference point `xi`: `N` (2^Dim) and `dN/dxi`
/// (`Dim x 2^Dim`, column c is the gradient of N_c).
template <int Dim>
void reference_shape(const Vec<Dim>& xi, Eigen::Matrix<double, corners_per_cell<Dim>, 1>& N,
                     Eigen::Matrix<double, Dim, corners_per_cell<Dim>>& dN) {
  for (int c = 0; c < corners_per_cell<Dim>; ++c) {
    const auto s = reference_corner<Dim>(c);
    double f[Dim];
    for (int k = 0; k < Dim; ++k) f[k] = 0.5 * (1.0 + s[k] * xi[k]);
    double n = 1.0;
    for (int k = 0; k < Dim; ++k) n *= f[k];
    N[c] = n;
    for (int k = 0; k < Dim; ++k) {
      double g = 0.5 * s[k];
      for (int l = 0; l < Dim; ++l)
        if (l != k) g *= f[l];
      dN(k, c) = g;
    }
  }
}

}  // namespace meld
