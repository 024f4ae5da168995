#pragma once
/// @file
/// Internals of adapt/refinement.hpp: the passes of meld::refine_cells after the validation
/// (splitting the cells, appending the new nodes, carrying node, face and cell sets over). The
/// closure is in refinement_grid.hpp, shared with meld::convert_cells.

#include <meld/adapt/detail/refinement_grid.hpp>
#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/fe/cells/default_cell.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <array>
#include <cstddef>
#include <limits>
#include <map>
#include <span>
#include <type_traits>
#include <utility>
#include <vector>

namespace meld::detail {

/// The validation pass: the marked cells in the order given (their priority: the caller's most
/// important first), each once (a repeat after its first place is dropped). Raises meld::Error
/// naming the first one that does not exist or is an FE element, before anything is changed.
template <int Dim, class Cell>
std::vector<Index> marked_in_order(const Mesh<Dim, Cell>& mesh, const std::vector<char>& is_efg,
                                   std::span<const Index> marked) {
  const Index n_cells = mesh.num_cells();
  std::vector<Index> order;
  order.reserve(marked.size());
  std::vector<char> seen(uz(n_cells), 0);
  for (Index e : marked) {
    if (e < 0 || e >= n_cells)
      raise("refine_cells: marked cell ", e, " does not exist (the mesh has cells 0..", n_cells - 1, ")");
    if (!is_efg[uz(e)])
      raise("refine_cells: element ", mesh.cell_id(e), " (cell ", e,
            ") is an FE element; only EFG background cells can be refined (convert it first)");
    if (seen[uz(e)]) continue;
    seen[uz(e)] = 1;
    order.push_back(e);
  }
  return order;
}

/// The nodes one refine_cells call creates; node `j` gets the id `first + j`.
template <int Dim>
struct NewNodes {
  Index first = 0;             ///< number of nodes before the call
  std::vector<Vec<Dim>> X;     ///< positions: the mean of the corners of their entity
  std::vector<EntityKey> key;  ///< the entity (edge, face or cell) each was created at
  std::vector<int> size;       ///< its number of corners: 2, 4 or 2^Dim
  Index count() const { return static_cast<Index>(X.size()); }
};

/// The cells one refine_cells call split, for the passes that follow the split.
template <int Dim, class Cell = DefaultCell<Dim>>
struct SplitCells {
  std::vector<Index> refined;                                  ///< parents (increasing once sorted)
  std::vector<CornerNodes<Cell>> corners;                      ///< their corners before the split
  std::vector<std::array<Index, Cell::num_corners>> children;  ///< [r][b]; child 0 is the parent

  /// Put the parents in increasing order (they are split in the order of their priority), with
  /// their corners and children: position() searches them.
  void sort_by_parent() {
    std::vector<std::size_t> perm(refined.size());
    for (std::size_t r = 0; r < perm.size(); ++r) perm[r] = r;
    std::sort(perm.begin(), perm.end(),
              [&](std::size_t a, std::size_t b) { return refined[a] < refined[b]; });
    auto permuted = [&](const auto& v) {
      std::remove_cvref_t<decltype(v)> out;
      out.reserve(v.size());
      for (std::size_t r : perm) out.push_back(v[r]);
      return out;
    };
    refined = permuted(refined);
    corners = permuted(corners);
    children = permuted(children);
  }
  /// Position of `cell` in `refined` (after sort_by_parent), or -1 if it was not split.
  std::ptrdiff_t position(Index cell) const {
    const auto it = std::lower_bound(refined.begin(), refined.end(), cell);
    return it != refined.end() && *it == cell ? it - refined.begin() : -1;
  }
  /// Corners of old cell `cell` as they were before the call (child 0 has overwritten its parent).
  const CornerNodes<Cell>& corners_before(const Mesh<Dim, Cell>& mesh, Index cell) const {
    const std::ptrdiff_t r = position(cell);
    return r >= 0 ? corners[static_cast<std::size_t>(r)] : mesh.cells[uz(cell)];
  }
  /// Flags (one per old node, `n_nodes` of them) of the corners of the split parents: the nodes
  /// around which the sets and the zones can change.
  std::vector<char> corner_flags(Index n_nodes) const {
    std::vector<char> touched(uz(n_nodes), 0);
    for (const auto& c : corners)
      for (Index id : c) touched[uz(id)] = 1;
    return touched;
  }
};

/// The split pass, one cell at a time: a cell becomes 2^Dim children on the grid of its
/// reference cell, with a node at every grid point.
///
/// Invariants: a grid point has one node, shared by every cell split with this object (looked up
/// by entity key) and with the nodes before it (kd-tree over them, within coincidence_factor times
/// the cell's shortest edge); old nodes and cells keep their ids, new cells are appended in the
/// order of the splits, new nodes are numbered in the order of their creation but kept aside
/// until append_nodes(), so the mesh's nodes stay the old ones during the pass.
template <int Dim, class Cell = DefaultCell<Dim>>
class CellSplitter {
 public:
  static constexpr int points = SplitPattern<Cell>::points;

