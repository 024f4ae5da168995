#pragma once
/// @file
/// The EFG zone of a hybrid discretisation: background cells (former FE elements and their
/// children), the EFG node set (every node of an EFG cell, interface nodes included), the nodes'
/// Voronoi spacing and supports, and the tables of N and grad N at the background cells' Gauss
/// points (DESIGN.md sections 4 and 5).

#include <meld/approx/support.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/parallel_errors.hpp>
#include <meld/fe/gauss.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/geometry/box.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/geometry/voronoi.hpp>
#include <meld/mesh/locate.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <type_traits>
#include <vector>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace meld {

/// Nodes, spacing and supports of the EFG zone. Node ids are global (mesh) ids; the kd-tree and
/// the radii use the zone's local numbering, `nodes[local] = global`.
template <int Dim>
class EfgZone {
 public:
  EfgZone() = default;
  // The support search refers to the zone's own kd-tree: the zone stays where it was built.
  EfgZone(const EfgZone&) = delete;
  EfgZone& operator=(const EfgZone&) = delete;

  /// Build the zone of the given background cells of `mesh` with support factor `dmax`
  /// (`d_I = dmax h_I`). Each node's Voronoi cell is clipped to the bounding box of its incident
  /// EFG cells, which keeps the spacing local in graded meshes and next to holes.
  template <ReferenceCell Cell>
  EfgZone(const Mesh<Dim, Cell>& mesh, std::vector<Index> cells, double dmax)
      : cells_(std::move(cells)), dmax_(dmax) {
    if (!(dmax > 0.0)) raise("EFG zone: the support factor d_max must be positive, got ", dmax);
    std::sort(cells_.begin(), cells_.end());
    cells_.erase(std::unique(cells_.begin(), cells_.end()), cells_.end());
    local_.assign(static_cast<std::size_t>(mesh.num_nodes()), -1);
    for (Index c : cells_) {
      if (c < 0 || c >= mesh.num_cells()) raise("EFG zone: cell ", c, " does not exist");
      for (Index I : mesh.cells[static_cast<std::size_t>(c)]) local_[static_cast<std::size_t>(I)] = 0;
    }
    for (Index I = 0; I < mesh.num_nodes(); ++I)
      if (local_[static_cast<std::size_t>(I)] == 0) {
        local_[static_cast<std::size_t>(I)] = static_cast<Index>(nodes_.size());
        nodes_.push_back(I);
      }
    if (cells_.empty()) return;
    PointMatrix<Dim> X(Dim, static_cast<Index>(nodes_.size()));
    for (std::size_t a = 0; a < nodes_.size(); ++a) X.col(static_cast<Index>(a)) = mesh.nodes.col(nodes_[a]);
    // Per-node box: the bounding box of the node's incident EFG cells.
    std::vector<Box<Dim>> boxes(nodes_.size());
    for (auto& b : boxes) {
      b.lo.setConstant(std::numeric_limits<double>::infinity());
      b.hi.setConstant(-std::numeric_limits<double>::infinity());
    }
    for (Index c : cells_) {
      const auto Xe = mesh.cell_coordinates(c);
      const Vec<Dim> lo = Xe.rowwise().minCoeff(), hi = Xe.rowwise().maxCoeff();
      for (Index I : mesh.cells[static_cast<std::size_t>(c)]) {
        auto& b = boxes[static_cast<std::size_t>(local_[static_cast<std::size_t>(I)])];
        b.lo = b.lo.cwiseMin(lo);
        b.hi = b.hi.cwiseMax(hi);
      }
    }
    tree_.build(std::move(X));
    VoronoiOptions vo;
    vo.neighbours = false;
    voronoi_ = voronoi<Dim>(tree_, std::span<const Box<Dim>>(boxes), vo);
    Eigen::VectorXd d = dmax_ * voronoi_.h;
    search_ = SupportSearch<Dim>(tree_, std::move(d));
  }

