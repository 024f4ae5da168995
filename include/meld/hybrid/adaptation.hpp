#pragma once
/// @file
/// One adaptation of the hybrid discretisation (DESIGN 1 steps 4-6, DESIGN 8), in three parts that
/// meld::HybridSolver runs in turn:
///  1. plan_adaptation: the new layout (marked FE elements converted, marked EFG cells refined,
///     hanging-node closure) from a copy of the current one;
///  2. CarriedFields: what the new stage needs of the current one (the displacement field at the
///     new nodes, the old integration points with their states and deformation gradients), taken
///     before the new stage is built;
///  3. settle: on the new stage, nodal parameters that reproduce the carried field, the history
///     transferred by MLS, and equilibrium restored at the same load factor (or the step solved
///     again from its transferred start).
/// A failure anywhere raises meld::Error; the caller then keeps the current stage.

#include <meld/adapt/error_estimate.hpp>
#include <meld/adapt/refinement.hpp>
#include <meld/adapt/transfer.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/error.hpp>
#include <meld/hybrid/stage.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace meld {

/// What happens after the discretisation changed in a step.
enum class AfterAdaptation {
  equilibrate,  ///< transfer the converged state, restore equilibrium at the same load factor
  resolve,      ///< transfer the state of the start of the step and solve the step again
};

/// How the history variables reach the integration points of a new discretisation (DESIGN 8).
enum class HistoryTransfer {
  /// The internal variables themselves (for J2: the plastic metric `C_p^{-1}` and `eps_p`) by MLS
  /// in the reference configuration; the stress follows from the new deformation gradient.
  referential,
  /// Where the old material has yielded (fitted `eps_p > 0`), the spatial elastic strain (so the
  /// deviatoric stress) by MLS with `C_p^{-1}` rebuilt at the new deformation gradient
  /// (meld::SpatialHistoryTransfer): a plastic zone keeps its stress on the yield surface although
  /// the new field's strain differs from the old one by more than the elastic strain. Elsewhere
  /// the referential state, so a region that stayed elastic is exactly the new discretisation's own
  /// (the old strain is not frozen in as plastic strain). docs/theory.md#3-transfer-and-equilibrium.
  spatial,
};

/// The adaptive loop's parameters (HybridSolver::Params::adapt).
struct AdaptParams {
  bool enabled = true;  ///< advance() estimates, marks, converts and refines after each step
  ErrorParams error{};  ///< eta_bar (25 %), d_max^p (1.1), recovery and fit options
  RefinementLimits limits{};
  AfterAdaptation after = AfterAdaptation::equilibrate;
  HistoryTransfer transfer = HistoryTransfer::spatial;
  /// Adaptation rounds per step (each: estimate, adapt, equilibrium); 1 as in DESIGN.md 1.
  int rounds = 1;
  /// A minimum batch against churn: while eta is within `batch_margin` of eta_bar
  /// (eta <= (1 + batch_margin) eta_bar), an adaptation that would act on fewer than `min_batch`
  /// of all elements and cells (marked cells at max_level do not count: they stay as they are) is
  /// deferred (meld::adaptation_deferred). Near eta_bar every step
  /// otherwise marks a handful of cells, and each such adaptation costs a rebuild and an
  /// equilibrium of 8-23 iterations for a few nodes (the footing with 5000 nodes allowed: 4
  /// adaptations of 1-5 cells in its last 7 steps, docs/benchmarks.md). 0 gives DESIGN.md 7's rule
  /// as written: adapt whenever a cell is marked.
  double min_batch = 0.01;
  double batch_margin = 0.1;  ///< see min_batch
};

/// The marked cells of `est` that an adaptation would change: FE elements (converted) and EFG
/// cells below `limits.max_level` (refined); a marked cell at the deepest level stays as it is.
template <int Dim, class Cell>
Index actionable_cells(const ErrorEstimate& est, const Discretisation<Dim, Cell>& layout,
                       const RefinementLimits& limits) {
  Index n = 0;
  for (const Index c : est.marked) {
    const auto k = static_cast<std::size_t>(c);
    n += !layout.is_efg[k] || layout.level[k] < limits.max_level;
  }
  return n;
}

