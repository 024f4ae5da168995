#pragma once
/// @file
/// The two-node line [-1, 1]: the face of a meld::Quad4.

#include <meld/fe/cells/tensor_cell.hpp>
#include <meld/fe/reference_cell.hpp>

namespace meld {

/// Two-node line on [-1, 1], corners at -1 and +1 (VTK_LINE, Gmsh type 1).
struct Line2 : detail::TensorCell<Line2, 1> {
  static constexpr const char* name = "line2";
  static constexpr int vtk_type = 3;
  static constexpr int gmsh_type = 1;

  static constexpr std::array<double, 1> corner(int c) { return {c == 0 ? -1.0 : 1.0}; }
};

static_assert(ReferenceShape<Line2>);

}  // namespace meld
