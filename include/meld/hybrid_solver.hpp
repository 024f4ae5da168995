#pragma once
/// @file
/// meld::HybridSolver: the adaptive coupled FE-EFG analysis of a body (DESIGN 1, 9). It composes
/// the five policies and runs the adaptive load step; the parts it composes live in hybrid/:
/// HybridDiscretisation (tables, fields), HybridStage (a discretisation with its Newton engine),
/// and the adaptation (plan_adaptation, CarriedFields, settle). docs/design.md#data-flow.

#include <meld/adapt/error_estimate.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/geometry/box.hpp>
#include <meld/hybrid/adaptation.hpp>
#include <meld/hybrid/discretisation.hpp>
#include <meld/hybrid/stage.hpp>
#include <meld/io/checkpoint.hpp>
#include <meld/io/solution_vtu.hpp>
#include <meld/parallel/partition.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace meld {

/// Adaptive coupled FE-EFG solver.
/// @tparam Dim 2 (plane strain, quad4) or 3 (hex8)
/// @tparam Weight the weight function / max-ent prior (a WeightFunction)
/// @tparam Shape the shape-function family template, `Shape<Dim, Weight>` (MaxEnt or MLS)
/// @tparam Material a ConstitutiveModel
/// @tparam Solver a LinearSolver
template <int Dim, class Weight, template <int, class> class Shape, class Material, class Solver = SparseLU>
class HybridSolver {
  // One static_assert per policy, each a sentence naming its section of docs/concepts.md.
  static_assert(detail::HybridPolicies<Dim, Weight, Shape, Material, Solver>::checked);

 public:
  using Family = Shape<Dim, Weight>;
  using LinearSolverPolicy = Solver;
  using State = typename Material::State;
  using Stage = HybridStage<Dim, Family, Material, Solver>;
  using Engine = typename Stage::Engine;

  /// Every parameter of every policy, with defaults.
  struct Params {
    typename Material::Params material{};
    typename Family::Params shape{};
    typename Solver::Params solver{};
    NewtonParams newton{};  ///< the first stage's; later stages inherit the current engine's
    struct Fe {
      /// F-bar elements against volumetric locking (de Souza Neto et al. 1996; unsymmetric tangent,
      /// needs an LU-type solver); false: the seed's fully integrated elements
      bool fbar = true;
      int gauss_order = 2;  ///< Gauss points per direction in FE elements
      /// Volume stabilisation of the F-bar elements: the energy (k / 2) sum_q w_q ln(J_q / J_0)^2
      /// per element with k this fraction of the material's stress scale, its initial yield stress
      /// (meld::volume_stabilisation_scale; 0: the plain F-bar element of de Souza Neto et al.;
      /// docs/theory.md#volume-stabilisation-of-f-bar)
      double volume_stabilisation = 0.0;
    } fe{};
    struct Efg {
      /// support size factor d_max^a, d_I = dmax h_I; 1.5 in 3D (DESIGN 4), 2.0 in 2D, where h = a/sqrt(2)
      /// on a grid and 1.5 h would not reach the opposite corner of a point's own cell
      double dmax = Dim == 3 ? 1.5 : 2.0;
      int gauss_order = Dim == 3 ? 3 : 4;  ///< Gauss points per direction in background cells
      /// Variationally consistent integration (exact linear patch test, unsymmetric tangent); on by
      /// default when the linear solver handles unsymmetric matrices (meld::apply_vci).
      bool vci = !Solver::symmetric_only;
      /// F-bar over each background cell (J0 = the cell's volume average of det F) against volumetric
      /// locking of the EFG points; false: the plain deformation gradient (docs/theory.md)
      bool fbar = true;
      /// Volume stabilisation of the F-bar cells, as fe.volume_stabilisation: without it the points'
      /// own det F drift apart under the cell's mean in large plastic flow until one inverts
      /// (docs/theory.md#volume-stabilisation-of-f-bar); 0: the unstabilised cell-mean F-bar
      double volume_stabilisation = 0.4;
      /// What the stabilisation holds each point's ln J to: the cell's ln J_0 (the default), or the
      /// cell's linear least-squares fit of ln J over its points (StabilisationFit::linear: only the
      /// spread beyond a linear field costs energy; less stiff at singular edges, but it leaves the
      /// linear part of a spurious spread free, docs/theory.md#volume-stabilisation-of-f-bar)
      StabilisationFit volume_stabilisation_fit = StabilisationFit::mean;
    } efg{};
    AdaptParams adapt{};  ///< enabled, error (eta_bar, d_max^p), limits, after, rounds
  };

