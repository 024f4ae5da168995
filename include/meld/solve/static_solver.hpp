#pragma once
/// @file
/// Quasi-static load stepping with Newton-Raphson and the consistent tangent on a fixed
/// discretisation (a point table + DOF map), with automatic step cut-back. The hybrid solver
/// drives this engine and swaps the discretisation between steps.

#include <meld/assemble/assembler.hpp>
#include <meld/assemble/dof_map.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/solve/bisection.hpp>
#include <meld/solve/line_search.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace meld {

/// A prescribed displacement: component `component` of every node of `nodes` equals
/// `value(lambda, X)` at load factor `lambda` (X the node's reference position).
template <int Dim>
struct Dirichlet {
  std::string name;  ///< for messages, usually the node set's name
  std::vector<Index> nodes;
  int component = 0;
  std::function<double(double, const Vec<Dim>&)> value;

  /// `u_k = lambda * amplitude` on the nodes.
  static Dirichlet linear(std::string set_name, std::vector<Index> ids, int k, double amplitude) {
    return {std::move(set_name), std::move(ids), k,
            [amplitude](double l, const Vec<Dim>&) { return l * amplitude; }};
  }
  /// `u_k = 0` on the nodes.
  static Dirichlet fixed(std::string set_name, std::vector<Index> ids, int k) {
    return {std::move(set_name), std::move(ids), k, [](double, const Vec<Dim>&) { return 0.0; }};
  }
};

/// Newton-Raphson and cut-back controls.
struct NewtonParams {
  double tolerance = 1e-8;  ///< |r| <= tolerance * reference force (reactions)
  /// |du . r| <= energy_tolerance * |du_0 . r_0| for the last correction du or, once the residual
  /// has met its tolerance, for the correction the current residual r would need (solved with the
  /// last factorisation)
  double energy_tolerance = 1e-14;
  int max_iterations = 25;
  int max_cutbacks = 8;            ///< bisections of one step before giving up
  double divergence_factor = 1e4;  ///< residual growth over the first one that counts as divergence
  /// Give an attempt up (and cut the step back) when, after `stall_iterations` iterations or
  /// more, its relative residual is still above `stall_reduction` times its first one (0: never).
  /// Newton near a solution converges quadratically, so an attempt that has not gained an order
  /// of magnitude in 12 iterations is wandering (plastic zones switching between loading and
  /// unloading past a limit point); measured on the plate past its peak, such attempts crawl on to
  /// max_iterations (0.14 to 0.134 over 20 iterations at 41k equations) while the halves of the
  /// step converge in 5 to 8 each. Attempts that converge after a plateau have dropped by far more
  /// than a tenth by their 12th iteration in both reference problems (docs/theory.md).
  int stall_iterations = 12;
  double stall_reduction = 0.1;
  int line_search_trials = 8;      ///< energy line-search trials per iteration (0: plain Newton)
  double line_search_ratio = 0.8;  ///< accept a step when |G(s)| <= ratio |G(0)|
  /// Start each Newton solve from the last converged increment scaled to the new load increment
  /// (linear extrapolation, as commercial codes do by default), prescribed values set exactly; the
  /// tangent predictor (K du = -K_fc du_c) when there is no previous increment in the same direction
  /// (first step, unloading, after set_state) or when a material point fails at the extrapolated
  /// displacement. The converged answer is the same; only the iterate path differs.
  bool extrapolate = true;
  /// Iterations per stage of equilibrate() before that stage is bisected (at most max_iterations):
  /// from a transferred state Newton either converges within a few iterations or not at all, and on
  /// a refined EFG zone every iteration costs a factorisation.
  int equilibrium_iterations = 10;
  /// Bisections of the out-of-balance force before equilibrate() gives up (at most max_cutbacks).
  /// Stages that keep failing as they shrink do not start to converge: after the level-3 adaptation
  /// of the footing (--max-level 3), eight bisections spent 128 iterations to remove 12.5 % of it,
  /// while the step solved again on the new discretisation, the adaptive loop's fallback, converged.
  int equilibrium_cutbacks = 3;
};

