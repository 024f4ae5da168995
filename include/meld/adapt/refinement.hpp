#pragma once
/// @file
/// Refinement of EFG background cells and the hanging-node closure (DESIGN.md section 8, steps 4
/// and 5 of section 1): a marked EFG cell is split into 2^Dim children on the structured grid of
/// its reference cell (new nodes at edge midpoints, face centres and the centre, de-duplicated
/// against the nodes of neighbouring cells), and every FE element that is left with a node on one
/// of its edges or faces becomes an EFG cell. Conversion keeps nodes and DOFs; old node ids never
/// change, new nodes are appended.
///
/// Zones are passed as `std::vector<char> is_efg` (1: EFG background cell, 0: FE element), one
/// entry per cell, and refinement levels as `std::vector<int>`, so this header does not depend on
/// the solver.

#include <meld/adapt/detail/refinement_grid.hpp>
#include <meld/adapt/detail/refinement_passes.hpp>
#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <numeric>
#include <span>
#include <vector>

namespace meld {

/// Limits on refinement.
struct RefinementLimits {
  int max_level = 4;         ///< a marked cell at this level or deeper is not refined
  Index max_nodes = 200000;  ///< refinement stops before the node count would exceed this
};

/// What meld::refine_cells did.
struct RefinementReport {
  std::vector<Index> parent;  ///< new cell -> old cell it lies in (size = new num_cells)
  Index cells_refined = 0, nodes_added = 0,
        cells_converted = 0;                   ///< converted = FE elements turned EFG by the closure
  Index skipped_level = 0, skipped_nodes = 0;  ///< marked cells not refined because of the limits
};

namespace detail {

/// The selection pass: split the cells of `order` (EFG, by priority) one by one, in that order. A
/// cell at `max_level` or deeper is skipped; the first cell whose new nodes would take the node
/// count above `max_nodes` stops the pass, and it and every later cell not skipped for its level
/// are left alone. Counts the skipped cells in `rep`.
template <int Dim, class Cell>
void split_within_limits(CellSplitter<Dim, Cell>& splitter, const std::vector<Index>& order,
                         const std::vector<int>& levels, const RefinementLimits& limits,
                         RefinementReport& rep) {
  bool stopped = false;
  for (Index e : order) {
    if (levels[uz(e)] >= limits.max_level) {
      ++rep.skipped_level;
      continue;
    }
    if (stopped) {
      ++rep.skipped_nodes;
      continue;
    }
    auto grid = splitter.grid_nodes(e);
    if (splitter.nodes_after(grid) > limits.max_nodes) {
      stopped = true;
      ++rep.skipped_nodes;
      continue;
    }
    splitter.split(e, grid);
  }
}

}  // namespace detail

/// Refine the marked EFG cells (2^Dim children each) and close: convert every FE element that is
/// left with a hanging node.
///
/// Each marked cell is split on the grid `xi in {-1, 0, 1}^Dim` of its reference cell; the new
/// nodes (edge midpoints, face centres, centre) are placed by the parent's isoparametric map, i.e.
/// at the mean of the 2, 4 or 2^Dim corners of their edge, face or cell, so the children tile the
/// parent exactly. A grid point that coincides with an existing node (of a neighbour refined in
/// this call: same sorted corner ids; or in an earlier call: kd-tree within 1e-7 of the parent's
/// shortest edge) reuses it. New nodes are appended after the existing ones. The parent keeps
/// its index and becomes child 0 (the one at its corner 0); the other children are appended in the
/// order `b = b_x + 2 b_y (+ 4 b_z)`, with the parent's corner order (VTK), level + 1, EFG, the
/// next cell ids after the largest one (when `mesh.cell_ids` is used) and the parent's cell sets.
///
/// Marked cells are processed in the order of `marked`, their priority (a repeat is ignored):
/// meld::estimate_error lists the largest errors first, so a node budget goes where the error is
/// largest. A cell at `levels >= limits.max_level` is skipped (`skipped_level`); once refining a
/// cell would take the node count above `limits.max_nodes`, that cell and every later one not
/// already skipped for its level are left alone (`skipped_nodes`).
///
/// Sets: a face of a face set on a refined parent is replaced by the 2^(Dim-1) child faces on it.
/// A new node joins a node set if the face set of the same name has a face it lies on; for node
/// sets without such a face set, if every corner of the edge or face it was created on belongs to
/// the set. Centre nodes join no node set. Sets stay sorted and unique.
///
/// Closure: every FE element with a node at the midpoint of one of its edges or at the centre of
/// one of its faces is converted (`is_efg = 1`, no refinement; `cells_converted`). This is
/// complete when the mesh had no hanging nodes on FE elements before the call (refined grids are
/// nested); meld::elements_with_hanging_nodes is the general check.
///
/// Cost: one kd-tree over the nodes, one sweep over the cells and the face sets, and
/// `O(log n)` per refined cell.
///
/// @tparam Cell a meld::TensorProductCell (quad4, hex8)
/// @param mesh the mesh, changed in place; passes Mesh::validate() afterwards if it did before.
/// @param is_efg zone of each cell (1: EFG background cell, 0: FE element), size num_cells; grown
///   for the new cells and updated by the closure.
/// @param levels refinement level of each cell, size num_cells; grown and updated.
/// @param marked cell indices to refine, most important first; each must be an EFG cell
///   (otherwise meld::Error naming it, and nothing is changed).
template <int Dim, ReferenceCell Cell>
RefinementReport refine_cells(Mesh<Dim, Cell>& mesh, std::vector<char>& is_efg, std::vector<int>& levels,
                              std::span<const Index> marked, const RefinementLimits& limits = {}) {
  using detail::uz;
  const Index cells0 = mesh.num_cells();
  MELD_ASSERT(is_efg.size() == uz(cells0), "refine_cells: is_efg needs one entry per cell");
  MELD_ASSERT(levels.size() == uz(cells0), "refine_cells: levels needs one entry per cell");
  const std::vector<Index> order = detail::marked_in_order<Dim>(mesh, is_efg, marked);

  RefinementReport rep;
  rep.parent.resize(uz(cells0));
  std::iota(rep.parent.begin(), rep.parent.end(), Index{0});
  detail::CellSplitter<Dim, Cell> splitter(mesh, is_efg, levels, rep.parent);
  detail::split_within_limits<Dim>(splitter, order, levels, limits, rep);
  const auto& split = splitter.cells();
  const auto& nodes = splitter.nodes();
  rep.cells_refined = static_cast<Index>(split.refined.size());
  rep.nodes_added = nodes.count();
  if (rep.cells_refined == 0) return rep;
  splitter.append_nodes();

  const std::vector<char> touched = split.corner_flags(nodes.first);
  detail::extend_node_sets<Dim>(mesh, split, nodes, touched);  // needs the faces before their split
  detail::split_face_sets<Dim>(mesh, split);
  detail::extend_cell_sets<Dim>(mesh, split);

  // Closure over the FE elements around the refined cells: the entities made in this call, and the
  // old nodes for hanging nodes an earlier change may have left.
  const auto candidates = detail::fe_elements_touching<Dim>(mesh, is_efg, cells0, touched);
  rep.cells_converted = detail::close_hanging_nodes<Dim>(
      mesh, is_efg, candidates, [&](const detail::EntityKey& k, int, const Vec<Dim>& X, double tol) {
        return splitter.node_at(k, X, tol);
      });
  return rep;
}

/// Convert (without refining) FE elements to EFG cells and close; returns the number of cells
/// converted beyond `cells`.
///
/// Conversion keeps the nodes, so it creates no hanging node; the closure (as in
/// meld::refine_cells, over the FE elements that share a node with a converted cell) only acts if
/// there already are hanging nodes. Cells that already are EFG are left as they are.
/// @param cells cell indices to convert; an index out of range raises meld::Error naming it (and
///   nothing is changed).
template <int Dim, ReferenceCell Cell>
Index convert_cells(const Mesh<Dim, Cell>& mesh, std::vector<char>& is_efg, std::span<const Index> cells) {
  using detail::uz;
  const Index n_cells = mesh.num_cells();
  MELD_ASSERT(is_efg.size() == uz(n_cells), "convert_cells: is_efg needs one entry per cell");
  for (Index e : cells)
    if (e < 0 || e >= n_cells)
      raise("convert_cells: cell ", e, " does not exist (the mesh has cells 0..", n_cells - 1, ")");
  std::vector<char> touched(uz(mesh.num_nodes()), 0);
  bool any = false;
  for (Index e : cells) {
    if (is_efg[uz(e)]) continue;
    is_efg[uz(e)] = 1;
    any = true;
    for (Index id : mesh.cells[uz(e)]) touched[uz(id)] = 1;
  }
  if (!any) return 0;
  const KdTree<Dim> tree(mesh.nodes);
  std::vector<Neighbour> hits;
  const auto candidates = detail::fe_elements_touching<Dim>(mesh, is_efg, n_cells, touched);
  return detail::close_hanging_nodes<Dim>(mesh, is_efg, candidates,
                                          [&](const detail::EntityKey&, int, const Vec<Dim>& X, double tol) {
                                            tree.radius_query(X, tol, hits);
                                            return !hits.empty();
                                          });
}

/// Every FE element that has a node of the mesh lying strictly inside one of its edges or faces
/// (not at one of its corners), within a tolerance relative to the element's size: the general
/// geometric check of the closure (any position on the edge or face, not only midpoints).
/// Sorted element indices.
template <int Dim, ReferenceCell Cell>
std::vector<Index> elements_with_hanging_nodes(const Mesh<Dim, Cell>& mesh, const std::vector<char>& is_efg) {
  using detail::uz;
  MELD_ASSERT(is_efg.size() == uz(mesh.num_cells()), "elements_with_hanging_nodes: one zone flag per cell");
  std::vector<Index> out;
  if (mesh.num_nodes() == 0) return out;
  const KdTree<Dim> tree(mesh.nodes);
  std::vector<Neighbour> hits;
  for (Index e = 0; e < mesh.num_cells(); ++e) {
    if (is_efg[uz(e)]) continue;
    const auto Xe = mesh.cell_coordinates(e);
    const Vec<Dim> c = Xe.rowwise().mean();
    const double R = (Xe.colwise() - c).colwise().norm().maxCoeff();
    tree.radius_query(c, R * (1.0 + 1e-6), hits);
    const auto& corners = mesh.cells[uz(e)];
    for (const auto& h : hits) {
      if (std::find(corners.begin(), corners.end(), h.index) != corners.end()) continue;
      if (detail::strictly_on_cell_boundary<Cell>(Xe, mesh.nodes.col(h.index), R)) {
        out.push_back(e);
        break;
      }
    }
  }
  return out;
}

}  // namespace meld
