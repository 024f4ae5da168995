#pragma once
/// @file
/// Voronoi cells of a node set, clipped to a box: cell volume, natural neighbours and nodal
/// spacing `h_I` (DESIGN.md section 4). Written in-house on plain arrays; no Voronoi library.
/// The narrative, with measured figures, is docs/voronoi.md.
///
/// **Algorithm.** Each cell is built on its own. It starts as the node's box, in coordinates
/// relative to the node `X_I`, and is clipped by the bisector half-space of one node `X_J` at a
/// time, nearest first:
/// @f[ H_J = \{ v : p_J \cdot v \le |p_J|^2 / 2 \}, \qquad p_J = X_J - X_I . @f]
///
/// **Security radius.** Let `R` be the largest distance from `X_I` to a vertex of the current cell;
/// the cell lies in the ball `B(X_I, R)`. A node at distance `|p_J| >= 2R` has its bisector at
/// distance `|p_J|/2 >= R` from `X_I`, so `p_J . v <= |p_J| R <= |p_J|^2/2` for every vertex `v`: it
/// cannot cut. Clipping only shrinks the cell, so `R` never grows and every farther node is
/// excluded too: the loop stops at the first node with `|p_J|^2 > 4 R^2` (squared, no roots).
/// Next to a much finer region the ball `B(X_I, 2R)` may hold thousands of nodes that cannot cut;
/// after a fixed number of tries each vertex `v` is then checked on its own: a node cuts `v`
/// exactly when it is closer to `v` than `X_I` is, so one nearest-node query per vertex either
/// finds a cutting node or proves that none exists.
///
/// **Neighbour fetching, determinism.** The full diagram visits nodes along a Morton curve, in
/// groups that are leaves of the implied octree; each group makes one kd-tree radius query and each
/// member takes from it the ball it is sure to be complete in. Whatever the source (that list, the
/// `batch` nearest for a single cell, later radius queries of growing size), the bisectors are
/// clipped in the global order of (distance, node id), so each cell is bitwise a function of its
/// node alone: independent of thread count, grouping and batch size.
///
/// **Robustness.** A vertex is *outside* a bisector when its signed distance exceeds
/// `eps = coincidence_tolerance * diag(box) / 4`, *on* it within `eps`, *inside* otherwise; each
/// vertex is classified once per plane and the new topology follows from those labels alone. A
/// plane cuts only when some vertex is outside, so a bisector that merely touches the cell at a
/// vertex or an edge (lattices, cospherical nodes) changes nothing and makes no face. In 3D a new
/// vertex next to a kept vertex that is on the plane takes its position bitwise, so a vertex where
/// k > 3 faces meet is stored as coincident copies that always classify alike; a face counts as a
/// natural neighbour when it is wider than the band, `area > eps * longest edge`, a property of the
/// face alone, so both cells sharing it agree. Inconsistent labels (impossible for an exactly
/// convex cell) make the cell rebuild with a wider band. A cloud whose box extent lies outside
/// [2^-64, 2^64] is built scaled by a power of two (exact), so squared distances never underflow
/// or overflow and the construction terminates for every finite input (docs/voronoi.md).

/// **Code.** This header is the public face. The internals live in `geometry/detail/`:
/// convex_clip.hpp (vertex labels, clip outcome), convex_polygon.hpp and convex_polyhedron.hpp
/// (the cell and its clipping by one half-space), voronoi_cell_builder.hpp (one cell: the
/// neighbour loop, its stopping rule, vertex verification, the rebuild with a wider band),
/// voronoi_sweep.hpp (all cells: Morton groups sharing queries, threads, the lowest failure) and
/// voronoi_neighbours.hpp (natural-neighbour CSR, made symmetric). Failures inside are values
/// (detail::Clip, detail::CellFailure); only the functions here raise meld::Error.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/geometry/box.hpp>
#include <meld/geometry/detail/voronoi_cell_builder.hpp>
#include <meld/geometry/detail/voronoi_neighbours.hpp>
#include <meld/geometry/detail/voronoi_sweep.hpp>
#include <meld/geometry/kdtree.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <optional>
#include <span>
#include <vector>

