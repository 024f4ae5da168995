#pragma once
/// @file
/// meld::RuntimeHybridSolver: the opt-in runtime choice among HybridSolver bundles, for programs
/// that pick the shape-function family and the linear solver by name (a command line). It holds one
/// meld::HybridSolver in a std::variant over {MaxEnt, MLS} x the linear solvers of this build
/// (meld::linear_solver_names) and forwards to it; the hot paths stay statically dispatched inside
/// the bundle. Its members are defined out of the class, so a program can compile the bundles once:
///
/// @code
/// // bundles.cpp, compiled once:
/// template class meld::RuntimeHybridSolver<3, meld::J2FiniteStrain>;
/// // every other file:
/// extern template class meld::RuntimeHybridSolver<3, meld::J2FiniteStrain>;
/// @endcode

#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>
#include <meld/approx/weight.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/parallel/petsc_sharing.hpp>
#include <meld/solve/solver_choice.hpp>

#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <variant>

namespace meld {

/// The parameters of a RuntimeHybridSolver: those every bundle shares (the shape family's and the
/// linear solver's own Params keep their defaults).
template <int Dim, ConstitutiveModel Material>
struct RuntimeParams {
  std::string family = "maxent";  ///< maxent | mls
  std::string solver = "auto";    ///< a name of meld::linear_solver_names, or auto (meld::auto_linear_solver)
  typename Material::Params material{};
  NewtonParams newton{};
  /// HybridSolver::Params::fe.fbar and efg.fbar (false: the seed's fully integrated hex8 and
  /// plain-F EFG points)
  bool fbar = true;
  int fe_order = 2;                    ///< HybridSolver::Params::fe.gauss_order
  double dmax = Dim == 3 ? 1.5 : 2.0;  ///< HybridSolver::Params::efg.dmax
  int efg_order = Dim == 3 ? 3 : 4;    ///< HybridSolver::Params::efg.gauss_order
  /// HybridSolver::Params::efg.vci (on: VCI wherever the solver handles the unsymmetric tangent)
  bool vci = true;
  /// HybridSolver::Params::fe.volume_stabilisation and efg.volume_stabilisation (fractions of the
  /// material's stress scale, meld::volume_stabilisation_scale)
  double fe_stabilisation = 0.0;
  double efg_stabilisation = 0.4;
  /// HybridSolver::Params::efg.volume_stabilisation_fit
  StabilisationFit efg_stabilisation_fit = StabilisationFit::mean;
  AdaptParams adapt{};  ///< HybridSolver::Params::adapt
};

/// What a run asks of its linear solver. `required`: the tangent is unsymmetric whatever the
/// solver (F-bar, a material without a symmetric tangent); `preferred`: in addition, an EFG zone
/// (present at the start, or possible later because the run adapts) is integrated consistently
/// (VCI) only with an unsymmetric solver. "auto" follows `preferred`; a named symmetric solver is
/// refused only where `required` says so (the EFG zone then goes without VCI).
struct RunNeeds {
  SolverNeeds required, preferred;
};
template <int Dim, ConstitutiveModel Material>
RunNeeds solver_needs(const RuntimeParams<Dim, Material>& p, const Discretisation<Dim>& start) {
  const bool efg = count_efg_cells(start) > 0;
  const bool required = p.fbar || !has_symmetric_tangent<Material>;
  const Index equations = Dim * start.mesh.num_nodes();  // the prescribed DOFs are not known yet
  return {{.unsymmetric = required, .equations = equations},
          {.unsymmetric = required || (p.vci && (p.adapt.enabled || efg)), .equations = equations}};
}

template <int Dim, ConstitutiveModel Material, class Weight = CubicSpline>
class RuntimeHybridSolver {
  template <class... S>
  static auto bundles(detail::TypeList<S...>)
      -> std::variant<HybridSolver<Dim, Weight, MaxEnt, Material, S>...,
                      HybridSolver<Dim, Weight, MLS, Material, S>...>;

 public:
  using Params = RuntimeParams<Dim, Material>;
  using Variant = decltype(bundles(detail::LinearSolverList{}));

  /// The bundle `p.family` x `p.solver` ("auto" resolved for this start, solver_needs) on `start`
  /// (a mesh, all FE, or a saved discretisation; cells may be made EFG with convert_region_to_efg
  /// on it first). Raises meld::Error for an unknown name or a symmetric-only
  /// solver on an unsymmetric system.
  RuntimeHybridSolver(Discretisation<Dim> start, const Params& p);
  RuntimeHybridSolver(Mesh<Dim> mesh, const Params& p);

