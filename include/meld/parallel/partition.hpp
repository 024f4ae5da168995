#pragma once
/// @file
/// meld::Partition: the cells of a mesh split into parts (one per MPI rank), the nodes renumbered
/// so that the nodes, and hence the equations, each part owns are one contiguous block, and the
/// ghost layer of a part: the nodes its cells' integration points read but another part owns
/// (docs/design.md#distributed-runs). Plain data and serial algorithms: no MPI here; every rank
/// computes the same partition from the same mesh.
///
/// Cells are partitioned by METIS (Karypis & Kumar 1998, k-way on the graph of cells that share a
/// node) where meld::metis is linked (MELD_HAVE_METIS), by recursive coordinate bisection of the
/// cell centroids otherwise. A node is owned by the lowest part among the cells it is a corner of.

#include <meld/assemble/dof_map.hpp>
#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#if defined(MELD_HAVE_METIS)
#include <metis.h>
#endif

namespace meld {

/// How the cells were partitioned.
enum class PartitionMethod {
  metis,      ///< METIS_PartGraphKway on the graph of cells sharing a node
  bisection,  ///< recursive coordinate bisection of the cell centroids (weighted medians)
};

constexpr std::string_view to_string(PartitionMethod m) noexcept {
  return m == PartitionMethod::metis ? "metis" : "bisection";
}

/// Whether this build can partition with METIS (meld::metis linked).
constexpr bool metis_available() noexcept {
#if defined(MELD_HAVE_METIS)
  return true;
#else
  return false;
#endif
}

/// Parameters of meld::partition_cells.
struct PartitionParams {
  /// METIS where it is available (metis_available()); coordinate bisection otherwise or when false.
  bool use_metis = true;
  /// METIS's random seed, fixed so that every rank computes the same partition of the same mesh.
  int seed = 1;
};

/// A partition of the cells of a mesh into `parts` parts and the node numbering that goes with it.
///
/// Node ids come in two numberings: the mesh's ("old") and the partition's ("new"). In the new
/// numbering part `p` owns the nodes `[node_begin[p], node_begin[p + 1])`: the nodes whose lowest
/// part among their cells is `p`, in their old order. A DofMap over the new numbering (DOF
/// `node * Dim + k`, free DOFs numbered in DOF order) therefore gives each part a contiguous block of
/// equations (owned_equations). A node that is the corner of no cell belongs to part 0.
struct Partition {
  int parts = 1;
  PartitionMethod method = PartitionMethod::bisection;
  std::vector<int> cell_part;           ///< per cell, its part
  std::vector<Index> new_id;            ///< per old node id, its new id
  std::vector<Index> old_id;            ///< per new node id, its old id
  std::vector<Index> node_begin{0, 0};  ///< parts + 1 entries: the owned block of each part (new ids)

