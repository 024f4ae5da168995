#pragma once
/// @file
/// meld::HybridDiscretisation: one coupled FE-EFG discretisation of a body, built once and then
/// only read. It owns the layout (mesh with its sets, the zone and refinement level of every cell),
/// the EFG zone (EFG-zone nodes, Voronoi spacing, supports), the integration-point tables of both
/// zones (F-bar centres included), the essential-face checks, and the evaluation of fields of a
/// displacement vector: at points, at nodes, at integration points. Solving is not its business:
/// meld::StaticSolver runs Newton on its tables, meld::HybridSolver composes the two.

#include <meld/adapt/error_estimate.hpp>
#include <meld/assemble/assembler.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/parallel_errors.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/efg/point_tables.hpp>
#include <meld/geometry/box.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/solution_vtu.hpp>
#include <meld/material/kinematics.hpp>
#include <meld/material/stress_measures.hpp>
#include <meld/mesh/locate.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/solve/static_solver.hpp>

#include <Eigen/Geometry>
#include <Eigen/SparseLU>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace meld {

/// The zone a cell belongs to.
enum class Zone : int { fe = 0, efg = 1 };

/// Values of a state at each integration point, for output and error estimation.
struct PointFields {
  Eigen::VectorXd eps_p;      ///< effective plastic strain
  Eigen::VectorXd von_mises;  ///< von Mises equivalent of the Cauchy stress
  std::vector<Mat<3>> tau;    ///< Kirchhoff stress
};

/// The fields of a step at each integration point, in the components of
/// meld::symmetric_components: what the incremental error of DESIGN 7 integrates
/// (HybridDiscretisation::step_fields).
template <int Dim>
struct StepFields {
  PointMatrix<Dim> X;          ///< reference positions, `Dim x points`
  std::vector<double> weight;  ///< quadrature weights (times det J)
  std::vector<Index> cell;     ///< the cell of each point
  Eigen::MatrixXd tau;         ///< Kirchhoff stress, `points x 6`
  Eigen::MatrixXd deps;        ///< incremental logarithmic strain of the step, `points x 6`
};

/// A mesh with every cell an FE element at level 0.
template <int Dim>
Discretisation<Dim> all_fe_discretisation(Mesh<Dim> mesh) {
  const auto nc = static_cast<std::size_t>(mesh.num_cells());
  return {std::move(mesh), std::vector<char>(nc, 0), std::vector<int>(nc, 0)};
}

/// `d` once checked: its mesh valid (Mesh::validate), one zone flag and one level per cell, and
/// no FE element with a hanging node (check_no_hanging_nodes). Raises meld::Error otherwise.
template <int Dim>
Discretisation<Dim> validated_layout(Discretisation<Dim> d) {
  d.mesh.validate();
  const auto nc = static_cast<std::size_t>(d.mesh.num_cells());
  if (d.is_efg.size() != nc || d.level.size() != nc)
    raise("HybridSolver: the discretisation needs one zone flag and one level per cell");
  check_no_hanging_nodes(d, "HybridSolver: ");
  return d;
}

/// How many cells of `d` are EFG background cells.
template <int Dim>
Index count_efg_cells(const Discretisation<Dim>& d) {
  return static_cast<Index>(std::count(d.is_efg.begin(), d.is_efg.end(), char(1)));
}

/// The zone of every cell of `d`.
template <int Dim>
std::vector<Zone> cell_zones(const Discretisation<Dim>& d) {
  std::vector<Zone> z;
  for (char f : d.is_efg) z.push_back(f ? Zone::efg : Zone::fe);
  return z;
}

/// Make the cells `cells` of `d` EFG background cells (same nodes, same DOFs). Raises meld::Error
/// naming a cell that does not exist.
template <int Dim>
void convert_to_efg(Discretisation<Dim>& d, std::span<const Index> cells) {
  for (Index c : cells) {
    if (c < 0 || c >= d.mesh.num_cells()) raise("convert_to_efg: cell ", c, " does not exist");
    d.is_efg[static_cast<std::size_t>(c)] = 1;
  }
}