/// What happened in one Newton solve (one sub-step).
struct NewtonReport {
  bool converged = false;
  int iterations = 0;
  std::vector<double> residuals;      ///< relative residual norm after each iteration
  std::vector<double> energies;       ///< |du . r| relative to the first iteration
  std::vector<double> step_lengths;   ///< line-search factor s of the correction that led to each
                                      ///< residual (1: the full Newton step)
  std::vector<Index> plastic_points;  ///< integration points in plastic flow after each iteration
  std::string failure;                ///< why it failed, empty if converged
  /// false when the failure is one a smaller step would only repeat (the linear solver ran out of
  /// memory: meld::cut_back_may_help): advance() raises at once, equilibrate() stops bisecting
  bool cut_back_may_help = true;
};

/// One load step, possibly in several sub-steps after cut-backs.
struct StepReport {
  double lambda_begin = 0, lambda_end = 0;
  int iterations = 0;  ///< total Newton iterations over the sub-steps
  int substeps = 0;
  int cutbacks = 0;
  NewtonReport last;  ///< the final sub-step's Newton history
  /// The first attempt that failed and was cut back (its failure and residuals); empty
  /// (`failure` empty) when no attempt failed.
  NewtonReport first_failure;
};

/// Wall-clock seconds spent in the parts of the Newton iterations (accumulated).
struct SolverTimings {
  double assembly = 0.0;       ///< residual and tangent assembly (material updates included)
  double factorization = 0.0;  ///< numerical factorisation of the tangent
  double solve = 0.0;          ///< triangular solves / iterations of the linear solver
  Index factorizations = 0;
};

/// Load stepping on one discretisation.
template <int Dim, ConstitutiveModel Material, LinearSolver Solver>
class StaticSolver {
 public:
  using State = typename Material::State;

  StaticSolver(const PointTable<Dim>& points, const PointTable<Dim>* fbar_centres, DofMap<Dim> dofs,
               std::vector<Dirichlet<Dim>> bcs, PointMatrix<Dim> X, Material material,
               Solver solver = Solver{}, NewtonParams params = {})
      : points_(&points),
        centres_(fbar_centres),
        dofs_(std::move(dofs)),
        bcs_(std::move(bcs)),
        X_(std::move(X)),
        material_(std::move(material)),
        solver_(std::move(solver)),
        params_(params) {
    if (Solver::symmetric_only && (fbar_centres || points.has_fbar()))
      raise("the F-bar tangent is unsymmetric: use an LU-type linear solver (e.g. --solver lu), not '",
            Solver::name, "', or switch F-bar off (HybridSolver::Params fe.fbar and efg.fbar, --no-fbar)");
    dofs_.finalize();
    assembler_ = std::make_unique<Assembler<Dim>>(*points_, centres_, dofs_);
    u_.setZero(dofs_.num_dofs());
    f_int_.setZero(dofs_.num_dofs());
    state_.assign(static_cast<std::size_t>(points_->size()), material_.initial_state());
    trial_ = state_;
    share_dof_layout();
    solver_.analyze(assembler_->matrix());
  }

  const Eigen::VectorXd& displacement() const { return u_; }
  const Eigen::VectorXd& internal_force() const { return f_int_; }
  const std::vector<State>& states() const { return state_; }
  const DofMap<Dim>& dofs() const { return dofs_; }
  const Assembler<Dim>& assembler() const { return *assembler_; }
  const Material& material() const { return material_; }
  Solver& linear_solver() { return solver_; }
  double load_factor() const { return lambda_; }
  NewtonParams& newton_params() { return params_; }
  const SolverTimings& timings() const { return timings_; }

  /// Replace the converged state (used by history transfer after a change of discretisation). The
  /// next step starts from the tangent predictor (the last increment is forgotten).
  void set_state(Eigen::VectorXd u, std::vector<State> states, double lambda) {
    MELD_ASSERT(u.size() == dofs_.num_dofs() && static_cast<Index>(states.size()) == points_->size(),
                "set_state sizes");
    last_dlambda_ = 0.0;
    u_ = std::move(u);
    state_ = std::move(states);
    trial_ = state_;
    lambda_ = lambda;
  }

  /// The moduli of the F-bar cells' volume stabilisation (Assembler::set_volume_stabilisation):
  /// `centre` for centre-linked (FE) cells, `cell_mean` for cell-mean (EFG) cells, whose points'
  /// `ln J` are held to `fit` (Assembler::set_volume_stabilisation_fit).
  void set_volume_stabilisation(double centre, double cell_mean,
                                StabilisationFit fit = StabilisationFit::mean) {
    assembler_->set_volume_stabilisation(centre, cell_mean);
    assembler_->set_volume_stabilisation_fit(fit);
  }

