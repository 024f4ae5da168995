#pragma once
/// @file
/// meld::HybridSolver: one type that owns the discretisation of a body (mesh, FE elements, EFG
/// background cells, supports, tables), its state (displacements, history per integration point)
/// and the load-stepping loop. Each of its five template parameters is a policy (docs/design.md).

#include <meld/adapt/error_estimate.hpp>
#include <meld/adapt/refinement.hpp>
#include <meld/adapt/transfer.hpp>
#include <meld/assemble/assembler.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/geometry/box.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/vtu.hpp>
#include <meld/material/kinematics.hpp>
#include <meld/material/stress_measures.hpp>
#include <meld/material/tangent.hpp>
#include <meld/mesh/locate.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/solve/linear_solvers.hpp>
#include <meld/solve/static_solver.hpp>

#include <Eigen/Geometry>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

namespace meld {

/// The zone a cell belongs to.
enum class Zone : int { fe = 0, efg = 1 };

/// Values of the converged state at each integration point, for output and error estimation.
struct PointFields {
  Eigen::VectorXd eps_p;      ///< effective plastic strain
  Eigen::VectorXd von_mises;  ///< von Mises equivalent of the Cauchy stress
  std::vector<Mat<3>> tau;    ///< Kirchhoff stress
};

/// What happens after the discretisation changed in a step.
enum class AfterAdaptation {
  equilibrate,  ///< transfer the converged state, restore equilibrium at the same load factor
  resolve,      ///< transfer the state of the start of the step and solve the step again
};

/// What one adaptation (conversion, refinement, closure, transfer, equilibrium) did.
struct AdaptReport {
  bool changed = false;
  Index converted = 0;          ///< marked FE elements made EFG cells
  Index closure_converted = 0;  ///< FE elements converted because they had hanging nodes
  Index refined = 0;            ///< EFG cells split into 2^Dim children
  Index nodes_added = 0;
  Index skipped = 0;  ///< marked cells left alone because of the refinement limits
  TransferReport transfer;
  StepReport equilibrium;  ///< the Newton iterations that restored equilibrium (or re-solved the step)
  /// Newton could not restore equilibrium in place (`equilibrium_failure` says why) and the step was
  /// solved again from its transferred start; `equilibrium` counts both attempts.
  bool resolved = false;
  std::string equilibrium_failure;
  /// Equilibrium could not be restored on the new discretisation (nor the step re-solved): the
  /// previous discretisation and its converged state were reinstated; `failure` says why.
  bool rejected = false;
  std::string failure;
};

/// A load step of the adaptive procedure (DESIGN.md section 1).
struct AdaptiveStepReport {
  StepReport solve;  ///< the step on the discretisation it started with
  bool estimated = false;
  double eta = 0.0;  ///< global relative error of the step, percent (if estimated)
  Index marked = 0;
  AdaptReport adapt;
  int iterations() const { return solve.iterations + adapt.equilibrium.iterations; }
};

/// Wall-clock split of a run (seconds), for the benchmarks of docs/benchmarks.md.
struct HybridTimings {
  double tables = 0.0;      ///< Voronoi, supports, shape-function tables, VCI, sparsity pattern
  double assembly = 0.0;    ///< residual and tangent assembly
  double linear = 0.0;      ///< factorisations and solves
  double estimation = 0.0;  ///< error estimation and marking
  double refinement = 0.0;  ///< conversion, refinement, closure
  double transfer = 0.0;    ///< history and displacement transfer
};

/// Adaptive coupled FE-EFG solver.
/// @tparam Dim 2 (plane strain, quad4) or 3 (hex8)
/// @tparam Weight the weight function / max-ent prior (a WeightFunction)
/// @tparam Shape the shape-function family template, `Shape<Dim, Weight>` (MaxEnt or MLS)
/// @tparam Material a ConstitutiveModel
/// @tparam Solver a LinearSolver
template <int Dim, class Weight, template <int, class> class Shape, class Material,
          class Solver = SimplicialLDLT>
class HybridSolver {
  static_assert(is_supported_dim<Dim>,
                "meld::HybridSolver: Dim must be 2 or 3 (see docs/design.md#policies)");
  static_assert(WeightFunction<Weight>,
                "meld::HybridSolver: the Weight parameter must model meld::WeightFunction "
                "(value, slope, Params, name; see docs/concepts.md#weightfunction)");
  static_assert(ShapeFunctionFamily<Shape<Dim, Weight>>,
                "meld::HybridSolver: Shape<Dim, Weight> must model meld::ShapeFunctionFamily "
                "(e.g. meld::MaxEnt or meld::MLS; see docs/concepts.md#shapefunctionfamily)");
  static_assert(ConstitutiveModel<Material>,
                "meld::HybridSolver: the Material parameter must model meld::ConstitutiveModel "
                "(e.g. meld::J2FiniteStrain; see docs/concepts.md#constitutivemodel)");
  static_assert(LinearSolver<Solver>,
                "meld::HybridSolver: the Solver parameter must model meld::LinearSolver "
                "(e.g. meld::SimplicialLDLT; see docs/concepts.md#linearsolver)");