/// Make every cell of `d` whose centroid lies in `box` an EFG background cell (same nodes, same
/// DOFs); returns how many cells lie in the box.
template <int Dim>
Index convert_region_to_efg(Discretisation<Dim>& d, const Box<Dim>& box) {
  Index n = 0;
  for (Index c = 0; c < d.mesh.num_cells(); ++c)
    if (box.contains(d.mesh.centroid(c))) {
      d.is_efg[static_cast<std::size_t>(c)] = 1;
      ++n;
    }
  return n;
}

/// A built coupled discretisation.
/// @tparam Dim 2 or 3
/// @tparam Family the shape-function family of the EFG zone (a ShapeFunctionFamily)
template <int Dim, ShapeFunctionFamily Family>
class HybridDiscretisation {
 public:
  /// The element type of the layout's mesh (the default cell of `Dim`: quad4, hex8).
  using Cell = typename Mesh<Dim>::CellType;

  /// Build the tables of `layout` (DESIGN 4, 5): FE points of the FE elements, the EFG zone of the
  /// EFG cells with its Voronoi spacing and supports, EFG points (with VCI when `p.vci`), and the
  /// essential-face checks of the conditions `bcs` (their node sets name the face sets checked).
  ///
  /// With `mine` (one flag per cell) only the points of those cells are built: one process's share
  /// of a distributed discretisation, built collectively over `comm` (build_point_tables), whose
  /// other processes pass the same layout with their own cells; the mesh and the EFG zone are
  /// whole on every process. `serial_id` (one per node; empty: the mesh's ids): each node's id in
  /// the layout the processes' numbering was made from (meld::Partition::old_id), so that the
  /// tables are those of a one-process build of that layout (build_point_tables).
  HybridDiscretisation(Discretisation<Dim> layout, const Family& family, const DiscretisationParams& p,
                       std::span<const Dirichlet<Dim>> bcs, const std::vector<char>* mine = nullptr,
                       const AnyCollective* comm = nullptr, std::span<const Index> serial_id = {})
      : layout_(std::move(layout)), family_(family), params_(p) {
    if (mine) comm_ = comm ? *comm : AnyCollective();
    const Index nc = layout_.mesh.num_cells();
    if (static_cast<Index>(layout_.is_efg.size()) != nc || static_cast<Index>(layout_.level.size()) != nc)
      raise("discretisation: one zone flag and one level per cell needed, got ", layout_.is_efg.size(),
            " and ", layout_.level.size(), " for ", nc, " cells");
    std::vector<Index> fe, efg;
    for (Index c = 0; c < nc; ++c) (is_efg(c) ? efg : fe).push_back(c);
    on_fe_.assign(static_cast<std::size_t>(num_nodes()), 0);
    for (Index c : fe)
      for (Index I : layout_.mesh.cells[static_cast<std::size_t>(c)]) on_fe_[static_cast<std::size_t>(I)] = 1;
    efg_ = std::make_unique<EfgZone<Dim>>(layout_.mesh, efg, p.dmax);
    if (comm_)
      build_point_tables<Dim>(layout_.mesh, layout_.is_efg, *efg_, family_, p, points_, centres_, mine,
                              *comm_, serial_id);
    else
      build_point_tables<Dim>(layout_.mesh, layout_.is_efg, *efg_, family_, p, points_, centres_, mine,
                              SingleProcess{}, serial_id);
    check_essential_faces(bcs);
  }

  HybridDiscretisation(const HybridDiscretisation&) = delete;
  HybridDiscretisation& operator=(const HybridDiscretisation&) = delete;

  /// Mesh, zones and levels: what io::write_discretisation saves.
  const Discretisation<Dim>& layout() const { return layout_; }
  const Mesh<Dim>& mesh() const { return layout_.mesh; }
  const DiscretisationParams& params() const { return params_; }
  const Family& family() const { return family_; }
  Index num_nodes() const { return layout_.mesh.num_nodes(); }
  bool is_efg(Index c) const { return layout_.is_efg[static_cast<std::size_t>(c)] != 0; }
  Zone zone(Index c) const { return is_efg(c) ? Zone::efg : Zone::fe; }
  Index num_efg_cells() const { return count_efg_cells(layout_); }
  Index num_fe_cells() const { return layout_.mesh.num_cells() - num_efg_cells(); }
  /// Whether node I is a corner of an FE element (its DOFs are then nodal values).
  bool on_fe_element(Index I) const { return on_fe_[static_cast<std::size_t>(I)] != 0; }
  const EfgZone<Dim>& efg_zone() const { return *efg_; }
  /// Integration points of both zones (FE first, then EFG), and the F-bar centres (nullptr: no F-bar).
  const PointTable<Dim>& points() const { return points_; }
  const PointTable<Dim>* fbar_centres() const { return params_.fbar ? &centres_ : nullptr; }
  /// Whether this holds one process's share of the points (the constructor's `mine`).
  bool shared() const { return comm_.has_value(); }
  /// Essential conditions on faces that are not on the convex hull of the EFG nodes reaching them.
  const std::vector<std::string>& warnings() const { return warnings_; }