  explicit HybridSolver(Mesh<Dim> mesh, Params params = {})
      : HybridSolver(all_fe_discretisation(std::move(mesh)), std::move(params)) {}
  /// Start from a saved discretisation (an adaptive stage written by discretisation()).
  explicit HybridSolver(Discretisation<Dim> d, Params params = {})
      : params_(std::move(params)),
        material_(params_.material),
        family_(params_.shape),
        layout_(validated_layout(std::move(d))) {}

  const Params& params() const { return params_; }
  const Family& family() const { return family_; }
  /// The current layout (mesh with its sets, zones, levels), e.g. to save an adaptive stage.
  const Discretisation<Dim>& discretisation() const {
    return stage_ ? stage_->discretisation().layout() : layout_;
  }
  const Mesh<Dim>& mesh() const { return discretisation().mesh; }
  Index num_nodes() const { return mesh().num_nodes(); }
  Index num_efg_cells() const { return count_efg_cells(discretisation()); }
  Index num_fe_cells() const { return mesh().num_cells() - num_efg_cells(); }
  std::vector<Zone> zones() const { return cell_zones(discretisation()); }
  const std::vector<int>& levels() const { return discretisation().level; }

  /// Make the given cells EFG background cells (same nodes, same DOFs). Before build().
  void convert_to_efg(std::span<const Index> cells) {
    unbuilt("convert_to_efg");
    meld::convert_to_efg(layout_, cells);
  }
  /// Make every cell whose centroid lies in `box` an EFG background cell; returns how many.
  Index convert_region_to_efg(const Box<Dim>& box) {
    unbuilt("convert_region_to_efg");
    return meld::convert_region_to_efg(layout_, box);
  }

  /// `u_k = 0` on the nodes of a node set. Before build().
  void fix(const std::string& node_set, int component) { prescribe({node_set, component, 0.0}); }
  /// `u_k = lambda * amplitude` on the nodes of a node set. Before build().
  void prescribe(const std::string& node_set, int component, double amplitude) {
    prescribe({node_set, component, amplitude});
  }
  /// A condition as plain data, or every condition of a list (e.g. a problem definition's).
  void prescribe(const BoundaryCondition& bc) {
    unbuilt("boundary conditions");
    bcs_.push_back(dirichlet_condition(mesh(), bc));
  }
  void prescribe(std::span<const BoundaryCondition> bcs) {
    for (const auto& bc : bcs) prescribe(bc);
  }
  /// `u_k = value(lambda, X)` on the nodes of a node set. Before build().
  void prescribe(const std::string& node_set, int component,
                 std::function<double(double, const Vec<Dim>&)> value) {
    unbuilt("boundary conditions");
    bcs_.push_back(dirichlet_condition(mesh(), node_set, component, std::move(value)));
  }

  /// How a distributed run shares its stages among processes (share()).
  struct Sharing {
    AnyCollective comm;  ///< the processes, every one of which makes the same calls
    /// This process's part of the distributed linear solver (with Params::solver) for a stage's DOF
    /// map, whose equations follow the partition's node numbering (rank r owns
    /// `owned_equations(dofs, partition, r)`); its right-hand side is replicated
    /// (StaticSolver::distribute). meld::petsc_sharing makes one for meld::Petsc.
    std::function<Solver(const typename Solver::Params&, const DofMap<Dim>&, const Partition&)> solver;
  };