 public:
  using Family = Shape<Dim, Weight>;
  using State = typename Material::State;
  using Engine = StaticSolver<Dim, Material, Solver>;

  /// Every parameter of every policy, with defaults.
  struct Params {
    typename Material::Params material{};
    typename Family::Params shape{};
    typename Solver::Params solver{};
    NewtonParams newton{};
    struct Fe {
      bool fbar = false;    ///< F-bar against volumetric locking (needs an LU-type solver)
      int gauss_order = 2;  ///< Gauss points per direction in FE elements
    } fe{};
    struct Efg {
      /// support size factor d_max^a, d_I = dmax h_I; 1.5 in 3D (DESIGN 4), 2.0 in 2D, where h = a/sqrt(2)
      /// on a grid and 1.5 h would not reach the opposite corner of a point's own cell
      double dmax = Dim == 3 ? 1.5 : 2.0;
      int gauss_order = Dim == 3 ? 3 : 4;  ///< Gauss points per direction in background cells
      /// Variationally consistent integration (exact linear patch test, unsymmetric tangent); on by
      /// default when the linear solver handles unsymmetric matrices (meld::apply_vci).
      bool vci = !Solver::symmetric_only;
    } efg{};
    struct Adapt {
      bool enabled = true;  ///< advance() estimates, marks, converts and refines after each step
      ErrorParams error{};  ///< eta_bar (25 %), d_max^p (1.1), recovery and fit options
      RefinementLimits limits{};
      AfterAdaptation after = AfterAdaptation::equilibrate;
      /// Adaptation rounds per step (each: estimate, adapt, equilibrium); 1 as in DESIGN.md 1.
      int rounds = 1;
    } adapt{};
  };

  explicit HybridSolver(Mesh<Dim> mesh, Params params = {})
      : mesh_(std::move(mesh)),
        params_(std::move(params)),
        material_(params_.material),
        family_(params_.shape) {
    mesh_.validate();
    zones_.assign(static_cast<std::size_t>(mesh_.num_cells()), Zone::fe);
    levels_.assign(static_cast<std::size_t>(mesh_.num_cells()), 0);
  }

  /// Start from a saved discretisation (an adaptive stage written by discretisation()).
  explicit HybridSolver(Discretisation<Dim> d, Params params = {})
      : HybridSolver(std::move(d.mesh), std::move(params)) {
    if (d.is_efg.size() != zones_.size() || d.level.size() != zones_.size())
      raise("HybridSolver: the discretisation needs one zone flag and one level per cell");
    for (std::size_t c = 0; c < zones_.size(); ++c) zones_[c] = d.is_efg[c] ? Zone::efg : Zone::fe;
    levels_ = std::move(d.level);
  }

  const Params& params() const { return params_; }
  /// The current discretisation (mesh with its sets, zones, levels), e.g. to save an adaptive stage.
  Discretisation<Dim> discretisation() const { return {mesh_, efg_flags(), levels_}; }
  const Mesh<Dim>& mesh() const { return mesh_; }
  Index num_nodes() const { return mesh_.num_nodes(); }
  Index num_fe_cells() const {
    return static_cast<Index>(std::count(zones_.begin(), zones_.end(), Zone::fe));
  }
  Index num_efg_cells() const { return mesh_.num_cells() - num_fe_cells(); }
  const std::vector<Zone>& zones() const { return zones_; }
  const std::vector<int>& levels() const { return levels_; }

  /// Make the given cells EFG background cells (same nodes, same DOFs). Before the first step.
  void convert_to_efg(std::span<const Index> cells) {
    if (engine_) raise("convert_to_efg: the discretisation is fixed once the first step has been solved");
    for (Index c : cells) {
      if (c < 0 || c >= mesh_.num_cells()) raise("convert_to_efg: cell ", c, " does not exist");
      zones_[static_cast<std::size_t>(c)] = Zone::efg;
    }
  }
  /// Make every cell whose centroid lies in `box` an EFG background cell; returns how many.
  Index convert_region_to_efg(const Box<Dim>& box) {
    std::vector<Index> cells;
    for (Index c = 0; c < mesh_.num_cells(); ++c)
      if (box.contains(mesh_.centroid(c))) cells.push_back(c);
    convert_to_efg(cells);
    return static_cast<Index>(cells.size());
  }
  /// The EFG zone (nodes, spacing, supports) of the current discretisation.
  const EfgZone<Dim>& efg_zone() const {
    ensure_engine();
    return *efg_;
  }
  const Family& family() const { return family_; }
  /// Warnings about the discretisation (essential conditions on faces that are not on the convex
  /// hull of the EFG nodes reaching them), one sentence each.
  const std::vector<std::string>& warnings() const {
    ensure_engine();
    return warnings_;
  }