  Index num_cells() const { return static_cast<Index>(cell_part.size()); }
  Index num_nodes() const { return static_cast<Index>(new_id.size()); }
  /// The cells of part `p`, ascending.
  std::vector<Index> cells_of(int p) const {
    std::vector<Index> c;
    for (Index e = 0; e < num_cells(); ++e)
      if (cell_part[static_cast<std::size_t>(e)] == p) c.push_back(e);
    return c;
  }
  /// Per cell, whether it belongs to part `p` (the selection meld::build_point_tables takes).
  std::vector<char> cell_mask(int p) const {
    std::vector<char> m(cell_part.size(), 0);
    for (std::size_t e = 0; e < cell_part.size(); ++e) m[e] = cell_part[e] == p;
    return m;
  }
  /// The nodes part `p` owns, `[first, last)` in the new numbering.
  std::pair<Index, Index> owned_nodes(int p) const {
    return {node_begin[static_cast<std::size_t>(p)], node_begin[static_cast<std::size_t>(p) + 1]};
  }
  /// The part that owns node `id` (new numbering).
  int owner(Index id) const {
    const auto it = std::upper_bound(node_begin.begin(), node_begin.end(), id);
    return static_cast<int>(it - node_begin.begin()) - 1;
  }
};

namespace detail {

/// The graph of cells that share a node, in compressed rows (`offset` num_cells + 1, `adjacent`),
/// each row ascending and without the cell itself.
template <int Dim, ReferenceCell Cell>
std::pair<std::vector<Index>, std::vector<Index>> cell_graph(const Mesh<Dim, Cell>& mesh) {
  std::vector<std::vector<Index>> node_cells(static_cast<std::size_t>(mesh.num_nodes()));
  for (Index e = 0; e < mesh.num_cells(); ++e)
    for (Index I : mesh.cells[static_cast<std::size_t>(e)])
      node_cells[static_cast<std::size_t>(I)].push_back(e);
  std::vector<Index> offset{0}, adjacent, row;
  for (Index e = 0; e < mesh.num_cells(); ++e) {
    row.clear();
    for (Index I : mesh.cells[static_cast<std::size_t>(e)])
      for (Index o : node_cells[static_cast<std::size_t>(I)])
        if (o != e) row.push_back(o);
    std::sort(row.begin(), row.end());
    row.erase(std::unique(row.begin(), row.end()), row.end());
    adjacent.insert(adjacent.end(), row.begin(), row.end());
    offset.push_back(static_cast<Index>(adjacent.size()));
  }
  return {std::move(offset), std::move(adjacent)};
}

/// Recursive coordinate bisection: the cells `ids` (centroids `X`, weights `w`) into the parts
/// `first .. first + parts - 1`. Each cut is across the longest side of the centroids' bounding box,
/// at the weighted median that gives the two halves weights in proportion to their part counts;
/// ties are broken by cell index, so the result depends on nothing but the mesh.
template <int Dim>
void bisect(const PointMatrix<Dim>& X, std::span<const double> w, std::span<Index> ids, int first, int parts,
            std::vector<int>& part) {
  if (parts == 1 || ids.size() <= 1) {
    for (Index e : ids) part[static_cast<std::size_t>(e)] = first;
    return;
  }
  Vec<Dim> lo = Vec<Dim>::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (Index e : ids) {
    lo = lo.cwiseMin(X.col(e));
    hi = hi.cwiseMax(X.col(e));
  }
  int axis = 0;
  (hi - lo).maxCoeff(&axis);
  std::sort(ids.begin(), ids.end(), [&](Index a, Index b) {
    const double xa = X(axis, a), xb = X(axis, b);
    return xa < xb || (xa == xb && a < b);
  });
  const int left = parts / 2;
  double total = 0.0;
  for (Index e : ids) total += w[static_cast<std::size_t>(e)];
  const double target = total * left / parts;
  std::size_t cut = 0;
  double acc = 0.0;
  while (cut + 1 < ids.size() && acc + 0.5 * w[static_cast<std::size_t>(ids[cut])] < target)
    acc += w[static_cast<std::size_t>(ids[cut++])];
  cut = std::max<std::size_t>(cut, 1);
  bisect<Dim>(X, w, ids.first(cut), first, left, part);
  bisect<Dim>(X, w, ids.subspan(cut), first + left, parts - left, part);
}

}  // namespace detail

/// The ownership and the node numbering of a given assignment of cells to parts (Partition's
/// rule: a node belongs to the lowest part among the cells it is a corner of). Raises meld::Error
/// when `cell_part` does not have one part in `[0, parts)` per cell.
template <int Dim, ReferenceCell Cell>
Partition partition_from_cell_parts(const Mesh<Dim, Cell>& mesh, int parts, std::vector<int> cell_part,
                                    PartitionMethod method = PartitionMethod::bisection) {
  if (parts < 1) raise("partition: the number of parts must be at least 1, got ", parts);
  if (static_cast<Index>(cell_part.size()) != mesh.num_cells())
    raise("partition: ", cell_part.size(), " cell parts for ", mesh.num_cells(), " cells");
  Partition P;
  P.parts = parts;
  P.method = method;
  const auto nn = static_cast<std::size_t>(mesh.num_nodes());
  std::vector<int> node_part(nn, parts);
  for (Index e = 0; e < mesh.num_cells(); ++e) {
    const int p = cell_part[static_cast<std::size_t>(e)];
    if (p < 0 || p >= parts) raise("partition: cell ", mesh.cell_id(e), " is given part ", p, " of ", parts);
    for (Index I : mesh.cells[static_cast<std::size_t>(e)]) {
      int& q = node_part[static_cast<std::size_t>(I)];
      q = std::min(q, p);
    }
  }
  for (int& q : node_part)
    if (q == parts) q = 0;  // in no cell
  P.node_begin.assign(static_cast<std::size_t>(parts) + 1, 0);
  for (int q : node_part) ++P.node_begin[static_cast<std::size_t>(q) + 1];
  std::partial_sum(P.node_begin.begin(), P.node_begin.end(), P.node_begin.begin());
  std::vector<Index> next(P.node_begin.begin(), P.node_begin.end() - 1);
  P.new_id.resize(nn);
  P.old_id.resize(nn);
  for (std::size_t I = 0; I < nn; ++I) {
    const Index id = next[static_cast<std::size_t>(node_part[I])]++;
    P.new_id[I] = id;
    P.old_id[static_cast<std::size_t>(id)] = static_cast<Index>(I);
  }
  P.cell_part = std::move(cell_part);
  return P;
}

/// Partition the cells of `mesh` into `parts` parts: METIS k-way on the graph of cells that share
/// a node where available (PartitionParams::use_metis and metis_available()), recursive coordinate
/// bisection of the centroids otherwise. `cell_weights` (one per cell, positive; empty: all 1)
/// balance the work, e.g. an EFG cell's integration points times their support size.
/// Deterministic: the same mesh gives the same partition on every rank.
/// Raises meld::Error for fewer than 1 part, wrong weights, or a METIS failure.
template <int Dim, ReferenceCell Cell>
Partition partition_cells(const Mesh<Dim, Cell>& mesh, int parts, const PartitionParams& p = {},
                          std::span<const double> cell_weights = {}) {
  if (parts < 1) raise("partition: the number of parts must be at least 1, got ", parts);
  const Index nc = mesh.num_cells();
  if (!cell_weights.empty() && static_cast<Index>(cell_weights.size()) != nc)
    raise("partition: ", cell_weights.size(), " cell weights for ", nc, " cells");
  for (std::size_t e = 0; e < cell_weights.size(); ++e)
    if (!(cell_weights[e] > 0.0))
      raise("partition: cell ", mesh.cell_id(static_cast<Index>(e)), " has weight ", cell_weights[e],
            " (expected a positive number)");
  std::vector<int> part(static_cast<std::size_t>(nc), 0);
  if (parts == 1 || nc == 0) return partition_from_cell_parts(mesh, parts, std::move(part));
#if defined(MELD_HAVE_METIS)
  if (p.use_metis) {
    const auto [offset, adjacent] = detail::cell_graph(mesh);
    constexpr auto idx_max = static_cast<Index>(std::numeric_limits<idx_t>::max());
    if (nc > idx_max || static_cast<Index>(adjacent.size()) > idx_max)
      raise("partition: ", nc, " cells with ", adjacent.size(), " adjacencies exceed METIS's index type (",
            sizeof(idx_t) * 8, " bits)");
    std::vector<idx_t> xadj(offset.begin(), offset.end()), adjncy(adjacent.begin(), adjacent.end()), vwgt;
    if (!cell_weights.empty()) {
      // METIS takes integer weights: scaled so that the lightest cell weighs about 100.
      const double lightest = *std::min_element(cell_weights.begin(), cell_weights.end());
      for (double w : cell_weights)
        vwgt.push_back(static_cast<idx_t>(std::max(1.0, std::round(100.0 * w / lightest))));
    }
    idx_t n = static_cast<idx_t>(nc), ncon = 1, nparts = parts, cut = 0;
    idx_t options[METIS_NOPTIONS];
    METIS_SetDefaultOptions(options);
    options[METIS_OPTION_SEED] = p.seed;
    options[METIS_OPTION_NUMBERING] = 0;
    std::vector<idx_t> out(static_cast<std::size_t>(nc), 0);
    const int status =
        METIS_PartGraphKway(&n, &ncon, xadj.data(), adjncy.data(), vwgt.empty() ? nullptr : vwgt.data(),
                            nullptr, nullptr, &nparts, nullptr, nullptr, options, &cut, out.data());
    if (status != METIS_OK)
      raise("partition: METIS_PartGraphKway failed (status ", status, ") for ", nc, " cells into ", parts,
            " parts");
    std::copy(out.begin(), out.end(), part.begin());
    return partition_from_cell_parts(mesh, parts, std::move(part), PartitionMethod::metis);
  }
#endif
  (void)p;
  PointMatrix<Dim> X(Dim, nc);
  for (Index e = 0; e < nc; ++e) X.col(e) = mesh.centroid(e);
  std::vector<double> w(cell_weights.begin(), cell_weights.end());
  if (w.empty()) w.assign(static_cast<std::size_t>(nc), 1.0);
  std::vector<Index> ids(static_cast<std::size_t>(nc));
  std::iota(ids.begin(), ids.end(), Index{0});
  detail::bisect<Dim>(X, w, ids, 0, parts, part);
  return partition_from_cell_parts(mesh, parts, std::move(part), PartitionMethod::bisection);
}

/// `mesh` with its nodes renumbered: node `old_id[id]` becomes node `id` (`old_id` a permutation
/// of the node ids, `new_id` its inverse). Node columns permuted, cell corners and node sets mapped
/// (node sets sorted again); cells, cell ids, face and cell sets unchanged.
template <int Dim, ReferenceCell Cell>
Mesh<Dim, Cell> renumbered(const Mesh<Dim, Cell>& mesh, std::span<const Index> old_id,
                           std::span<const Index> new_id) {
  if (static_cast<Index>(old_id.size()) != mesh.num_nodes() || new_id.size() != old_id.size())
    raise("renumbered: a numbering of ", old_id.size(), " nodes (inverse ", new_id.size(), ") for a mesh of ",
          mesh.num_nodes());
  Mesh<Dim, Cell> m = mesh;
  for (Index id = 0; id < m.num_nodes(); ++id)
    m.nodes.col(id) = mesh.nodes.col(old_id[static_cast<std::size_t>(id)]);
  for (auto& c : m.cells)
    for (auto& I : c) I = new_id[static_cast<std::size_t>(I)];
  for (auto& [name, ids] : m.node_sets) {
    for (auto& I : ids) I = new_id[static_cast<std::size_t>(I)];
    std::sort(ids.begin(), ids.end());
  }
  return m;
}

/// `mesh` in the partition's node numbering (renumbered with Partition::old_id and new_id).
template <int Dim, ReferenceCell Cell>
Mesh<Dim, Cell> renumbered(const Mesh<Dim, Cell>& mesh, const Partition& P) {
  if (P.num_nodes() != mesh.num_nodes() || P.num_cells() != mesh.num_cells())
    raise("renumbered: the partition has ", P.num_nodes(), " nodes and ", P.num_cells(), " cells, the mesh ",
          mesh.num_nodes(), " and ", mesh.num_cells());
  return renumbered(mesh, std::span<const Index>(P.old_id), std::span<const Index>(P.new_id));
}

/// The equations part `p` owns, `[first, last)`: those of its nodes, for a DofMap over the
/// partition's node numbering (one contiguous block, because free DOFs are numbered in DOF order).
template <int Dim>
std::pair<Index, Index> owned_equations(const DofMap<Dim>& dofs, const Partition& P, int p) {
  if (dofs.num_nodes() != P.num_nodes())
    raise("owned_equations: the DOF map has ", dofs.num_nodes(), " nodes, the partition ", P.num_nodes());
  const auto first_equation_from = [&](Index node) {
    for (Index d = node * Dim; d < dofs.num_dofs(); ++d)
      if (const Index q = dofs.eq(d); q >= 0) return q;
    return dofs.num_equations();
  };
  const auto [n0, n1] = P.owned_nodes(p);
  return {first_equation_from(n0), first_equation_from(n1)};
}

/// The nodes a part reads and the ones among them that it owns.
struct GhostLayer {
  Index owned_begin = 0, owned_end = 0;  ///< owned nodes, new numbering
  std::vector<Index> ghosts;             ///< the other nodes the part's points read, ascending
  bool owns(Index id) const { return id >= owned_begin && id < owned_end; }
  bool contains(Index id) const { return owns(id) || std::binary_search(ghosts.begin(), ghosts.end(), id); }
  Index size() const { return owned_end - owned_begin + static_cast<Index>(ghosts.size()); }
};

/// The ghost layer of part `p` of a mesh in the partition's numbering: the corners of its cells
/// and, for its EFG cells, every node of `zone` whose support reaches the cell, i.e. whose ball
/// `|X - X_I| <= d_I` meets the ball around the cell's corners (which holds the cell, so every
/// integration point of it and every boundary point of VCI), less the nodes it owns. The radii are
/// the zone's current ones: take the layer after the tables are built, once supports have widened.
/// @param is_efg one flag per cell
template <int Dim, ReferenceCell Cell>
GhostLayer ghost_layer(const Mesh<Dim, Cell>& mesh, const Partition& P, int p,
                       const std::vector<char>& is_efg, const EfgZone<Dim>& zone) {
  if (P.num_cells() != mesh.num_cells() || static_cast<Index>(is_efg.size()) != mesh.num_cells())
    raise("ghost_layer: one part and one zone flag per cell needed");
  GhostLayer g;
  std::tie(g.owned_begin, g.owned_end) = P.owned_nodes(p);
  std::vector<char> reads(static_cast<std::size_t>(mesh.num_nodes()), 0);
  SupportCandidates<Dim> cand;
  for (Index e = 0; e < mesh.num_cells(); ++e) {
    if (P.cell_part[static_cast<std::size_t>(e)] != p) continue;
    for (Index I : mesh.cells[static_cast<std::size_t>(e)]) reads[static_cast<std::size_t>(I)] = 1;
    if (!is_efg[static_cast<std::size_t>(e)] || zone.empty()) continue;
    const auto Xe = mesh.cell_coordinates(e);
    const Vec<Dim> centre = Xe.rowwise().mean();
    // A hair wider: candidates() compares strictly, a support may end exactly on the ball.
    const double r = (Xe.colwise() - centre).colwise().norm().maxCoeff() * (1.0 + 1e-9);
    zone.candidates(centre, r, cand);
    for (Index a : cand.nodes) reads[static_cast<std::size_t>(zone.nodes()[static_cast<std::size_t>(a)])] = 1;
  }
  for (Index I = 0; I < mesh.num_nodes(); ++I)
    if (reads[static_cast<std::size_t>(I)] && !g.owns(I)) g.ghosts.push_back(I);
  return g;
}

}  // namespace meld