  bool empty() const { return cells_.empty(); }
  const std::vector<Index>& cells() const { return cells_; }
  /// Global ids of the EFG nodes.
  const std::vector<Index>& nodes() const { return nodes_; }
  /// Local index of a global node, or -1 if it is not an EFG node.
  Index local(Index global) const { return local_[static_cast<std::size_t>(global)]; }
  bool contains_node(Index global) const { return local(global) >= 0; }
  const KdTree<Dim>& tree() const { return tree_; }
  const SupportSearch<Dim>& supports() const { return search_; }
  /// Nodal spacing `h_I` (local numbering).
  const Eigen::VectorXd& spacing() const { return voronoi_.h; }
  double dmax() const { return dmax_; }
  /// Number of nodes whose radius was raised above `dmax h_I` (see widen_to_reach).
  Index enlarged_supports() const { return enlarged_; }

  /// On strongly anisotropic or graded cells `dmax h_I` may not reach across a node's own cell, and
  /// a Gauss point `x` of cell `c` then lies outside the convex hull of its support. Raise the
  /// radius of every corner of `c` to at least `factor |x - X_I|` so the point sees its whole cell.
  template <ReferenceCell Cell>
  void widen_to_reach(const Mesh<Dim, Cell>& mesh, Index c, const Vec<Dim>& x, double factor = 1.2) {
    Eigen::VectorXd d = search_.radii();
    for (Index I : mesh.cells[static_cast<std::size_t>(c)]) {
      const Index a = local(I);
      const double need = factor * (x - mesh.nodes.col(I)).norm();
      if (a >= 0 && need > d[a]) {
        if (d[a] <= dmax_ * voronoi_.h[a] * (1 + 1e-12)) ++enlarged_;
        d[a] = need;
      }
    }
    search_.set_radii(std::move(d));
  }

  /// The support of `x` with global node ids in `s.nodes` (positions and radii gathered).
  void query(const Vec<Dim>& x, Support<Dim>& s) const {
    search_.query(x, s);
    for (auto& I : s.nodes) I = nodes_[static_cast<std::size_t>(I)];
  }

  /// The nodes (local ids) whose supports reach the ball `B(centre, r)`, for mask() and gather().
  void candidates(const Vec<Dim>& centre, double r, SupportCandidates<Dim>& c) const {
    search_.candidates(centre, r, c);
  }
  /// SupportSearch::mask: which candidates' supports contain `x`; returns their number.
  int mask(const Vec<Dim>& x, const SupportCandidates<Dim>& c, std::uint64_t* bits) const {
    return search_.mask(x, c, bits);
  }
  /// SupportSearch::gather (candidate ids local, as candidates() gives them), with global node ids.
  void gather(std::span<const Index> candidates, const std::uint64_t* bits, Support<Dim>& s) const {
    search_.gather(candidates, bits, s);
    for (auto& I : s.nodes) I = nodes_[static_cast<std::size_t>(I)];
  }

 private:
  std::vector<Index> cells_, nodes_, local_;
  double dmax_ = 1.5;
  Index enlarged_ = 0;
  KdTree<Dim> tree_;
  VoronoiDiagram<Dim> voronoi_;
  SupportSearch<Dim> search_;
};