  /// `u_k = 0` on the nodes of a node set.
  void fix(const std::string& node_set, int component) {
    add_bc(Dirichlet<Dim>::fixed(node_set, mesh_.node_set(node_set), component));
  }
  /// `u_k = lambda * amplitude` on the nodes of a node set.
  void prescribe(const std::string& node_set, int component, double amplitude) {
    add_bc(Dirichlet<Dim>::linear(node_set, mesh_.node_set(node_set), component, amplitude));
  }
  /// `u_k = value(lambda, X)` on the nodes of a node set.
  void prescribe(const std::string& node_set, int component,
                 std::function<double(double, const Vec<Dim>&)> value) {
    add_bc({node_set, mesh_.node_set(node_set), component, std::move(value)});
  }

  /// Solve for equilibrium at load factor `lambda` (the `step`-th step, for messages).
  StepReport solve_to(double lambda, int step) {
    ensure_engine();
    u_begin_ = engine_->displacement();
    states_begin_ = engine_->states();
    lambda_begin_ = engine_->load_factor();
    return engine_->advance(lambda, step);
  }

  /// One step of the adaptive procedure: solve to `lambda`; then, if params.adapt.enabled,
  /// estimate the error of the step and, where `eta > eta_bar`, convert the marked FE elements,
  /// refine the marked EFG cells, close, transfer the history and restore equilibrium
  /// (params.adapt.after). With adaptivity off the error is still estimated (for the report)
  /// when `estimate` is true.
  AdaptiveStepReport advance(double lambda, int step, bool estimate = true) {
    AdaptiveStepReport r;
    r.solve = solve_to(lambda, step);
    if (!params_.adapt.enabled && !estimate) return r;
    for (int round = 0; round < std::max(1, params_.adapt.rounds); ++round) {
      const auto est = estimate_error();
      if (round == 0) {
        r.estimated = true;
        r.eta = est.eta;
        r.marked = static_cast<Index>(est.marked.size());
      }
      if (!params_.adapt.enabled || est.marked.empty()) break;
      auto a = adapt(est, step);
      r.adapt.changed = r.adapt.changed || a.changed;
      r.adapt.converted += a.converted;
      r.adapt.closure_converted += a.closure_converted;
      r.adapt.refined += a.refined;
      r.adapt.nodes_added += a.nodes_added;
      r.adapt.skipped += a.skipped;
      r.adapt.transfer = a.transfer;
      r.adapt.equilibrium.iterations += a.equilibrium.iterations;
      r.adapt.equilibrium.cutbacks += a.equilibrium.cutbacks;
      r.adapt.equilibrium.last = a.equilibrium.last;
      if (a.rejected) {
        r.adapt.rejected = true;
        r.adapt.failure = a.failure;
      }
      if (!a.changed) break;
    }
    return r;
  }

  /// The incremental energy-norm error of the last step (from the state at its start to now),
  /// per cell, with the marking of DESIGN.md section 7.
  ErrorEstimate estimate_error() const {
    ensure_engine();
    const auto t0 = std::chrono::steady_clock::now();
    const auto& u = engine_->displacement();
    const Eigen::VectorXd un = u_begin_.size() == u.size() ? u_begin_ : Eigen::VectorXd::Zero(u.size());
    const auto& st = engine_->states();
    const auto& as = engine_->assembler();
    const Index n = points_.size();
    Eigen::MatrixXd tau(n, 6), deps(n, 6);
    const auto nn = static_cast<std::int64_t>(n);
    bool ok = true;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(static) reduction(&& : ok)
#endif
    for (std::int64_t i = 0; i < nn; ++i) {
      const auto q = static_cast<Index>(i);
      const Mat<3> F = embed_deformation_gradient<Dim>(as.material_deformation_gradient(q, u));
      const Mat<3> Fn = embed_deformation_gradient<Dim>(as.material_deformation_gradient(q, un));
      MaterialResponse resp;
      State s = st[static_cast<std::size_t>(q)], s2 = s;
      ok = material_.update(F, s, s2, resp, Tangent::skip) == MaterialStatus::ok && ok;
      tau.row(q) = symmetric_components(resp.tau).transpose();
      deps.row(q) = symmetric_components(incremental_log_strain(Fn, F)).transpose();
    }
    if (!ok) raise("error estimation: a material point of the converged state failed to evaluate");
    auto est = meld::estimate_error<Dim>(mesh_, efg_flags(), *efg_, family_, points_, tau, deps,
                                         params_.adapt.error);
    timings_.estimation += seconds_since(t0);
    return est;
  }

