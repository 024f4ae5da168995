#pragma once
/// @file
/// Integration points described the same way for FE and EFG: weight, node list, shape-function
/// values and reference gradients. The total-Lagrangian assembly runs over such a table and does
/// not care where a point came from.

#include <meld/core/error.hpp>
#include <meld/core/memory.hpp>
#include <meld/core/types.hpp>
#include <meld/fe/element.hpp>
#include <meld/fe/gauss.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <span>
#include <vector>

namespace meld {

/// What the volume stabilisation of a cell-mean F-bar cell holds each point's `ln J_q` to
/// (docs/theory.md#volume-stabilisation-of-f-bar): `linear`, the weighted linear least-squares fit of
/// `ln J` over the cell's points (constant and linear variations across the cell cost nothing);
/// `mean`, the cell's `ln J_0` (which resists a linear variation too).
enum class StabilisationFit { linear, mean };

/// Integration points in compressed rows: point q couples nodes `node[offset[q] .. offset[q+1])`,
/// with values `N` and reference gradients `dN` (`Dim x total`, one column per (point, node)).
/// `fbar_point[q]` says where the F-bar method takes `J_0` for point q: the point of the centre
/// table that it names (FE elements: `J_0 = det F` at the element's centre), `cell_mean` (EFG
/// background cells: `J_0` = the volume average of `det F` over the cell's points), or -1 (the plain
/// deformation gradient). Every point of a cell has the same link.
template <int Dim>
struct PointTable {
  std::vector<Index> offset{0};
  std::vector<Index> node;
  Eigen::VectorXd N;
  PointMatrix<Dim> dN;
  std::vector<double> weight;  ///< quadrature weight times det J, in the reference configuration
  std::vector<Vec<Dim>> X;     ///< reference position of each point
  std::vector<Index> cell;     ///< the element or background cell the point belongs to
  std::vector<Index> fbar_point;
  /// `fbar_point` of a point whose `J_0` is the average of `det F` over its cell (meld::use_cell_mean_fbar).
  static constexpr Index cell_mean = -2;
  /// Test-function gradients where they differ from `dN` (Petrov-Galerkin, e.g. after the
  /// variationally consistent integration correction of EFG points); empty otherwise.
  PointMatrix<Dim> dNt;

  Index size() const { return static_cast<Index>(weight.size()); }
  int num_nodes(Index q) const { return static_cast<int>(offset[q + 1] - offset[q]); }
  std::span<const Index> nodes(Index q) const {
    return {node.data() + offset[static_cast<std::size_t>(q)], static_cast<std::size_t>(num_nodes(q))};
  }
  auto grads(Index q) const { return dN.middleCols(offset[static_cast<std::size_t>(q)], num_nodes(q)); }
  bool has_test_gradients() const { return dNt.cols() > 0; }
  /// Test-function gradients of point q (`dN` unless a correction was applied).
  auto test_grads(Index q) const {
    return (has_test_gradients() ? dNt : dN).middleCols(offset[static_cast<std::size_t>(q)], num_nodes(q));
  }
  auto values(Index q) const { return N.segment(offset[static_cast<std::size_t>(q)], num_nodes(q)); }