  /// Nodes of the grid points of one cell to split, as looked up by grid_nodes().
  struct GridNodes {
    CornerNodes<Cell> corners{};          ///< the cell's corners
    std::array<Index, points> id{};       ///< node of each grid point; -1: none yet, to be created
    std::array<EntityKey, points> key{};  ///< entity of each grid point (not set at the corners)
    Index fresh = 0;                      ///< grid points without a node
  };

  /// Splits cells of `mesh`, growing `is_efg`, `levels` and `parent` (one entry per cell) with it.
  CellSplitter(Mesh<Dim, Cell>& mesh, std::vector<char>& is_efg, std::vector<int>& levels,
               std::vector<Index>& parent)
      : mesh_(mesh), is_efg_(is_efg), levels_(levels), parent_(parent) {
    nodes_.first = mesh.num_nodes();
    if (!mesh.cell_ids.empty()) next_id_ = *std::max_element(mesh.cell_ids.begin(), mesh.cell_ids.end()) + 1;
  }

  /// The nodes at the grid points of old cell `e`: made by an earlier split, or old nodes at the
  /// same place, or none yet (counted in `fresh`). Changes nothing but the kd-tree, built here at
  /// the first call.
  GridNodes grid_nodes(Index e) {
    const auto& pat = split_pattern<Cell>;
    if (tree_.empty()) tree_.build(mesh_.nodes);
    GridNodes p;
    p.corners = mesh_.cells[uz(e)];
    const double tol = coincidence_factor * shortest_edge<Dim, Cell>(mesh_.nodes, p.corners);
    for (int g = 0; g < points; ++g) {
      const auto ug = static_cast<std::size_t>(g);
      const int n = pat.entity_size[ug];
      if (n == 1) {
        p.id[ug] = p.corners[static_cast<std::size_t>(pat.entity[ug][0])];
        continue;
      }
      p.key[ug] = entity_key<Cell>(p.corners, g);
      if (const auto it = made_.find(p.key[ug]); it != made_.end()) {
        p.id[ug] = it->second;
        continue;
      }
      p.id[ug] = existing_node(entity_centre<Dim>(mesh_.nodes, p.key[ug], n), tol);
      if (p.id[ug] < 0) ++p.fresh;
    }
    return p;
  }

  /// Number of nodes the mesh will have once the split with `p` is done and the nodes appended.
  Index nodes_after(const GridNodes& p) const { return nodes_.first + nodes_.count() + p.fresh; }

  /// Split old cell `e` with the nodes `p` of grid_nodes(e): create its missing nodes, overwrite
  /// `e` by child 0 and append the other children (level + 1, EFG, next cell ids).
  void split(Index e, GridNodes& p) {
    const auto& pat = split_pattern<Cell>;
    constexpr int nc = Cell::num_corners;
    for (int g = 0; g < points; ++g) {
      const auto ug = static_cast<std::size_t>(g);
      const int n = pat.entity_size[ug];
      if (n == 1) continue;
      if (p.id[ug] < 0) {
        p.id[ug] = nodes_.first + nodes_.count();
        nodes_.X.push_back(entity_centre<Dim>(mesh_.nodes, p.key[ug], n));
        nodes_.key.push_back(p.key[ug]);
        nodes_.size.push_back(n);
      }
      made_.emplace(p.key[ug], p.id[ug]);
    }
    const int child_level = levels_[uz(e)] + 1;
    std::array<Index, nc> kids;
    for (int b = 0; b < nc; ++b) {
      CornerNodes<Cell> ch;
      for (int a = 0; a < nc; ++a)
        ch[static_cast<std::size_t>(a)] = p.id[static_cast<std::size_t>(
            pat.child_corner[static_cast<std::size_t>(b)][static_cast<std::size_t>(a)])];
      if (b == 0) {
        mesh_.cells[uz(e)] = ch;
        kids[0] = e;
        continue;
      }
      kids[static_cast<std::size_t>(b)] = mesh_.num_cells();
      mesh_.cells.push_back(ch);
      if (!mesh_.cell_ids.empty()) mesh_.cell_ids.push_back(next_id_++);
      is_efg_.push_back(1);
      levels_.push_back(child_level);
      parent_.push_back(e);
    }
    levels_[uz(e)] = child_level;
    cells_.refined.push_back(e);
    cells_.corners.push_back(p.corners);
    cells_.children.push_back(kids);
  }