  /// Change the discretisation as `est` marks it (FE elements -> EFG cells, EFG cells refined,
  /// closure), transfer displacements and history, and restore equilibrium at the current load
  /// factor (or re-solve the step, params.adapt.after). `step` names the step in messages.
  AdaptReport adapt(const ErrorEstimate& est, int step) {
    ensure_engine();
    AdaptReport rep;
    if (est.marked.empty()) return rep;
    auto t0 = std::chrono::steady_clock::now();
    std::vector<char> is_efg = efg_flags();
    std::vector<Index> refine;
    for (Index c : est.marked) {
      if (c < 0 || c >= mesh_.num_cells()) raise("adapt: marked cell ", c, " does not exist");
      if (is_efg[static_cast<std::size_t>(c)]) {
        refine.push_back(c);
      } else {
        is_efg[static_cast<std::size_t>(c)] = 1;
        ++rep.converted;
      }
    }
    const Index old_nodes = mesh_.num_nodes();
    // What is needed to reinstate this discretisation if the new one cannot be equilibrated.
    Mesh<Dim> mesh_before = mesh_;
    const std::vector<Zone> zones_before = zones_;
    const std::vector<int> levels_before = levels_;
    const std::vector<Dirichlet<Dim>> bcs_before = bcs_;
    const Eigen::VectorXd u_before = engine_->displacement(), u_begin_before = u_begin_;
    const std::vector<State> states_before = engine_->states(), states_begin_before = states_begin_;
    const double lambda_now = engine_->load_factor(), lambda_begin_before = lambda_begin_;
    const auto rr = refine_cells<Dim>(mesh_, is_efg, levels_, refine, params_.adapt.limits);
    rep.refined = rr.cells_refined;
    rep.closure_converted = rr.cells_converted;
    rep.nodes_added = rr.nodes_added;
    rep.skipped = rr.skipped_level + rr.skipped_nodes;
    rep.changed = rep.converted > 0 || rep.refined > 0 || rep.closure_converted > 0;
    timings_.refinement += seconds_since(t0);
    if (!rep.changed) return rep;
    try {
      t0 = std::chrono::steady_clock::now();
      zones_.resize(is_efg.size());
      for (std::size_t c = 0; c < is_efg.size(); ++c) zones_[c] = is_efg[c] ? Zone::efg : Zone::fe;
      // The old displacement field at every node of the new mesh, of the current state and of the
      // state at the start of the step (the fallback below re-solves the step): the nodal value at
      // nodes of old FE elements, the old EFG approximation elsewhere (new nodes lie in refined
      // EFG cells). The new parameters reproduce it at the nodes (parameters_from_values).
      const bool resolve = params_.adapt.after == AfterAdaptation::resolve;
      std::vector<char> on_old_fe(static_cast<std::size_t>(old_nodes), 0);
      for (std::size_t c = 0; c < zones_before.size(); ++c)
        if (zones_before[c] == Zone::fe)
          for (Index I : mesh_before.cells[c]) on_old_fe[static_cast<std::size_t>(I)] = 1;
      auto field_at_nodes = [&](const Eigen::VectorXd& u_old) {
        PointMatrix<Dim> v(Dim, mesh_.num_nodes());
        for (Index I = 0; I < mesh_.num_nodes(); ++I)
          v.col(I) = I < old_nodes && (on_old_fe[static_cast<std::size_t>(I)] || !efg_->contains_node(I))
                         ? Vec<Dim>(u_old.template segment<Dim>(I * Dim))
                         : efg_value(mesh_.nodes.col(I), u_old);
        return v;
      };
      const PointMatrix<Dim> v_end = resolve ? PointMatrix<Dim>() : field_at_nodes(engine_->displacement());
      const PointMatrix<Dim> v_start =
          field_at_nodes(u_begin_.size() ? u_begin_ : Eigen::VectorXd::Zero(old_nodes * Dim));
      PointMatrix<Dim> old_X(Dim, points_.size());
      for (Index q = 0; q < points_.size(); ++q) old_X.col(q) = points_.X[static_cast<std::size_t>(q)];
      const std::vector<State> old_end = engine_->states(),
                               old_start = states_begin_.empty() ? old_end : states_begin_;
      const double lambda = engine_->load_factor(), lambda_begin = lambda_begin_;
      // F at every integration point of the current discretisation (before the rebuild: the
      // deformation each old state belongs to, which transfer_history carries the state with).
      auto point_F = [&](const Eigen::VectorXd& u) {
        std::vector<Mat<3>> F(static_cast<std::size_t>(points_.size()));
        for (Index q = 0; q < points_.size(); ++q)
          F[static_cast<std::size_t>(q)] =
              embed_deformation_gradient<Dim>(engine_->assembler().material_deformation_gradient(q, u));
        return F;
      };
      const std::vector<Mat<3>> F_old_end =
          resolve ? std::vector<Mat<3>>() : point_F(engine_->displacement());
      const std::vector<Mat<3>> F_old_start =
          point_F(u_begin_.size() ? u_begin_ : Eigen::VectorXd::Zero(old_nodes * Dim));
      const NewtonParams newton = engine_->newton_params();
      const SolverTimings engine_time = engine_->timings();
      timings_.transfer += seconds_since(t0);
      // Node sets may have gained nodes: refresh the boundary conditions, then rebuild.
      for (auto& bc : bcs_)
        if (const auto it = mesh_.node_sets.find(bc.name); it != mesh_.node_sets.end()) bc.nodes = it->second;
      carried_time_.assembly += engine_time.assembly;
      carried_time_.linear += engine_time.factorization + engine_time.solve;
      engine_.reset();
      locator_.reset();
      build_discretisation();
      engine_->newton_params() = newton;
      t0 = std::chrono::steady_clock::now();
      const Eigen::VectorXd u_end = resolve ? Eigen::VectorXd() : parameters_from_values(v_end);
      const Eigen::VectorXd u_start = parameters_from_values(v_start);
      timings_.transfer += seconds_since(t0);
      const double size = (mesh_.nodes.rowwise().maxCoeff() - mesh_.nodes.rowwise().minCoeff()).norm();
      auto transfer = [&](const Eigen::VectorXd& u_new, const std::vector<State>& old_states,
                          const std::vector<Mat<3>>& F_old) {
        const auto t1 = std::chrono::steady_clock::now();
        const std::vector<Mat<3>> F = point_F(u_new);
        PointMatrix<Dim> new_X(Dim, points_.size());
        for (Index q = 0; q < points_.size(); ++q) new_X.col(q) = points_.X[static_cast<std::size_t>(q)];
        auto states = transfer_history<Dim>(material_, old_X, std::span<const State>(old_states),
                                            std::span<const Mat<3>>(F_old), new_X, std::span<const Mat<3>>(F),
                                            1e-10 * size, &rep.transfer);
        timings_.transfer += seconds_since(t1);
        return states;
      };
      auto resolve_step = [&] {
        engine_->set_state(u_start, transfer(u_start, old_start, F_old_start), lambda_begin);
        u_begin_ = engine_->displacement();
        states_begin_ = engine_->states();
        const auto r = engine_->advance(lambda, step);
        // Its increment holds the correction of the transferred start: no base for extrapolation.
        engine_->forget_increment();
        rep.equilibrium.iterations += r.iterations;
        rep.equilibrium.cutbacks += r.cutbacks;
        rep.equilibrium.substeps += r.substeps;
        rep.equilibrium.last = r.last;
      };
      rep.equilibrium.lambda_begin = lambda_begin;
      rep.equilibrium.lambda_end = lambda;
      if (resolve) {
        resolve_step();
        return rep;
      }
      // Equilibrium at the same load factor; if Newton cannot restore it from the transferred state
      // (a large change of a plastic zone), solve the step again from its transferred start, where
      // cut-backs are available.
      engine_->set_state(u_end, transfer(u_end, old_end, F_old_end), lambda);
      auto nr = engine_->equilibrate();
      rep.equilibrium.iterations = nr.iterations;
      rep.equilibrium.substeps = 1;
      if (nr.converged) {
        rep.equilibrium.last = std::move(nr);
        return rep;
      }
      rep.resolved = true;
      rep.equilibrium_failure = nr.failure;
      try {
        // A bounded attempt: each failed sub-step costs a full Newton loop on the new discretisation.
        engine_->newton_params().max_cutbacks = std::min(newton.max_cutbacks, 1);
        resolve_step();
        engine_->newton_params() = newton;
      } catch (const Error& e) {
        raise("step ", step, ": equilibrium at load factor ", lambda,
              " could not be restored after the adaptation (", rep.converted + rep.closure_converted,
              " elements converted, ", rep.refined, " cells refined): ", nr.failure,
              "; solving the step again failed too: ", e.what());
      }
      return rep;

    } catch (const Error& e) {
      // Reinstate the previous discretisation and its converged state (the tables are rebuilt
      // deterministically, so the state fits them exactly).
      mesh_ = std::move(mesh_before);
      zones_ = zones_before;
      levels_ = levels_before;
      bcs_ = bcs_before;
      if (engine_) {
        carried_time_.assembly += engine_->timings().assembly;
        carried_time_.linear += engine_->timings().factorization + engine_->timings().solve;
      }
      const NewtonParams newton = engine_ ? engine_->newton_params() : params_.newton;
      engine_.reset();
      locator_.reset();
      build_discretisation();
      engine_->newton_params() = newton;
      engine_->set_state(u_before, states_before, lambda_now);
      engine_->equilibrate();
      u_begin_ = u_begin_before;
      states_begin_ = states_begin_before;
      lambda_begin_ = lambda_begin_before;
      AdaptReport rejected;
      rejected.rejected = true;
      rejected.failure = e.what();
      rejected.skipped = static_cast<Index>(est.marked.size());
      return rejected;
    }
  }