  /// Share the analysis among the processes of `s.comm` (docs/design.md#distributed-runs): on
  /// build() every process partitions the cells in the same way (meld::partition_cells), renumbers
  /// the nodes so that each owns a contiguous block of equations (the mesh and its node sets are
  /// then in that numbering: mesh(), discretisation()), and builds and assembles the points of its
  /// own cells; Newton's forces are summed over the processes, so reactions, reports and errors
  /// are the same everywhere. Every call from build() on is collective. The error estimate is
  /// every process's (recovery and projection over the points of all: the one-process estimate),
  /// and so is an adaptation: each process plans the same new layout, which is partitioned and
  /// renumbered again, and takes its new points' history from the old points of all (adapt()).
  /// Checkpoints are whole on every process (checkpoint(), restore()); the step fields are not
  /// available on a shared solver yet and raise meld::Error; point_fields() and the like give this
  /// process's points. Before build().
  void share(Sharing s) {
    unbuilt("share");
    if (!s.solver) raise("HybridSolver::share: no linear solver for the processes' shares");
    sharing_ = std::make_unique<Sharing>(std::move(s));
  }
  /// Whether the analysis is shared among processes (share()).
  bool shared() const { return sharing_ != nullptr; }
  /// The partition of the cells among the processes (after build(), on a shared solver).
  const Partition& partition() const {
    if (!sharing_ || !stage_) raise("HybridSolver::partition: the solver is not shared, or not built yet");
    return partition_;
  }

  /// Build the discretisation (tables, supports, sparsity pattern) and its Newton engine. Zones and
  /// boundary conditions are fixed from here on; the first step builds it if this was not called.
  void build() {
    unbuilt("build");
    Partition part = partitioned(layout_);
    // The layout given is in the one-process numbering: each node's id there is its old id.
    stage_ = make_stage(std::move(layout_), params_.newton, part, part.old_id);
    serial_id_ = part.old_id;
    partition_ = std::move(part);
  }
  bool built() const { return stage_ != nullptr; }

  /// Solve for equilibrium at load factor `lambda` (the `step`-th step, for messages).
  StepReport solve_to(double lambda, int step) {
    if (!stage_) build();
    stage_->begin_step();
    return stage_->engine().advance(lambda, step);
  }

