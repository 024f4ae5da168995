#pragma once
/// @file
/// The policy contracts of meld, each written once as a C++20 concept: WeightFunction,
/// ShapeFunctionFamily, ConstitutiveModel, LinearSolver, and the optional hooks
/// SpatialHistoryTransfer (history transfer), DofLayoutAware (a linear solver told the DOF
/// layout) and LoadStepAware (told that a load step begins), and Collective (the processes that build one
/// distributed discretisation). Each concept lists every member the library calls on a policy, so a policy
/// that satisfies it compiles everywhere the library uses it. Small concepts are layered into the big ones
/// (Policy, RadialKernel, ShapeEvaluation, MaterialHistory, StressUpdate, DeclaresTangentSymmetry).
/// docs/concepts.md says in prose what every member must do.

#include <meld/core/dof_layout.hpp>
#include <meld/core/material_response.hpp>
#include <meld/core/shape_values.hpp>
#include <meld/core/solver_status.hpp>
#include <meld/core/types.hpp>

#include <Eigen/SparseCore>

#include <array>
#include <concepts>
#include <span>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace meld {

/// The two members every policy has: a short static `name` (output, command lines, messages)
/// and a nested `Params` with defaults from which the policy is constructed. HybridSolver::Params
/// value-initialises and copies each policy's `Params`. docs/concepts.md#policies.
template <class P>
concept Policy = requires {
  { P::name } -> std::convertible_to<std::string_view>;
  typename P::Params;
  requires std::semiregular<typename P::Params>;
  requires std::constructible_from<P, const typename P::Params&>;
};

// ---------------------------------------------------------------------------------------------
// Weight functions

/// The evaluation members of a radial kernel `w(r)`, `r >= 0`: its value and its slope `dw/dr`,
/// both 0 for `r >= 1`. Called per node inside the shape-function loops.
template <class W>
concept RadialKernel = requires(const W w, double r) {
  { w.value(r) } -> std::same_as<double>;  // w(r)
  { w.slope(r) } -> std::same_as<double>;  // dw/dr
};

/// A radial weight (kernel) `w(r)`, `r = |X - X_I| / d_I`, with compact support `r <= 1`: the
/// prior of max-ent and the weight of MLS. It is dimension-free; callers form
/// `grad w = w'(r) (X - X_I) / (r d_I^2)` in their own `Dim` (see meld::weight_gradient). A shape
/// family holds a copy. docs/concepts.md#weightfunction.
template <class W>
concept WeightFunction = std::copyable<W> && Policy<W> && RadialKernel<W>;

// ---------------------------------------------------------------------------------------------
// Shape-function families

namespace detail {
/// The node positions (`Dim x n`) and radii (`n`) the library passes to a family: the leading
/// columns of a Support's storage (approx/support.hpp, `Support::X()` and `Support::d()`).
template <int Dim>
using SupportNodes =
    std::remove_const_t<decltype(std::declval<const PointMatrix<Dim>&>().leftCols(Eigen::Index{}))>;
using SupportRadii =
    std::remove_const_t<decltype(std::declval<const Eigen::VectorXd&>().head(Eigen::Index{}))>;
}  // namespace detail

/// The evaluation members of a family at a point `x`: `evaluate` (N and grad N: the quadrature
/// tables) and `evaluate_values` (N only: VCI boundary terms, the Chung-Belytschko projection,
/// displacements at arbitrary points), each for the library's two kinds of arguments, whole
/// matrices (`Dim x n` nodes, `n` radii) and the column blocks of a Support. Both fill `out` and
/// return its status; neither throws.
template <class S>
concept ShapeEvaluation = requires(const S s, const Vec<S::dim>& x, const PointMatrix<S::dim>& nodes,
                                   const Eigen::VectorXd& radii, const detail::SupportNodes<S::dim>& block,
                                   const detail::SupportRadii& block_radii, ShapeValues<S::dim>& out) {
  { s.evaluate(x, nodes, radii, out) } -> std::same_as<ShapeStatus>;
  { s.evaluate(x, block, block_radii, out) } -> std::same_as<ShapeStatus>;
  { s.evaluate_values(x, nodes, radii, out) } -> std::same_as<ShapeStatus>;
  { s.evaluate_values(x, block, block_radii, out) } -> std::same_as<ShapeStatus>;
};

/// A family of meshless shape functions in `S::dim` dimensions (max-ent, MLS) built on the weight
/// `S::Weight`: given a point `x`, the support nodes' positions (`Dim x n`) and radii `d_a` (n),
/// `evaluate` fills `N` and `grad N`, `evaluate_values` `N` only, and both return a status.
/// HybridSolver takes the family as a template `Shape<Dim, Weight>`. docs/concepts.md#shapefunctionfamily.
template <class S>
concept ShapeFunctionFamily = std::copyable<S> && Policy<S> && requires {
  { S::dim } -> std::convertible_to<int>;
  requires is_supported_dim<S::dim>;
  typename S::Weight;
  requires WeightFunction<typename S::Weight>;
} && ShapeEvaluation<S>;