  /// Wall-clock split of the run so far.
  HybridTimings timings() const {
    HybridTimings t = timings_;
    if (engine_) {
      t.assembly = carried_time_.assembly + engine_->timings().assembly;
      t.linear = carried_time_.linear + engine_->timings().factorization + engine_->timings().solve;
    } else {
      t.assembly = carried_time_.assembly;
      t.linear = carried_time_.linear;
    }
    return t;
  }

  double load_factor() const { return engine_ ? engine_->load_factor() : 0.0; }
  /// Nodal displacements, full DOF vector (node * Dim + k).
  const Eigen::VectorXd& displacement() const {
    ensure_engine();
    return engine_->displacement();
  }
  /// Sum of internal forces over a node set (the reaction it carries).
  Vec<Dim> reaction(const std::string& node_set) const {
    ensure_engine();
    return engine_->reaction(mesh_.node_set(node_set));
  }
  const PointTable<Dim>& points() const {
    ensure_engine();
    return points_;
  }
  const std::vector<State>& states() const {
    ensure_engine();
    return engine_->states();
  }
  Engine& engine() {
    ensure_engine();
    return *engine_;
  }

  /// Displacement at the reference position `x`: FE interpolation in an FE element, the EFG
  /// approximation `sum_a N_a(x) u_a` in the EFG zone (where nodal values are parameters, not
  /// values). Raises meld::Error if `x` lies in no cell or the EFG evaluation fails.
  Vec<Dim> displacement_at(const Vec<Dim>& x) const {
    ensure_engine();
    const auto [cell, xi] = locate(x);
    if (cell < 0) raise("displacement_at: point (", x.transpose(), ") lies outside the mesh");
    const auto& u = engine_->displacement();
    if (zones_[static_cast<std::size_t>(cell)] == Zone::fe) {
      Eigen::Matrix<double, corners_per_cell<Dim>, 1> N;
      Eigen::Matrix<double, Dim, corners_per_cell<Dim>> dN;
      reference_shape<Dim>(xi, N, dN);
      Vec<Dim> r = Vec<Dim>::Zero();
      for (int a = 0; a < corners_per_cell<Dim>; ++a)
        r += N[a] * u.template segment<Dim>(
                        mesh_.cells[static_cast<std::size_t>(cell)][static_cast<std::size_t>(a)] * Dim);
      return r;
    }
    return efg_value(x, u);
  }