/// Whether the adaptation that `est` marks waits for a larger batch (AdaptParams::min_batch): it
/// would change `actionable` cells (meld::actionable_cells), fewer than `min_batch` of all
/// elements and cells but at least one, and eta is at most `1 + batch_margin` times eta_bar.
inline bool adaptation_deferred(const ErrorEstimate& est, Index actionable, const AdaptParams& p) {
  const double cells = static_cast<double>(est.error2.size());
  return actionable > 0 && static_cast<double>(actionable) < p.min_batch * cells &&
         est.eta <= (1.0 + p.batch_margin) * p.error.eta_bar;
}

/// `est` with the marked cells that `flags` sets (a flag per cell; cells beyond its end are not
/// set) taken out, in the same order: HybridSolver::advance leaves out the cells of a rejected
/// adaptation this way.
inline ErrorEstimate without_cells(const ErrorEstimate& est, const std::vector<char>& flags) {
  ErrorEstimate open = est;
  std::erase_if(open.marked, [&](Index c) {
    const auto k = static_cast<std::size_t>(c);
    return k < flags.size() && flags[k];
  });
  return open;
}

/// Set the flags of `cells` in `flags` (a flag per cell), growing it as needed.
inline void flag_cells(std::vector<char>& flags, const std::vector<Index>& cells) {
  for (Index c : cells) {
    const auto k = static_cast<std::size_t>(c);
    if (k >= flags.size()) flags.resize(k + 1, 0);
    flags[k] = 1;
  }
}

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
  /// previous discretisation and its converged state were kept; `failure` says why.
  bool rejected = false;
  std::string failure;
};

/// A load step of the adaptive procedure (DESIGN.md section 1).
struct AdaptiveStepReport {
  StepReport solve;  ///< the step on the discretisation it started with
  bool estimated = false;
  double eta = 0.0;  ///< global relative error of the step, percent (if estimated)
  Index marked = 0;
  /// cells an adaptation would have changed, left for a later step because they were too few
  /// (meld::adaptation_deferred); 0 when the step adapted or nothing was marked
  Index deferred = 0;
  /// marked cells left alone because an earlier adaptation that would have changed them was
  /// rejected (HybridSolver::advance does not try the same change again)
  Index refused = 0;
  AdaptReport adapt;  ///< all adaptation rounds of the step together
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

namespace detail {
/// Seconds from `t0` to now (steady clock).
inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
/// Run `f` and add its wall-clock seconds to `seconds` (nothing if it raises); returns what `f` returns.
template <class F>
auto timed(double& seconds, F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  auto result = std::forward<F>(f)();
  seconds += seconds_since(t0);
  return result;
}
}  // namespace detail

/// The bookkeeping behind HybridSolver::timings(): the phases the solver times itself (tables,
/// estimation, refinement, transfer) and the assembly and solver time of the Newton engines of the
/// stages it has dropped (replaced by the next stage, or rejected with it).
struct RunTimings {
  HybridTimings phases;   ///< tables, estimation, refinement, transfer
  HybridTimings retired;  ///< assembly and linear: the dropped engines'

  /// Count the assembly and solver time of the engine of a stage that is dropped.
  template <class Engine>
  void retire(const Engine& e) {
    add_engine_time(retired, e);
  }
  /// The run so far, with `current` the engine of the stage in use (nullptr: none yet).
  template <class Engine>
  HybridTimings total(const Engine* current) const {
    HybridTimings t = phases;
    t.assembly = retired.assembly;
    t.linear = retired.linear;
    if (current) add_engine_time(t, *current);
    return t;
  }