  /// Append a point; `n` (n) values and `g` (Dim x n) gradients for the nodes `ids`.
  template <class Ids, class Values, class Grads>
  void add(double w, const Vec<Dim>& x, Index owner, const Ids& ids, const Values& n, const Grads& g,
           Index fbar = -1) {
    const auto k = static_cast<Index>(ids.size());
    const Index start = offset.back();
    node.insert(node.end(), ids.begin(), ids.end());
    offset.push_back(start + k);
    if (N.size() < start + k) {
      const Index cap = std::max<Index>(start + k, 2 * N.size());
      N.conservativeResize(cap);
      dN.conservativeResize(Dim, cap);
    }
    N.segment(start, k) = n;
    dN.middleCols(start, k) = g;
    weight.push_back(w);
    X.push_back(x);
    cell.push_back(owner);
    fbar_point.push_back(fbar);
  }
  /// Resize to `points` points and `entries` (point, node) entries: existing points and entries are
  /// kept (or cut off), new ones are left for the caller to fill, offsets included; new points get
  /// no F-bar link. For writers that know the sizes in advance (add_efg_points).
  /// Storage that grows is advised to use huge pages before it is first written (core/memory.hpp).
  void resize(Index points, Index entries) {
    const auto np = static_cast<std::size_t>(points);
    offset.resize(np + 1);
    weight.resize(np);
    X.resize(np);
    cell.resize(np);
    fbar_point.resize(np, -1);
    const auto ne = static_cast<std::size_t>(entries), old = node.size();
    if (ne > old) {
      node.reserve(ne);
      detail::advise_huge_pages(node.data() + old, (ne - old) * sizeof(Index));
    }
    node.resize(ne);
    const Index n_before = N.size(), g_before = dN.cols();
    N.conservativeResize(entries);
    dN.conservativeResize(Dim, entries);
    if (entries > n_before)
      detail::advise_huge_pages(N.data() + n_before,
                                static_cast<std::size_t>(entries - n_before) * sizeof(double));
    if (entries > g_before)
      detail::advise_huge_pages(dN.data() + Dim * g_before,
                                static_cast<std::size_t>(Dim * (entries - g_before)) * sizeof(double));
    if (has_test_gradients()) dNt.conservativeResize(Dim, entries);
  }
  /// Whether any point has an F-bar link (its tangent is then unsymmetric).
  bool has_fbar() const {
    return std::any_of(fbar_point.begin(), fbar_point.end(), [](Index z) { return z != -1; });
  }
  /// Drop spare capacity once the table is complete.
  void shrink() {
    N.conservativeResize(offset.back());
    dN.conservativeResize(Dim, offset.back());
    if (has_test_gradients()) dNt.conservativeResize(Dim, offset.back());
  }
};

/// FE integration points of the given cells with the cell's Gauss rule of the given order
/// (`Cell::gauss(order)`: `order`^Dim points on quad4 / hex8). With `fbar`, also fills `centres`
/// with one centre point per cell (weight: the cell's volume at the centre's det J) and links every
/// Gauss point to it. Raises meld::Error naming the element if det J is not positive at a point.
template <int Dim, ReferenceCell Cell>
void add_fe_points(const Mesh<Dim, Cell>& mesh, std::span<const Index> cells, int order,
                   PointTable<Dim>& table, PointTable<Dim>* centres = nullptr) {
  const QuadratureRule<Dim> rule = Cell::gauss(order);
  const Vec<Dim> xi_centre = reference_centre<Cell>();
  const double measure = centres ? reference_measure<Cell>() : 0.0;
  ShapeVector<Cell> N;
  ShapeGradients<Cell> dN;
  for (Index e : cells) {
    const auto Xe = mesh.cell_coordinates(e);
    const auto& ids = mesh.cells[static_cast<std::size_t>(e)];
    Index centre = -1;
    if (centres) {
      const double detJ = cell_shape_gradients<Dim, Cell>(Xe, xi_centre, N, dN);
      if (!(detJ > 0.0)) raise("element ", mesh.cell_id(e), ": det J = ", detJ, " at its centre");
      centre = centres->size();
      centres->add(detJ * measure, Xe * N, e, ids, N, dN);
    }
    for (int q = 0; q < rule.size(); ++q) {
      const double detJ =
          cell_shape_gradients<Dim, Cell>(Xe, rule.points[static_cast<std::size_t>(q)], N, dN);
      if (!(detJ > 0.0))
        raise("element ", mesh.cell_id(e), " is inverted or degenerate: det J = ", detJ, " at Gauss point ",
              q);
      table.add(rule.weights[static_cast<std::size_t>(q)] * detJ, Xe * N, e, ids, N, dN, centre);
    }
  }
}

/// The EFG zone's F-bar: points `first` .. end of `table` take `J_0` from the volume average of
/// `det F` over the points of their cell (PointTable::cell_mean). Points of one cell must be
/// contiguous, as add_efg_points writes them. docs/theory.md#f-bar-in-the-efg-zone.
template <int Dim>
void use_cell_mean_fbar(PointTable<Dim>& table, Index first = 0) {
  MELD_ASSERT(first >= 0 && first <= table.size(), "use_cell_mean_fbar: first point out of range");
  std::fill(table.fbar_point.begin() + first, table.fbar_point.end(), PointTable<Dim>::cell_mean);
}

}  // namespace meld