  std::string_view family_name() const;
  std::string_view solver_name() const;
  /// The bundle itself, for std::visit.
  Variant& bundle() { return v_; }
  const Variant& bundle() const { return v_; }

  void prescribe(std::span<const BoundaryCondition> bcs);
#if defined(MELD_HAVE_PETSC)
  /// Share the analysis among the processes of `comm` (HybridSolver::share with
  /// meld::petsc_sharing). Raises meld::Error unless the bundle's linear solver is petsc. Before
  /// build(); collective from there on.
  void share(MPI_Comm comm);
#endif
  /// Whether the analysis is shared among processes (HybridSolver::shared).
  bool shared() const;
  void build();
  /// HybridSolver::checkpoint and HybridSolver::restore (instead of build()).
  Checkpoint<Dim> checkpoint() const;
  void restore(Checkpoint<Dim> c);
  AdaptiveStepReport advance(double lambda, int step);
  Vec<Dim> reaction(const std::string& node_set) const;
  const Discretisation<Dim>& discretisation() const;
  const Mesh<Dim>& mesh() const;
  Index num_nodes() const;
  Index num_fe_cells() const;
  Index num_efg_cells() const;
  const std::vector<std::string>& warnings() const;
  PointMatrix<Dim> nodal_displacements() const;
  Eigen::MatrixXd cell_fields() const;
  /// HybridSolver::write_vtu: the file written for a series index (a .pvtu when shared).
  std::filesystem::path write_vtu(const std::filesystem::path& path) const;
  HybridTimings timings() const;
  /// The error estimate of the last step, and the fields it is measured in (HybridSolver's).
  ErrorEstimate estimate_error() const;
  StepFields<Dim> step_fields() const;