 private:
  template <class Engine>
  static void add_engine_time(HybridTimings& t, const Engine& e) {
    t.assembly += e.timings().assembly;
    t.linear += e.timings().factorization + e.timings().solve;
  }
};

/// Add the counts of a further adaptation round `a` to `total` (the last round's transfer report,
/// Newton history and failure messages are kept).
inline AdaptReport& operator+=(AdaptReport& total, const AdaptReport& a) {
  total.changed = total.changed || a.changed;
  total.converted += a.converted;
  total.closure_converted += a.closure_converted;
  total.refined += a.refined;
  total.nodes_added += a.nodes_added;
  total.skipped += a.skipped;
  total.transfer = a.transfer;
  total.equilibrium.lambda_begin = a.equilibrium.lambda_begin;
  total.equilibrium.lambda_end = a.equilibrium.lambda_end;
  total.equilibrium.iterations += a.equilibrium.iterations;
  total.equilibrium.cutbacks += a.equilibrium.cutbacks;
  total.equilibrium.substeps += a.equilibrium.substeps;
  total.equilibrium.last = a.equilibrium.last;
  total.resolved = total.resolved || a.resolved;
  if (a.resolved) total.equilibrium_failure = a.equilibrium_failure;
  if (a.rejected) {
    total.rejected = true;
    total.failure = a.failure;
  }
  return total;
}

/// The report of an adaptation that failed with `e` and was dropped (the current stage is kept):
/// `rejected`, the reason, and every cell `est` marked counted as skipped.
inline AdaptReport rejected_adaptation(const ErrorEstimate& est, const Error& e) {
  AdaptReport r;
  r.rejected = true;
  r.failure = e.what();
  r.skipped = static_cast<Index>(est.marked.size());
  return r;
}

/// The layout after the changes `est` marks: marked FE elements become EFG cells, marked EFG cells
/// are refined (within `limits`), and FE elements left with hanging nodes are converted. Fills the
/// counts of `rep` (changed, converted, refined, closure_converted, nodes_added, skipped).
template <int Dim>
Discretisation<Dim> plan_adaptation(Discretisation<Dim> layout, const ErrorEstimate& est,
                                    const RefinementLimits& limits, AdaptReport& rep) {
  std::vector<Index> refine;
  for (Index c : est.marked) {
    if (c < 0 || c >= layout.mesh.num_cells()) raise("adapt: marked cell ", c, " does not exist");
    if (layout.is_efg[static_cast<std::size_t>(c)]) {
      refine.push_back(c);
    } else {
      layout.is_efg[static_cast<std::size_t>(c)] = 1;
      ++rep.converted;
    }
  }
  const auto rr = refine_cells<Dim>(layout.mesh, layout.is_efg, layout.level, refine, limits);
  rep.refined = rr.cells_refined;
  rep.closure_converted = rr.cells_converted;
  rep.nodes_added = rr.nodes_added;
  rep.skipped = rr.skipped_level + rr.skipped_nodes;
  rep.changed = rep.converted > 0 || rep.refined > 0 || rep.closure_converted > 0;
  return layout;
}

/// What a new stage takes over from the current one: the displacement field of the converged state
/// (`end`) and of the start of the step (`start`) at every node of the new mesh (old nodes first),
/// and the old integration points with their histories and the deformation each history belongs to.
template <int Dim, class Stage>
struct CarriedFields {
  using State = typename Stage::State;
  PointMatrix<Dim> v_end, v_start;  ///< `Dim x new nodes`; v_end empty when only the start is needed
  PointMatrix<Dim> X;               ///< old integration points
  std::vector<State> end, start;
  std::vector<Mat<3>> F_end, F_start;
  double lambda = 0.0, lambda_begin = 0.0;

  /// Take the fields of `old` at the nodes `new_nodes` of the new mesh; `with_end`: the converged
  /// state too (not needed when the step is solved again).
  CarriedFields(const Stage& old, const PointMatrix<Dim>& new_nodes, bool with_end) {
    const auto& d = old.discretisation();
    const auto& e = old.engine();
    const Eigen::VectorXd u_start = old.step_start_displacement();
    if (with_end) v_end = d.field_at_nodes(e.displacement(), new_nodes);
    v_start = d.field_at_nodes(u_start, new_nodes);
    X = d.point_positions();
    end = e.states();
    start = old.step_start_states();
    if (with_end) F_end = d.deformation_gradients(e.displacement());
    F_start = d.deformation_gradients(u_start);
    lambda = e.load_factor();
    lambda_begin = old.step_start_load_factor();
  }