  /// Make this solver one process's part of a Newton loop over the processes of `comm`
  /// (docs/design.md#distributed-runs). Each process's engine holds the point table of its own
  /// cells (meld::RankDiscretisation) and the same global DofMap and boundary conditions; after
  /// every assembly the internal forces (and the predictor's `K_fc du_c`) are summed over the
  /// processes and the assembly reports combined (plastic points summed; a failure is the lowest
  /// failing rank's, its point numbered in that rank's table), so every process sees the global
  /// residual and takes the same decisions: norms, line search, cut-backs and reactions agree,
  /// and the collective linear-solver calls are made in the same order everywhere. The linear
  /// solver must be distributed over `comm` with a replicated right-hand side (meld::Petsc with
  /// PetscDistribution::replicated_rhs). Collective from the next assembly on; call it on every
  /// process, before the first step.
  template <Collective Comm>
  void distribute(const Comm& comm) {
    if constexpr (!Comm::distributed) {
      reduce_ = nullptr;
    } else {
      reduce_ = [comm](Eigen::VectorXd& f, Eigen::VectorXd* kdu, AssemblyReport& a) {
        comm.sum(std::span<double>(f.data(), static_cast<std::size_t>(f.size())));
        if (kdu) comm.sum(std::span<double>(kdu->data(), static_cast<std::size_t>(kdu->size())));
        const std::array<long long, 4> mine{static_cast<long long>(a.status), a.point, a.cell,
                                            a.plastic_points};
        std::vector<char> bytes(sizeof(mine));
        std::memcpy(bytes.data(), mine.data(), sizeof(mine));
        const auto all = comm.all_gather(std::move(bytes));
        AssemblyReport r;
        for (std::size_t p = 0; p + sizeof(mine) <= all.size(); p += sizeof(mine)) {
          std::array<long long, 4> v{};
          std::memcpy(v.data(), all.data() + p, sizeof(v));
          r.plastic_points += static_cast<Index>(v[3]);
          if (r.ok() && static_cast<MaterialStatus>(v[0]) != MaterialStatus::ok) {
            r.status = static_cast<MaterialStatus>(v[0]);
            r.point = static_cast<Index>(v[1]);
            r.cell = static_cast<Index>(v[2]);
          }
        }
        a = r;
      };
    }
  }
  bool distributed() const { return static_cast<bool>(reduce_); }

  /// Start the next step from the tangent predictor (after a step that is not representative of the
  /// next one, such as a step solved again from a transferred state).
  void forget_increment() { last_dlambda_ = 0.0; }

  /// The last converged (sub-)step's displacement increment and load-factor increment (0: none),
  /// from which the next step's predictor extrapolates (NewtonParams::extrapolate).
  const Eigen::VectorXd& last_increment() const { return last_increment_; }
  double last_load_increment() const { return last_dlambda_; }

  /// Continue from a saved converged state (a restart): displacement, history, load factor and the
  /// last increment (empty, or a full DOF vector, with its load-factor increment), so the next
  /// step is solved exactly as it would have been without the interruption. The internal forces
  /// are evaluated at the state (the reaction). Raises meld::Error for sizes that do not fit.
  void restore(Eigen::VectorXd u, std::vector<State> states, double lambda, Eigen::VectorXd increment,
               double dlambda) {
    if (u.size() != dofs_.num_dofs() || static_cast<Index>(states.size()) != points_->size() ||
        (increment.size() != 0 && increment.size() != dofs_.num_dofs()))
      raise("restore: ", u.size(), " displacements, ", states.size(), " material states and ",
            increment.size(), " increments given; the discretisation has ", dofs_.num_dofs(), " DOFs and ",
            points_->size(), " integration points");
    u_ = std::move(u);
    state_ = std::move(states);
    trial_ = state_;
    lambda_ = lambda;
    last_increment_ = std::move(increment);
    last_dlambda_ = last_increment_.size() == 0 ? 0.0 : dlambda;
    evaluate_forces();
  }

  /// Sum of the internal nodal forces over `nodes` (the reaction on a node set), `Dim` components.
  Vec<Dim> reaction(const std::vector<Index>& nodes) const {
    Vec<Dim> r = Vec<Dim>::Zero();
    for (Index I : nodes) r += f_int_.template segment<Dim>(I * Dim);
    return r;
  }