  /// Displacement at every node (`Dim x n`): the nodal value at nodes of FE elements, the EFG
  /// approximation at nodes that belong to EFG cells only.
  PointMatrix<Dim> nodal_displacements() const {
    ensure_engine();
    const auto& u = engine_->displacement();
    PointMatrix<Dim> out(Dim, num_nodes());
    std::vector<char> on_fe(static_cast<std::size_t>(num_nodes()), 0);
    for (Index c = 0; c < mesh_.num_cells(); ++c)
      if (zones_[static_cast<std::size_t>(c)] == Zone::fe)
        for (Index I : mesh_.cells[static_cast<std::size_t>(c)]) on_fe[static_cast<std::size_t>(I)] = 1;
    for (Index I = 0; I < num_nodes(); ++I)
      out.col(I) = (on_fe[static_cast<std::size_t>(I)] || !efg_->contains_node(I))
                       ? Vec<Dim>(u.template segment<Dim>(I * Dim))
                       : efg_value(mesh_.nodes.col(I), u);
    return out;
  }

  /// The cell containing reference position `x` and the reference coordinates there, or -1.
  std::pair<Index, Vec<Dim>> locate(const Vec<Dim>& x) const {
    if (!locator_) locator_ = std::make_unique<CellLocator<Dim>>(mesh_);
    return locator_->locate(x);
  }

  /// Effective plastic strain, von Mises stress and Kirchhoff stress at every integration point.
  PointFields point_fields() const {
    ensure_engine();
    const auto& u = engine_->displacement();
    const auto& st = engine_->states();
    PointFields pf;
    const Index n = points_.size();
    pf.eps_p.resize(n);
    pf.von_mises.resize(n);
    pf.tau.resize(static_cast<std::size_t>(n));
    MaterialResponse resp;
    for (Index q = 0; q < n; ++q) {
      const Mat<3> F =
          embed_deformation_gradient<Dim>(engine_->assembler().material_deformation_gradient(q, u));
      State s = st[static_cast<std::size_t>(q)], s2 = s;
      // Re-evaluate from the converged state: with the converged F the update returns the same state.
      material_.update(F, s, s2, resp, Tangent::skip);
      pf.eps_p[q] = Material::effective_plastic_strain(s);
      pf.tau[static_cast<std::size_t>(q)] = resp.tau;
      pf.von_mises[q] = von_mises(cauchy_stress(F, resp.tau));
    }
    return pf;
  }

  /// Volume averages over each cell of its integration points' effective plastic strain (row 0)
  /// and von Mises stress (row 1), 2 x cells.
  Eigen::MatrixXd cell_fields() const { return fields_on_nodes_and_cells(false).second; }

