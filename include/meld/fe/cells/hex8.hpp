#pragma once
/// @file
/// The eight-node hexahedron [-1, 1]^3 (trilinear), the default cell of a 3D mesh.

#include <meld/fe/cells/quad4.hpp>
#include <meld/fe/cells/tensor_cell.hpp>
#include <meld/fe/reference_cell.hpp>

namespace meld {

/// Trilinear hexahedron on [-1, 1]^3 (VTK_HEXAHEDRON, Gmsh type 5). Corners counter-clockwise
/// around the bottom (z = -1), then the top. Face `f` lies at `xi_(f/2) = (f % 2 ? +1 : -1)`:
/// x-, x+, y-, y+, z-, z+, its corners counter-clockwise seen from outside.
struct Hex8 : detail::TensorCell<Hex8, 3> {
  static constexpr const char* name = "hex8";
  static constexpr int vtk_type = 12;
  static constexpr int gmsh_type = 5;
  static constexpr int num_faces = 6;
  using Face = Quad4;

  static constexpr std::array<double, 3> corner(int c) {
    constexpr double x[8] = {-1, 1, 1, -1, -1, 1, 1, -1};
    constexpr double y[8] = {-1, -1, 1, 1, -1, -1, 1, 1};
    constexpr double z[8] = {-1, -1, -1, -1, 1, 1, 1, 1};
    return {x[c], y[c], z[c]};
  }
  static constexpr std::array<int, 4> face_corners(int f) {
    constexpr int t[6][4] = {{0, 4, 7, 3}, {1, 2, 6, 5}, {0, 1, 5, 4},
                             {3, 7, 6, 2}, {0, 3, 2, 1}, {4, 5, 6, 7}};
    return {t[f][0], t[f][1], t[f][2], t[f][3]};
  }
};

static_assert(TensorProductCell<Hex8>);

}  // namespace meld