// ---------------------------------------------------------------------------------------------
// Constitutive models

/// The history of a material point as the library stores, outputs and transfers it: a trivially
/// copyable `State` (one per integration point, copied freely), the virgin state, the effective
/// plastic strain (VTU output), `pack` / `unpack` to and from `history_size` doubles (the MLS
/// history transfer) and `project_to_yield_surface(F, state)`, which makes a transferred state
/// admissible at the deformation `F` of its new point.
template <class M>
concept MaterialHistory = requires(const M m, const Mat<3>& F, const typename M::State& state,
                                   typename M::State& transferred) {
  typename M::State;
  requires std::is_trivially_copyable_v<typename M::State>;
  { M::history_size } -> std::convertible_to<int>;
  requires M::history_size >= 0;
  { m.initial_state() } -> std::same_as<typename M::State>;
  { M::effective_plastic_strain(state) } -> std::same_as<double>;
  { M::pack(state) } -> std::same_as<std::array<double, M::history_size>>;
  { M::unpack(M::pack(state)) } -> std::same_as<typename M::State>;
  { m.project_to_yield_surface(F, transferred) } -> std::same_as<MaterialStatus>;
};

/// The stress update of a material point: `update(F, old_state, new_state, out[, tangent])` fills
/// `P`, `tau`, `plastic` and (unless `Tangent::skip`) `A = dP/dF`, and writes `new_state`. It is
/// `noexcept`: it runs inside (parallel) quadrature loops and reports failures as a status. The
/// assembler passes the `Tangent` as a run-time value; the default argument is `Tangent::compute`.
template <class M>
concept StressUpdate = requires(const M m, const Mat<3>& F, const typename M::State& old_state,
                                typename M::State& new_state, MaterialResponse& out, Tangent tangent) {
  { m.update(F, old_state, new_state, out) }
  noexcept->std::same_as<MaterialStatus>;
  { m.update(F, old_state, new_state, out, tangent) }
  noexcept->std::same_as<MaterialStatus>;
};

/// The declaration `static constexpr bool symmetric_tangent` of a material: whether its consistent
/// tangent is major-symmetric, `A_iJkL = A_kLiJ` (hyperelastic and associated models), so that a
/// symmetric linear solver may be used with it. A non-associated or non-potential model declares
/// `false`. It must be a constant expression. Read it through meld::has_symmetric_tangent.
template <class M>
concept DeclaresTangentSymmetry = requires {
  { M::symmetric_tangent } -> std::convertible_to<bool>;
  typename std::bool_constant<M::symmetric_tangent>;
};

/// A constitutive model for total-Lagrangian assembly: given a 3 x 3 deformation gradient and the
/// history of the previous converged step it returns `P`, `A = dP/dF` (9 x 9, flattening
/// `A(i + 3J, k + 3L) = dP_iJ / dF_kL`) and `tau` in a MaterialResponse, writes the new history,
/// and reports failures as a MaterialStatus, never by throwing. It declares whether `A` is
/// major-symmetric. The library copies a model into each solver. docs/concepts.md#constitutivemodel.
template <class M>
concept ConstitutiveModel =
    std::copyable<M> && Policy<M> && MaterialHistory<M> && StressUpdate<M> && DeclaresTangentSymmetry<M>;

/// The optional yield stress of a plastic ConstitutiveModel, `yield_stress(eps_p)` at an equivalent
/// plastic strain: the scale of the F-bar cells' volume stabilisation
/// (meld::volume_stabilisation_scale). docs/concepts.md#constitutivemodel.
template <class M>
concept HasYieldStress = requires(const M m, double eps_p) {
  { m.yield_stress(eps_p) } -> std::convertible_to<double>;
};

/// Whether the consistent tangent `A = dP/dF` of `M` is major-symmetric (`M::symmetric_tangent`).
/// A solver choice reads it: an unsymmetric tangent needs an LU-type LinearSolver.
template <ConstitutiveModel M>
inline constexpr bool has_symmetric_tangent = static_cast<bool>(M::symmetric_tangent);

// ---------------------------------------------------------------------------------------------
// History transfer between discretisations (optional)

/// The optional history-transfer hook of a ConstitutiveModel, used by meld::transfer_history when
/// the displacement field changes with the discretisation (an FE element converted to EFG, a
/// refined EFG cell; the overload of transfer_history that takes the old deformation gradients):
///  - `pack_spatial(F, s)`: the state `s` as it is seen at the deformation `F` of its old point,
///    `history_size` doubles that are meaningful to interpolate between points whose `F` differ
///    (J2FiniteStrain: the spatial elastic log strain and `eps_p`); NaNs if `F` or `s` is not
///    admissible;
///  - `unpack_spatial(F, v, s)`: the state whose spatial view at the new point's `F` is the
///    interpolated `v`, written to `s` only on `ok`; a status otherwise (never throws).
/// transfer_history then calls project_to_yield_surface on the rebuilt state. A model without
/// the hook is transferred referentially (`pack` / `unpack`). A model that declares only half of
/// it, or either member with another signature, is rejected by a static_assert
/// (meld::partial_spatial_history_transfer). docs/concepts.md#spatialhistorytransfer.
template <class M>
concept SpatialHistoryTransfer = ConstitutiveModel<M> &&
    requires(const M m, const Mat<3>& F, const typename M::State& s,
             const std::array<double, M::history_size>& v, typename M::State& out) {
  { m.pack_spatial(F, s) } -> std::same_as<std::array<double, M::history_size>>;
  { m.unpack_spatial(F, v, out) } -> std::same_as<MaterialStatus>;
};