  /// One step of the adaptive procedure: solve to `lambda`; then, if params.adapt.enabled,
  /// estimate the error of the step and, where `eta > eta_bar`, adapt (HybridSolver::adapt) unless
  /// the marked cells are too few for now (meld::adaptation_deferred, AdaptParams::min_batch). With
  /// adaptivity off the error is still estimated (for the report) when `estimate` is true.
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
      // Cells of a rejected adaptation are not tried again: the same change would fail again
      // and cost another rebuild and equilibrium in every later step.
      const ErrorEstimate est_open = without_cells(est, refused_);
      if (round == 0) r.refused = static_cast<Index>(est.marked.size() - est_open.marked.size());
      const Index actionable = actionable_cells(est_open, discretisation(), params_.adapt.limits);
      if (actionable == 0) break;
      if (adaptation_deferred(est_open, actionable, params_.adapt)) {
        r.deferred = actionable;
        break;
      }
      const AdaptReport a = adapt(est_open, step);
      if (a.rejected) flag_cells(refused_, est_open.marked);
      r.adapt += a;
      if (!a.changed) break;
    }
    return r;
  }

  /// The incremental energy-norm error of the last step (from the state at its start to now),
  /// per cell, with the marking of DESIGN.md section 7.
  ErrorEstimate estimate_error() const {
    const Stage& s = stage("estimate_error");
    return detail::timed(timings_.phases.estimation, [&] {
      return s.discretisation().estimate_step_error(material_, s.step_start_displacement(),
                                                    s.engine().displacement(), s.engine().states(),
                                                    params_.adapt.error);
    });
  }

  /// The fields the error of the last step is measured in, at every integration point
  /// (HybridDiscretisation::step_fields).
  StepFields<Dim> step_fields() const {
    const Stage& s = stage("step_fields");
    unshared("step_fields");
    return s.discretisation().step_fields(material_, s.step_start_displacement(), s.engine().displacement(),
                                          s.engine().states());
  }

  /// Change the discretisation as `est` marks it (FE elements -> EFG cells, EFG cells refined,
  /// closure), transfer displacements and history, and restore equilibrium at the current load
  /// factor (or re-solve the step, params.adapt.after). `step` names the step in messages. If the
  /// new discretisation cannot be equilibrated, the current one is kept as it was (`rejected`).
  ///
  /// Shared among processes (collective; `est` the same on every process, as estimate_error gives
  /// it): every process plans the same layout, partitions and renumbers it, carries the old points
  /// of all processes and settles its own share of the new stage. The run is meant to be the
  /// one-process run (measured for both reference problems' default adaptive runs,
  /// docs/design.md#distributed-runs): the new stage's VCI visits its faces in the one-process
  /// order (serial ids), so it widens the supports one process widens.
  AdaptReport adapt(const ErrorEstimate& est, int step) {
    if (!stage_) build();
    AdaptReport rep;
    if (est.marked.empty()) return rep;
    auto layout = detail::timed(timings_.phases.refinement, [&] {
      return plan_adaptation<Dim>(stage_->discretisation().layout(), est, params_.adapt.limits, rep);
    });
    if (!rep.changed) return rep;
    std::unique_ptr<Stage> next;
    Partition part;
    std::vector<Index> serial;
    try {
      const bool with_end = params_.adapt.after != AfterAdaptation::resolve;
      // The new mesh's nodes, old ones first, as the old stage numbers them (field_at_nodes).
      auto carried = detail::timed(timings_.phases.transfer, [&] {
        return sharing_ ? CarriedFields<Dim, Stage>(*stage_, layout.mesh.nodes, with_end, sharing_->comm)
                        : CarriedFields<Dim, Stage>(*stage_, layout.mesh.nodes, with_end);
      });
      part = partitioned(layout);
      if (sharing_) {
        carried.renumber(part.old_id);
        serial = serial_ids_after_adaptation(part);
      }
      next = make_stage(std::move(layout), stage_->engine().newton_params(), part, serial);
      settle(*next, carried, material_, params_.adapt.after, params_.adapt.transfer, step, rep,
             timings_.phases.transfer, sharing_ ? &sharing_->comm : nullptr);
    } catch (const Error& e) {
      if (next) timings_.retire(next->engine());
      return rejected_adaptation(est, e);
    }
    timings_.retire(stage_->engine());
    stage_ = std::move(next);
    partition_ = std::move(part);
    serial_id_ = std::move(serial);
    return rep;
  }

  /// The state after the last converged step, from which restore() continues the analysis exactly
  /// (bit for bit) as this solver would: the layout, displacements, history, load factor, the
  /// increment the next predictor extrapolates and the cells whose adaptation was rejected.
  ///
  /// Shared among processes: collective, and every process gets the whole checkpoint, the one a
  /// one-process run writes: the layout and the displacements in the one-process numbering, the
  /// history of every point in the order of a one-process table. Any process can write it; it
  /// restores on any number of processes.
  Checkpoint<Dim> checkpoint() const {
    const Stage& s = stage("checkpoint");
    const Engine& e = s.engine();
    Checkpoint<Dim> c;
    c.layout = discretisation();
    c.load_factor = e.load_factor();
    c.displacement = e.displacement();
    c.last_increment = e.last_load_increment() != 0.0 ? e.last_increment() : Eigen::VectorXd();
    c.last_load_increment = c.last_increment.size() ? e.last_load_increment() : 0.0;
    c.material = std::string(Material::name);
    c.history_size = Material::history_size;
    c.history.reserve(e.states().size() * static_cast<std::size_t>(Material::history_size));
    for (const State& st : e.states()) {
      const auto v = Material::pack(st);
      c.history.insert(c.history.end(), v.begin(), v.end());
    }
    if (sharing_) {
      c.history = gathered_history(std::move(c.history));
      in_serial_numbering(c);
    }
    c.refused = refused_;
    return c;
  }

  /// Continue from a checkpoint (of a solver with the same parameters and boundary conditions):
  /// its layout replaces the one this solver was made with, is built, and gets the checkpoint's
  /// state. Before build(), after the boundary conditions. Raises meld::Error when the checkpoint
  /// does not fit: another material, a history or displacement of another size than its layout's
  /// (the solver is then built on the checkpoint's layout, at its initial state).
  ///
  /// Shared among processes: collective, every process with the same checkpoint (in the numbering
  /// of a one-process run, as checkpoint() writes it); the layout is partitioned and renumbered as
  /// build() does, and each process takes the displacements in the new numbering and the history of
  /// its own points.
  void restore(Checkpoint<Dim> c) {
    unbuilt("restore");
    if (c.material != Material::name || c.history_size != Material::history_size)
      raise("restore: the checkpoint holds the history of the material '", c.material, "' (", c.history_size,
            " values per point), this solver's is '", Material::name, "' (", Material::history_size, ")");
    if (c.refused.size() > c.layout.is_efg.size())
      raise("restore: the checkpoint flags ", c.refused.size(), " cells, its layout has ",
            c.layout.is_efg.size());
    layout_ = validated_layout(std::move(c.layout));
    build();
    const auto n = static_cast<std::size_t>(stage_->discretisation().points().size());
    const auto h = static_cast<std::size_t>(Material::history_size);
    // Where this process's points are in the checkpoint's one-process order (shared), and how
    // many points there are in all.
    const std::vector<std::size_t> at = sharing_ ? serial_point_index() : std::vector<std::size_t>();
    const std::size_t total =
        sharing_ ? static_cast<std::size_t>(sum_over_processes(static_cast<double>(n))) : n;
    if (c.history.size() != total * h)
      raise("restore: the checkpoint holds ", h ? c.history.size() / h : 0,
            " material states, its layout has ", total, " integration points");
    std::vector<State> states(n, material_.initial_state());
    for (std::size_t q = 0; q < n && h > 0; ++q) {
      std::array<double, Material::history_size> v;
      const std::size_t from = sharing_ ? at[q] : q;
      std::copy_n(c.history.begin() + static_cast<std::ptrdiff_t>(from * h), h, v.begin());
      states[q] = Material::unpack(v);
    }
    if (sharing_) {  // the checkpoint's vectors are in the numbering of its layout
      const auto dofs = c.displacement.size();
      if (dofs != num_nodes() * Dim)
        raise("restore: the checkpoint holds ", dofs, " displacements, its layout has ", num_nodes() * Dim,
              " DOFs");
      renumber_nodal(c.displacement, partition_.old_id);
      renumber_nodal(c.last_increment, partition_.old_id);
    }
    stage_->engine().restore(std::move(c.displacement), std::move(states), c.load_factor,
                             std::move(c.last_increment), c.last_load_increment);
    refused_ = std::move(c.refused);
  }

  /// Wall-clock split of the run so far.
  HybridTimings timings() const { return timings_.total(stage_ ? &stage_->engine() : nullptr); }

  double load_factor() const { return stage_ ? stage_->engine().load_factor() : 0.0; }
  /// Nodal displacements, full DOF vector (node * Dim + k).
  const Eigen::VectorXd& displacement() const { return stage("displacement").engine().displacement(); }
  /// Sum of internal forces over a node set (the reaction it carries).
  Vec<Dim> reaction(const std::string& node_set) const {
    const Stage& s = stage("reaction");
    return s.engine().reaction(mesh().node_set(node_set));
  }
  const HybridDiscretisation<Dim, Family>& built_discretisation() const {
    return stage("built_discretisation").discretisation();
  }
  const EfgZone<Dim>& efg_zone() const { return built_discretisation().efg_zone(); }
  const PointTable<Dim>& points() const { return built_discretisation().points(); }
  /// Warnings about the discretisation (essential conditions on faces that are not on the convex
  /// hull of the EFG nodes reaching them), one sentence each.
  const std::vector<std::string>& warnings() const { return built_discretisation().warnings(); }
  const std::vector<State>& states() const { return stage("states").engine().states(); }
  Engine& engine() {
    if (!stage_) build();
    return stage_->engine();
  }

  /// The cell containing reference position `x` and the reference coordinates there, or -1.
  std::pair<Index, Vec<Dim>> locate(const Vec<Dim>& x) const { return built_discretisation().locate(x); }
  /// Displacement at the reference position `x` (HybridDiscretisation::displacement_at).
  Vec<Dim> displacement_at(const Vec<Dim>& x) const {
    return built_discretisation().displacement_at(x, displacement());
  }
  /// Displacement at every node (`Dim x n`): the nodal value at nodes of FE elements, the EFG
  /// approximation at nodes that belong to EFG cells only.
  PointMatrix<Dim> nodal_displacements() const {
    return built_discretisation().field_at_nodes(displacement());
  }
  /// Effective plastic strain, von Mises stress and Kirchhoff stress at every integration point.
  PointFields point_fields() const {
    return built_discretisation().point_fields(material_, displacement(), states());
  }
  /// Volume averages over each cell of its integration points' effective plastic strain (row 0)
  /// and von Mises stress (row 1), 2 x cells. Shared among processes: collective, over the points
  /// of every process.
  Eigen::MatrixXd cell_fields() const {
    return built_discretisation().field_averages(material_, displacement(), states(), false).second;
  }
  /// The fields the VTU output writes (io::write_solution_vtu).
  io::SolutionFields<Dim> solution_fields() const {
    return built_discretisation().solution_fields(material_, displacement(), states());
  }
  /// Write the VTU file of the current state to `path`; returns the file a series index (.pvd)
  /// names. Shared among processes (collective): every process writes the piece of its own cells,
  /// `<stem>_<rank>.vtu` beside `path`, and rank 0 the parallel index over them, `path` with the
  /// extension .pvtu, which is returned (a write that fails on one process raises on all).
  std::filesystem::path write_vtu(const std::filesystem::path& path) const {
    const auto fields = solution_fields();  // collective on a shared solver
    if (!sharing_) {
      io::write_solution_vtu<Dim>(path, discretisation(), fields);
      return path;
    }
    auto piece = [&](int r) {
      return path.parent_path() / (path.stem().string() + "_" + std::to_string(r) + ".vtu");
    };
    const int rank = sharing_->comm.rank();
    auto index = path;
    index.replace_extension(".pvtu");
    collectively(sharing_->comm, [&] {
      const auto mine = partition_.cells_of(rank);
      io::write_solution_vtu<Dim>(piece(rank), discretisation(), fields, mine);
      if (rank != 0) return;
      std::vector<std::string> pieces;
      for (int r = 0; r < sharing_->comm.size(); ++r) pieces.push_back(piece(r).filename().string());
      io::write_solution_pvtu(index, pieces);
    });
    return index;
  }

 private:
  // On a shared solver: the partition of `layout`'s cells among the processes (the same on every
  // one), with the mesh renumbered so that each owns a contiguous block of equations. Otherwise an
  // empty partition and `layout` unchanged.
  Partition partitioned(Discretisation<Dim>& layout) const {
    if (!sharing_) return {};
    Partition p = partition_cells(layout.mesh, sharing_->comm.size());
    layout.mesh = renumbered(layout.mesh, p);
    return p;
  }

  // The stage of `layout` (partitioned: `part`, when shared, with `serial` the one-process id of
  // each of its nodes).
  std::unique_ptr<Stage> make_stage(Discretisation<Dim> layout, const NewtonParams& newton,
                                    const Partition& part, const std::vector<Index>& serial) {
    const auto t0 = std::chrono::steady_clock::now();
    const bool has_efg = count_efg_cells(layout) > 0;
    if (Solver::symmetric_only && (params_.fe.fbar || (has_efg && params_.efg.fbar)))
      raise(
          "F-bar (on by default) makes the tangent unsymmetric: use an LU-type solver (e.g. meld::SparseLU, "
          "--solver lu) or set params.fe.fbar and params.efg.fbar = false (--no-fbar), not '",
          Solver::name, "'");
    if (has_efg && params_.efg.vci && Solver::symmetric_only)
      raise(
          "variationally consistent integration makes the EFG tangent unsymmetric: use an LU-type solver "
          "(e.g. meld::SparseLU, --solver lu) or set params.efg.vci = false, not '",
          Solver::name, "'");
    for (const auto& [name, k] : {std::pair{"fe", params_.fe.volume_stabilisation},
                                  std::pair{"efg", params_.efg.volume_stabilisation}})
      if (!(k >= 0.0) || !std::isfinite(k))
        raise("HybridSolver::Params ", name, ".volume_stabilisation must be finite and >= 0, not ", k);
    const DiscretisationParams dp{.fbar = params_.fe.fbar,
                                  .fe_order = params_.fe.gauss_order,
                                  .dmax = params_.efg.dmax,
                                  .efg_order = params_.efg.gauss_order,
                                  .vci = params_.efg.vci,
                                  .efg_fbar = params_.efg.fbar,
                                  .fe_stabilisation = params_.fe.volume_stabilisation,
                                  .efg_stabilisation = params_.efg.volume_stabilisation,
                                  .efg_stabilisation_fit = params_.efg.volume_stabilisation_fit};
    std::unique_ptr<Stage> s;
    if (sharing_) {
      const StageShare<Dim, Solver> share{
          sharing_->comm, part.cell_mask(sharing_->comm.rank()),
          [this, &part](const DofMap<Dim>& dofs) { return sharing_->solver(params_.solver, dofs, part); },
          serial};
      s = std::make_unique<Stage>(std::move(layout), family_, dp, bcs_, material_, params_.solver, newton,
                                  &share);
    } else {
      s = std::make_unique<Stage>(std::move(layout), family_, dp, bcs_, material_, params_.solver, newton);
    }
    timings_.phases.tables += detail::seconds_since(t0);
    return s;
  }

  // The layout and nodal vectors of `c` (in the current numbering of a shared stage) in the
  // one-process numbering.
  void in_serial_numbering(Checkpoint<Dim>& c) const {
    const std::size_t n = serial_id_.size();
    std::vector<Index> current(n);  // per one-process id, the current id
    for (std::size_t id = 0; id < n; ++id)
      current[static_cast<std::size_t>(serial_id_[id])] = static_cast<Index>(id);
    c.layout.mesh =
        renumbered(c.layout.mesh, std::span<const Index>(current), std::span<const Index>(serial_id_));
    renumber_nodal(c.displacement, current);
    renumber_nodal(c.last_increment, current);
  }

  // A nodal vector (`Dim` values per node) in a new numbering: node `old_id[id]` becomes node `id`.
  // A vector of another size (an empty increment) is left as it is.
  static void renumber_nodal(Eigen::VectorXd& u, std::span<const Index> old_id) {
    if (u.size() != static_cast<Index>(old_id.size()) * Dim) return;
    Eigen::VectorXd w(u.size());
    for (std::size_t id = 0; id < old_id.size(); ++id)
      w.template segment<Dim>(static_cast<Index>(id) * Dim) = u.template segment<Dim>(old_id[id] * Dim);
    u = std::move(w);
  }

  // Per node of the adapted layout partitioned by `part`, its one-process id. plan_adaptation keeps
  // the nodes of the current stage and appends the new ones in an order that does not depend on
  // the node numbering (marked cells in priority order, grid points in the cell's corner order), so
  // a one-process run appends them in the same order: a new node's id is the same in both.
  std::vector<Index> serial_ids_after_adaptation(const Partition& part) const {
    const auto n_old = static_cast<Index>(serial_id_.size());
    std::vector<Index> serial(part.old_id.size());
    for (std::size_t id = 0; id < serial.size(); ++id) {
      const Index I = part.old_id[id];
      serial[id] = I < n_old ? serial_id_[static_cast<std::size_t>(I)] : I;
    }
    return serial;
  }

  const Stage& stage(const char* what) const {
    if (!stage_)
      raise("HybridSolver::", what, ": the discretisation is not built yet (call build() or solve a step)");
    return *stage_;
  }
  double sum_over_processes(double x) const {
    sharing_->comm.sum(std::span<double>(&x, 1));
    return x;
  }

  // For each point of this process's share, its index in the one-process table of the same layout
  // (FE cells, then EFG cells, each by index; a cell's points in their order). Collective.
  std::vector<std::size_t> serial_point_index() const {
    const auto& d = stage_->discretisation();
    const auto& cell = d.points().cell;
    const Index nc = d.mesh().num_cells();
    std::vector<double> count(static_cast<std::size_t>(nc), 0.0);
    for (const Index c : cell) count[static_cast<std::size_t>(c)] += 1.0;
    sharing_->comm.sum(count);
    std::vector<std::size_t> first(static_cast<std::size_t>(nc));
    std::size_t next = 0;
    for (const bool efg : {false, true})
      for (Index c = 0; c < nc; ++c)
        if (d.is_efg(c) == efg) {
          first[static_cast<std::size_t>(c)] = next;
          next += static_cast<std::size_t>(count[static_cast<std::size_t>(c)]);
        }
    std::vector<std::size_t> at(cell.size());
    for (std::size_t q = 0; q < cell.size(); ++q) at[q] = first[static_cast<std::size_t>(cell[q])]++;
    return at;
  }

  // The packed history of this process's points, `h` doubles each, as the whole history of every
  // process's points in one-process order. Collective.
  std::vector<double> gathered_history(std::vector<double> mine) const {
    constexpr std::size_t h = Material::history_size;
    const auto at = serial_point_index();
    std::vector<double> tagged;
    tagged.reserve(at.size() * (h + 1));
    for (std::size_t q = 0; q < at.size(); ++q) {
      tagged.push_back(static_cast<double>(at[q]));
      tagged.insert(tagged.end(), mine.begin() + static_cast<std::ptrdiff_t>(q * h),
                    mine.begin() + static_cast<std::ptrdiff_t>((q + 1) * h));
    }
    const std::vector<double> all = sharing_->comm.all_gather(std::move(tagged));
    const std::size_t n = all.size() / (h + 1);
    std::vector<double> out(n * h);
    for (std::size_t i = 0; i < n; ++i) {
      const double* r = all.data() + i * (h + 1);
      std::copy_n(r + 1, h, out.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(r[0]) * h));
    }
    return out;
  }

  void unshared(const char* what) const {
    if (sharing_)
      raise("HybridSolver::", what, " is not available yet when the analysis is shared among processes");
  }
  void unbuilt(const char* what) const {
    if (stage_)
      raise(what, ": the discretisation is fixed once it has been built (build() or the first step)");
  }

  Params params_;
  Material material_;
  Family family_;
  Discretisation<Dim> layout_;       // until build(); then the stage's
  std::vector<Dirichlet<Dim>> bcs_;  // the conditions (node ids of the first mesh)
  std::unique_ptr<Stage> stage_;
  std::unique_ptr<Sharing> sharing_;  // share(): the processes and their solvers
  Partition partition_;               // of the current stage's cells, when shared
  // When shared, per node of the current stage, its id in the one-process run: the stages are
  // renumbered for the processes, but the VCI face order and the checkpoints follow these ids.
  std::vector<Index> serial_id_;
  /// Cells (of the current layout) whose adaptation was rejected; advance() leaves them alone.
  /// Indices stay valid: an adaptation keeps the index of every cell and appends new ones.
  std::vector<char> refused_;
  mutable RunTimings timings_;
};

}  // namespace meld
