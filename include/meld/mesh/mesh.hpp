#pragma once
/// @file
/// Meshes of one cell type (a meld::ReferenceCell: hex8 in 3D and quad4 in 2D by default) with named
/// node, face and cell sets, and their validation.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/fe/cells/default_cell.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/detail/cell_overlap.hpp>
#include <meld/mesh/reference_cell.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <string>
#include <vector>

namespace meld {

/// One face of one cell: the cell index and the local face number (see ReferenceCell::face_corners).
struct CellFace {
  Index cell;
  int face;
  friend bool operator==(const CellFace&, const CellFace&) = default;
  friend auto operator<=>(const CellFace&, const CellFace&) = default;
};

/// A mesh of cells of type `Cell` (quad4 in 2D, hex8 in 3D unless named).
///
/// `nodes` is `Dim x n_nodes`; `cells[e]` lists the corner node ids of cell `e` in the cell's
/// corner order (VTK order).
/// `cell_ids[e]` is the id a user knows the cell by (the Gmsh element tag when read from a file,
/// otherwise `e`), used in every error message. Named sets: node sets (sorted, unique node ids),
/// face sets (boundary faces) and cell sets (e.g. Gmsh physical volumes).
/// @tparam Dim 2 or 3
/// @tparam Cell a meld::ReferenceCell of dimension Dim
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
struct Mesh {
  static_assert(is_supported_dim<Dim>, "meld::Mesh: Dim must be 2 or 3");
  static_assert(Cell::dim == Dim, "meld::Mesh: the cell type's dimension must be the mesh's");

  /// The element type of every cell.
  using CellType = Cell;

  PointMatrix<Dim> nodes;
  std::vector<CornerNodes<Cell>> cells;
  std::vector<Index> cell_ids;
  std::map<std::string, std::vector<Index>> node_sets;
  std::map<std::string, std::vector<CellFace>> face_sets;
  std::map<std::string, std::vector<Index>> cell_sets;

  Index num_nodes() const { return static_cast<Index>(nodes.cols()); }
  Index num_cells() const { return static_cast<Index>(cells.size()); }
  /// The id of cell `e` as the user knows it.
  Index cell_id(Index e) const { return cell_ids.empty() ? e : cell_ids[static_cast<std::size_t>(e)]; }

  /// Positions of the corners of cell `e`, `Dim x Cell::num_corners`.
  Eigen::Matrix<double, Dim, Cell::num_corners> cell_coordinates(Index e) const {
    Eigen::Matrix<double, Dim, Cell::num_corners> Xe;
    const auto& c = cells[static_cast<std::size_t>(e)];
    for (int a = 0; a < Cell::num_corners; ++a) Xe.col(a) = nodes.col(c[static_cast<std::size_t>(a)]);
    return Xe;
  }
  /// The mean of the corners of cell `e`.
  Vec<Dim> centroid(Index e) const { return cell_coordinates(e).rowwise().mean(); }
  /// Node ids of face `cf`'s corners, in the face's outward order (Cell::face_corners).
  std::array<Index, Cell::Face::num_corners> face_nodes(const CellFace& cf) const {
    std::array<Index, Cell::Face::num_corners> ids;
    const auto fc = Cell::face_corners(cf.face);
    for (std::size_t a = 0; a < ids.size(); ++a)
      ids[a] = cells[static_cast<std::size_t>(cf.cell)][static_cast<std::size_t>(fc[a])];
    return ids;
  }

  /// Node set by name; raises meld::Error listing the known names if there is none.
  const std::vector<Index>& node_set(const std::string& name) const {
    const auto it = node_sets.find(name);
    if (it == node_sets.end()) raise("mesh has no node set '", name, "' (known: ", set_names(node_sets), ")");
    return it->second;
  }
  /// Face set by name; raises meld::Error listing the known names if there is none.
  const std::vector<CellFace>& face_set(const std::string& name) const {
    const auto it = face_sets.find(name);
    if (it == face_sets.end()) raise("mesh has no face set '", name, "' (known: ", set_names(face_sets), ")");
    return it->second;
  }
  /// The nodes of the faces of a face set, sorted and unique.
  std::vector<Index> face_set_nodes(const std::string& name) const {
    std::vector<Index> out;
    for (const auto& cf : face_set(name))
      for (Index I : face_nodes(cf)) out.push_back(I);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }
  /// Define node set `name` from the nodes of face set `name` (replacing any previous one).
  void node_set_from_faces(const std::string& name) { node_sets[name] = face_set_nodes(name); }

