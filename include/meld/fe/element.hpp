#pragma once
/// @file
/// Isoparametric kinematics of a cell in the reference configuration: shape functions and their
/// gradients with respect to the reference coordinates X, computed once per discretisation
/// (total Lagrangian). Any meld::ReferenceCell; quad4 / hex8 by default.

#include <meld/core/types.hpp>
#include <meld/fe/cells/default_cell.hpp>
#include <meld/fe/reference_cell.hpp>

#include <Eigen/LU>

namespace meld {

/// Corner coordinates of a cell, `Dim x Cell::num_corners`.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
using CellCoordinates = Eigen::Matrix<double, Dim, Cell::num_corners>;

/// Shape functions of a cell at the reference point `xi`:
/// `N` (`num_corners`), `dN/dX` (`Dim x num_corners`, column a = grad_X N_a) and
/// `det J = det(dX/dxi)`. Returns `det J`; the gradients are meaningful only when it is positive.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
double cell_shape_gradients(const CellCoordinates<Dim, Cell>& Xe, const Vec<Dim>& xi, ShapeVector<Cell>& N,
                            ShapeGradients<Cell>& dNdX) {
  static_assert(Cell::dim == Dim, "cell_shape_gradients: the cell's dimension must be the mesh's");
  ShapeGradients<Cell> dNdxi;
  Cell::shape(xi, N, dNdxi);
  const Mat<Dim> J = Xe * dNdxi.transpose();  // J_ij = dX_i / dxi_j
  const double detJ = J.determinant();
  // grad_X N = J^{-T} grad_xi N
  dNdX = J.transpose().inverse() * dNdxi;
  return detJ;
}

/// Map a reference point of a cell to its reference-configuration position.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
Vec<Dim> cell_map(const CellCoordinates<Dim, Cell>& Xe, const Vec<Dim>& xi) {
  ShapeVector<Cell> N;
  ShapeGradients<Cell> dN;
  Cell::shape(xi, N, dN);
  return Xe * N;
}

}  // namespace meld