  /// After the last split: the new nodes appended to the mesh in one go, the split parents sorted.
  void append_nodes() {
    cells_.sort_by_parent();
    mesh_.nodes.conservativeResize(Eigen::NoChange, nodes_.first + nodes_.count());
    for (Index j = 0; j < nodes_.count(); ++j) mesh_.nodes.col(nodes_.first + j) = nodes_.X[uz(j)];
  }

  /// Is there a node at the centre `X` of entity `k`: made by a split, or an old node within
  /// `tol`? (The question the closure asks; needs a split done.)
  bool node_at(const EntityKey& k, const Vec<Dim>& X, double tol) {
    return made_.count(k) > 0 || existing_node(X, tol) >= 0;
  }

  const NewNodes<Dim>& nodes() const { return nodes_; }
  const SplitCells<Dim, Cell>& cells() const { return cells_; }

 private:
  /// The old node nearest to `X` within `tol`, or -1.
  Index existing_node(const Vec<Dim>& X, double tol) {
    tree_.radius_query(X, tol, hits_);
    Index best = -1;
    double d2 = std::numeric_limits<double>::infinity();
    for (const auto& h : hits_)
      if (h.dist2 < d2) {
        best = h.index;
        d2 = h.dist2;
      }
    return best;
  }

  Mesh<Dim, Cell>& mesh_;
  std::vector<char>& is_efg_;
  std::vector<int>& levels_;
  std::vector<Index>& parent_;
  KdTree<Dim> tree_;  // over the old nodes
  std::vector<Neighbour> hits_;
  std::map<EntityKey, Index> made_;  // entity of a split cell -> its node (new or old)
  NewNodes<Dim> nodes_;
  SplitCells<Dim, Cell> cells_;
  Index next_id_ = 0;
};

/// The faces of a face set around the split cells (with their corners before the split), by
/// corner node: the faces a new node can lie on, found through a corner of its edge or face.
template <int Dim, class Cell>
class FacesByCorner {
 public:
  using Face = std::array<Index, Cell::Face::num_corners>;
  using Entry = std::pair<Index, Face>;

  FacesByCorner(const Mesh<Dim, Cell>& mesh, const std::vector<CellFace>& faces,
                const SplitCells<Dim, Cell>& split, const std::vector<char>& touched) {
    for (const auto& cf : faces) {
      const auto& c = split.corners_before(mesh, cf.cell);
      Face f;
      const auto fc = Cell::face_corners(cf.face);
      for (std::size_t a = 0; a < f.size(); ++a) f[a] = c[static_cast<std::size_t>(fc[a])];
      for (Index id : f)
        if (touched[uz(id)]) by_corner_.push_back({id, f});
    }
    std::sort(by_corner_.begin(), by_corner_.end());
  }

  /// The faces with corner `id`.
  std::span<const Entry> at(Index id) const {
    const auto lo = std::lower_bound(by_corner_.begin(), by_corner_.end(), id,
                                     [](const Entry& p, Index v) { return p.first < v; });
    auto hi = lo;
    while (hi != by_corner_.end() && hi->first == id) ++hi;
    return {lo, hi};
  }