namespace detail {

/// Whether a wider support may cure a point's failed shape-function status, so the EFG zone widens
/// and retries instead of raising: outside the convex hull, too few nodes, a singular moment
/// matrix, or shape functions that miss the consistency check (`inaccurate`: an ill-conditioned
/// MLS moment matrix next to a boundary of refined cells, where the support holds few nodes on
/// one side). Not for invalid input, non-finite values or a failed iteration.
constexpr bool widening_may_help(ShapeStatus st) noexcept {
  return st == ShapeStatus::outside_hull || st == ShapeStatus::too_few_nodes || st == ShapeStatus::singular ||
         st == ShapeStatus::inaccurate;
}

/// An integration point that could not be evaluated (trivially copyable: processes exchange them).
template <int Dim>
struct EfgPointFailure {
  Index cell = -1, point = -1;
  std::array<double, Dim> x{};
  ShapeStatus status = ShapeStatus::converged;
  int n = 0;
  double detJ = 1.0;
  Vec<Dim> position() const { return Eigen::Map<const Vec<Dim>>(x.data()); }
  /// The failure of point `point` of cell `c` at `at` (`point` -1: a boundary point of the cell).
  static EfgPointFailure of(Index c, Index point, const Vec<Dim>& at, ShapeStatus st, int n,
                            double detJ = 1.0) {
    EfgPointFailure f;
    f.cell = c;
    f.point = point;
    for (int d = 0; d < Dim; ++d) f.x[static_cast<std::size_t>(d)] = at[d];
    f.status = st;
    f.n = n;
    f.detJ = detJ;
    return f;
  }
};

/// The failures of every process, `mine` the ones of this process (those with `cell >= 0`), in
/// cell order: the order one process finds them in.
template <int Dim, Collective Comm>
std::vector<EfgPointFailure<Dim>> gathered_failures(const std::vector<EfgPointFailure<Dim>>& mine,
                                                    const Comm& comm) {
  static_assert(std::is_trivially_copyable_v<EfgPointFailure<Dim>>);
  std::vector<EfgPointFailure<Dim>> own;
  for (const auto& f : mine)
    if (f.cell >= 0) own.push_back(f);
  auto all = comm.all_gather(std::move(own));
  if constexpr (Comm::distributed)
    std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.cell < b.cell; });
  return all;
}

/// The background cells of `zone` that `mine` selects (nullptr: all of them), in the zone's order.
template <int Dim>
std::vector<Index> selected_cells(const EfgZone<Dim>& zone, const std::vector<char>* mine) {
  if (!mine) return zone.cells();
  std::vector<Index> c;
  for (Index e : zone.cells())
    if ((*mine)[static_cast<std::size_t>(e)]) c.push_back(e);
  return c;
}

}  // namespace detail