  /// The cell containing reference position `x` and the reference coordinates there, or -1.
  std::pair<Index, Vec<Dim>> locate(const Vec<Dim>& x) const {
    if (!locator_) locator_ = std::make_unique<CellLocator<Dim>>(layout_.mesh);
    return locator_->locate(x);
  }

  /// Displacement of `u` at reference position `x`: FE interpolation in an FE element, the EFG
  /// approximation `sum_a N_a(x) u_a` in the EFG zone. Raises meld::Error outside the mesh or where
  /// the EFG shape functions cannot be evaluated.
  Vec<Dim> displacement_at(const Vec<Dim>& x, const Eigen::VectorXd& u) const {
    const auto [cell, xi] = locate(x);
    if (cell < 0) raise("displacement_at: point (", x.transpose(), ") lies outside the mesh");
    if (is_efg(cell)) return efg_value(x, u);
    ShapeVector<Cell> N;
    ShapeGradients<Cell> dN;
    Cell::shape(xi, N, dN);
    Vec<Dim> r = Vec<Dim>::Zero();
    const auto& nodes = layout_.mesh.cells[static_cast<std::size_t>(cell)];
    for (int a = 0; a < Cell::num_corners; ++a)
      r += N[a] * u.template segment<Dim>(nodes[static_cast<std::size_t>(a)] * Dim);
    return r;
  }

  /// The displacement field of `u` at the points `X` (`Dim x m`), column I < num_nodes() being node
  /// I's position: the nodal value at nodes of FE elements and nodes outside the EFG zone, the EFG
  /// approximation elsewhere (nodal values of the EFG zone are parameters, not values). With `X`
  /// the mesh's nodes this is the displacement at every node; with the nodes of a refined copy of
  /// the mesh (old nodes first) it carries the field to the new nodes.
  PointMatrix<Dim> field_at_nodes(const Eigen::VectorXd& u, const PointMatrix<Dim>& X) const {
    PointMatrix<Dim> out(Dim, X.cols());
    for (Index I = 0; I < X.cols(); ++I)
      out.col(I) = I < num_nodes() && (on_fe_element(I) || !efg_->contains_node(I))
                       ? Vec<Dim>(u.template segment<Dim>(I * Dim))
                       : efg_value(X.col(I), u);
    return out;
  }
  PointMatrix<Dim> field_at_nodes(const Eigen::VectorXd& u) const {
    return field_at_nodes(u, layout_.mesh.nodes);
  }

  /// The deformation gradient the material sees (F-bar where the point has a centre) at every
  /// integration point, embedded in 3 x 3.
  std::vector<Mat<3>> deformation_gradients(const Eigen::VectorXd& u) const {
    const auto Fd = material_deformation_gradients<Dim>(points_, fbar_centres(), u);
    std::vector<Mat<3>> F(Fd.size());
    for (std::size_t q = 0; q < Fd.size(); ++q) F[q] = embed_deformation_gradient<Dim>(Fd[q]);
    return F;
  }
  /// Reference positions of the integration points, `Dim x points`.
  PointMatrix<Dim> point_positions() const {
    PointMatrix<Dim> X(Dim, points_.size());
    for (Index q = 0; q < points_.size(); ++q) X.col(q) = points_.X[static_cast<std::size_t>(q)];
    return X;
  }