 private:
  std::vector<Entry> by_corner_;
};

/// Does new node `j` lie on a face of the set? An edge midpoint does if it lies on one of the
/// face's edges (the same edge, or a coarser neighbour's edge that contains it); a face centre
/// only if its face is that face; a cell centre never.
template <int Dim, class Cell>
bool on_face_set(const Mesh<Dim, Cell>& mesh, const FacesByCorner<Dim, Cell>& faces,
                 const NewNodes<Dim>& nodes, std::size_t j) {
  const int n = nodes.size[j];
  const EntityKey& k = nodes.key[j];
  if (n == 2) {
    // A face's edges join its consecutive corners; a line face is its one edge.
    constexpr int edges = Cell::Face::dim == 1 ? 1 : Cell::Face::num_corners;
    for (int end = 0; end < 2; ++end)
      for (const auto& entry : faces.at(k[static_cast<std::size_t>(end)])) {
        const auto& f = entry.second;
        for (int a = 0; a < edges; ++a)
          if (on_segment<Dim>(nodes.X[j], mesh.nodes.col(f[static_cast<std::size_t>(a)]),
                              mesh.nodes.col(f[static_cast<std::size_t>((a + 1) % f.size())]), 1e-8))
            return true;
      }
  } else if (n < Cell::num_corners) {
    for (const auto& entry : faces.at(k[0])) {
      auto sorted = entry.second;
      std::sort(sorted.begin(), sorted.end());
      if (std::equal(sorted.begin(), sorted.end(), k.begin())) return true;
    }
  }
  return false;
}

/// The node-set pass, before the face sets are split: a new node joins a node set if the face
/// set of the same name has a face it lies on; for a node set without such a face set, if every
/// corner of its edge or face is in the set (cell centres never). Sets stay sorted and unique:
/// new ids exceed every old one and are appended in increasing order.
template <int Dim, class Cell>
void extend_node_sets(Mesh<Dim, Cell>& mesh, const SplitCells<Dim, Cell>& split, const NewNodes<Dim>& nodes,
                      const std::vector<char>& touched) {
  for (auto& [name, ids] : mesh.node_sets) {
    std::vector<Index> join;
    const auto fs = mesh.face_sets.find(name);
    if (fs != mesh.face_sets.end()) {
      const FacesByCorner<Dim, Cell> faces(mesh, fs->second, split, touched);
      for (std::size_t j = 0; j < nodes.X.size(); ++j)
        if (on_face_set<Dim, Cell>(mesh, faces, nodes, j))
          join.push_back(nodes.first + static_cast<Index>(j));
    } else {
      for (std::size_t j = 0; j < nodes.X.size(); ++j) {
        const int n = nodes.size[j];
        if (n == Cell::num_corners) continue;
        bool all = true;
        for (int i = 0; i < n && all; ++i)
          all = std::binary_search(ids.begin(), ids.end(), nodes.key[j][static_cast<std::size_t>(i)]);
        if (all) join.push_back(nodes.first + static_cast<Index>(j));
      }
    }
    ids.insert(ids.end(), join.begin(), join.end());
  }
}

/// The face-set pass: a face of a split parent becomes the faces of the 2^(Dim-1) children on it
/// (same local face number), in place of the parent's face and in increasing child order.
template <int Dim, class Cell>
void split_face_sets(Mesh<Dim, Cell>& mesh, const SplitCells<Dim, Cell>& split) {
  const auto& pat = split_pattern<Cell>;
  for (auto& [name, faces] : mesh.face_sets) {
    std::vector<CellFace> out;
    out.reserve(faces.size());
    for (const auto& cf : faces) {
      const std::ptrdiff_t r = split.position(cf.cell);
      if (r < 0) {
        out.push_back(cf);
        continue;
      }
      const auto f = static_cast<std::size_t>(cf.face);
      const int axis = pat.face_axis[f], side = pat.face_side[f];
      for (int b = 0; b < Cell::num_corners; ++b)
        if (((b >> axis) & 1) == side)
          out.push_back({split.children[static_cast<std::size_t>(r)][static_cast<std::size_t>(b)], cf.face});
    }
    faces = std::move(out);
  }
}

/// The cell-set pass: the children of a parent join its cell sets. The old entries keep their
/// order, the new ones follow sorted.
template <int Dim, class Cell>
void extend_cell_sets(Mesh<Dim, Cell>& mesh, const SplitCells<Dim, Cell>& split) {
  for (auto& [name, set] : mesh.cell_sets) {
    const std::size_t old_size = set.size();
    for (std::size_t i = 0; i < old_size; ++i) {
      const std::ptrdiff_t r = split.position(set[i]);
      if (r < 0) continue;
      for (int b = 1; b < Cell::num_corners; ++b)
        set.push_back(split.children[static_cast<std::size_t>(r)][static_cast<std::size_t>(b)]);
    }
    std::sort(set.begin() + static_cast<std::ptrdiff_t>(old_size), set.end());
  }
}

}  // namespace meld::detail