/// Evaluate `family` at the Gauss points (`Cell::gauss(order)`, `order`^Dim points on quad4 / hex8)
/// of every background cell of `zone` and
/// append the points (reference weights, global node ids, N, grad N) to `table`, cell by cell in
/// the zone's order. Raises meld::Error naming the cell and the point's position when an
/// evaluation does not converge (never uses an invalid point); `table` is then as it was.
///
/// Two passes over the cells, both in parallel: the first places the Gauss points, finds with one
/// kd-tree query per cell the nodes that can reach it and counts each point's support; the second,
/// once the table has its final size, writes node ids, N and grad N straight into it.
///
/// Several processes (`comm`, collective): each one gives the cells it builds in `mine` (one flag
/// per mesh cell; nullptr: all of the zone's), the zone being the same everywhere. The points that
/// fail are exchanged, so every process widens the same supports, retries the same rounds, and
/// raises the same error, that of the first failing cell: the radii stay those of one process
/// building every cell.
template <int Dim, ShapeFunctionFamily Family, ReferenceCell Cell, Collective Comm = SingleProcess>
void add_efg_points(const Mesh<Dim, Cell>& mesh, EfgZone<Dim>& zone, const Family& family, int order,
                    PointTable<Dim>& table, int widen_rounds = 8, const std::vector<char>* mine = nullptr,
                    const Comm& comm = {}) {
  if (table.has_test_gradients()) raise("add_efg_points: the table already has corrected test gradients");
  if (mine && static_cast<Index>(mine->size()) != mesh.num_cells())
    raise("add_efg_points: ", mine->size(), " cell flags for ", mesh.num_cells(), " cells");
  const std::vector<Index> cells = detail::selected_cells(zone, mine);
  const QuadratureRule<Dim> rule = Cell::gauss(order);
  const auto nq = static_cast<std::size_t>(rule.size());
  std::vector<ShapeVector<Cell>> Nr(nq);
  std::vector<ShapeGradients<Cell>> dNr(nq);
  for (std::size_t q = 0; q < nq; ++q) Cell::shape(rule.points[q], Nr[q], dNr[q]);
  const Index p0 = table.size(), e0 = table.offset.back();
  const auto n_cells = static_cast<std::int64_t>(cells.size());
  const Index n_points = static_cast<Index>(cells.size() * nq);
  // Per cell: the nodes that can reach its points, and one membership mask per point.
  struct Reach {
    std::vector<Index> candidates;
    std::vector<std::uint64_t> bits;
  };
  std::vector<Reach> reach(cells.size());
  using Failure = detail::EfgPointFailure<Dim>;
  std::vector<Failure> failures(cells.size());
  const auto restore_and_raise = [&](const Failure& f) {
    table.resize(p0, e0);
    if (!(f.detJ > 0.0))
      raise("EFG cell ", mesh.cell_id(f.cell), " is inverted or degenerate: det J = ", f.detJ,
            " at Gauss point ", f.point);
    raise("EFG cell ", mesh.cell_id(f.cell), ": integration point ", f.point, " at (",
          f.position().transpose(), ") has shape-function status ", to_string(f.status), " with ", f.n,
          " support nodes (d_max = ", zone.dmax(), ")");
  };
  for (int round = 0;; ++round) {
    std::fill(failures.begin(), failures.end(), Failure{});
    table.resize(p0 + n_points, e0);
    // Pass 1: positions, weights, the candidates of each cell and the size of each support.
    ParallelErrors errors;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel
#endif
    {
      std::optional<SupportCandidates<Dim>> cand;
      errors.run(ParallelErrors::setup, [&] { cand.emplace(); });
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 4)
#endif
      for (std::int64_t k = 0; k < n_cells; ++k) {
        errors.run(k, [&] {
          const Index c = cells[static_cast<std::size_t>(k)];
          const auto Xe = mesh.cell_coordinates(c);
          const auto p = static_cast<std::size_t>(p0) + static_cast<std::size_t>(k) * nq;
          Vec<Dim> centre = Vec<Dim>::Zero();
          for (std::size_t q = 0; q < nq; ++q) {
            const Mat<Dim> J = Xe * dNr[q].transpose();
            const double detJ = J.determinant();
            const Vec<Dim> x = Xe * Nr[q];
            if (!(detJ > 0.0)) {
              failures[static_cast<std::size_t>(k)] =
                  Failure::of(c, static_cast<Index>(q), x, ShapeStatus::singular, 0, detJ);
              break;
            }
            table.weight[p + q] = rule.weights[q] * detJ;
            table.X[p + q] = x;
            table.cell[p + q] = c;
            table.fbar_point[p + q] = -1;
            centre += x;
          }
          if (failures[static_cast<std::size_t>(k)].cell >= 0) return;
          centre /= static_cast<double>(nq);
          double r = 0.0;
          for (std::size_t q = 0; q < nq; ++q) r = std::max(r, (table.X[p + q] - centre).norm());
          zone.candidates(centre, r, *cand);
          auto& [ids, bits] = reach[static_cast<std::size_t>(k)];
          ids = cand->nodes;
          const auto nw = static_cast<std::size_t>(cand->words());
          bits.resize(nq * nw);
          for (std::size_t q = 0; q < nq; ++q)
            table.offset[p + q + 1] = zone.mask(table.X[p + q], *cand, bits.data() + q * nw);
        });
      }
    }
    if (errors.failed()) table.resize(p0, e0);
    errors.rethrow();
    if (const auto all = detail::gathered_failures(failures, comm); !all.empty())
      restore_and_raise(all.front());
    for (auto i = static_cast<std::size_t>(p0); i < static_cast<std::size_t>(p0 + n_points); ++i)
      table.offset[i + 1] += table.offset[i];
    table.resize(p0 + n_points, table.offset.back());
    // Pass 2: shape functions, written in place.
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel
#endif
    {
      std::optional<Support<Dim>> s;
      std::optional<ShapeValues<Dim>> v;
      errors.run(ParallelErrors::setup, [&] {
        s.emplace();
        v.emplace();
      });
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 4)
#endif
      for (std::int64_t k = 0; k < n_cells; ++k) {
        errors.run(k, [&] {
          const Index c = cells[static_cast<std::size_t>(k)];
          const auto& [ids, bits] = reach[static_cast<std::size_t>(k)];
          const auto nw = (ids.size() + 63) / 64;
          const auto p = static_cast<std::size_t>(p0) + static_cast<std::size_t>(k) * nq;
          for (std::size_t q = 0; q < nq; ++q) {
            const Vec<Dim>& x = table.X[p + q];
            zone.gather(ids, bits.data() + q * nw, *s);
            const auto st = family.evaluate(x, s->X(), s->d(), *v);
            if (st != ShapeStatus::converged) {
              failures[static_cast<std::size_t>(k)] = Failure::of(c, static_cast<Index>(q), x, st, s->n);
              break;
            }
            const Index off = table.offset[p + q];
            MELD_ASSERT(table.offset[p + q + 1] - off == s->n,
                        "add_efg_points: support changed between passes");
            std::copy(s->nodes.begin(), s->nodes.end(), table.node.begin() + off);
            table.N.segment(off, s->n) = v->N();
            table.dN.middleCols(off, s->n) = v->dN();
          }
        });
      }
    }
    if (errors.failed()) table.resize(p0, e0);
    errors.rethrow();
    // Points whose support a wider one may cure (detail::widening_may_help): widen the supports of
    // their cells' corners and redo.
    const auto all = detail::gathered_failures(failures, comm);
    bool retry = false;
    if (round < widen_rounds)
      for (const auto& f : all)
        if (detail::widening_may_help(f.status)) {
          zone.widen_to_reach(mesh, f.cell, f.position());
          retry = true;
        }
    if (retry) continue;
    if (!all.empty()) restore_and_raise(all.front());
    break;
  }
}