  /// Effective plastic strain, von Mises and Kirchhoff stress at every integration point of the
  /// state (`u`, `states`), re-evaluated by the material from the converged history (with the
  /// converged F the update returns the same state). Raises meld::Error naming the first point whose
  /// update fails: such a state is not a converged one.
  template <ConstitutiveModel Material>
  PointFields point_fields(const Material& material, const Eigen::VectorXd& u,
                           std::span<const typename Material::State> states) const {
    const Index n = points_.size();
    MELD_ASSERT(static_cast<Index>(states.size()) == n, "point_fields: one state per integration point");
    PointFields pf;
    pf.eps_p.resize(n);
    pf.von_mises.resize(n);
    pf.tau.resize(static_cast<std::size_t>(n));
    std::vector<MaterialStatus> status(static_cast<std::size_t>(n), MaterialStatus::ok);
    const auto Fs = deformation_gradients(u);
    const auto nn = static_cast<std::int64_t>(n);
    ParallelErrors errors;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(static)
#endif
    for (std::int64_t i = 0; i < nn; ++i) {
      errors.run(i, [&] {
        const auto q = static_cast<Index>(i);
        const Mat<3>& F = Fs[static_cast<std::size_t>(q)];
        MaterialResponse resp;
        typename Material::State s = states[static_cast<std::size_t>(q)], s2 = s;
        status[static_cast<std::size_t>(i)] = material.update(F, s, s2, resp, Tangent::skip);
        pf.eps_p[q] = Material::effective_plastic_strain(s);
        pf.tau[static_cast<std::size_t>(q)] = resp.tau;
        pf.von_mises[q] = von_mises(cauchy_stress(F, resp.tau));
      });
    }
    errors.rethrow();
    const auto bad =
        std::find_if(status.begin(), status.end(), [](auto st) { return st != MaterialStatus::ok; });
    if (bad != status.end()) {
      const auto q = static_cast<std::size_t>(bad - status.begin());
      raise("integration point ", q, " of cell ", layout_.mesh.cell_id(points_.cell[q]),
            " cannot be evaluated from its converged state: ", to_string(*bad));
    }
    return pf;
  }

  /// The incremental energy-norm error of a step from `u_n` to `u` (states: the converged ones at
  /// `u`), per cell, with the marking of DESIGN 7: the Kirchhoff stress of the converged state and
  /// the incremental log strain of the step at every integration point, recovered by ZZ in the FE
  /// zone and by Chung-Belytschko in the EFG zone (meld::estimate_error).
  template <ConstitutiveModel Material>
  ErrorEstimate estimate_step_error(const Material& material, const Eigen::VectorXd& u_n,
                                    const Eigen::VectorXd& u,
                                    std::span<const typename Material::State> states,
                                    const ErrorParams& params) const {
    const StepFields<Dim> f = step_fields(material, u_n, u, states);
    return estimate_error<Dim>(layout_.mesh, layout_.is_efg, *efg_, family_, points_, f.tau, f.deps, params,
                               comm_ ? &*comm_ : nullptr);
  }

  /// The fields the error of a step from `u_n` to `u` is measured in (DESIGN 7), at every
  /// integration point: the Kirchhoff stress of the converged state and the incremental log
  /// strain of the step (of the treated deformation gradients), with the points' positions,
  /// weights and cells, e.g. to measure the estimate against a finer reference.
  template <ConstitutiveModel Material>
  StepFields<Dim> step_fields(const Material& material, const Eigen::VectorXd& u_n, const Eigen::VectorXd& u,
                              std::span<const typename Material::State> states) const {
    const auto F = deformation_gradients(u), Fn = deformation_gradients(u_n);
    const auto pf = point_fields(material, u, states);
    const Index n = points_.size();
    StepFields<Dim> f;
    f.X = point_positions();
    f.weight = points_.weight;
    f.cell = points_.cell;
    f.tau.resize(n, 6);
    f.deps.resize(n, 6);
    for (Index q = 0; q < n; ++q) {
      const auto i = static_cast<std::size_t>(q);
      f.tau.row(q) = symmetric_components(pf.tau[i]).transpose();
      f.deps.row(q) = symmetric_components(incremental_log_strain(Fn[i], F[i])).transpose();
    }
    return f;
  }

