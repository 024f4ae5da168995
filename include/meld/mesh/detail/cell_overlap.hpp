#pragma once
/// @file
/// Overlapping cells of a mesh (Mesh::validate): pairs of cells whose interiors intersect. Bounding
/// boxes over a kd-tree of the cell centroids give the candidate pairs, then a separating-axis test
/// on the cells' corners decides.

#include <meld/core/types.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/geometry/kdtree.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <utility>
#include <vector>

namespace meld::detail {

/// The edges of a cell type, as pairs of local corners (read from its faces' corner cycles).
template <ReferenceCell Cell>
std::vector<std::array<int, 2>> cell_edges() {
  std::vector<std::array<int, 2>> edges;
  for (int f = 0; f < Cell::num_faces; ++f) {
    const auto fc = Cell::face_corners(f);
    const int m = static_cast<int>(fc.size());
    for (int i = 0; i < m; ++i) {
      if (m == 2 && i == 1) break;  // a 2D face is itself one edge
      std::array<int, 2> e{fc[i], fc[(i + 1) % m]};
      if (e[0] > e[1]) std::swap(e[0], e[1]);
      if (std::find(edges.begin(), edges.end(), e) == edges.end()) edges.push_back(e);
    }
  }
  return edges;
}

/// Outward-or-inward unit normal of face `f` of a cell with corners `Xe` (the direction does not
/// matter to a separating-axis test): the edge normal in 2D, Newell's normal in 3D. Also the face's
/// warp: the largest distance of its corners from the plane of that normal through their mean.
template <int Dim, ReferenceCell Cell>
Vec<Dim> face_normal(const Eigen::Matrix<double, Dim, Cell::num_corners>& Xe, int f, double& warp) {
  const auto fc = Cell::face_corners(f);
  const int m = static_cast<int>(fc.size());
  Vec<Dim> n;
  if constexpr (Dim == 2) {
    const Vec<2> t = Xe.col(fc[1]) - Xe.col(fc[0]);
    n = Vec<2>(t[1], -t[0]);
  } else {
    n.setZero();
    for (int i = 0; i < m; ++i) n += Vec<3>(Xe.col(fc[i])).cross(Vec<3>(Xe.col(fc[(i + 1) % m])));
  }
  const double len = n.norm();
  warp = 0.0;
  if (!(len > 0.0)) return Vec<Dim>::Zero();
  n /= len;
  double mean = 0.0;
  for (int i = 0; i < m; ++i) mean += n.dot(Xe.col(fc[i]));
  mean /= m;
  for (int i = 0; i < m; ++i) warp = std::max(warp, std::abs(n.dot(Xe.col(fc[i])) - mean));
  return n;
}

/// True when the projections of the corners of `A` and `B` on the unit axis `u` are apart, or
/// overlap by no more than `band`.
template <int Dim, int NC>
bool separated_along(const Eigen::Matrix<double, Dim, NC>& A, const Eigen::Matrix<double, Dim, NC>& B,
                     const Vec<Dim>& u, double band) {
  const auto pa = (u.transpose() * A).eval(), pb = (u.transpose() * B).eval();
  return pa.maxCoeff() <= pb.minCoeff() + band || pb.maxCoeff() <= pa.minCoeff() + band;
}

/// The first pair of cells (lower index first, pairs ordered by their first cell) whose interiors
/// intersect by more than `relative_tolerance` times the smaller cell's size, or nothing.
///
/// The test is the separating-axis theorem on the cells' corners: two convex polytopes have
/// disjoint interiors exactly when their projections on one of the face normals of either, or
/// (3D) on a cross product of an edge of each, overlap by no more than zero. It is exact for
/// convex cells (every valid quad4 and tet4, a hex8 with planar faces); a hex8 whose faces are
/// warped is its convex hull minus at most its warp, so the band of each pair is widened by the
/// two cells' warps: cells that share a warped face are not reported, an overlap deeper than the
/// warp is. Candidate pairs are cells whose bounding boxes overlap by more than the band, found by
/// a kd-tree radius query around each centroid; cells of an axis-aligned grid only touch and are
/// never tested further.
template <int Dim, ReferenceCell Cell>
std::optional<std::pair<Index, Index>> find_overlapping_cells(const PointMatrix<Dim>& nodes,
                                                              const std::vector<CornerNodes<Cell>>& cells,
                                                              double relative_tolerance = 1e-9) {
  using Corners = Eigen::Matrix<double, Dim, Cell::num_corners>;
  const auto n = static_cast<Index>(cells.size());
  if (n < 2) return std::nullopt;
  std::vector<Corners> X(static_cast<std::size_t>(n));
  std::vector<std::array<Vec<Dim>, Cell::num_faces>> normals(static_cast<std::size_t>(n));
  std::vector<double> warp(static_cast<std::size_t>(n), 0.0), size(static_cast<std::size_t>(n)),
      reach(static_cast<std::size_t>(n));
  std::vector<Vec<Dim>> lo(static_cast<std::size_t>(n)), hi(static_cast<std::size_t>(n));
  PointMatrix<Dim> centres(Dim, n);
  double max_reach = 0.0;
  for (Index e = 0; e < n; ++e) {
    const auto k = static_cast<std::size_t>(e);
    for (int a = 0; a < Cell::num_corners; ++a)
      X[k].col(a) = nodes.col(cells[k][static_cast<std::size_t>(a)]);
    lo[k] = X[k].rowwise().minCoeff();
    hi[k] = X[k].rowwise().maxCoeff();
    size[k] = (hi[k] - lo[k]).maxCoeff();
    centres.col(e) = 0.5 * (lo[k] + hi[k]);
    reach[k] = 0.5 * (hi[k] - lo[k]).norm();
    max_reach = std::max(max_reach, reach[k]);
    for (int f = 0; f < Cell::num_faces; ++f) {
      double w = 0.0;
      normals[k][static_cast<std::size_t>(f)] = face_normal<Dim, Cell>(X[k], f, w);
      warp[k] = std::max(warp[k], w);
    }
  }
  const auto edges = cell_edges<Cell>();
  const KdTree<Dim> tree(centres);
  std::vector<Neighbour> hits;
  for (Index e = 0; e < n; ++e) {
    const auto ke = static_cast<std::size_t>(e);
    tree.radius_query(centres.col(e), (reach[ke] + max_reach) * (1.0 + 1e-12), hits);
    std::sort(hits.begin(), hits.end(), Neighbour::by_index);
    for (const Neighbour& h : hits) {
      const Index f = h.index;
      if (f <= e) continue;
      const auto kf = static_cast<std::size_t>(f);
      const double band = relative_tolerance * std::min(size[ke], size[kf]) + warp[ke] + warp[kf];
      if (((hi[ke].array() - lo[kf].array()).min(hi[kf].array() - lo[ke].array()) <= band).any()) continue;
      bool apart = false;
      for (int a = 0; a < Cell::num_faces && !apart; ++a) {
        const auto fa = static_cast<std::size_t>(a);
        apart =
            (normals[ke][fa].squaredNorm() > 0.0 && separated_along(X[ke], X[kf], normals[ke][fa], band)) ||
            (normals[kf][fa].squaredNorm() > 0.0 && separated_along(X[ke], X[kf], normals[kf][fa], band));
      }
      if constexpr (Dim == 3) {
        for (std::size_t i = 0; i < edges.size() && !apart; ++i)
          for (std::size_t j = 0; j < edges.size() && !apart; ++j) {
            const Vec<3> ta = X[ke].col(edges[i][1]) - X[ke].col(edges[i][0]);
            const Vec<3> tb = X[kf].col(edges[j][1]) - X[kf].col(edges[j][0]);
            Vec<3> u = ta.cross(tb);
            const double len = u.norm();
            if (!(len > 1e-12 * ta.norm() * tb.norm())) continue;  // parallel edges: no new axis
            apart = separated_along(X[ke], X[kf], Vec<3>(u / len), band);
          }
      }
      if (!apart) return std::pair<Index, Index>{e, f};
    }
  }
  return std::nullopt;
}

}  // namespace meld::detail