 private:
  template <class F>
  decltype(auto) visit(F&& f) {
    return std::visit(std::forward<F>(f), v_);
  }
  template <class F>
  decltype(auto) visit(F&& f) const {
    return std::visit(std::forward<F>(f), v_);
  }
  static Variant make(Discretisation<Dim> start, const Params& p);
  Variant v_;
};

template <int Dim, ConstitutiveModel Material, class Weight>
auto RuntimeHybridSolver<Dim, Material, Weight>::make(Discretisation<Dim> start, const Params& p) -> Variant {
  if (p.family != "maxent" && p.family != "mls")
    raise("unknown shape-function family '", p.family, "': maxent or mls");
  const RunNeeds needs = solver_needs(p, start);
  check_linear_solver(p.solver, needs.required);
  const std::string_view solver = p.solver == "auto" ? auto_linear_solver(needs.preferred) : p.solver;
  return with_linear_solver(solver, [&]<class S>(std::type_identity<S>) -> Variant {
    auto construct = [&]<template <int, class> class Shape>() -> Variant {
      using H = HybridSolver<Dim, Weight, Shape, Material, S>;
      typename H::Params hp;
      hp.material = p.material;
      hp.newton = p.newton;
      hp.fe.fbar = p.fbar;
      hp.efg.fbar = p.fbar;
      hp.fe.gauss_order = p.fe_order;
      hp.efg.dmax = p.dmax;
      hp.efg.gauss_order = p.efg_order;
      hp.efg.vci = p.vci && !S::symmetric_only;
      hp.fe.volume_stabilisation = p.fe_stabilisation;
      hp.efg.volume_stabilisation = p.efg_stabilisation;
      hp.efg.volume_stabilisation_fit = p.efg_stabilisation_fit;
      hp.adapt = p.adapt;
#if defined(MELD_HAVE_PETSC)
      if constexpr (std::is_same_v<S, Petsc>) {
        // "auto" on a large system: MUMPS while it fits in memory, GAMG beyond (auto_linear_solver).
        if (p.solver == "auto") {
          hp.solver.method = PetscParams::Method::automatic;
          hp.solver.symmetric = !needs.preferred.unsymmetric;
        }
      }
#endif
      return Variant(std::in_place_type<H>, std::move(start), hp);
    };
    return p.family == "mls" ? construct.template operator()<MLS>() : construct.template operator()<MaxEnt>();
  });
}

template <int Dim, ConstitutiveModel Material, class Weight>
RuntimeHybridSolver<Dim, Material, Weight>::RuntimeHybridSolver(Discretisation<Dim> start, const Params& p)
    : v_(make(std::move(start), p)) {}

template <int Dim, ConstitutiveModel Material, class Weight>
RuntimeHybridSolver<Dim, Material, Weight>::RuntimeHybridSolver(Mesh<Dim> mesh, const Params& p)
    : RuntimeHybridSolver(all_fe_discretisation(std::move(mesh)), p) {}

template <int Dim, ConstitutiveModel Material, class Weight>
std::string_view RuntimeHybridSolver<Dim, Material, Weight>::family_name() const {
  return visit([](const auto& h) -> std::string_view { return std::decay_t<decltype(h)>::Family::name; });
}
template <int Dim, ConstitutiveModel Material, class Weight>
std::string_view RuntimeHybridSolver<Dim, Material, Weight>::solver_name() const {
  return visit([]<class H>(const H&) -> std::string_view { return H::LinearSolverPolicy::name; });
}
template <int Dim, ConstitutiveModel Material, class Weight>
void RuntimeHybridSolver<Dim, Material, Weight>::prescribe(std::span<const BoundaryCondition> bcs) {
  visit([&](auto& h) { h.prescribe(bcs); });
}
#if defined(MELD_HAVE_PETSC)
template <int Dim, ConstitutiveModel Material, class Weight>
void RuntimeHybridSolver<Dim, Material, Weight>::share(MPI_Comm comm) {
  visit([&]<class H>(H& h) {
    if constexpr (std::is_same_v<typename H::LinearSolverPolicy, Petsc>)
      h.share(petsc_sharing<H>(comm));
    else
      raise("a run over several processes needs the linear solver petsc (--solver petsc), not '",
            H::LinearSolverPolicy::name, "'");
  });
}
#endif
template <int Dim, ConstitutiveModel Material, class Weight>
bool RuntimeHybridSolver<Dim, Material, Weight>::shared() const {
  return visit([](const auto& h) { return h.shared(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
void RuntimeHybridSolver<Dim, Material, Weight>::build() {
  visit([](auto& h) { h.build(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
Checkpoint<Dim> RuntimeHybridSolver<Dim, Material, Weight>::checkpoint() const {
  return visit([](const auto& h) { return h.checkpoint(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
void RuntimeHybridSolver<Dim, Material, Weight>::restore(Checkpoint<Dim> c) {
  visit([&](auto& h) { h.restore(std::move(c)); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
AdaptiveStepReport RuntimeHybridSolver<Dim, Material, Weight>::advance(double lambda, int step) {
  return visit([&](auto& h) { return h.advance(lambda, step); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
Vec<Dim> RuntimeHybridSolver<Dim, Material, Weight>::reaction(const std::string& node_set) const {
  return visit([&](const auto& h) { return h.reaction(node_set); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
const Discretisation<Dim>& RuntimeHybridSolver<Dim, Material, Weight>::discretisation() const {
  return visit([](const auto& h) -> const Discretisation<Dim>& { return h.discretisation(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
const Mesh<Dim>& RuntimeHybridSolver<Dim, Material, Weight>::mesh() const {
  return discretisation().mesh;
}
template <int Dim, ConstitutiveModel Material, class Weight>
Index RuntimeHybridSolver<Dim, Material, Weight>::num_nodes() const {
  return mesh().num_nodes();
}
template <int Dim, ConstitutiveModel Material, class Weight>
Index RuntimeHybridSolver<Dim, Material, Weight>::num_efg_cells() const {
  return count_efg_cells(discretisation());
}
template <int Dim, ConstitutiveModel Material, class Weight>
Index RuntimeHybridSolver<Dim, Material, Weight>::num_fe_cells() const {
  return mesh().num_cells() - num_efg_cells();
}
template <int Dim, ConstitutiveModel Material, class Weight>
const std::vector<std::string>& RuntimeHybridSolver<Dim, Material, Weight>::warnings() const {
  return visit([](const auto& h) -> const std::vector<std::string>& { return h.warnings(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
PointMatrix<Dim> RuntimeHybridSolver<Dim, Material, Weight>::nodal_displacements() const {
  return visit([](const auto& h) { return h.nodal_displacements(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
Eigen::MatrixXd RuntimeHybridSolver<Dim, Material, Weight>::cell_fields() const {
  return visit([](const auto& h) { return h.cell_fields(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
std::filesystem::path RuntimeHybridSolver<Dim, Material, Weight>::write_vtu(
    const std::filesystem::path& path) const {
  return visit([&](const auto& h) { return h.write_vtu(path); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
HybridTimings RuntimeHybridSolver<Dim, Material, Weight>::timings() const {
  return visit([](const auto& h) { return h.timings(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
ErrorEstimate RuntimeHybridSolver<Dim, Material, Weight>::estimate_error() const {
  return visit([](const auto& h) { return h.estimate_error(); });
}
template <int Dim, ConstitutiveModel Material, class Weight>
StepFields<Dim> RuntimeHybridSolver<Dim, Material, Weight>::step_fields() const {
  return visit([](const auto& h) { return h.step_fields(); });
}

}  // namespace meld