  /// Integration-point values (`rows x points`) averaged over each cell (volume-weighted), and,
  /// when `at_nodes`, to the nodes (weighted by the points' non-negative shape-function values;
  /// empty otherwise): `{nodes (rows x n), cells (rows x cells)}`. On a share (the constructor's
  /// `mine`): collective, over the points of every process, the same on each.
  std::pair<Eigen::MatrixXd, Eigen::MatrixXd> averages(const Eigen::MatrixXd& values, bool at_nodes) const {
    const Index nn = at_nodes ? num_nodes() : 0, nc = layout_.mesh.num_cells(), m = values.rows();
    Eigen::MatrixXd node = Eigen::MatrixXd::Zero(m, nn), cell = Eigen::MatrixXd::Zero(m, nc);
    Eigen::VectorXd node_w = Eigen::VectorXd::Zero(nn), cell_w = Eigen::VectorXd::Zero(nc);
    for (Index q = 0; q < points_.size(); ++q) {
      const double w = points_.weight[static_cast<std::size_t>(q)];
      const auto ids = points_.nodes(q);
      const auto N = points_.values(q);
      for (std::size_t a = 0; at_nodes && a < ids.size(); ++a) {
        const double wa = w * std::max(N[static_cast<Eigen::Index>(a)], 0.0);
        node.col(ids[a]) += wa * values.col(q);
        node_w[ids[a]] += wa;
      }
      const Index c = points_.cell[static_cast<std::size_t>(q)];
      cell.col(c) += w * values.col(q);
      cell_w[c] += w;
    }
    if (comm_) {  // a share: every process's points, summed before the division
      const auto sum = [&](auto& x) {
        comm_->sum(std::span<double>(x.data(), static_cast<std::size_t>(x.size())));
      };
      sum(node);
      sum(cell);
      sum(node_w);
      sum(cell_w);
    }
    for (Index I = 0; I < nn; ++I) node.col(I) /= std::max(node_w[I], 1e-300);
    for (Index c = 0; c < nc; ++c) cell.col(c) /= std::max(cell_w[c], 1e-300);
    return {std::move(node), std::move(cell)};
  }

  /// Effective plastic strain (row 0) and von Mises stress (row 1) of the state (`u`, `states`)
  /// (point_fields) averaged over each cell and, when `at_nodes`, to the nodes (averages).
  template <ConstitutiveModel Material>
  std::pair<Eigen::MatrixXd, Eigen::MatrixXd> field_averages(const Material& material,
                                                             const Eigen::VectorXd& u,
                                                             std::span<const typename Material::State> states,
                                                             bool at_nodes) const {
    const auto pf = point_fields(material, u, states);
    Eigen::MatrixXd v(2, pf.eps_p.size());
    v.row(0) = pf.eps_p.transpose();
    v.row(1) = pf.von_mises.transpose();
    return averages(v, at_nodes);
  }
  /// The fields the VTU output of the state (`u`, `states`) writes (io::write_solution_vtu): the
  /// displacement at every node (field_at_nodes) and the field_averages at the nodes and cells.
  template <ConstitutiveModel Material>
  io::SolutionFields<Dim> solution_fields(const Material& material, const Eigen::VectorXd& u,
                                          std::span<const typename Material::State> states) const {
    auto [nodes, cells] = field_averages(material, u, states, true);
    return {field_at_nodes(u), std::move(nodes), std::move(cells)};
  }