  /// The same for a stage shared among the processes of `comm` (each holds the points of its own
  /// cells, HybridSolver::share): the old points of every process, gathered in the order of a
  /// one-process table (FE cells, then EFG cells, each by index, a cell's points in their order),
  /// so that the transfer is the one-process run's. Collective; a failure on one process raises on
  /// all. The nodal fields need no exchange: the mesh, the EFG zone and the displacements are whole
  /// on every process.
  CarriedFields(const Stage& old, const PointMatrix<Dim>& new_nodes, bool with_end,
                const AnyCollective& comm) {
    collectively(comm, [&] { *this = CarriedFields(old, new_nodes, with_end); });
    gather(old.discretisation(), comm, with_end);
  }

  /// Put the nodal fields in a new numbering of the new mesh's nodes: `old_id[id]` is the node
  /// that becomes node `id` (meld::Partition::old_id, the mesh renumbered by meld::renumbered).
  void renumber(std::span<const Index> old_id) {
    for (PointMatrix<Dim>* v : {&v_end, &v_start}) {
      if (v->cols() == 0) continue;
      if (v->cols() != static_cast<Index>(old_id.size()))
        raise("CarriedFields::renumber: ", v->cols(), " nodal values for a numbering of ", old_id.size(),
              " nodes");
      PointMatrix<Dim> w(Dim, v->cols());
      for (Index id = 0; id < w.cols(); ++id) w.col(id) = v->col(old_id[static_cast<std::size_t>(id)]);
      *v = std::move(w);
    }
  }

 private:
  void gather(const auto& d, const AnyCollective& comm, bool with_end) {
    using Model = typename Stage::MaterialModel;
    constexpr std::size_t h = Model::history_size;
    const std::size_t per = 1 + Dim + (9 + h) * (with_end ? 2 : 1);
    const auto n = static_cast<std::size_t>(X.cols());
    const Index cells = d.mesh().num_cells();
    std::vector<double> mine(n * per);
    for (std::size_t q = 0; q < n; ++q) {
      double* r = mine.data() + q * per;
      const Index c = d.points().cell[q];
      *r++ = static_cast<double>(d.is_efg(c) ? cells + c : c);
      for (int k = 0; k < Dim; ++k) *r++ = X(k, static_cast<Index>(q));
      auto put = [&r](const Mat<3>& F, const State& s) {
        r = std::copy_n(F.data(), 9, r);
        const auto v = Model::pack(s);
        r = std::copy(v.begin(), v.end(), r);
      };
      put(F_start[q], start[q]);
      if (with_end) put(F_end[q], end[q]);
    }
    const std::vector<double> all = comm.all_gather(std::move(mine));
    const std::size_t m = all.size() / per;
    std::vector<std::size_t> order(m);
    for (std::size_t i = 0; i < m; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return all[a * per] < all[b * per]; });
    X.resize(Dim, static_cast<Index>(m));
    start.clear();
    end.clear();
    F_start.clear();
    F_end.clear();
    for (std::size_t i = 0; i < m; ++i) {
      const double* r = all.data() + order[i] * per + 1;
      for (int k = 0; k < Dim; ++k) X(k, static_cast<Index>(i)) = *r++;
      auto take = [&r](std::vector<Mat<3>>& F, std::vector<State>& s) {
        F.emplace_back(Eigen::Map<const Mat<3>>(r));
        r += 9;
        std::array<double, h> v;
        std::copy_n(r, h, v.begin());
        r += h;
        s.push_back(Model::unpack(v));
      };
      take(F_start, start);
      if (with_end) take(F_end, end);
    }
  }
};