namespace detail {
// A member of the hook is declared if its name can be taken (one non-template member function)
// or a call with the hook's arguments is well-formed (overloads, templates).
template <class M>
concept declares_pack_spatial = requires {
  &M::pack_spatial;
}
|| requires(const M m, const Mat<3>& F, const typename M::State& s) { m.pack_spatial(F, s); };
template <class M>
concept declares_unpack_spatial = requires {
  &M::unpack_spatial;
}
|| requires(const M m, const Mat<3>& F, typename M::State& s) { m.unpack_spatial(F, M::pack(s), s); };
}  // namespace detail

/// True for a model that declares `pack_spatial` or `unpack_spatial` but does not model
/// SpatialHistoryTransfer (the other member is missing, or a signature is wrong): an error, since
/// transfer_history would otherwise ignore the hook silently.
template <class M>
inline constexpr bool partial_spatial_history_transfer =
    (detail::declares_pack_spatial<M> || detail::declares_unpack_spatial<M>)&&!SpatialHistoryTransfer<M>;

// ---------------------------------------------------------------------------------------------
// Linear solvers

/// A sparse linear solver for the reduced tangent system `K x = b` (free DOFs only, column-major
/// `Eigen::SparseMatrix<double>`, full storage): `analyze` once per sparsity pattern, `factorize`
/// per Newton iteration, `solve` with the last factorisation, each returning a SolverStatus and
/// never throwing. `symmetric_only` (a constant) says it assumes `K = K^T`, which the F-bar and VCI
/// tangents and a material without meld::has_symmetric_tangent break. The library constructs a
/// solver from its `Params` and moves it into the Newton driver. docs/concepts.md#linearsolver.
template <class S>
concept LinearSolver = std::move_constructible<S> && Policy<S> &&
    requires(S s, const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b, Eigen::VectorXd& x) {
  { S::symmetric_only } -> std::convertible_to<bool>;
  typename std::bool_constant<S::symmetric_only>;
  { s.analyze(K) } -> std::same_as<SolverStatus>;
  { s.factorize(K) } -> std::same_as<SolverStatus>;
  { s.solve(b, x) } -> std::same_as<SolverStatus>;
};

/// The optional DOF-layout hook of a LinearSolver: `s.set_dof_layout(layout)` tells the solver how
/// the equations of the reduced system sit on the nodes (meld::DofLayout: dimension, node
/// coordinates, the equation of each DOF or -1). StaticSolver calls it, when the policy has it,
/// before its first `analyze` and whenever its DOF map is new; the layout then describes every
/// matrix until the next call. A policy must still solve a system whose size does not match its
/// layout (it then works on the reduced system alone). meld::Petsc uses it to keep the node blocks
/// and the rigid-body modes for algebraic multigrid. docs/concepts.md#doflayoutaware.
template <class S>
concept DofLayoutAware = LinearSolver<S> && requires(S s, const DofLayout& layout) {
  { s.set_dof_layout(layout) } -> std::same_as<void>;
};

/// The optional load-step hook of a LinearSolver: `s.new_load_step()` says that a load step begins,
/// so a solver that carries state from one solve to the next (a kept factorisation, a forcing
/// term) starts it afresh. StaticSolver::advance calls it, when the policy has it, before the
/// step's first Newton iteration; a run restarted from a step's checkpoint (a new solver) then takes
/// the same path as the run that went on. meld::CholmodGmres drops its kept factorisation.
/// docs/concepts.md#loadstepaware.
template <class S>
concept LoadStepAware = LinearSolver<S> && requires(S s) {
  { s.new_load_step() } -> std::same_as<void>;
};

/// The processes that build one discretisation together (the table builders' `comm`): every
/// member is collective. `rank()`, `size()`; `sum(x)`, the element-wise sum of `x` over the
/// processes, in place, the same on every process; `all_gather(v)`, every process's `v`
/// concatenated in rank order (a member template over trivially copyable element types; checked
/// here with `char`); `distributed`, false for the one-process model meld::SingleProcess, so code
/// can skip what only several processes need. Models: SingleProcess (core/collective.hpp),
/// MpiCollective (parallel/mpi_collective.hpp). docs/concepts.md#collective.
template <class C>
concept Collective = requires(const C& c, std::span<double> x, std::vector<char> v) {
  { C::distributed } -> std::convertible_to<bool>;
  { c.rank() } -> std::convertible_to<int>;
  { c.size() } -> std::convertible_to<int>;
  c.sum(x);
  { c.all_gather(std::move(v)) } -> std::same_as<std::vector<char>>;
};

}  // namespace meld