namespace meld {

/// Options of the Voronoi construction.
struct VoronoiOptions {
  /// Keep the vertices of every cell in VoronoiDiagram::vertices (costs memory).
  bool keep_vertices = false;
  /// Collect natural neighbours (the CSR arrays of VoronoiDiagram).
  bool neighbours = true;
  /// k-nearest batch that starts a single cell (voronoi_cell; the full diagram shares queries
  /// between neighbouring nodes instead). Only speed depends on it, never the result.
  int batch = 32;
  /// Two nodes closer than this times the box diagonal are coincident (a meld::Error); a quarter
  /// of it is the thickness of the "on the plane" band used to classify cell vertices.
  double coincidence_tolerance = 1e-10;
};

/// One Voronoi cell.
/// @tparam Dim 2 or 3
template <int Dim>
struct VoronoiCell {
  std::vector<Vec<Dim>> vertices;  ///< cell vertices, global coordinates, no particular order
  std::vector<Index> neighbours;   ///< natural neighbours, ascending
  double volume = 0.0;             ///< cell volume (area in 2D)
  double h = 0.0;                  ///< largest distance from the node to a cell vertex
};

/// Voronoi cells of every node of a kd-tree, clipped to a box.
/// @tparam Dim 2 or 3
template <int Dim>
struct VoronoiDiagram {
  Eigen::VectorXd h;       ///< `h_I`, largest distance from `X_I` to a vertex of its cell (n)
  Eigen::VectorXd volume;  ///< cell volumes (areas in 2D) (n)
  /// Natural neighbours in CSR form: those of node I are `neighbour_ids[neighbour_offsets[I] ..
  /// neighbour_offsets[I+1])`, ascending. Empty unless VoronoiOptions::neighbours.
  std::vector<Index> neighbour_offsets, neighbour_ids;
  /// Vertices of each cell (global coordinates); empty unless VoronoiOptions::keep_vertices.
  std::vector<std::vector<Vec<Dim>>> vertices;
  /// Pairs (I, J) where only one of the two cells had a face on their common bisector before the
  /// relation was made symmetric (by union). Zero for one common box in all but near-degenerate
  /// input; with per-node boxes a box may cut a shared face away from one side only.
  Index one_sided_pairs = 0;

