#pragma once
/// @file
/// The reference-cell contract: what meshes, point location, output and FE integration need to
/// know of an element type (corners, faces, shape functions, Gauss rule, file-format ids), so that
/// the element type is a parameter (`Mesh<Dim, Cell>`) rather than 2^Dim corners. The models live
/// in fe/cells/ (meld::Line2, meld::Quad4, meld::Hex8); a new element is one more header there.

#include <meld/core/types.hpp>
#include <meld/fe/gauss.hpp>

#include <array>
#include <concepts>

namespace meld {

/// An entity with corners and shape functions on its own reference coordinates: a cell, or the
/// face of one (meld::ReferenceCell::Face). With `S` the type, `xi` a `Vec<S::dim>`, `c` a corner:
/// - `S::dim` (1..3), `S::num_corners`, `S::name` (e.g. "hex8", for messages),
///   `S::vtk_type` (the VTK cell type id) and `S::gmsh_type` (the Gmsh element type id);
/// - `S::corner(c)`: reference coordinates of corner `c` (`std::array<double, dim>`), corners in
///   VTK order, which is also Gmsh's for the linear cells;
/// - `S::shape(xi, N, dN)`: the values `N` (`num_corners`) and reference gradients `dN/dxi`
///   (`dim x num_corners`, column a = grad_xi N_a) at `xi`;
/// - `S::gauss(order)`: a meld::QuadratureRule on the reference entity, exact for polynomials of
///   degree `2 order - 1` (per direction on tensor-product cells: `order` points per direction).
template <class S>
concept ReferenceShape = requires(const Vec<S::dim>& xi, Eigen::Matrix<double, S::num_corners, 1>& N,
                                  Eigen::Matrix<double, S::dim, S::num_corners>& dN, int i) {
  requires S::dim >= 1 && S::dim <= 3;
  requires S::num_corners > S::dim;
  { S::name } -> std::convertible_to<const char*>;
  { S::vtk_type } -> std::convertible_to<int>;
  { S::gmsh_type } -> std::convertible_to<int>;
  { S::corner(i) } -> std::same_as<std::array<double, S::dim>>;
  S::shape(xi, N, dN);
  { S::gauss(i) } -> std::same_as<QuadratureRule<S::dim>>;
};

/// A reference cell: a meld::ReferenceShape with local faces. With `C` the type, `f` a face:
/// - `C::Face`: the faces' own reference shape (every face of a cell has the same type here), of
///   dimension `dim - 1`; `C::num_faces`;
/// - `C::face_corners(f)`: the local corners of face `f` (`std::array<int, Face::num_corners>`)
///   ordered so that the face's own map has the outward normal (counter-clockwise seen from
///   outside in 3D; in 2D the outward normal is the tangent turned clockwise);
/// - `C::contains(xi, tolerance)`: whether the reference point `xi` lies in the cell, within
///   `tolerance` in reference coordinates.
template <class C>
concept ReferenceCell = ReferenceShape<C> && ReferenceShape<typename C::Face> &&
    requires(const Vec<C::dim>& xi, double t, int f) {
  requires C::Face::dim == C::dim - 1;
  { C::num_faces } -> std::convertible_to<int>;
  { C::face_corners(f) } -> std::same_as<std::array<int, C::Face::num_corners>>;
  { C::contains(xi, t) } -> std::same_as<bool>;
};

/// A tensor-product cell [-1, 1]^dim with 2^dim corners (quad4, hex8): the cells that refinement
/// into 2^dim children, the multilinear ZZ basis and the VCI face quadrature are written for.
/// A model says so with `static constexpr bool tensor_product = true`.
template <class C>
concept TensorProductCell = ReferenceCell<C> &&(C::num_corners == 1 << C::dim) && requires {
  requires C::tensor_product;
};

/// Node ids of one cell of type `Cell`, in its corner order.
template <ReferenceCell Cell>
using CornerNodes = std::array<Index, Cell::num_corners>;

/// Shape-function values of `S` at one point, `num_corners`.
template <ReferenceShape S>
using ShapeVector = Eigen::Matrix<double, S::num_corners, 1>;

/// Reference gradients of the shape functions of `S` at one point, `dim x num_corners`.
template <ReferenceShape S>
using ShapeGradients = Eigen::Matrix<double, S::dim, S::num_corners>;

/// Reference coordinates of corner `c` of `S` as a vector.
template <ReferenceShape S>
Vec<S::dim> reference_point(int c) {
  const auto p = S::corner(c);
  Vec<S::dim> xi;
  for (int k = 0; k < S::dim; ++k) xi[k] = p[static_cast<std::size_t>(k)];
  return xi;
}

/// The centre of `S`: the mean of its corners' reference coordinates (0 on [-1, 1]^dim).
template <ReferenceShape S>
Vec<S::dim> reference_centre() {
  Vec<S::dim> xi = Vec<S::dim>::Zero();
  for (int c = 0; c < S::num_corners; ++c) xi += reference_point<S>(c);
  return xi / S::num_corners;
}

/// The measure (length, area, volume) of `S` in reference coordinates: the weights of any exact
/// rule add up to it (2^dim on [-1, 1]^dim).
template <ReferenceShape S>
double reference_measure() {
  double m = 0.0;
  for (double w : S::gauss(1).weights) m += w;
  return m;
}

}  // namespace meld