  /// Nodal parameters whose approximation passes through `values` (the displacement at every node,
  /// `Dim x n`) at the EFG-zone nodes: collocation `sum_J N_J(X_I) d_J = v_I`. Nodes of FE elements
  /// (their parameters are values) and DOFs fixed by `bcs` keep their value; so do nodes where the
  /// shape functions cannot be evaluated. Without this the conversion or refinement of a cell would
  /// change the displacement field (max-ent parameters are not values away from the zone's
  /// boundary) and with it the strain that goes with the transferred history. The collocation matrix
  /// is unsymmetric: `LuSolver` is an LU-type meld::LinearSolver. Raises meld::Error if it cannot
  /// be solved.
  template <LinearSolver LuSolver>
  Eigen::VectorXd parameters_from_values(const PointMatrix<Dim>& values, std::span<const Dirichlet<Dim>> bcs,
                                         LuSolver solver) const {
    static_assert(!LuSolver::symmetric_only, "parameters_from_values: the collocation matrix is unsymmetric");
    const Index n = num_nodes();
    Eigen::VectorXd d = Eigen::Map<const Eigen::VectorXd>(values.data(), n * Dim);
    if (efg_->empty()) return d;
    std::vector<char> fixed(static_cast<std::size_t>(n * Dim), 0);
    for (Index I = 0; I < n; ++I)
      if (on_fe_element(I))
        for (int k = 0; k < Dim; ++k) fixed[static_cast<std::size_t>(I * Dim + k)] = 1;
    for (const auto& bc : bcs)
      for (Index I : bc.nodes) fixed[static_cast<std::size_t>(I * Dim + bc.component)] = 1;
    std::vector<Index> row_of(static_cast<std::size_t>(n * Dim), -1);
    Index rows = 0;
    Support<Dim> s;
    ShapeValues<Dim> v;
    std::vector<Support<Dim>> supports;
    std::vector<Eigen::VectorXd> shapes;
    std::vector<Index> at;
    for (Index I : efg_->nodes()) {
      bool any = false;
      for (int k = 0; k < Dim; ++k) any = any || !fixed[static_cast<std::size_t>(I * Dim + k)];
      if (!any || efg_shape_values(layout_.mesh.nodes.col(I), s, v) != ShapeStatus::converged) continue;
      for (int k = 0; k < Dim; ++k)
        if (!fixed[static_cast<std::size_t>(I * Dim + k)])
          row_of[static_cast<std::size_t>(I * Dim + k)] = rows++;
      supports.push_back(s);
      shapes.push_back(v.N().head(s.n));
      at.push_back(I);
    }
    if (rows == 0) return d;
    std::vector<Eigen::Triplet<double>> trip;
    Eigen::VectorXd rhs(rows);
    for (std::size_t i = 0; i < at.size(); ++i) {
      const Index I = at[i];
      for (int k = 0; k < Dim; ++k) {
        const Index r = row_of[static_cast<std::size_t>(I * Dim + k)];
        if (r < 0) continue;
        double b = values(k, I);
        for (int a = 0; a < supports[i].n; ++a) {
          const Index J = supports[i].nodes[static_cast<std::size_t>(a)];
          const Index col = row_of[static_cast<std::size_t>(J * Dim + k)];
          if (col >= 0)
            trip.emplace_back(r, col, shapes[i][a]);
          else
            b -= shapes[i][a] * values(k, J);
        }
        rhs[r] = b;
      }
    }
    Eigen::SparseMatrix<double> A(rows, rows);
    A.setFromTriplets(trip.begin(), trip.end());
    Eigen::VectorXd x;
    SolverStatus st = solver.analyze(A);
    if (st == SolverStatus::ok) st = solver.factorize(A);
    if (st == SolverStatus::ok) st = solver.solve(rhs, x);
    if (st != SolverStatus::ok || !x.allFinite())
      raise("the nodal parameters of the EFG zone (", at.size(),
            " nodes) that reproduce the displacement at "
            "its nodes cannot be computed: linear solver '",
            LuSolver::name, "': ", to_string(st));
    for (Index i = 0; i < n * Dim; ++i)
      if (row_of[static_cast<std::size_t>(i)] >= 0) d[i] = x[row_of[static_cast<std::size_t>(i)]];
    return d;
  }

 private:
  // The EFG shape functions at `x` over its support, widened where `x` (a node or a new node of a
  // refined cell, not an integration point) lies outside the convex hull of the small supports.
  ShapeStatus efg_shape_values(const Vec<Dim>& x, Support<Dim>& s, ShapeValues<Dim>& v) const {
    efg_->query(x, s);
    auto st = family_.evaluate_values(x, s.X(), s.d(), v);
    for (double grow = 1.25; st != ShapeStatus::converged && grow < 2.5; grow *= 1.25) {
      std::vector<Neighbour> near, in;
      efg_->tree().radius_query(x, grow * efg_->supports().max_radius(), near);
      for (const auto& h : near)
        if (std::sqrt(h.dist2) < grow * efg_->supports().radii()[h.index]) in.push_back(h);
      std::sort(in.begin(), in.end(), Neighbour::by_index);
      s.resize(static_cast<int>(in.size()));
      for (int a = 0; a < s.n; ++a) {
        const Index l = in[static_cast<std::size_t>(a)].index;
        s.nodes[static_cast<std::size_t>(a)] = efg_->nodes()[static_cast<std::size_t>(l)];
        s.X_.col(a) = efg_->tree().point(l);
        s.d_[a] = grow * efg_->supports().radii()[l];
      }
      st = family_.evaluate_values(x, s.X(), s.d(), v);
    }
    return st;
  }