/// Settle the new stage `s` on the carried fields (DESIGN 8): nodal parameters from the carried
/// displacements (collocation, meld::HybridDiscretisation::parameters_from_values), the history by
/// MLS onto the new points (meld::transfer_history), then equilibrium at the same load factor; if
/// Newton cannot restore it from the transferred state (a large change of a plastic zone), the step
/// is solved again from its transferred start, where cut-backs are available. With
/// AfterAdaptation::resolve the step is solved again directly. Raises meld::Error when that fails
/// too. `transfer_seconds` accumulates the time of the transfers.
template <int Dim, class Stage, class Material>
void settle(Stage& s, const CarriedFields<Dim, Stage>& c, const Material& material, AfterAdaptation after,
            HistoryTransfer how, int step, AdaptReport& rep, double& transfer_seconds,
            const AnyCollective* comm = nullptr) {
  // The collocation system is small and unsymmetric; Eigen's SparseLU solves it for every bundle,
  // so the transferred state does not depend on the analysis' linear solver.
  using Collocation = SparseLU;
  const auto& d = s.discretisation();
  auto& engine = s.engine();
  const bool resolve = after == AfterAdaptation::resolve;
  auto lap = [t = std::chrono::steady_clock::now()]() mutable {
    const auto now = std::chrono::steady_clock::now();
    const double dt = std::chrono::duration<double>(now - t).count();
    t = now;
    return dt;
  };
  const auto bcs = std::span<const Dirichlet<Dim>>(s.conditions());
  const Eigen::VectorXd u_end =
      resolve ? Eigen::VectorXd() : d.parameters_from_values(c.v_end, bcs, Collocation{});
  const Eigen::VectorXd u_start = d.parameters_from_values(c.v_start, bcs, Collocation{});
  transfer_seconds += lap();
  const double size = (d.mesh().nodes.rowwise().maxCoeff() - d.mesh().nodes.rowwise().minCoeff()).norm();
  const PointMatrix<Dim> new_X = d.point_positions();
  auto transfer = [&](const Eigen::VectorXd& u_new, const auto& old_states,
                      const std::vector<Mat<3>>& F_old) {
    lap();
    const std::vector<Mat<3>> F = d.deformation_gradients(u_new);
    const auto old = std::span<const typename Stage::State>(old_states);
    std::vector<typename Stage::State> states;
    auto run = [&] {
      states = how == HistoryTransfer::spatial
                   ? transfer_history<Dim>(material, c.X, old, std::span<const Mat<3>>(F_old), new_X,
                                           std::span<const Mat<3>>(F), 1e-10 * size, &rep.transfer)
                   : transfer_history<Dim>(material, c.X, old, new_X, std::span<const Mat<3>>(F),
                                           1e-10 * size, &rep.transfer);
    };
    if (comm) {  // each process its own new points, from the old points of all
      collectively(*comm, run);
      auto& t = rep.transfer;
      std::array<double, 5> counts{double(t.copied), double(t.fitted), double(t.nearest), double(t.projected),
                                   double(t.spatial)};
      comm->sum(counts);
      t = {Index(counts[0]), Index(counts[1]), Index(counts[2]), Index(counts[3]), Index(counts[4])};
    } else {
      run();
    }
    transfer_seconds += lap();
    return states;
  };
  auto resolve_step = [&] {
    engine.set_state(u_start, transfer(u_start, c.start, c.F_start), c.lambda_begin);
    s.begin_step();
    const auto r = engine.advance(c.lambda, step);
    // Its increment holds the correction of the transferred start: no base for extrapolation.
    engine.forget_increment();
    rep.equilibrium.iterations += r.iterations;
    rep.equilibrium.cutbacks += r.cutbacks;
    rep.equilibrium.substeps += r.substeps;
    rep.equilibrium.last = r.last;
  };
  rep.equilibrium.lambda_begin = c.lambda_begin;
  rep.equilibrium.lambda_end = c.lambda;
  if (resolve) return resolve_step();
  engine.set_state(u_end, transfer(u_end, c.end, c.F_end), c.lambda);
  auto nr = engine.equilibrate();
  rep.equilibrium.iterations = nr.iterations;
  rep.equilibrium.substeps = 1;
  if (nr.converged) {
    rep.equilibrium.last = std::move(nr);
    return;
  }
  rep.resolved = true;
  rep.equilibrium_failure = nr.failure;
  // A bounded attempt: each failed sub-step costs a full Newton loop on the new discretisation.
  struct Cutbacks {  // restored on every way out
    NewtonParams& p;
    int saved;
    ~Cutbacks() { p.max_cutbacks = saved; }
  } cutbacks{engine.newton_params(), engine.newton_params().max_cutbacks};
  engine.newton_params().max_cutbacks = std::min(cutbacks.saved, 1);
  try {
    resolve_step();
  } catch (const Error& e) {
    raise("step ", step, ": equilibrium at load factor ", c.lambda,
          " could not be restored after the adaptation (", rep.converted + rep.closure_converted,
          " elements converted, ", rep.refined, " cells refined): ", nr.failure,
          "; solving the step again failed too: ", e.what());
  }
}

}  // namespace meld