  /// Write the current solution: point data displacement, effective_plastic_strain, von_mises
  /// (integration-point values averaged to the nodes), cell data zone, level and the cell averages.
  void write_vtu(const std::filesystem::path& path) const {
    const Index nn = num_nodes(), nc = mesh_.num_cells();
    Eigen::MatrixXd disp = Eigen::MatrixXd::Zero(3, nn);
    disp.topRows<Dim>() = nodal_displacements();
    const auto [node_f, cell_f] = fields_on_nodes_and_cells(true);
    const Eigen::MatrixXd node_ep = node_f.row(0), node_vm = node_f.row(1);
    const Eigen::MatrixXd cell_ep = cell_f.row(0), cell_vm = cell_f.row(1);
    Eigen::MatrixXd zone(1, nc), level(1, nc);
    for (Index c = 0; c < nc; ++c) {
      zone(0, c) = static_cast<double>(zones_[static_cast<std::size_t>(c)]);
      level(0, c) = levels_[static_cast<std::size_t>(c)];
    }
    io::write_vtu<Dim>(
        path, mesh_.nodes, mesh_.cells,
        {{"displacement", disp}, {"effective_plastic_strain", node_ep}, {"von_mises", node_vm}},
        {{"zone", zone}, {"level", level}, {"effective_plastic_strain", cell_ep}, {"von_mises", cell_vm}});
  }

 private:
  // Effective plastic strain and von Mises stress (rows 0, 1) at the nodes (weighted by the
  // integration points' non-negative shape-function values; left empty unless `at_nodes`) and
  // cell averages.
  std::pair<Eigen::MatrixXd, Eigen::MatrixXd> fields_on_nodes_and_cells(bool at_nodes) const {
    const auto pf = point_fields();
    const Index nn = at_nodes ? num_nodes() : 0, nc = mesh_.num_cells();
    Eigen::MatrixXd node = Eigen::MatrixXd::Zero(2, nn), cell = Eigen::MatrixXd::Zero(2, nc);
    Eigen::VectorXd node_w = Eigen::VectorXd::Zero(nn), cell_w = Eigen::VectorXd::Zero(nc);
    for (Index q = 0; q < points_.size(); ++q) {
      const double w = points_.weight[static_cast<std::size_t>(q)];
      const Eigen::Vector2d v(pf.eps_p[q], pf.von_mises[q]);
      const auto ids = points_.nodes(q);
      const auto N = points_.values(q);
      for (std::size_t a = 0; at_nodes && a < ids.size(); ++a) {
        const double wa = w * std::max(N[static_cast<Eigen::Index>(a)], 0.0);
        node.col(ids[a]) += wa * v;
        node_w[ids[a]] += wa;
      }
      const Index c = points_.cell[static_cast<std::size_t>(q)];
      cell.col(c) += w * v;
      cell_w[c] += w;
    }
    for (Index I = 0; I < nn; ++I) node.col(I) /= std::max(node_w[I], 1e-300);
    for (Index c = 0; c < nc; ++c) cell.col(c) /= std::max(cell_w[c], 1e-300);
    return {std::move(node), std::move(cell)};
  }

  static double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }

  std::vector<char> efg_flags() const {
    std::vector<char> f(zones_.size());
    for (std::size_t c = 0; c < zones_.size(); ++c) f[c] = zones_[c] == Zone::efg;
    return f;
  }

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

  // Nodal parameters whose approximation passes through `values` (the displacement at every node,
  // `Dim x n`) at the EFG-zone nodes: collocation `sum_J N_J(X_I) d_J = v_I`. Nodes of FE elements
  // (their parameters are values) and prescribed DOFs keep their value; so do nodes where the shape
  // functions cannot be evaluated. Without this the conversion or refinement of a cell would change
  // the displacement field (max-ent parameters are not values away from the zone's boundary) and
  // with it the strain that goes with the transferred history.
  Eigen::VectorXd parameters_from_values(const PointMatrix<Dim>& values) const {
    const Index n = mesh_.num_nodes();
    Eigen::VectorXd d = Eigen::Map<const Eigen::VectorXd>(values.data(), n * Dim);
    if (efg_->empty()) return d;
    std::vector<char> fixed(static_cast<std::size_t>(n * Dim), 0);
    for (Index c = 0; c < mesh_.num_cells(); ++c)
      if (zones_[static_cast<std::size_t>(c)] == Zone::fe)
        for (Index I : mesh_.cells[static_cast<std::size_t>(c)])
          for (int k = 0; k < Dim; ++k) fixed[static_cast<std::size_t>(I * Dim + k)] = 1;
    for (const auto& bc : bcs_)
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
      if (!any || efg_shape_values(mesh_.nodes.col(I), s, v) != ShapeStatus::converged) continue;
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
    Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
    lu.compute(A);
    if (lu.info() != Eigen::Success) return d;  // the values themselves: the old behaviour
    const Eigen::VectorXd x = lu.solve(rhs);
    if (lu.info() != Eigen::Success || !x.allFinite()) return d;
    for (Index i = 0; i < n * Dim; ++i)
      if (row_of[static_cast<std::size_t>(i)] >= 0) d[i] = x[row_of[static_cast<std::size_t>(i)]];
    return d;
  }