  Vec<Dim> efg_value(const Vec<Dim>& x, const Eigen::VectorXd& u) const {
    Support<Dim> s;
    ShapeValues<Dim> v;
    const auto st = efg_shape_values(x, s, v);
    if (st != ShapeStatus::converged)
      raise("EFG approximation at (", x.transpose(), "): shape-function status ", to_string(st), " with ",
            s.n, " support nodes");
    Vec<Dim> r = Vec<Dim>::Zero();
    for (int a = 0; a < s.n; ++a)
      r += v.N()[a] * u.template segment<Dim>(s.nodes[static_cast<std::size_t>(a)] * Dim);
    return r;
  }

  // DESIGN 5: essential conditions on nodal values are exact on an EFG face only if the face lies on
  // the convex hull of the EFG nodes that reach it (weak Kronecker delta). Say where it does not.
  void check_essential_faces(std::span<const Dirichlet<Dim>> bcs) {
    if (efg_->empty()) return;
    const Mesh<Dim>& mesh = layout_.mesh;
    std::vector<std::string> checked;
    Support<Dim> s;
    for (const auto& bc : bcs) {
      if (std::find(checked.begin(), checked.end(), bc.name) != checked.end()) continue;
      checked.push_back(bc.name);
      const auto it = mesh.face_sets.find(bc.name);
      if (it == mesh.face_sets.end()) continue;
      Index bad = 0, first = -1;
      for (const auto& cf : it->second) {
        if (!is_efg(cf.cell)) continue;
        const auto ids = mesh.face_nodes(cf);
        const auto X = [&](std::size_t a) { return mesh.nodes.col(ids[a]); };
        Vec<Dim> centre = Vec<Dim>::Zero();
        for (std::size_t a = 0; a < ids.size(); ++a) centre += X(a);
        centre /= static_cast<double>(ids.size());
        // Outward normal: the corners of a face run counter-clockwise seen from outside
        // (Cell::face_corners); in 3D the cross product of a quadrilateral's diagonals.
        Vec<Dim> n;
        if constexpr (Dim == 2) {
          const Vec<2> t = X(1) - X(0);
          n = Vec<2>(t[1], -t[0]).normalized();
        } else {
          static_assert(Cell::Face::num_corners == 4,
                        "the essential-face check is written for quadrilaterals");
          n = Vec<3>(X(2) - X(0)).cross(Vec<3>(X(3) - X(1))).normalized();
        }
        efg_->query(centre, s);
        double h = 0.0;
        for (int a = 0; a < s.n; ++a) h = std::max(h, s.d()[a]);
        for (int a = 0; a < s.n; ++a)
          if ((s.X().col(a) - centre).dot(n) > 1e-8 * h) {
            if (first < 0) first = cf.cell;
            ++bad;
            break;
          }
      }
      if (bad)
        warnings_.push_back(
            detail::cat("face set '", bc.name, "': ", bad, " face(s) of EFG cells (the first of cell ",
                        mesh.cell_id(first),
                        ") are not on the convex hull of the EFG nodes that reach them; the "
                        "essential condition on their nodal values is then not exact between the nodes"));
    }
  }

  Discretisation<Dim> layout_;
  Family family_;
  DiscretisationParams params_;
  std::optional<AnyCollective> comm_;  // the points of some cells only: the processes that share them
  std::vector<char> on_fe_;            // node is a corner of an FE element
  PointTable<Dim> points_, centres_;
  std::unique_ptr<EfgZone<Dim>> efg_;
  std::vector<std::string> warnings_;
  mutable std::unique_ptr<CellLocator<Dim>> locator_;  // built on the first locate()
};

}  // namespace meld