  /// Restore equilibrium at the current load factor (after a change of discretisation and a
  /// history transfer, set_state). The out-of-balance force `r_0` of the transferred state is removed
  /// in stages: Newton solves `f_int(u) = (1 - mu) r_0` on the free DOFs for mu = 1 first and, when
  /// that fails, bisects mu as advance() bisects a load step (at most equilibrium_cutbacks and
  /// max_cutbacks times), committing
  /// the history after every converged stage; each stage gets NewtonParams::equilibrium_iterations.
  /// On failure the state set before is kept and the report says why; its iterations count every
  /// attempt.
  NewtonReport equilibrate() {
    struct Limit {  // NewtonParams::equilibrium_iterations for the stages, restored on every return
      NewtonParams& p;
      int saved;
      ~Limit() { p.max_iterations = saved; }
    } limit{params_, params_.max_iterations};
    params_.max_iterations = std::min(params_.max_iterations, params_.equilibrium_iterations);
    const Eigen::VectorXd u_start = u_;
    const std::vector<State> state_start = state_;
    trial_ = state_;
    const auto a = evaluate_forces();
    NewtonReport total;
    if (!a.ok()) {
      total.failure = failure_of(a);
      return total;
    }
    Eigen::VectorXd r0(dofs_.num_equations());
    for (Index d = 0; d < dofs_.num_dofs(); ++d)
      if (dofs_.eq(d) >= 0) r0[dofs_.eq(d)] = f_int_[d];
    double mu = 0.0;
    Eigen::VectorXd f_ext;
    NewtonReport failed;
    bool hopeless = false;  // a failure that bisection would only repeat
    const Bisection b = bisect(
        1.0, std::min(params_.max_cutbacks, params_.equilibrium_cutbacks),
        [&] { return mu < 1.0 && !hopeless; },
        [&](double dmu) {
          const double to = std::min(1.0, mu + dmu);
          f_ext = (1.0 - to) * r0;
          NewtonReport nr = newton(lambda_, to < 1.0 ? &f_ext : nullptr);
          total.iterations += nr.iterations;
          if (!nr.converged) {
            discard_trial();
            hopeless = !nr.cut_back_may_help;
            failed = std::move(nr);
            return false;
          }
          state_ = trial_;
          mu = to;
          total.converged = to >= 1.0;
          total.residuals = std::move(nr.residuals);
          total.energies = std::move(nr.energies);
          total.step_lengths = std::move(nr.step_lengths);
          total.plastic_points = std::move(nr.plastic_points);
          return true;
        });
    if (!b.reached || hopeless) {
      total.converged = false;
      total.cut_back_may_help = !hopeless;
      total.failure =
          detail::cat("equilibrium not restored: ", failed.failure, " (after ",
                      hopeless ? b.cutbacks : b.cutbacks - 1, " bisections of the out-of-balance force, ",
                      mu * 100.0, " % of it removed", hopeless ? "; a smaller stage cannot help" : "", ")");
      total.residuals = std::move(failed.residuals);
      u_ = u_start;
      state_ = state_start;
      trial_ = state_;
      evaluate_forces();
    }
    return total;
  }

  /// Advance the load factor to `lambda_target` (up or down: unloading is a step like any other),
  /// cutting the increment back by bisection when Newton fails. Raises meld::Error (naming `step`)
  /// when it still fails after max_cutbacks bisections; the state is then the last converged one.
  StepReport advance(double lambda_target, int step) {
    if constexpr (LoadStepAware<Solver>) solver_.new_load_step();
    StepReport rep;
    rep.lambda_begin = lambda_;
    rep.lambda_end = lambda_target;
    const double dl = lambda_target - lambda_;
    const double dir = dl < 0.0 ? -1.0 : 1.0;
    NewtonReport failed;
    const Bisection b = bisect(
        dl, params_.max_cutbacks,
        [&] { return dir * (lambda_target - lambda_) > 1e-14 * std::abs(lambda_target); },
        [&](double increment) {
          const double to = dir > 0.0 ? std::min(lambda_ + increment, lambda_target)
                                      : std::max(lambda_ + increment, lambda_target);
          NewtonReport nr = newton(to);
          rep.iterations += nr.iterations;
          if (!nr.converged) {
            discard_trial();
            if (!nr.cut_back_may_help) {
              evaluate_forces();
              raise("step ", step, " (load factor ", rep.lambda_begin, " -> ", lambda_target,
                    "): ", nr.failure, "; a smaller step cannot help, the state is the last converged one");
            }
            if (rep.first_failure.failure.empty()) rep.first_failure = nr;
            failed = std::move(nr);
            return false;
          }
          last_increment_ = u_ - u_converged_;
          last_dlambda_ = to - lambda_;
          lambda_ = to;
          state_ = trial_;
          ++rep.substeps;
          rep.last = std::move(nr);
          return true;
        });
    rep.cutbacks = b.cutbacks;
    if (!b.reached) {
      evaluate_forces();
      raise("step ", step, " (load factor ", rep.lambda_begin, " -> ", lambda_target,
            "): no convergence after ", params_.max_cutbacks, " cut-backs, stuck at load factor ", lambda_,
            " with increment ", b.increment, ": ", failed.failure);
    }
    return rep;
  }

