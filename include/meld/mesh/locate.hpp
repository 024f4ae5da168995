#pragma once
/// @file
/// Point location in a mesh: which cell contains a reference position, and where in the cell
/// (the inverse of the isoparametric map). Used for displacements at arbitrary points, for probing
/// the far side of a face (EFG zone boundaries after refinement) and by the examples.

#include <meld/core/types.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/reference_cell.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <utility>
#include <vector>

namespace meld {

/// Reference coordinates `xi` of `x` in the cell with corners `Xe` (Newton on the isoparametric
/// map); false if Newton does not converge (far outside, or a degenerate cell).
template <int Dim>
bool inverse_map(const Eigen::Matrix<double, Dim, corners_per_cell<Dim>>& Xe, const Vec<Dim>& x,
                 Vec<Dim>& xi) {
  xi.setZero();
  Eigen::Matrix<double, corners_per_cell<Dim>, 1> N;
  Eigen::Matrix<double, Dim, corners_per_cell<Dim>> dN;
  for (int it = 0; it < 30; ++it) {
    reference_shape<Dim>(xi, N, dN);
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
template <int Dim>
class CellLocator {
 public:
  explicit CellLocator(const Mesh<Dim>& mesh) : mesh_(&mesh) {
    PointMatrix<Dim> C(Dim, mesh.num_cells());
    for (Index c = 0; c < mesh.num_cells(); ++c) {
      const auto Xe = mesh.cell_coordinates(c);
      C.col(c) = Xe.rowwise().mean();
      for (int a = 0; a < corners_per_cell<Dim>; ++a)
        max_radius_ = std::max(max_radius_, (Xe.col(a) - C.col(c)).norm());
    }
    tree_.build(std::move(C));
  }

  /// The cell containing `x` (reference coordinates within `1 + tolerance`) and `xi` there, or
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
      if (inverse_map<Dim>(mesh_->cell_coordinates(h.index), x, xi) &&
          xi.cwiseAbs().maxCoeff() <= 1.0 + tolerance)
        return {h.index, xi};
    return {-1, Vec<Dim>::Zero()};
  }

  const Mesh<Dim>* mesh_;
  KdTree<Dim> tree_;
  double max_radius_ = 0.0;
};

}  // namespace meld
