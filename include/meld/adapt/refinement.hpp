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

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/reference_cell.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <map>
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

/// Sorted node ids of the corners of an edge (2), face (4) or cell (2^Dim) of a cell, padded with
/// the largest Index: the topological name of the grid point at its centre.
using EntityKey = std::array<Index, 8>;

/// The structured 2^Dim split of the reference cell. Its grid points are `xi in {-1, 0, 1}^Dim`,
/// numbered `g = g_0 + 3 g_1 (+ 9 g_2)` with `xi_k = g_k - 1`; each is the centre of the entity
/// (corner, edge, face or the cell) spanned by the parent corners whose coordinates agree with it
/// wherever `xi_k != 0`.
template <int Dim>
struct SplitPattern {
  static constexpr int corners = corners_per_cell<Dim>;
  static constexpr int points = Dim == 2 ? 9 : 27;
  std::array<std::array<int, corners>, points> entity{};         ///< local parent corners of each entity
  std::array<int, points> entity_size{};                         ///< 1 corner, 2 edge, 4 face, 2^Dim cell
  std::array<std::array<int, corners>, corners> child_corner{};  ///< [child b][corner a] -> grid point
};

template <int Dim>
constexpr SplitPattern<Dim> make_split_pattern() {
  SplitPattern<Dim> p;
  for (int g = 0; g < p.points; ++g) {
    std::array<int, Dim> gk{};
    for (int k = 0, r = g; k < Dim; ++k, r /= 3) gk[static_cast<std::size_t>(k)] = r % 3;
    int n = 0;
    for (int a = 0; a < p.corners; ++a) {
      const auto s = reference_corner<Dim>(a);
      bool spans = true;
      for (int k = 0; k < Dim; ++k) {
        const int gi = gk[static_cast<std::size_t>(k)];
        if (gi != 1 && s[static_cast<std::size_t>(k)] + 1 != gi) spans = false;
      }
      if (spans) p.entity[static_cast<std::size_t>(g)][static_cast<std::size_t>(n++)] = a;
    }
    p.entity_size[static_cast<std::size_t>(g)] = n;
  }
  // Child b occupies the sub-cell at offset b_k = (b >> k) & 1 in each direction, with the corner
  // order of the parent, so its Jacobian has the parent's sign.
  for (int b = 0; b < p.corners; ++b)
    for (int a = 0; a < p.corners; ++a) {
      const auto s = reference_corner<Dim>(a);
      int g = 0;
      for (int k = 0, stride = 1; k < Dim; ++k, stride *= 3)
        g += stride * (((b >> k) & 1) + (s[static_cast<std::size_t>(k)] + 1) / 2);
      p.child_corner[static_cast<std::size_t>(b)][static_cast<std::size_t>(a)] = g;
    }
  return p;
}

template <int Dim>
inline constexpr SplitPattern<Dim> split_pattern = make_split_pattern<Dim>();

inline std::size_t uz(Index i) { return static_cast<std::size_t>(i); }

/// Key of grid point `g` of a cell with corner ids `c`.
template <int Dim>
EntityKey entity_key(const CellNodes<Dim>& c, int g) {
  const auto& p = split_pattern<Dim>;
  const int n = p.entity_size[static_cast<std::size_t>(g)];
  EntityKey k;
  k.fill(std::numeric_limits<Index>::max());
  for (int i = 0; i < n; ++i)
    k[static_cast<std::size_t>(i)] =
        c[static_cast<std::size_t>(p.entity[static_cast<std::size_t>(g)][static_cast<std::size_t>(i)])];
  std::sort(k.begin(), k.end());  // the padding stays last
  return k;
}

/// Mean of the `n` corners of an entity, summed in the order of the key (increasing node id), so
/// the cells that share the entity compute the same bits.
template <int Dim>
Vec<Dim> entity_centre(const PointMatrix<Dim>& X, const EntityKey& k, int n) {
  Vec<Dim> s = Vec<Dim>::Zero();
  for (int i = 0; i < n; ++i) s += X.col(k[static_cast<std::size_t>(i)]);
  return s / n;
}