  /// Newton-Raphson from the converged state at the current load factor to `lambda_to`; with
  /// `f_ext` (one entry per equation), equilibrium with those forces on the free DOFs. Each
  /// correction is scaled by the energy line search (EnergyLineSearch, NewtonParams::
  /// line_search_trials), which may ask for several assemblies per iteration.
  NewtonReport newton(double lambda_to, const Eigen::VectorXd* f_ext = nullptr) {
    NewtonReport r;
    u_converged_ = u_;
    const Eigen::VectorXd du_c = prescribed_increment(lambda_to);
    bool extrapolated = extrapolate(lambda_to);
    Eigen::VectorXd kdu, du, rhs;
    Eigen::VectorXd u_base, step = Eigen::VectorXd::Zero(dofs_.num_dofs());  // u = u_base + s * step
    double e0 = 0.0;
    EnergyLineSearch search(params_.line_search_trials, params_.line_search_ratio);
    for (int it = 0; it <= params_.max_iterations; ++it) {
      const bool first = it == 0;
      bool predictor = first && !extrapolated;
      auto a = predictor ? assemble_trial(&du_c, &kdu) : assemble_trial();
      if (first && extrapolated && !a.ok()) {  // back to the tangent predictor
        extrapolated = false;
        predictor = true;
        u_ = u_converged_;
        a = assemble_trial(&du_c, &kdu);
      }
      // Along the last correction, assemble again at every step length the line search asks for.
      if (!first)
        while (const auto s = search.next(a.ok(), a.ok() ? correction_work(step, f_ext) : 0.0)) {
          u_ = u_base + *s * step;
          a = assemble_trial();
        }
      if (!a.ok()) {
        r.failure = failure_of(a);
        return r;
      }
      const double ref = out_of_balance(f_ext, rhs), free_norm = rhs.norm();
      if (!predictor) {
        const double rel = free_norm / std::max(ref, 1e-300);
        r.residuals.push_back(rel);
        r.step_lengths.push_back(search.length());
        r.plastic_points.push_back(a.plastic_points);
        if (!std::isfinite(rel)) {
          r.failure = "the residual is not finite";
          return r;
        }
        if (has_converged(r, rel, free_norm, e0, rhs, du)) {
          r.converged = true;
          return r;
        }
        if (it == params_.max_iterations) break;
        if (params_.stall_iterations > 0 && r.iterations >= params_.stall_iterations &&
            rel > params_.tolerance && rel > params_.stall_reduction * r.residuals.front()) {
          r.failure = detail::cat("Newton stalls: relative residual ", rel, " after ", r.iterations,
                                  " iterations, above ", params_.stall_reduction, " of the first (",
                                  r.residuals.front(), ")");
          return r;
        }
        if (r.residuals.size() > 2 && rel > params_.divergence_factor * r.residuals.front()) {
          r.failure = detail::cat("Newton diverges: relative residual ", rel, " after ", it, " iterations");
          return r;
        }
      } else {
        rhs -= kdu;
      }
      if (const auto st = solve_correction(rhs, du); st != SolverStatus::ok) {
        r.failure =
            detail::cat("linear solver '", Solver::name, "': ", describe(st), " (", dofs_.num_equations(),
                        " equations, ", assembler_->matrix().nonZeros(), " non-zeros)");
        // A backend that can say more (PETSc: its KSPConvergedReason, MUMPS's INFOG(1)) says it.
        if constexpr (requires { solver_.last_reason(); })
          if (!solver_.last_reason().empty()) r.failure += detail::cat(": ", solver_.last_reason());
        r.cut_back_may_help = cut_back_may_help(st);
        return r;
      }
      ++r.iterations;
      // Energy norm of the correction, relative to the first one.
      const double e = std::abs(du.dot(rhs));
      if (predictor || e0 == 0.0) e0 = std::max(e, 1e-300);
      r.energies.push_back(e / e0);
      if (predictor) u_ += du_c;
      u_base = u_;
      step.setZero();
      dofs_.add_free(du, step);
      search.restart(du.dot(rhs));
      u_ += step;
    }
    r.failure = detail::cat("no convergence in ", params_.max_iterations, " iterations (relative residual ",
                            r.residuals.empty() ? 0.0 : r.residuals.back(), ")");
    return r;
  }

