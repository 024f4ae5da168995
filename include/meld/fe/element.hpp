#pragma once
/// @file
/// Isoparametric quad4 / hex8 kinematics in the reference configuration: shape functions and
/// their gradients with respect to the reference coordinates X, computed once per discretisation
/// (total Lagrangian).

#include <meld/core/types.hpp>
#include <meld/mesh/reference_cell.hpp>

#include <Eigen/LU>

namespace meld {

/// Corner coordinates of a cell, `Dim x 2^Dim`.
template <int Dim>
using CellCoordinates = Eigen::Matrix<double, Dim, corners_per_cell<Dim>>;

/// Shape functions of a cell at the reference point `xi`:
/// `N` (2^Dim), `dN/dX` (`Dim x 2^Dim`, column a = grad_X N_a) and `det J = det(dX/dxi)`.
/// Returns `det J`; the gradients are meaningful only when it is positive.
template <int Dim>
double cell_shape_gradients(const CellCoordinates<Dim>& Xe, const Vec<Dim>& xi,
                            Eigen::Matrix<double, corners_per_cell<Dim>, 1>& N,
                            Eigen::Matrix<double, Dim, corners_per_cell<Dim>>& dNdX) {
  Eigen::Matrix<double, Dim, corners_per_cell<Dim>> dNdxi;
  reference_shape<Dim>(xi, N, dNdxi);
  const Mat<Dim> J = Xe * dNdxi.transpose();  // J_ij = dX_i / dxi_j
  const double detJ = J.determinant();
  // grad_X N = J^{-T} grad_xi N
  dNdX = J.transpose().inverse() * dNdxi;
  return detJ;
}

/// Map a reference point of a cell to its reference-configuration position.
template <int Dim>
Vec<Dim> cell_map(const CellCoordinates<Dim>& Xe, const Vec<Dim>& xi) {
  Eigen::Matrix<double, corners_per_cell<Dim>, 1> N;
  Eigen::Matrix<double, Dim, corners_per_cell<Dim>> dN;
  reference_shape<Dim>(xi, N, dN);
  return Xe * N;
}

}  // namespace meld