  void add_bc(Dirichlet<Dim> bc) {
    if (bc.component < 0 || bc.component >= Dim)
      raise("boundary condition on '", bc.name, "': component ", bc.component, " does not exist in ", Dim,
            "D");
    if (engine_) raise("boundary conditions must be set before the first step");
    bcs_.push_back(std::move(bc));
  }

  void ensure_engine() const {
    if (engine_) return;
    auto& self = const_cast<HybridSolver&>(*this);
    self.build_discretisation();
  }

  void build_discretisation() {
    const auto t0 = std::chrono::steady_clock::now();
    points_ = {};
    centres_ = {};
    std::vector<Index> fe, efg;
    for (Index c = 0; c < mesh_.num_cells(); ++c)
      (zones_[static_cast<std::size_t>(c)] == Zone::fe ? fe : efg).push_back(c);
    add_fe_points<Dim>(mesh_, fe, params_.fe.gauss_order, points_, params_.fe.fbar ? &centres_ : nullptr);
    efg_ = std::make_unique<EfgZone<Dim>>(mesh_, efg, params_.efg.dmax);
    if (!efg_->empty()) {
      if (params_.efg.vci && Solver::symmetric_only)
        raise(
            "variationally consistent integration makes the EFG tangent unsymmetric: use an LU-type solver "
            "(e.g. meld::SparseLU, --solver lu) or set params.efg.vci = false, not '",
            Solver::name, "'");
      std::vector<char> is_efg(zones_.size());
      for (std::size_t c = 0; c < zones_.size(); ++c) is_efg[c] = zones_[c] == Zone::efg;
      const PointTable<Dim> fe_only = points_;
      for (int round = 0;; ++round) {
        points_ = fe_only;
        add_efg_points<Dim>(mesh_, *efg_, family_, params_.efg.gauss_order, points_);
        if (!params_.efg.vci) break;
        // Boundary points of thin cells may widen supports; then the EFG points are rebuilt.
        if (apply_vci<Dim>(mesh_, is_efg, *efg_, family_, params_.efg.gauss_order, points_, round < 4)) break;
      }
    }
    points_.shrink();
    check_essential_faces();
    engine_ = std::make_unique<Engine>(points_, params_.fe.fbar ? &centres_ : nullptr,
                                       make_dof_map<Dim>(mesh_.num_nodes(), bcs_), bcs_, mesh_.nodes,
                                       material_, Solver(params_.solver), params_.newton);
    timings_.tables += seconds_since(t0);
  }

  // DESIGN 5: essential conditions on nodal values are exact on an EFG face only if the face lies on
  // the convex hull of the EFG nodes that reach it (weak Kronecker delta). Say where it does not.
  void check_essential_faces() {
    warnings_.clear();
    if (efg_->empty()) return;
    std::vector<std::string> checked;
    Support<Dim> s;
    for (const auto& bc : bcs_) {
      if (std::find(checked.begin(), checked.end(), bc.name) != checked.end()) continue;
      checked.push_back(bc.name);
      const auto it = mesh_.face_sets.find(bc.name);
      if (it == mesh_.face_sets.end()) continue;
      Index bad = 0, first = -1;
      for (const auto& cf : it->second) {
        if (zones_[static_cast<std::size_t>(cf.cell)] != Zone::efg) continue;
        const auto fc = face_corners<Dim>(cf.face);
        Vec<Dim> centre = Vec<Dim>::Zero();
        for (int a : fc)
          centre +=
              mesh_.nodes.col(mesh_.cells[static_cast<std::size_t>(cf.cell)][static_cast<std::size_t>(a)]);
        centre /= static_cast<double>(fc.size());
        // Outward normal: the corners of a face run counter-clockwise seen from outside.
        Vec<Dim> n;
        const auto X = [&](int a) {
          return mesh_.nodes.col(mesh_.cells[static_cast<std::size_t>(cf.cell)]
                                            [static_cast<std::size_t>(fc[static_cast<std::size_t>(a)])]);
        };
        if constexpr (Dim == 2) {
          const Vec<2> t = X(1) - X(0);
          n = Vec<2>(t[1], -t[0]).normalized();
        } else {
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
                        mesh_.cell_id(first),
                        ") are not on the convex hull of the EFG nodes that reach them; the "
                        "essential condition on their nodal values is then not exact between the nodes"));
    }
  }

  Mesh<Dim> mesh_;
  Params params_;
  Material material_;
  std::vector<Zone> zones_;
  std::vector<int> levels_;
  std::vector<Dirichlet<Dim>> bcs_;
  Family family_;
  PointTable<Dim> points_, centres_;
  std::unique_ptr<EfgZone<Dim>> efg_;
  std::vector<std::string> warnings_;
  mutable std::unique_ptr<CellLocator<Dim>> locator_;
  std::unique_ptr<Engine> engine_;
  Eigen::VectorXd u_begin_;
  std::vector<State> states_begin_;
  double lambda_begin_ = 0.0;
  mutable HybridTimings timings_;
  HybridTimings carried_time_;  // assembly and solver time of engines replaced by adaptations
};

}  // namespace meld