/// Shortest edge of a cell with corner ids `c`.
template <int Dim>
double shortest_edge(const PointMatrix<Dim>& X, const CellNodes<Dim>& c) {
  const auto& p = split_pattern<Dim>;
  double h = std::numeric_limits<double>::infinity();
  for (int g = 0; g < p.points; ++g) {
    if (p.entity_size[static_cast<std::size_t>(g)] != 2) continue;
    const auto& e = p.entity[static_cast<std::size_t>(g)];
    h = std::min(
        h, (X.col(c[static_cast<std::size_t>(e[0])]) - X.col(c[static_cast<std::size_t>(e[1])])).norm());
  }
  return h;
}

// De-duplication tolerance and geometric tests, relative to the size of the cell / segment. The
// nearest other node of a grid point is at least half a (finer) edge away, many orders further.
inline constexpr double coincidence_factor = 1e-7;

/// Does an FE element have an existing node at the midpoint of one of its edges or the centre of
/// one of its faces? `node_at(key, n, centre, tol)` answers for one entity.
template <int Dim, class NodeAt>
bool has_midpoint_node(const Mesh<Dim>& mesh, Index e, NodeAt&& node_at) {
  const auto& p = split_pattern<Dim>;
  const auto& c = mesh.cells[uz(e)];
  const double tol = coincidence_factor * shortest_edge<Dim>(mesh.nodes, c);
  for (int g = 0; g < p.points; ++g) {
    const int n = p.entity_size[static_cast<std::size_t>(g)];
    if (n == 1 || n == p.corners) continue;
    const EntityKey k = entity_key<Dim>(c, g);
    if (node_at(k, n, entity_centre<Dim>(mesh.nodes, k, n), tol)) return true;
  }
  return false;
}

/// Closure: convert every candidate FE element with a node at an edge midpoint or face centre,
/// until none is left. Conversion adds no node, so the second sweep only confirms.
template <int Dim, class NodeAt>
Index close_hanging_nodes(const Mesh<Dim>& mesh, std::vector<char>& is_efg,
                          const std::vector<Index>& candidates, NodeAt&& node_at) {
  Index converted = 0;
  for (bool changed = true; changed;) {
    changed = false;
    for (Index e : candidates)
      if (!is_efg[uz(e)] && has_midpoint_node<Dim>(mesh, e, node_at)) {
        is_efg[uz(e)] = 1;
        ++converted;
        changed = true;
      }
  }
  return converted;
}

/// FE elements (among the first `n_cells` cells) with a corner flagged in `touched`.
template <int Dim>
std::vector<Index> fe_elements_touching(const Mesh<Dim>& mesh, const std::vector<char>& is_efg, Index n_cells,
                                        const std::vector<char>& touched) {
  std::vector<Index> out;
  for (Index e = 0; e < n_cells; ++e) {
    if (is_efg[uz(e)]) continue;
    for (Index id : mesh.cells[uz(e)])
      if (touched[uz(id)]) {
        out.push_back(e);
        break;
      }
  }
  return out;
}

/// Is `x` on the segment `[A, B]` (within `rel_tol |B - A|`)?
template <int Dim>
bool on_segment(const Vec<Dim>& x, const Vec<Dim>& A, const Vec<Dim>& B, double rel_tol) {
  const Vec<Dim> d = B - A;
  const double L2 = d.squaredNorm();
  if (!(L2 > 0.0)) return false;
  const double t = (x - A).dot(d) / L2, eps = rel_tol;
  if (t < -eps || t > 1.0 + eps) return false;
  return (A + t * d - x).squaredNorm() <= rel_tol * rel_tol * L2;
}

