#pragma once
/// @file
/// The policy contracts of meld, each written once as a C++20 concept. docs/concepts.md says in
/// prose what every member must do. Later parts of the library add ConstitutiveModel and
/// LinearSolver here.

#include <meld/core/shape_values.hpp>
#include <meld/core/types.hpp>

#include <concepts>
#include <string_view>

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
concept ShapeFunctionFamily =
    std::copyable<S> && is_supported_dim<S::dim> &&
    requires(const S s, const Vec<S::dim>& x, const PointMatrix<S::dim>& nodes,
             const Eigen::VectorXd& radii, ShapeValues<S::dim>& out) {
      typename S::Params;
      typename S::Weight;
      requires WeightFunction<typename S::Weight>;
      requires std::constructible_from<S, typename S::Params>;
      { S::name } -> std::convertible_to<std::string_view>;
      { s.evaluate(x, nodes, radii, out) } -> std::same_as<ShapeStatus>;
    };

}  // namespace meld
