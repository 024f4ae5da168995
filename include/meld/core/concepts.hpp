#pragma once
/// @file
/// The policy contracts of meld, each written once as a C++20 concept. docs/concepts.md says in
/// prose what every member must do.

#include <meld/core/material_response.hpp>
#include <meld/core/shape_values.hpp>
#include <meld/core/solver_status.hpp>
#include <meld/core/types.hpp>

#include <Eigen/SparseCore>

#include <array>
#include <concepts>
#include <string_view>
#include <type_traits>

namespace meld {

/// A radial weight (kernel) `w(r)`, `r = |X - X_I| / d_I`, with compact support `r <= 1`.
/// It is dimension-free; callers form `grad w = w'(r) (X - X_I) / (r d_I^2)` in their own `Dim`
/// (see meld::weight_gradient). docs/concepts.md#weightfunction.
template <class W>
concept WeightFunction = std::copyable<W> && requires(const W w, double r) {
  typename W::Params;
  requires std::constructible_from<W, typename W::Params>;
  { W::name } -> std::convertible_to<std::string_view>;
  { w.value(r) } -> std::same_as<double>;  // w(r), 0 for r >= 1
  { w.slope(r) } -> std::same_as<double>;  // dw/dr, 0 for r >= 1
};

/// A family of meshless shape functions in `S::dim` dimensions (max-ent, MLS): given a point `x`,
/// the support nodes' positions (`Dim x n`) and radii `d_a` (n), it fills `N` and `grad N` and
/// returns a status; it never throws inside the evaluation. docs/concepts.md#shapefunctionfamily.
template <class S>
concept ShapeFunctionFamily = std::copyable<S> && is_supported_dim<S::dim> &&
    requires(const S s, const Vec<S::dim>& x, const PointMatrix<S::dim>& nodes, const Eigen::VectorXd& radii,
             ShapeValues<S::dim>& out) {
  typename S::Params;
  typename S::Weight;
  requires WeightFunction<typename S::Weight>;
  requires std::constructible_from<S, typename S::Params>;
  { S::name } -> std::convertible_to<std::string_view>;
  { s.evaluate(x, nodes, radii, out) } -> std::same_as<ShapeStatus>;
};

/// A constitutive model for total-Lagrangian assembly: given a 3 x 3 deformation gradient and the
/// history of the previous converged step it returns `P`, `A = dP/dF` (9 x 9, flattening
/// `A(i + 3J, k + 3L) = dP_iJ / dF_kL`) and `tau` in a MaterialResponse, writes the new history,
/// and reports failures as a MaterialStatus, never by throwing (it runs inside quadrature loops).
/// The history is a trivially copyable `State` that packs into `history_size` doubles for the MLS
/// history transfer; `project_to_yield_surface(F, state)` re-validates a transferred state.
/// docs/concepts.md#constitutivemodel.
template <class M>
concept ConstitutiveModel = std::copyable<M> &&
    requires(const M m, const Mat<3>& F, const typename M::State& old_state, typename M::State& new_state,
             MaterialResponse& out) {
  typename M::Params;
  typename M::State;
  requires std::constructible_from<M, typename M::Params>;
  requires std::is_trivially_copyable_v<typename M::State>;
  { M::name } -> std::convertible_to<std::string_view>;
  { M::history_size } -> std::convertible_to<int>;
  { m.initial_state() } -> std::same_as<typename M::State>;
  { m.update(F, old_state, new_state, out) } -> std::same_as<MaterialStatus>;
  { m.update(F, old_state, new_state, out, Tangent::skip) } -> std::same_as<MaterialStatus>;
  { m.project_to_yield_surface(F, new_state) } -> std::same_as<MaterialStatus>;
  { M::effective_plastic_strain(old_state) } -> std::same_as<double>;
  { M::pack(old_state) } -> std::same_as<std::array<double, M::history_size>>;
  { M::unpack(M::pack(old_state)) } -> std::same_as<typename M::State>;
};

/// A sparse linear solver for the reduced tangent system `K x = b` (column-major, full storage).
/// `symmetric_only` solvers assume `K = K^T` (no F-bar). docs/concepts.md#linearsolver.
template <class S>
concept LinearSolver = requires(S s, const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b,
                                Eigen::VectorXd& x) {
  typename S::Params;
  requires std::constructible_from<S, typename S::Params>;
  { S::name } -> std::convertible_to<std::string_view>;
  { S::symmetric_only } -> std::convertible_to<bool>;
  { s.analyze(K) } -> std::same_as<SolverStatus>;
  { s.factorize(K) } -> std::same_as<SolverStatus>;
  { s.solve(b, x) } -> std::same_as<SolverStatus>;
};

}  // namespace meld