 private:
  /// Tell a solver with the optional DofLayoutAware hook how the equations sit on the nodes
  /// (constructor: the DOF map of an engine never changes; a new discretisation is a new engine).
  void share_dof_layout() {
    if constexpr (DofLayoutAware<Solver>) {
      DofLayout layout;
      layout.dim = Dim;
      layout.coordinates = X_;
      layout.equation.resize(static_cast<std::size_t>(dofs_.num_dofs()));
      for (Index d = 0; d < dofs_.num_dofs(); ++d) layout.equation[static_cast<std::size_t>(d)] = dofs_.eq(d);
      solver_.set_dof_layout(layout);
    }
  }

  /// Seconds of `f()` added to `seconds`; returns what f returns.
  template <class F>
  static auto timed(double& seconds, F f) {
    const auto start = std::chrono::steady_clock::now();
    auto result = f();
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  }

  /// The message of an assembly in which a material point failed.
  static std::string failure_of(const AssemblyReport& a) {
    return detail::cat("material point ", a.point, " of cell ", a.cell, ": ", to_string(a.status));
  }

  /// Drop the trial state of a failed attempt: back to the last converged displacement and history.
  void discard_trial() {
    u_ = u_converged_;
    trial_ = state_;
  }

  /// The internal forces at u_ from the committed history (no tangent); the trial history is left
  /// equal to the committed one.
  AssemblyReport evaluate_forces() {
    auto a = assembler_->assemble(material_, u_, state_, trial_, f_int_, Tangent::skip);
    if (reduce_) reduce_(f_int_, nullptr, a);
    trial_ = state_;
    return a;
  }

  /// Residual, tangent and trial history at u_; with `du_c` and `kdu`, also the predictor term
  /// `kdu = K_fc du_c` of the prescribed increments.
  AssemblyReport assemble_trial(const Eigen::VectorXd* du_c = nullptr, Eigen::VectorXd* kdu = nullptr) {
    return timed(timings_.assembly, [&] {
      auto a = assembler_->assemble(material_, u_, state_, trial_, f_int_, Tangent::compute, du_c, kdu);
      if (reduce_) reduce_(f_int_, kdu, a);
      return a;
    });
  }

  /// Increments of the prescribed values from u_ to their values at `lambda_to` (a full DOF
  /// vector, zero on the free DOFs).
  Eigen::VectorXd prescribed_increment(double lambda_to) const {
    Eigen::VectorXd du_c = Eigen::VectorXd::Zero(dofs_.num_dofs());
    for (const auto& bc : bcs_)
      for (Index I : bc.nodes) {
        const Index d = I * Dim + bc.component;
        du_c[d] = bc.value(lambda_to, X_.col(I)) - u_[d];
      }
    return du_c;
  }

  /// Linear extrapolation of the last converged increment to `lambda_to` (NewtonParams::
  /// extrapolate), the prescribed values set exactly; false, and u_ unchanged, when there is no
  /// previous increment in the same direction.
  bool extrapolate(double lambda_to) {
    const double dl = lambda_to - lambda_;
    if (!(params_.extrapolate && dl * last_dlambda_ > 0.0 && last_increment_.size() == u_.size()))
      return false;
    u_ += (dl / last_dlambda_) * last_increment_;
    for (const auto& bc : bcs_)
      for (Index I : bc.nodes) u_[I * Dim + bc.component] = bc.value(lambda_to, X_.col(I));
    return true;
  }

  /// The line search's G(s) = step . (f_ext - f_int) over the free DOFs at the current iterate.
  double correction_work(const Eigen::VectorXd& step, const Eigen::VectorXd* f_ext) const {
    double g = 0.0;
    for (Index d = 0; d < dofs_.num_dofs(); ++d)
      if (const Index q = dofs_.eq(d); q >= 0) g += step[d] * ((f_ext ? (*f_ext)[q] : 0.0) - f_int_[d]);
    return g;
  }