  /// Check the mesh; raises meld::Error naming the first problem found:
  /// dangling node ids, repeated corners (degenerate cell), duplicated cells (same corner set),
  /// inverted or degenerate cells (the Jacobian determinant at a corner or the centre is not
  /// positive, relative to the cell's size), coincident nodes, overlapping cells (interiors that
  /// intersect, distinct nodes or not: detail::find_overlapping_cells), non-finite coordinates,
  /// face and node sets that refer to missing cells or nodes.
  void validate(double coincidence_tolerance = 1e-10) const;

 private:
  template <class M>
  static std::string set_names(const M& m) {
    std::string s;
    for (const auto& [k, v] : m) s += (s.empty() ? "" : ", ") + k;
    return s.empty() ? std::string("none") : s;
  }
};

/// Jacobian determinant of the isoparametric map of a cell at reference point `xi`.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
double jacobian_determinant(const Eigen::Matrix<double, Dim, Cell::num_corners>& Xe, const Vec<Dim>& xi) {
  ShapeVector<Cell> N;
  ShapeGradients<Cell> dN;
  Cell::shape(xi, N, dN);
  const Mat<Dim> J = Xe * dN.transpose();  // J_ij = dX_i / dxi_j
  return J.determinant();
}

template <int Dim, ReferenceCell Cell>
void Mesh<Dim, Cell>::validate(double coincidence_tolerance) const {
  const Index n = num_nodes();
  if (!cell_ids.empty() && cell_ids.size() != cells.size())
    raise("mesh: ", cell_ids.size(), " cell ids for ", cells.size(), " cells");
  if (cells.empty()) raise("mesh has no cells");
  for (Index i = 0; i < n; ++i)
    if (!nodes.col(i).allFinite()) raise("mesh: node ", i, " has a non-finite coordinate");

  // Connectivity: ids in range, corners distinct.
  for (Index e = 0; e < num_cells(); ++e) {
    const auto& c = cells[static_cast<std::size_t>(e)];
    for (int a = 0; a < Cell::num_corners; ++a) {
      if (c[a] < 0 || c[a] >= n)
        raise("element ", cell_id(e), ": corner ", a, " refers to node ", c[a],
              ", but the mesh has nodes 0..", n - 1);
      for (int b = 0; b < a; ++b)
        if (c[a] == c[b])
          raise("element ", cell_id(e), " is degenerate: corners ", b, " and ", a, " are both node ", c[a]);
    }
  }
  // Duplicated cells: the same set of corners twice.
  {
    std::vector<std::pair<CornerNodes<Cell>, Index>> keys;
    keys.reserve(cells.size());
    for (Index e = 0; e < num_cells(); ++e) {
      auto k = cells[static_cast<std::size_t>(e)];
      std::sort(k.begin(), k.end());
      keys.push_back({k, e});
    }
    std::sort(keys.begin(), keys.end());
    for (std::size_t i = 1; i < keys.size(); ++i)
      if (keys[i].first == keys[i - 1].first)
        raise("elements ", cell_id(keys[i - 1].second), " and ", cell_id(keys[i].second),
              " are duplicates (same nodes)");
  }
  // Geometry: det J > 0 at every corner and the centre, relative to the cell's size h: the test
  // runs on the corners scaled to unit size, so it means the same at 1e-150 and at 1e150. Then
  // det J itself, which scales as h^Dim, must be a normal double, or every integral over the cell
  // would be infinite or zero.
  const Vec<Dim> centre = reference_centre<Cell>();
  for (Index e = 0; e < num_cells(); ++e) {
    const auto Xe = cell_coordinates(e);
    double size = 0.0;
    for (int a = 1; a < Cell::num_corners; ++a) size = std::max(size, (Xe.col(a) - Xe.col(0)).stableNorm());
    if (!std::isfinite(size))
      raise("element ", cell_id(e),
            ": its corners are too far apart for double precision (coordinates up to ",
            Xe.cwiseAbs().maxCoeff(), "); scale the coordinates");
    if (!(size > 0.0)) raise("element ", cell_id(e), " is degenerate: all its corners are at one point");
    const auto Xs = ((Xe.colwise() - Xe.col(0)) / size).eval();
    const double ref = std::pow(0.5, Dim);  // det J of a cube of unit size
    auto check = [&](const Vec<Dim>& xi, const char* where, int corner) {
      const double rel = jacobian_determinant<Dim, Cell>(Xs, xi);  // det J / h^Dim
      if (!(rel > 1e-10 * ref)) {
        const bool inverted = rel < -1e-10 * ref;
        if (corner >= 0)
          raise("element ", cell_id(e), " is ", inverted ? "inverted" : "degenerate", ": det J / h^", Dim,
                " = ", rel, " at ", where, " ", corner, ", h = ", size,
                " the cell's size (expected > 0; check the corner order and the geometry)");
        raise("element ", cell_id(e), " is ", inverted ? "inverted" : "degenerate", ": det J / h^", Dim,
              " = ", rel, " at its ", where, ", h = ", size, " the cell's size (expected > 0)");
      }
      const double detJ = jacobian_determinant<Dim, Cell>(Xe, xi);
      if (!std::isnormal(detJ))
        raise("element ", cell_id(e), ": det J = ", detJ, " at its ", where, corner >= 0 ? " " : "",
              corner >= 0 ? std::to_string(corner) : std::string(), " ",
              std::isinf(detJ) ? "overflows" : "underflows", " double precision (cell size h = ", size,
              ", det J about h^", Dim, "); scale the coordinates");
    };
    check(centre, "centre", -1);
    for (int a = 0; a < Cell::num_corners; ++a) check(reference_point<Cell>(a), "corner", a);
  }
  // Coincident nodes.
  {
    const Vec<Dim> lo = nodes.rowwise().minCoeff(), hi = nodes.rowwise().maxCoeff();
    const double tol = coincidence_tolerance * std::max((hi - lo).stableNorm(), 1e-300);
    KdTree<Dim> tree(nodes);
    std::vector<Neighbour> hits;
    for (Index i = 0; i < n; ++i) {
      tree.radius_query(nodes.col(i), tol, hits);
      for (const auto& h : hits)
        if (h.index != i)
          raise("nodes ", std::min(i, h.index), " and ", std::max(i, h.index), " coincide at ",
                nodes.col(i).transpose());
    }
  }
  // Overlapping cells: with distinct nodes neither the duplicate nor the coincidence check sees them.
  if (const auto pair = detail::find_overlapping_cells<Dim, Cell>(nodes, cells))
    raise("elements ", cell_id(pair->first), " and ", cell_id(pair->second),
          " overlap: their interiors intersect (a mesh must fill its domain once)");
  for (const auto& [name, set] : node_sets)
    for (Index i : set)
      if (i < 0 || i >= n)
        raise("node set '", name, "' refers to node ", i, ", but the mesh has ", n, " nodes");
  for (const auto& [name, set] : face_sets)
    for (const auto& cf : set)
      if (cf.cell < 0 || cf.cell >= num_cells() || cf.face < 0 || cf.face >= Cell::num_faces)
        raise("face set '", name, "' refers to face ", cf.face, " of element ", cf.cell,
              ", which does not exist");
  for (const auto& [name, set] : cell_sets)
    for (Index e : set)
      if (e < 0 || e >= num_cells())
        raise("cell set '", name, "' refers to element ", e, ", which does not exist");
}

}  // namespace meld
