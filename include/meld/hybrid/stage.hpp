#pragma once
/// @file
/// meld::HybridStage: one stage of an adaptive analysis, i.e. a built discretisation with the
/// Newton engine that solves on it and the state at the start of the current step. An adaptation
/// builds the next stage beside the current one and either takes it or drops it: a failed
/// adaptation leaves the current stage exactly as it was (nothing is rebuilt).

#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/hybrid/discretisation.hpp>
#include <meld/solve/static_solver.hpp>

#include <chrono>
#include <functional>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace meld {

namespace detail {

/// What meld::HybridSolver requires of its policies, one static_assert per policy whose message
/// reads as a sentence and names the section of docs/concepts.md (tests/failtest/ checks each).
/// HybridSolver asserts `checked`, so they fire when the class is completed, before any member
/// that would call a missing function is instantiated.
template <int Dim, class Weight, template <int, class> class Shape, class Material, class Solver>
struct HybridPolicies {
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
  // An adaptation transfers the history; half a hook would be ignored there without a word.
  static_assert(!partial_spatial_history_transfer<Material>,
                "meld::HybridSolver: the Material declares pack_spatial or unpack_spatial but does not model "
                "meld::SpatialHistoryTransfer: it needs both members, with the signatures of "
                "docs/concepts.md#spatialhistorytransfer (or neither, for the referential transfer)");
  static_assert(LinearSolver<Solver>,
                "meld::HybridSolver: the Solver parameter must model meld::LinearSolver "
                "(e.g. meld::SparseLU; see docs/concepts.md#linearsolver)");
  static constexpr bool checked = true;
};

}  // namespace detail

/// A boundary condition in terms of a node set (plain data): `u_k = amplitude * lambda` on the
/// nodes of `node_set` at load factor `lambda` (amplitude 0: the DOFs are fixed). For values that
/// are not linear in the load factor, see HybridSolver::prescribe with a function.
struct BoundaryCondition {
  std::string node_set;
  int component = 0;
  double amplitude = 0.0;
};

/// The condition `u_k = value(lambda, X)` on the nodes of node set `node_set` of `mesh`. Raises
/// meld::Error for a component that does not exist in Dim dimensions or a set the mesh lacks.
template <int Dim>
Dirichlet<Dim> dirichlet_condition(const Mesh<Dim>& mesh, const std::string& node_set, int component,
                                   std::function<double(double, const Vec<Dim>&)> value) {
  if (component < 0 || component >= Dim)
    raise("boundary condition on '", node_set, "': component ", component, " does not exist in ", Dim, "D");
  return {node_set, mesh.node_set(node_set), component, std::move(value)};
}
/// The plain-data condition `bc` on `mesh`: `u_k = lambda * amplitude`.
template <int Dim>
Dirichlet<Dim> dirichlet_condition(const Mesh<Dim>& mesh, const BoundaryCondition& bc) {
  const double a = bc.amplitude;
  return dirichlet_condition<Dim>(mesh, bc.node_set, bc.component,
                                  [a](double lambda, const Vec<Dim>&) { return lambda * a; });
}

/// The stress that the volume stabilisation of F-bar cells is a fraction of
/// (DiscretisationParams::fe_stabilisation, efg_stabilisation; docs/theory.md#volume-stabilisation-of-f-bar):
/// the initial yield stress of a plastic model (HasYieldStress). Plastic flow, whose deviatoric
/// stress is bounded, is what lets the points' volumes drift; an elastic model's shear stiffness
/// holds them, so it gets 0 (no stabilisation).
template <ConstitutiveModel Material>
double volume_stabilisation_scale(const Material& m) {
  if constexpr (HasYieldStress<Material>)
    return static_cast<double>(m.yield_stress(0.0));
  else
    return 0.0;
}

/// One process's share of a stage of a distributed run (HybridSolver::share): the processes it
/// shares the stage with, the cells whose points it builds and assembles (one flag per cell), its
/// part of the distributed linear solver for the stage's DOF map, and per node of the stage's
/// (renumbered) mesh its id in the one-process numbering of the same layout.
template <int Dim, class Solver>
struct StageShare {
  AnyCollective comm;
  std::vector<char> mine;
  std::function<Solver(const DofMap<Dim>&)> solver;
  std::vector<Index> serial_id;
};

