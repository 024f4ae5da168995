#pragma once
/// @file
/// Point location in a mesh: which cell contains a reference position, and where in the cell
/// (the inverse of the isoparametric map). Used for displacements at arbitrary points, for probing
/// the far side of a face (EFG zone boundaries after refinement) and by the examples. Any
/// meld::ReferenceCell.

#include <meld/core/types.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/mesh.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <utility>
#include <vector>

namespace meld {

/// Reference coordinates `xi` of `x` in the cell with corners `Xe` (Newton on the isoparametric
/// map from the cell's centre); false if Newton does not converge (far outside, or a degenerate
/// cell).
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
bool inverse_map(const Eigen::Matrix<double, Dim, Cell::num_corners>& Xe, const Vec<Dim>& x, Vec<Dim>& xi) {
  xi = reference_centre<Cell>();
  ShapeVector<Cell> N;
  ShapeGradients<Cell> dN;
  for (int it = 0; it < 30; ++it) {
    Cell::shape(xi, N, dN);
    const Vec<Dim> r = Xe * N - x;
    const Mat<Dim> J = Xe * dN.transpose();
    const Vec<Dim> dxi = J.partialPivLu().solve(r);
    xi -= dxi;
    if (!xi.allFinite() || xi.cwiseAbs().maxCoeff() > 10.0) return false;
    if (dxi.norm() < 1e-13) return true;
  }
  return false;
}

/// Finds the cell that contains a point. Cells are searched by the distance of their centroids;
/// a point inside cell c lies within c's circumradius of its centroid, so a radius search with the
/// largest circumradius finds it whatever the grading.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
class CellLocator {
 public:
  explicit CellLocator(const Mesh<Dim, Cell>& mesh) : mesh_(&mesh) {
    PointMatrix<Dim> C(Dim, mesh.num_cells());
    for (Index c = 0; c < mesh.num_cells(); ++c) {
      const auto Xe = mesh.cell_coordinates(c);
      C.col(c) = Xe.rowwise().mean();
      for (int a = 0; a < Cell::num_corners; ++a)
        max_radius_ = std::max(max_radius_, (Xe.col(a) - C.col(c)).norm());
    }
    tree_.build(std::move(C));
  }

  /// The cell containing `x` (Cell::contains with `tolerance`) and `xi` there, or
  /// `{-1, 0}`. Among several (a point on a shared face) the one with the nearest centroid.
  std::pair<Index, Vec<Dim>> locate(const Vec<Dim>& x, double tolerance = 1e-9) const {
    std::vector<Neighbour> near;
    tree_.nearest(x, static_cast<int>(std::min<Index>(16, mesh_->num_cells())), near);
    if (auto hit = first_containing(near, x, tolerance); hit.first >= 0) return hit;
    tree_.radius_query(x, max_radius_ * (1.0 + 1e-9), near);
    std::sort(near.begin(), near.end(), [](const Neighbour& a, const Neighbour& b) {
      return a.dist2 < b.dist2 || (a.dist2 == b.dist2 && a.index < b.index);
    });
    return first_containing(near, x, tolerance);
  }

 private:
  std::pair<Index, Vec<Dim>> first_containing(const std::vector<Neighbour>& near, const Vec<Dim>& x,
                                              double tolerance) const {
    Vec<Dim> xi;
    for (const auto& h : near)
      if (inverse_map<Dim, Cell>(mesh_->cell_coordinates(h.index), x, xi) && Cell::contains(xi, tolerance))
        return {h.index, xi};
    return {-1, Vec<Dim>::Zero()};
  }

  const Mesh<Dim, Cell>* mesh_;
  KdTree<Dim> tree_;
  double max_radius_ = 0.0;
};

}  // namespace meld