namespace detail {

/// Gauss points of a cell face of type `Face` with outward area vectors: positions x_f and
/// `w_f * dA/ds dt` (so that sum_f N(x_f) a_f approximates int N n dS), and the face's corner
/// shape functions (`Face::shape`) at each point. The face corners are ordered counter-clockwise
/// seen from outside (ReferenceCell::face_corners), which makes the area vector point outwards.
/// Written for the faces of tensor-product cells (lines in 2D, quadrilaterals in 3D): the rule is
/// Gauss-Legendre on [-1, 1]^(Dim-1), its points with the last coordinate fastest.
template <ReferenceShape Face>
struct FaceQuadrature {
  static constexpr int dim = Face::dim + 1;  ///< of the cell
  std::vector<Vec<dim>> x, area;
  std::vector<std::array<double, Face::num_corners>> Nc;
};

template <ReferenceShape Face>
FaceQuadrature<Face> face_quadrature(const Eigen::Matrix<double, Face::dim + 1, Face::num_corners>& Xf,
                                     int order) {
  constexpr int Dim = Face::dim + 1, fd = Face::dim, nc = Face::num_corners;
  FaceQuadrature<Face> fq;
  const auto g = gauss_legendre(order);
  int total = 1;
  for (int k = 0; k < fd; ++k) total *= order;
  ShapeVector<Face> N;
  ShapeGradients<Face> dN;
  for (int q = 0; q < total; ++q) {
    std::array<std::size_t, fd> i{};
    for (int k = fd - 1, r = q; k >= 0; --k, r /= order)
      i[static_cast<std::size_t>(k)] = static_cast<std::size_t>(r % order);
    Vec<fd> xi;
    double w = 1.0;
    for (int k = 0; k < fd; ++k) {
      xi[k] = g.points[i[static_cast<std::size_t>(k)]];
      w *= g.weights[i[static_cast<std::size_t>(k)]];
    }
    Face::shape(xi, N, dN);
    // Positions and tangents summed corner by corner.
    Vec<Dim> x = Vec<Dim>::Zero();
    Eigen::Matrix<double, Dim, fd> J = Eigen::Matrix<double, Dim, fd>::Zero();
    std::array<double, nc> Nq;
    for (int c = 0; c < nc; ++c) {
      Nq[static_cast<std::size_t>(c)] = N[c];
      x += N[c] * Xf.col(c);
      for (int k = 0; k < fd; ++k) J.col(k) += dN(k, c) * Xf.col(c);
    }
    fq.x.push_back(x);
    if constexpr (Dim == 2)
      fq.area.push_back(w * Vec<2>(J(1, 0), -J(0, 0)));  // the tangent turned clockwise
    else
      fq.area.push_back(w * Vec<3>(J.col(0)).cross(Vec<3>(J.col(1))));
    fq.Nc.push_back(Nq);
  }
  return fq;
}

}  // namespace detail