/// A stage: discretisation + engine + start of the current step. Not copyable or movable (the
/// engine holds pointers into the discretisation's tables); held by std::unique_ptr.
template <int Dim, ShapeFunctionFamily Family, ConstitutiveModel Material, LinearSolver Solver>
class HybridStage {
 public:
  using State = typename Material::State;
  using MaterialModel = Material;
  using Engine = StaticSolver<Dim, Material, Solver>;

  /// Build the discretisation of `layout` and an engine on it with the conditions `conditions`
  /// (their node sets are taken from the layout's mesh, so a refined mesh's new boundary nodes are
  /// included). With `share`, this process's share of it (collective over `share->comm`): the
  /// points of its cells, a Newton engine whose forces are summed over the processes
  /// (StaticSolver::distribute) and the share's linear solver.
  HybridStage(Discretisation<Dim> layout, const Family& family, const DiscretisationParams& dp,
              const std::vector<Dirichlet<Dim>>& conditions, const Material& material,
              const typename Solver::Params& solver, const NewtonParams& newton,
              const StageShare<Dim, Solver>* share = nullptr)
      : bcs_(on_mesh(conditions, layout.mesh)),
        disc_(std::move(layout), family, dp, bcs_, share ? &share->mine : nullptr,
              share ? &share->comm : nullptr,
              share ? std::span<const Index>(share->serial_id) : std::span<const Index>()),
        engine_(disc_.points(), disc_.fbar_centres(), make_dof_map<Dim>(disc_.num_nodes(), bcs_), bcs_,
                disc_.mesh().nodes, material,
                share ? share->solver(make_dof_map<Dim>(disc_.num_nodes(), bcs_)) : Solver(solver), newton) {
    const double s = volume_stabilisation_scale(material);
    engine_.set_volume_stabilisation(dp.fe_stabilisation * s, dp.efg_stabilisation * s,
                                     dp.efg_stabilisation_fit);
    if (share) engine_.distribute(share->comm);
  }

  HybridStage(const HybridStage&) = delete;
  HybridStage& operator=(const HybridStage&) = delete;

  const HybridDiscretisation<Dim, Family>& discretisation() const { return disc_; }
  Engine& engine() { return engine_; }
  const Engine& engine() const { return engine_; }
  /// The conditions with the node ids of this stage's mesh.
  const std::vector<Dirichlet<Dim>>& conditions() const { return bcs_; }

  /// Remember the current state as the start of the step about to be solved.
  void begin_step() {
    u_begin_ = engine_.displacement();
    states_begin_ = engine_.states();
    lambda_begin_ = engine_.load_factor();
  }
  /// The state at the start of the current step (zero displacement and the engine's states before
  /// the first step).
  Eigen::VectorXd step_start_displacement() const {
    const Index n = engine_.displacement().size();
    return u_begin_.size() == n ? u_begin_ : Eigen::VectorXd::Zero(n);
  }
  const std::vector<State>& step_start_states() const {
    return states_begin_.empty() ? engine_.states() : states_begin_;
  }
  double step_start_load_factor() const { return lambda_begin_; }
  /// Set the start of the step (a transferred state of a new stage).
  void set_step_start(Eigen::VectorXd u, std::vector<State> states, double lambda) {
    u_begin_ = std::move(u);
    states_begin_ = std::move(states);
    lambda_begin_ = lambda;
  }

 private:
  // The node sets of the conditions on `mesh` (raises meld::Error for a set the mesh lacks).
  static std::vector<Dirichlet<Dim>> on_mesh(std::vector<Dirichlet<Dim>> bcs, const Mesh<Dim>& mesh) {
    for (auto& bc : bcs) bc.nodes = mesh.node_set(bc.name);
    return bcs;
  }

  std::vector<Dirichlet<Dim>> bcs_;
  HybridDiscretisation<Dim, Family> disc_;
  Engine engine_;
  Eigen::VectorXd u_begin_;
  std::vector<State> states_begin_;
  double lambda_begin_ = 0.0;
};

}  // namespace meld
