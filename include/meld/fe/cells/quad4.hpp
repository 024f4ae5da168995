#pragma once
/// @file
/// The four-node quadrilateral [-1, 1]^2 (bilinear), the default cell of a 2D mesh.

#include <meld/fe/cells/line2.hpp>
#include <meld/fe/cells/tensor_cell.hpp>
#include <meld/fe/reference_cell.hpp>

namespace meld {

/// Bilinear quadrilateral on [-1, 1]^2 (VTK_QUAD, Gmsh type 3). Corners counter-clockwise from
/// (-1, -1). Face `f` (an edge) lies at `xi_(f/2) = (f % 2 ? +1 : -1)`: x-, x+, y-, y+.
struct Quad4 : detail::TensorCell<Quad4, 2> {
  static constexpr const char* name = "quad4";
  static constexpr int vtk_type = 9;
  static constexpr int gmsh_type = 3;
  static constexpr int num_faces = 4;
  using Face = Line2;

  static constexpr std::array<double, 2> corner(int c) {
    constexpr double x[4] = {-1, 1, 1, -1}, y[4] = {-1, -1, 1, 1};
    return {x[c], y[c]};
  }
  static constexpr std::array<int, 2> face_corners(int f) {
    constexpr int t[4][2] = {{3, 0}, {1, 2}, {0, 1}, {2, 3}};
    return {t[f][0], t[f][1]};
  }
};

static_assert(TensorProductCell<Quad4>);

}  // namespace meld
