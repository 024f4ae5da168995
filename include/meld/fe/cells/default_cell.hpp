#pragma once
/// @file
/// The cell a `Mesh<Dim>` has when none is named: quad4 in 2D, hex8 in 3D.

#include <meld/fe/cells/hex8.hpp>
#include <meld/fe/cells/quad4.hpp>

#include <type_traits>

namespace meld {

/// meld::Quad4 for `Dim == 2`, meld::Hex8 for `Dim == 3`.
template <int Dim>
using DefaultCell = std::conditional_t<Dim == 2, Quad4, Hex8>;

}  // namespace meld