  /// `rhs = f_ext - f_int` on the free DOFs (no external forces: the loading is by prescribed
  /// displacements, f_ext only while equilibrate() removes an out-of-balance force in stages).
  /// Returns the norm of the reactions, the force scale of NewtonParams::tolerance.
  double out_of_balance(const Eigen::VectorXd* f_ext, Eigen::VectorXd& rhs) const {
    rhs.resize(dofs_.num_equations());
    for (Index d = 0; d < dofs_.num_dofs(); ++d)
      if (dofs_.eq(d) >= 0) rhs[dofs_.eq(d)] = -f_int_[d];
    if (f_ext) rhs += *f_ext;
    double ref = 0.0;
    for (Index d = 0; d < dofs_.num_dofs(); ++d)
      if (dofs_.eq(d) < 0) ref += f_int_[d] * f_int_[d];
    return std::sqrt(ref);
  }

  /// Whether the iterate with relative residual `rel` (absolute `free_norm`, right-hand side `rhs`)
  /// is converged: the residual and the energy of the correction both within their tolerances.
  /// May solve for `du` with the last factorisation.
  bool has_converged(const NewtonReport& r, double rel, double free_norm, double e0,
                     const Eigen::VectorXd& rhs, Eigen::VectorXd& du) {
    // Energy of the last correction, relative to the first one or, when the step starts in
    // equilibrium with nothing to do, to the work of the internal forces.
    const double e_ref = std::max(e0, std::abs(f_int_.dot(u_)));
    const double e = r.energies.empty() ? 1.0 : r.energies.back() * e0 / std::max(e_ref, 1e-300);
    const bool force_ok = rel <= params_.tolerance || free_norm == 0.0;
    bool energy_ok = e <= params_.energy_tolerance;
    if (force_ok && !energy_ok && !r.energies.empty()) {
      // The last correction measures the error of the previous iterate, not of this one: with
      // quadratic convergence it is still large when the residual has already dropped far below
      // its tolerance. The correction this residual would need, solved with the last
      // factorisation (one solve, no factorisation), measures the error that is left.
      if (timed(timings_.solve, [&] { return solver_.solve(rhs, du); }) == SolverStatus::ok)
        energy_ok = std::abs(du.dot(rhs)) <= params_.energy_tolerance * std::max(e_ref, 1e-300);
    }
    return force_ok && energy_ok;
  }

  /// Factorise the tangent and solve `K du = rhs`: the status of the first call that failed, or ok.
  SolverStatus solve_correction(const Eigen::VectorXd& rhs, Eigen::VectorXd& du) {
    const auto fst = timed(timings_.factorization, [&] { return solver_.factorize(assembler_->matrix()); });
    ++timings_.factorizations;
    return fst == SolverStatus::ok ? timed(timings_.solve, [&] { return solver_.solve(rhs, du); }) : fst;
  }

  const PointTable<Dim>* points_;
  const PointTable<Dim>* centres_;
  DofMap<Dim> dofs_;
  std::vector<Dirichlet<Dim>> bcs_;
  PointMatrix<Dim> X_;
  Material material_;
  Solver solver_;
  NewtonParams params_;
  std::unique_ptr<Assembler<Dim>> assembler_;
  Eigen::VectorXd u_, u_converged_, f_int_;
  std::vector<State> state_, trial_;
  double lambda_ = 0.0;
  Eigen::VectorXd last_increment_;  ///< u after minus u before the last converged (sub-)step
  double last_dlambda_ = 0.0;       ///< its load-factor increment (0: none)
  SolverTimings timings_;
  /// distribute(): sums the internal forces (and K_fc du_c) over the processes and combines the
  /// assembly reports; empty on one process.
  std::function<void(Eigen::VectorXd&, Eigen::VectorXd*, AssemblyReport&)> reduce_;
};

/// A DOF map with every DOF of the boundary conditions constrained.
template <int Dim>
DofMap<Dim> make_dof_map(Index n_nodes, const std::vector<Dirichlet<Dim>>& bcs) {
  DofMap<Dim> d(n_nodes);
  for (const auto& bc : bcs)
    for (Index I : bc.nodes) d.constrain(I, bc.component);
  d.finalize();
  return d;
}

}  // namespace meld