/// Is `x` on the boundary of the cell with corners `Xe` (strictly inside one of its edges or
/// faces, not at a corner)? Inverts the isoparametric map by Newton's method from the centre.
template <int Dim>
bool strictly_on_cell_boundary(const Eigen::Matrix<double, Dim, corners_per_cell<Dim>>& Xe, const Vec<Dim>& x,
                               double size) {
  Eigen::Matrix<double, corners_per_cell<Dim>, 1> N;
  Eigen::Matrix<double, Dim, corners_per_cell<Dim>> dN;
  Vec<Dim> xi = Vec<Dim>::Zero();
  bool converged = false;
  for (int it = 0; it < 50 && !converged; ++it) {
    reference_shape<Dim>(xi, N, dN);
    const Mat<Dim> J = Xe * dN.transpose();
    const double detJ = J.determinant();
    if (!(std::abs(detJ) > 0.0) || !std::isfinite(detJ)) return false;
    const Vec<Dim> dxi = J.inverse() * (x - Xe * N);
    xi += dxi;
    if (!(xi.cwiseAbs().maxCoeff() < 4.0)) return false;  // far outside (or NaN)
    converged = dxi.cwiseAbs().maxCoeff() < 1e-13;
  }
  reference_shape<Dim>(xi, N, dN);
  if (!((Xe * N - x).norm() <= 1e-9 * size)) return false;
  constexpr double eps = 1e-8;
  int on = 0;
  for (int k = 0; k < Dim; ++k) {
    const double a = std::abs(xi[k]);
    if (a > 1.0 + eps) return false;
    if (a >= 1.0 - eps) ++on;
  }
  return on >= 1 && on < Dim;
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
/// Marked cells are processed in increasing index order (duplicates ignored). A cell at
/// `levels >= limits.max_level` is skipped (`skipped_level`); once refining a cell would take
/// the node count above `limits.max_nodes`, that cell and every later one not already skipped for
/// its level are left alone (`skipped_nodes`).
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
/// @param mesh the mesh, changed in place; passes Mesh::validate() afterwards if it did before.
/// @param is_efg zone of each cell (1: EFG background cell, 0: FE element), size num_cells; grown
///   for the new cells and updated by the closure.
/// @param levels refinement level of each cell, size num_cells; grown and updated.
/// @param marked cell indices to refine; each must be an EFG cell (otherwise meld::Error naming
///   it, and nothing is changed).
template <int Dim>
RefinementReport refine_cells(Mesh<Dim>& mesh, std::vector<char>& is_efg, std::vector<int>& levels,
                              std::span<const Index> marked, const RefinementLimits& limits = {}) {
  using detail::uz;
  using Key = detail::EntityKey;
  const auto& pat = detail::split_pattern<Dim>;
  constexpr int nc = corners_per_cell<Dim>;
  constexpr int np = detail::SplitPattern<Dim>::points;
  const Index cells0 = mesh.num_cells(), nodes0 = mesh.num_nodes();
  MELD_ASSERT(is_efg.size() == uz(cells0), "refine_cells: is_efg needs one entry per cell");
  MELD_ASSERT(levels.size() == uz(cells0), "refine_cells: levels needs one entry per cell");

  std::vector<Index> order(marked.begin(), marked.end());
  std::sort(order.begin(), order.end());
  order.erase(std::unique(order.begin(), order.end()), order.end());
  for (Index e : order) {
    if (e < 0 || e >= cells0)
      raise("refine_cells: marked cell ", e, " does not exist (the mesh has cells 0..", cells0 - 1, ")");
    if (!is_efg[uz(e)])
      raise("refine_cells: element ", mesh.cell_id(e), " (cell ", e,
            ") is an FE element; only EFG background cells can be refined (convert it first)");
  }

  RefinementReport rep;
  rep.parent.resize(uz(cells0));
  std::iota(rep.parent.begin(), rep.parent.end(), Index{0});

  KdTree<Dim> tree;  // over the old nodes, built at the first cell refined
  std::vector<Neighbour> hits;
  std::map<Key, Index> made;  // entity of a refined cell -> its node (new or reused)
  std::vector<Vec<Dim>> new_X;
  std::vector<Key> new_key;
  std::vector<int> new_size;
  std::vector<Index> refined;                   // refined parents, increasing
  std::vector<CellNodes<Dim>> refined_corners;  // their corners before the split
  std::vector<std::array<Index, nc>> children;  // their children, [b]
  Index next_id = 0;
  if (!mesh.cell_ids.empty()) next_id = *std::max_element(mesh.cell_ids.begin(), mesh.cell_ids.end()) + 1;

  auto existing_node = [&](const Vec<Dim>& X, double tol) -> Index {
    tree.radius_query(X, tol, hits);
    Index best = -1;
    double d2 = std::numeric_limits<double>::infinity();
    for (const auto& h : hits)
      if (h.dist2 < d2) {
        best = h.index;
        d2 = h.dist2;
      }
    return best;
  };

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
    if (tree.empty()) tree.build(mesh.nodes);
    const CellNodes<Dim> corners = mesh.cells[uz(e)];
    const double tol = detail::coincidence_factor * detail::shortest_edge<Dim>(mesh.nodes, corners);
    std::array<Index, np> gid;
    std::array<Key, np> keys;
    Index fresh = 0;
    for (int g = 0; g < np; ++g) {
      const auto ug = static_cast<std::size_t>(g);
      const int n = pat.entity_size[ug];
      if (n == 1) {
        gid[ug] = corners[static_cast<std::size_t>(pat.entity[ug][0])];
        continue;
      }
      keys[ug] = detail::entity_key<Dim>(corners, g);
      if (const auto it = made.find(keys[ug]); it != made.end()) {
        gid[ug] = it->second;
        continue;
      }
      gid[ug] = existing_node(detail::entity_centre<Dim>(mesh.nodes, keys[ug], n), tol);
      if (gid[ug] < 0) ++fresh;
    }
    if (nodes0 + static_cast<Index>(new_X.size()) + fresh > limits.max_nodes) {
      stopped = true;
      ++rep.skipped_nodes;
      continue;
    }
    for (int g = 0; g < np; ++g) {
      const auto ug = static_cast<std::size_t>(g);
      const int n = pat.entity_size[ug];
      if (n == 1) continue;
      if (gid[ug] < 0) {
        gid[ug] = nodes0 + static_cast<Index>(new_X.size());
        new_X.push_back(detail::entity_centre<Dim>(mesh.nodes, keys[ug], n));
        new_key.push_back(keys[ug]);
        new_size.push_back(n);
      }
      made.emplace(keys[ug], gid[ug]);
    }
    const int child_level = levels[uz(e)] + 1;
    std::array<Index, nc> kids;
    for (int b = 0; b < nc; ++b) {
      CellNodes<Dim> ch;
      for (int a = 0; a < nc; ++a)
        ch[static_cast<std::size_t>(a)] = gid[static_cast<std::size_t>(
            pat.child_corner[static_cast<std::size_t>(b)][static_cast<std::size_t>(a)])];
      if (b == 0) {
        mesh.cells[uz(e)] = ch;
        kids[0] = e;
        continue;
      }
      kids[static_cast<std::size_t>(b)] = mesh.num_cells();
      mesh.cells.push_back(ch);
      if (!mesh.cell_ids.empty()) mesh.cell_ids.push_back(next_id++);
      is_efg.push_back(1);
      levels.push_back(child_level);
      rep.parent.push_back(e);
    }
    levels[uz(e)] = child_level;
    refined.push_back(e);
    refined_corners.push_back(corners);
    children.push_back(kids);
  }
  rep.cells_refined = static_cast<Index>(refined.size());
  rep.nodes_added = static_cast<Index>(new_X.size());
  if (refined.empty()) return rep;

  // The new nodes, appended in one go.
  mesh.nodes.conservativeResize(Eigen::NoChange, nodes0 + rep.nodes_added);
  for (std::size_t j = 0; j < new_X.size(); ++j) mesh.nodes.col(nodes0 + static_cast<Index>(j)) = new_X[j];

  std::vector<char> touched(uz(nodes0), 0);  // corners of the refined parents
  for (const auto& c : refined_corners)
    for (Index id : c) touched[uz(id)] = 1;
  auto refined_position = [&](Index cell) -> std::ptrdiff_t {
    const auto it = std::lower_bound(refined.begin(), refined.end(), cell);
    return it != refined.end() && *it == cell ? it - refined.begin() : -1;
  };
  // Corners of a face-set face as they were before this call (child 0 has overwritten its parent).
  auto old_face = [&](const CellFace& cf) {
    const std::ptrdiff_t r = refined_position(cf.cell);
    const auto& c = r >= 0 ? refined_corners[static_cast<std::size_t>(r)] : mesh.cells[uz(cf.cell)];
    std::array<Index, corners_per_face<Dim>> f;
    const auto fc = face_corners<Dim>(cf.face);
    for (std::size_t a = 0; a < f.size(); ++a) f[a] = c[static_cast<std::size_t>(fc[a])];
    return f;
  };

  // Node sets, decided on the face sets before their faces are split.
  for (auto& [name, ids] : mesh.node_sets) {
    std::vector<Index> join;
    const auto fs = mesh.face_sets.find(name);
    if (fs != mesh.face_sets.end()) {
      // Faces of the set around the refined cells, by corner node.
      std::vector<std::pair<Index, std::array<Index, corners_per_face<Dim>>>> around;
      for (const auto& cf : fs->second) {
        const auto f = old_face(cf);
        for (Index id : f)
          if (touched[uz(id)]) around.push_back({id, f});
      }
      std::sort(around.begin(), around.end());
      auto faces_at = [&](Index id) {
        const auto lo = std::lower_bound(around.begin(), around.end(), id,
                                         [](const auto& p, Index v) { return p.first < v; });
        auto hi = lo;
        while (hi != around.end() && hi->first == id) ++hi;
        return std::pair{lo, hi};
      };
      for (std::size_t j = 0; j < new_X.size(); ++j) {
        const int n = new_size[j];
        const Key& k = new_key[j];
        bool on = false;
        if (n == 2) {
          // An edge midpoint lies on a face if it lies on one of the face's edges (the same edge,
          // or a coarser neighbour's edge that contains it); faces are found through its ends.
          for (int end = 0; end < 2 && !on; ++end) {
            const auto [lo, hi] = faces_at(k[static_cast<std::size_t>(end)]);
            for (auto it = lo; it != hi && !on; ++it) {
              const auto& f = it->second;
              const int ne = Dim == 2 ? 1 : corners_per_face<Dim>;
              for (int a = 0; a < ne && !on; ++a)
                on = detail::on_segment<Dim>(new_X[j], mesh.nodes.col(f[static_cast<std::size_t>(a)]),
                                             mesh.nodes.col(f[static_cast<std::size_t>((a + 1) % f.size())]),
                                             1e-8);
            }
          }
        } else if (n < nc) {
          // A face centre lies on a face of the set only if its face is that face.
          const auto [lo, hi] = faces_at(k[0]);
          for (auto it = lo; it != hi && !on; ++it) {
            auto f = it->second;
            std::sort(f.begin(), f.end());
            on = std::equal(f.begin(), f.end(), k.begin());
          }
        }
        if (on) join.push_back(nodes0 + static_cast<Index>(j));
      }
    } else {
      for (std::size_t j = 0; j < new_X.size(); ++j) {
        const int n = new_size[j];
        if (n == nc) continue;
        bool all = true;
        for (int i = 0; i < n && all; ++i)
          all = std::binary_search(ids.begin(), ids.end(), new_key[j][static_cast<std::size_t>(i)]);
        if (all) join.push_back(nodes0 + static_cast<Index>(j));
      }
    }
    ids.insert(ids.end(), join.begin(), join.end());  // new ids exceed every old one: still sorted
  }

  // Face sets: a parent's face becomes the faces of the children on it (same local face number).
  for (auto& [name, faces] : mesh.face_sets) {
    std::vector<CellFace> out;
    out.reserve(faces.size());
    for (const auto& cf : faces) {
      const std::ptrdiff_t r = refined_position(cf.cell);
      if (r < 0) {
        out.push_back(cf);
        continue;
      }
      const int axis = cf.face / 2, side = cf.face % 2;
      for (int b = 0; b < nc; ++b)
        if (((b >> axis) & 1) == side)
          out.push_back({children[static_cast<std::size_t>(r)][static_cast<std::size_t>(b)], cf.face});
    }
    faces = std::move(out);
  }

  // Cell sets: children join their parent's sets.
  for (auto& [name, set] : mesh.cell_sets) {
    const std::size_t old_size = set.size();
    for (std::size_t i = 0; i < old_size; ++i) {
      const std::ptrdiff_t r = refined_position(set[i]);
      if (r < 0) continue;
      for (int b = 1; b < nc; ++b)
        set.push_back(children[static_cast<std::size_t>(r)][static_cast<std::size_t>(b)]);
    }
    std::sort(set.begin() + static_cast<std::ptrdiff_t>(old_size), set.end());
  }

  // Closure over the FE elements around the refined cells: the entities made in this call, and the
  // old nodes for hanging nodes an earlier change may have left.
  const auto candidates = detail::fe_elements_touching<Dim>(mesh, is_efg, cells0, touched);
  rep.cells_converted = detail::close_hanging_nodes<Dim>(
      mesh, is_efg, candidates, [&](const Key& k, int, const Vec<Dim>& X, double tol) {
        return made.count(k) > 0 || existing_node(X, tol) >= 0;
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
template <int Dim>
Index convert_cells(const Mesh<Dim>& mesh, std::vector<char>& is_efg, std::span<const Index> cells) {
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
template <int Dim>
std::vector<Index> elements_with_hanging_nodes(const Mesh<Dim>& mesh, const std::vector<char>& is_efg) {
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
      if (detail::strictly_on_cell_boundary<Dim>(Xe, mesh.nodes.col(h.index), R)) {
        out.push_back(e);
        break;
      }
    }
  }
  return out;
}

}  // namespace meld
