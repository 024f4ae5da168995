#pragma once
/// @file
/// The Dim-based names of the default cell (quad4 in 2D, hex8 in 3D): thin aliases over
/// `DefaultCell<Dim>` (fe/cells/default_cell.hpp), kept for code written before the element type
/// became a parameter of the mesh. New code names the cell and uses its own members
/// (meld::ReferenceCell: `Cell::num_corners`, `Cell::face_corners`, `Cell::shape`, ...), which
/// work for any element.

#include <meld/core/types.hpp>
#include <meld/fe/cells/default_cell.hpp>
#include <meld/fe/reference_cell.hpp>

#include <array>

namespace meld {

/// Corners of a default cell: `DefaultCell<Dim>::num_corners` (4 in 2D, 8 in 3D).
template <int Dim>
inline constexpr int corners_per_cell = DefaultCell<Dim>::num_corners;
/// Faces of a default cell: `DefaultCell<Dim>::num_faces` (4 edges in 2D, 6 quadrilaterals in 3D).
template <int Dim>
inline constexpr int faces_per_cell = DefaultCell<Dim>::num_faces;
/// Corners of a face of a default cell: `DefaultCell<Dim>::Face::num_corners` (2 in 2D, 4 in 3D).
template <int Dim>
inline constexpr int corners_per_face = DefaultCell<Dim>::Face::num_corners;

/// Node ids of one default cell: `CornerNodes<DefaultCell<Dim>>`, in VTK / Gmsh order.
template <int Dim>
using CellNodes = CornerNodes<DefaultCell<Dim>>;

/// Reference coordinates (each -1 or +1) of corner `c` of the default cell:
/// `DefaultCell<Dim>::corner(c)` as integers.
template <int Dim>
constexpr std::array<int, Dim> reference_corner(int c) {
  const auto x = DefaultCell<Dim>::corner(c);
  std::array<int, Dim> s{};
  for (std::size_t k = 0; k < static_cast<std::size_t>(Dim); ++k) s[k] = static_cast<int>(x[k]);
  return s;
}

/// Local corners of face `f` of the default cell, counter-clockwise seen from outside:
/// `DefaultCell<Dim>::face_corners(f)`. Face `f` lies at `xi_(f/2) = (f % 2 ? +1 : -1)`.
template <int Dim>
constexpr std::array<int, corners_per_face<Dim>> face_corners(int f) {
  return DefaultCell<Dim>::face_corners(f);
}

/// Shape functions of the default cell at `xi`: `DefaultCell<Dim>::shape(xi, N, dN)`, `N` (2^Dim)
/// and `dN/dxi` (`Dim x 2^Dim`, column c is the gradient of N_c).
template <int Dim>
void reference_shape(const Vec<Dim>& xi, Eigen::Matrix<double, corners_per_cell<Dim>, 1>& N,
                     Eigen::Matrix<double, Dim, corners_per_cell<Dim>>& dN) {
  DefaultCell<Dim>::shape(xi, N, dN);
}

}  // namespace meld