  Index size() const { return h.size(); }
  /// Natural neighbours of node `I`, ascending.
  std::span<const Index> neighbours(Index I) const {
    MELD_ASSERT(!neighbour_offsets.empty(), "VoronoiDiagram::neighbours: neighbours were not collected");
    MELD_ASSERT(I >= 0 && I + 1 < static_cast<Index>(neighbour_offsets.size()),
                "VoronoiDiagram::neighbours: node index out of range");
    const auto b = static_cast<std::size_t>(neighbour_offsets[static_cast<std::size_t>(I)]);
    const auto e = static_cast<std::size_t>(neighbour_offsets[static_cast<std::size_t>(I) + 1]);
    return {neighbour_ids.data() + b, e - b};
  }
};

namespace detail {

/// The exponent e of the power of two 2^e that brings the largest box extent `extent` into [1, 2),
/// or 0 when the cloud's scale is safe as it is. The cell loop works with squared distances: below
/// an extent of about 1e-150 they underflow (the neighbour search stops growing: it looped forever)
/// and above about 1e150 they overflow. Within [2^-64, 2^64] every squared distance the loop forms
/// (down to coincidence_tolerance^2 times the diagonal^2) is a normal number, so nothing is scaled
/// and the result is that of the input's own coordinates. A power of two scales exactly: every
/// operation of the scaled problem is the scaled operation, so the cells are those of the cloud at
/// scale 1 to the last bit, only their volumes and h are multiplied back.
inline int voronoi_scale_exponent(double extent) {
  if (!(extent > 0.0) || !std::isfinite(extent)) return 0;  // an invalid box: check_voronoi_box says so
  if (extent >= 0x1p-64 && extent <= 0x1p64) return 0;
  return -std::ilogb(extent);
}

/// The largest extent of any of the boxes.
template <int Dim, class BoxOf>
double largest_extent(Index n, BoxOf box_of) {
  double m = 0.0;
  for (Index I = 0; I < n; ++I) m = std::max(m, box_of(I).extent().maxCoeff());
  return m;
}

/// `b` times 2^e, exactly.
template <int Dim>
Box<Dim> scaled_box(const Box<Dim>& b, int e) {
  Box<Dim> s;
  for (int k = 0; k < Dim; ++k) {
    s.lo[k] = std::ldexp(b.lo[k], e);
    s.hi[k] = std::ldexp(b.hi[k], e);
  }
  return s;
}

/// The nodes of `tree` times 2^e, exactly.
template <int Dim>
KdTree<Dim> scaled_tree(const KdTree<Dim>& tree, int e) {
  PointMatrix<Dim> P = tree.points();
  for (Index j = 0; j < P.cols(); ++j)
    for (int k = 0; k < Dim; ++k) P(k, j) = std::ldexp(P(k, j), e);
  return KdTree<Dim>(std::move(P));
}

/// A diagram or cell of the cloud scaled by 2^e, brought back to the input's scale: h and the
/// vertices times 2^-e, volumes times 2^-(Dim e) (0 or infinity when the true volume is not a
/// representable number, e.g. 1e-600 for a cloud at scale 1e-200 in 3D).
template <int Dim>
void unscale(VoronoiDiagram<Dim>& d, int e) {
  for (Index I = 0; I < d.size(); ++I) {
    d.h[I] = std::ldexp(d.h[I], -e);
    d.volume[I] = std::ldexp(d.volume[I], -Dim * e);
  }
  for (auto& vs : d.vertices)
    for (auto& v : vs)
      for (int k = 0; k < Dim; ++k) v[k] = std::ldexp(v[k], -e);
}

/// The whole diagram; `box_of(I)` gives node I's box. The input checks, then the sweep over the
/// cells and the neighbour CSR (both in geometry/detail/); a failed cell is raised here.
/// `unscale_exponent`: the cloud was scaled by 2^-unscale_exponent (see voronoi_scale_exponent); a
/// failure's distances are reported at the input's scale.
template <int Dim, class BoxOf>
VoronoiDiagram<Dim> voronoi_impl(const KdTree<Dim>& tree, BoxOf box_of, const VoronoiOptions& opt,
                                 int unscale_exponent = 0) {
  const CellOptions cell_opt{opt.batch, opt.coincidence_tolerance};
  check_cell_options(cell_opt);
  const Index n = tree.size();
  for (Index I = 0; I < n; ++I) check_voronoi_box(tree, I, box_of(I));
  VoronoiDiagram<Dim> out;
  out.h.resize(n);
  out.volume.resize(n);
  if (opt.keep_vertices) out.vertices.resize(static_cast<std::size_t>(n));
  const VoronoiGroups groups = n > 0 ? voronoi_groups(tree.points(), kGroupSize<Dim>) : VoronoiGroups{};
  const int n_threads = voronoi_threads();
  NeighbourLists lists(n_threads, opt.neighbours ? n : 0);
  const auto failure = sweep_cells(
      tree, groups, n_threads, box_of, cell_opt, [&](Index I, int t, const VoronoiCellBuilder<Dim>& builder) {
        const auto& cell = builder.cell();
        out.h[I] = builder.h();
        out.volume[I] = cell.volume();
        if (opt.neighbours) lists.add(t, I, cell);
        if (opt.keep_vertices) cell.vertices(out.vertices[static_cast<std::size_t>(I)], tree.point(I));
      });
  if (failure) failure->rescaled(unscale_exponent).raise();
  if (opt.neighbours)
    out.one_sided_pairs = lists.to_csr(groups.order, out.neighbour_offsets, out.neighbour_ids);
  return out;
}

}  // namespace detail

/// Voronoi diagram of the nodes of `tree`, every cell clipped to `box`: per node the volume, the
/// spacing `h_I = max_v |v - X_I|` over the cell's vertices, the natural neighbours (nodes whose
/// bisector carries a face of positive measure: an edge in 2D) and optionally the vertices.
/// The volumes sum to `box.volume()`. On a regular grid of spacing `a`, an interior
/// @f$ h_I = a \sqrt{\mathrm{Dim}} / 2 @f$. Runs in parallel over the nodes under OpenMP; the
/// result does not depend on the thread count.
/// @tparam Dim 2 or 3
/// @param tree kd-tree over the `Dim x n` node positions
/// @param box bounding box; every node must lie in it
/// @throws meld::Error if a node lies outside the box or two nodes coincide (naming them), or if
///         a cell cannot be built consistently (input degenerate at the tolerance scale)
template <int Dim>
VoronoiDiagram<Dim> voronoi(const KdTree<Dim>& tree, const Box<Dim>& box, const VoronoiOptions& opt = {}) {
  const int e = detail::voronoi_scale_exponent(box.extent().maxCoeff());
  if (e == 0)
    return detail::voronoi_impl<Dim>(
        tree, [&box](Index) -> const Box<Dim>& { return box; }, opt);
  detail::check_cell_options({opt.batch, opt.coincidence_tolerance});
  for (Index I = 0; I < tree.size(); ++I) detail::check_voronoi_box(tree, I, box);
  const KdTree<Dim> scaled = detail::scaled_tree(tree, e);
  const Box<Dim> sbox = detail::scaled_box(box, e);
  auto out = detail::voronoi_impl<Dim>(
      scaled, [&sbox](Index) -> const Box<Dim>& { return sbox; }, opt, -e);
  detail::unscale(out, e);
  return out;
}

/// As above, but node I's cell starts from (and is clipped to) its own box `per_node_boxes[I]`,
/// e.g. the box of the elements around it. Neighbours are made symmetric by union (see
/// VoronoiDiagram::one_sided_pairs).
/// @param per_node_boxes one box per node, each containing its node
template <int Dim>
VoronoiDiagram<Dim> voronoi(const KdTree<Dim>& tree, std::span<const Box<Dim>> per_node_boxes,
                            const VoronoiOptions& opt = {}) {
  if (static_cast<Index>(per_node_boxes.size()) != tree.size())
    raise("voronoi: ", per_node_boxes.size(), " per-node boxes for ", tree.size(), " nodes");
  const auto box_of = [per_node_boxes](Index I) -> const Box<Dim>& {
    return per_node_boxes[static_cast<std::size_t>(I)];
  };
  const int e = detail::voronoi_scale_exponent(detail::largest_extent<Dim>(tree.size(), box_of));
  if (e == 0) return detail::voronoi_impl<Dim>(tree, box_of, opt);
  detail::check_cell_options({opt.batch, opt.coincidence_tolerance});
  for (Index I = 0; I < tree.size(); ++I) detail::check_voronoi_box(tree, I, box_of(I));
  const KdTree<Dim> scaled = detail::scaled_tree(tree, e);
  std::vector<Box<Dim>> boxes(per_node_boxes.size());
  for (std::size_t I = 0; I < boxes.size(); ++I) boxes[I] = detail::scaled_box(per_node_boxes[I], e);
  auto out = detail::voronoi_impl<Dim>(
      scaled, [&boxes](Index I) -> const Box<Dim>& { return boxes[static_cast<std::size_t>(I)]; }, opt, -e);
  detail::unscale(out, e);
  return out;
}

/// The Voronoi cell of one node, clipped to `box`, with its vertices (whatever
/// `opt.keep_vertices`): bitwise the cell that voronoi(tree, box, opt) computes for that node,
/// found from the node's `opt.batch` nearest neighbours instead of a shared query. Nothing in the
/// library calls it (EfgZone computes the whole diagram on every build); it serves users who need
/// a few cells, and the tests, which check the diagram against it cell by cell.
/// @throws meld::Error if the node is not in the tree, lies outside the box or coincides with
///         another node
template <int Dim>
VoronoiCell<Dim> voronoi_cell(const KdTree<Dim>& tree, Index node, const Box<Dim>& box,
                              const VoronoiOptions& opt = {}) {
  if (node < 0 || node >= tree.size())
    raise("voronoi_cell: node ", node, " is not in the tree of ", tree.size());
  const detail::CellOptions cell_opt{opt.batch, opt.coincidence_tolerance};
  detail::check_cell_options(cell_opt);
  detail::check_voronoi_box(tree, node, box);
  // As voronoi(): squared distances must neither underflow nor overflow (see voronoi_scale_exponent).
  const int e = detail::voronoi_scale_exponent(box.extent().maxCoeff());
  std::optional<KdTree<Dim>> scaled;
  if (e != 0) scaled.emplace(detail::scaled_tree(tree, e));
  const KdTree<Dim>& t = e != 0 ? *scaled : tree;
  const Box<Dim> b = e != 0 ? detail::scaled_box(box, e) : box;
  detail::VoronoiCellBuilder<Dim> builder(t, cell_opt);
  if (auto failure = builder.build(node, b)) failure->rescaled(-e).raise();
  const auto& cell = builder.cell();
  VoronoiCell<Dim> c;
  c.volume = std::ldexp(cell.volume(), -Dim * e);
  c.h = std::ldexp(builder.h(), -e);
  if (opt.neighbours) {
    cell.neighbours(c.neighbours);
    std::sort(c.neighbours.begin(), c.neighbours.end());
  }
  cell.vertices(c.vertices, t.point(node));
  for (auto& v : c.vertices)
    for (int k = 0; k < Dim; ++k) v[k] = std::ldexp(v[k], -e);
  return c;
}

}  // namespace meld