/// Variationally consistent integration (Chen, Hillman & Rueter 2013) of the EFG points of `table`:
/// Gauss quadrature of meshfree shape functions does not satisfy the discrete divergence theorem
/// `sum_q w_q grad N_a(x_q) = int_{dOmega} N_a n dS`, which the linear patch test needs. The test
/// gradients are corrected per node,
/// @f[ \tilde\nabla N_a = \nabla N_a + \xi_a N_a, \quad
///     \xi_a = \Big(b_a - \sum_q w_q \nabla N_a(x_q)\Big) \Big/ \sum_q w_q N_a(x_q), @f]
/// with `b_a` the boundary integral over the EFG zone's boundary: on faces shared with an FE element
/// the FE trace is used (so the interface terms of the two zones cancel and the coupled patch test
/// is passed for any interface), elsewhere the EFG trace at face Gauss points. Trial gradients stay
/// as they are, so the tangent becomes unsymmetric (Petrov-Galerkin).
/// @param is_efg one flag per mesh cell; @param order Gauss points per face direction.
///
/// A boundary point outside the convex hull of its support (a thin cell whose corners' supports do
/// not reach across it) widens those supports (EfgZone::widen_to_reach); apply_vci then returns
/// false without touching `table`, and the caller rebuilds the EFG points with the new supports.
///
/// The boundary faces are visited in the order of their sorted corner ids, and a widening changes
/// the supports the later faces see: which supports widen depends on that order. `serial_id` (one
/// per node; empty: the mesh's ids) gives the ids the order is taken from, so that a mesh whose
/// nodes were renumbered (meld::renumbered) widens the supports of the mesh it came from.
///
/// Several processes (`comm`, collective): each one holds the points of the cells `mine` selects
/// (one flag per mesh cell; nullptr: all). Every process integrates every boundary face of the
/// zone, as one process does on the same mesh and in the same order (the zone is whole on each, and
/// the faces are few next to the cells), so it widens the same supports at the same points of the
/// loop and gets that process's `b_a` bit for bit, and an evaluation that fails raises on every
/// process alike; the domain sums `sum_q w_q grad N_a` and `sum_q w_q N_a` are summed over the
/// processes, so every process corrects its points with the same `xi_a`. (Faces of its own cells
/// only, with the widenings exchanged after the loop, gave other radii than one process where VCI
/// widens: one process widens as soon as a point asks, and the later points of its loop see the
/// wider support.) A distributed run passes each node's one-process id as `serial_id`.
template <int Dim, ShapeFunctionFamily Family, ReferenceCell Cell, Collective Comm = SingleProcess>
bool apply_vci(const Mesh<Dim, Cell>& mesh, const std::vector<char>& is_efg, EfgZone<Dim>& zone,
               const Family& family, int order, PointTable<Dim>& table, bool may_widen = true,
               const std::vector<char>* mine = nullptr, const Comm& comm = {},
               std::span<const Index> serial_id = {}) {
  static_assert(TensorProductCell<Cell>,
                "apply_vci: the boundary quadrature of the VCI correction is written for the line / "
                "quadrilateral faces of tensor-product cells (quad4, hex8)");
  if (mine && static_cast<Index>(mine->size()) != mesh.num_cells())
    raise("apply_vci: ", mine->size(), " cell flags for ", mesh.num_cells(), " cells");
  if (!serial_id.empty() && static_cast<Index>(serial_id.size()) != mesh.num_nodes())
    raise("apply_vci: ", serial_id.size(), " serial node ids for ", mesh.num_nodes(), " nodes");
  bool widened = false;
  detail::EfgPointFailure<Dim> fatal;
  const Index nn = mesh.num_nodes();
  PointMatrix<Dim> b = PointMatrix<Dim>::Zero(Dim, nn), S = PointMatrix<Dim>::Zero(Dim, nn);
  Eigen::VectorXd m = Eigen::VectorXd::Zero(nn);
  // Faces of EFG cells that are not shared with another EFG cell.
  const auto faces = sorted_cell_faces(mesh, serial_id);
  Support<Dim> s;
  ShapeValues<Dim> v;
  // After refinement, a face of an EFG cell may lie against the finer (or coarser) faces of its
  // neighbour instead of matching one: not a boundary, although no face matches it. A probe just
  // outside the face tells: it lands in another cell unless the face is on the zone's boundary.
  // The probe is off the face's centre, at corner weights that no split of the face puts on an edge
  // of a finer face. At the centre it would lie on the common edge of the finer cells against a
  // split face, where a locator without tolerance can miss all of them. The coarse face was then
  // integrated as a boundary of the zone, and the correction made the refined zone too soft.
  const CellLocator<Dim, Cell> locator(mesh);
  auto against_a_cell = [&](const CellFace& cf) {
    const auto fc = Cell::face_corners(cf.face);
    constexpr int nf = static_cast<int>(fc.size());
    static_assert(nf == 2 || nf == 4, "against_a_cell: line or quadrilateral faces");
    constexpr std::array<double, 4> weights =
        nf == 4 ? std::array<double, 4>{0.31, 0.23, 0.19, 0.27} : std::array<double, 4>{0.37, 0.63, 0.0, 0.0};
    Vec<Dim> xi = Vec<Dim>::Zero();
    for (int a = 0; a < nf; ++a) {
      const auto corner = Cell::corner(fc[static_cast<std::size_t>(a)]);
      for (int k = 0; k < Dim; ++k)
        xi[k] += weights[static_cast<std::size_t>(a)] * corner[static_cast<std::size_t>(k)];
    }
    const auto first = Cell::corner(fc[0]);
    for (int k = 0; k < Dim; ++k) {  // the coordinate that is +-1 on the whole face: a step outwards
      bool fixed = true;
      for (int a = 1; a < nf; ++a)
        fixed = fixed && Cell::corner(fc[static_cast<std::size_t>(a)])[static_cast<std::size_t>(k)] ==
                             first[static_cast<std::size_t>(k)];
      if (fixed) xi[k] = (1.0 + 1e-6) * first[static_cast<std::size_t>(k)];
    }
    Eigen::Matrix<double, Cell::num_corners, 1> N;
    Eigen::Matrix<double, Dim, Cell::num_corners> dN;
    Cell::shape(xi, N, dN);
    const auto [other, xi_other] = locator.locate(mesh.cell_coordinates(cf.cell) * N, 0.0);
    return other >= 0 && other != cf.cell;
  };
  for (std::size_t i = 0; i < faces.size();) {
    std::size_t j = i;
    int n_efg = 0;
    bool has_fe = false;
    CellFace own{-1, 0};
    for (; j < faces.size() && faces[j].first == faces[i].first; ++j) {
      if (is_efg[static_cast<std::size_t>(faces[j].second.cell)]) {
        ++n_efg;
        own = faces[j].second;
      } else {
        has_fe = true;
      }
    }
    const bool unmatched = j - i == 1;
    i = j;
    if (n_efg != 1) continue;                        // interior of the EFG zone, or no EFG cell at all
    if (unmatched && against_a_cell(own)) continue;  // a non-conforming interior face
    const auto ids = mesh.face_nodes(own);
    Eigen::Matrix<double, Dim, Cell::Face::num_corners> Xf;
    for (int a = 0; a < Cell::Face::num_corners; ++a)
      Xf.col(a) = mesh.nodes.col(ids[static_cast<std::size_t>(a)]);
    const auto fq = detail::face_quadrature<typename Cell::Face>(Xf, order);
    for (std::size_t q = 0; q < fq.x.size(); ++q) {
      if (has_fe) {  // FE-EFG interface: the FE trace of the face's corner nodes
        for (int a = 0; a < Cell::Face::num_corners; ++a)
          b.col(ids[static_cast<std::size_t>(a)]) += fq.Nc[q][static_cast<std::size_t>(a)] * fq.area[q];
        continue;
      }
      zone.query(fq.x[q], s);
      auto st = family.evaluate_values(fq.x[q], s.X(), s.d(), v);
      if (st != ShapeStatus::converged) {
        // A point exactly on a hull face is the degenerate case of max-ent; if its boundary
        // treatment fails, evaluate a hair inside the cell instead (N is continuous up to the face).
        const Vec<Dim> inward = (mesh.centroid(own.cell) - fq.x[q]) * 1e-7;
        zone.query(fq.x[q] + inward, s);
        st = family.evaluate_values(fq.x[q] + inward, s.X(), s.d(), v);
      }
      if (st != ShapeStatus::converged && may_widen && detail::widening_may_help(st)) {
        zone.widen_to_reach(mesh, own.cell, fq.x[q]);
        widened = true;
        continue;
      }
      if (st != ShapeStatus::converged) {
        fatal = detail::EfgPointFailure<Dim>::of(own.cell, -1, fq.x[q], st, s.n);
        break;
      }
      for (int a = 0; a < s.n; ++a) b.col(s.nodes[static_cast<std::size_t>(a)]) += v.N()[a] * fq.area[q];
    }
    if (fatal.cell >= 0) break;
  }
  // The same on every process (each ran the whole loop).
  if (fatal.cell >= 0)
    raise("EFG cell ", mesh.cell_id(fatal.cell), ": boundary integration point at (",
          fatal.position().transpose(), ") has shape-function status ", to_string(fatal.status), " with ",
          fatal.n, " support nodes");
  if (widened) return false;
  // Domain sums over the EFG points.
  std::vector<char> efg_point(static_cast<std::size_t>(table.size()), 0);
  for (Index q = 0; q < table.size(); ++q) {
    if (!is_efg[static_cast<std::size_t>(table.cell[static_cast<std::size_t>(q)])]) continue;
    efg_point[static_cast<std::size_t>(q)] = 1;
    const double w = table.weight[static_cast<std::size_t>(q)];
    const auto ids = table.nodes(q);
    const auto N = table.values(q);
    const auto G = table.grads(q);
    for (std::size_t a = 0; a < ids.size(); ++a) {
      S.col(ids[a]) += w * G.col(static_cast<Eigen::Index>(a));
      m[ids[a]] += w * N[static_cast<Eigen::Index>(a)];
    }
  }
  if constexpr (Comm::distributed) {
    comm.sum(std::span<double>(S.data(), static_cast<std::size_t>(S.size())));
    comm.sum(std::span<double>(m.data(), static_cast<std::size_t>(m.size())));
  }
  PointMatrix<Dim> xi = PointMatrix<Dim>::Zero(Dim, nn);
  for (Index I : zone.nodes())
    if (m[I] > 0.0) xi.col(I) = (b.col(I) - S.col(I)) / m[I];
  table.dNt = table.dN;
  for (Index q = 0; q < table.size(); ++q) {
    if (!efg_point[static_cast<std::size_t>(q)]) continue;
    const auto ids = table.nodes(q);
    const auto N = table.values(q);
    const Index off = table.offset[static_cast<std::size_t>(q)];
    for (std::size_t a = 0; a < ids.size(); ++a)
      table.dNt.col(off + static_cast<Index>(a)) += N[static_cast<Eigen::Index>(a)] * xi.col(ids[a]);
  }
  return true;
}

}  // namespace meld
