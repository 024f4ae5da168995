#pragma once
/// @file
/// Basic vocabulary types shared by every part of meld.

#include <Eigen/Core>
#include <cstdint>

namespace meld {

/// Index type for nodes, elements, integration points and degrees of freedom.
using Index = std::int64_t;

/// Fixed-size column vector in `Dim` dimensions (a point or a direction).
template <int Dim>
using Vec = Eigen::Matrix<double, Dim, 1>;

/// Fixed-size `Dim x Dim` matrix (a deformation gradient, a stress, a moment matrix).
template <int Dim>
using Mat = Eigen::Matrix<double, Dim, Dim>;

/// A set of points stored column-wise: `Dim x n`, column `a` is point `a`.
template <int Dim>
using PointMatrix = Eigen::Matrix<double, Dim, Eigen::Dynamic>;

/// Dimensions meld supports.
template <int Dim>
inline constexpr bool is_supported_dim = (Dim == 2 || Dim == 3);

}  // namespace meld
