#pragma once
/// @file
/// Internals of adapt/refinement.hpp: the reference grid `{-1, 0, 1}^Dim` of the 2^Dim split of a
/// tensor-product cell, the topological names (entity keys) of its points, and the geometric tests
/// of the hanging-node closure.

#include <meld/core/types.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/mesh/mesh.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

namespace meld::detail {

/// Sorted node ids of the corners of an edge (2), face (4) or cell (2^Dim) of a cell, padded with
/// the largest Index: the topological name of the grid point at its centre.
using EntityKey = std::array<Index, 8>;

/// Corner `c` of the tensor-product cell `Cell` as signs: each coordinate -1 or +1.
template <class Cell>
constexpr std::array<int, Cell::dim> corner_signs(int c) {
  const auto x = Cell::corner(c);
  std::array<int, Cell::dim> s{};
  for (std::size_t k = 0; k < s.size(); ++k) s[k] = static_cast<int>(x[k]);
  return s;
}

/// The structured 2^Dim split of the reference cell of `Cell`. Its grid points are
/// `xi in {-1, 0, 1}^Dim`, numbered `g = g_0 + 3 g_1 (+ 9 g_2)` with `xi_k = g_k - 1`; each is the
/// centre of the entity (corner, edge, face or the cell) spanned by the parent corners whose
/// coordinates agree with it wherever `xi_k != 0`.
template <class Cell>
struct SplitPattern {
  static_assert(
      TensorProductCell<Cell>,
      "meld refinement splits a cell into 2^Dim children on the grid {-1, 0, 1}^Dim of its reference "
      "cell: the cell type must model meld::TensorProductCell (quad4, hex8; see "
      "docs/concepts.md#tensorproductcell)");
  static constexpr int dim = Cell::dim;
  static constexpr int corners = Cell::num_corners;
  static constexpr int points = dim == 2 ? 9 : 27;
  std::array<std::array<int, corners>, points> entity{};         ///< local parent corners of each entity
  std::array<int, points> entity_size{};                         ///< 1 corner, 2 edge, 4 face, 2^Dim cell
  std::array<std::array<int, corners>, corners> child_corner{};  ///< [child b][corner a] -> grid point
  /// Face `f` lies at `xi_(face_axis[f]) = 2 face_side[f] - 1`: the children `b` on it have
  /// `(b >> face_axis[f]) & 1 == face_side[f]`.
  std::array<int, Cell::num_faces> face_axis{}, face_side{};
};

template <class Cell>
constexpr SplitPattern<Cell> make_split_pattern() {
  constexpr int Dim = Cell::dim;
  SplitPattern<Cell> p;
  for (int g = 0; g < p.points; ++g) {
    std::array<int, Dim> gk{};
    for (int k = 0, r = g; k < Dim; ++k, r /= 3) gk[static_cast<std::size_t>(k)] = r % 3;
    int n = 0;
    for (int a = 0; a < p.corners; ++a) {
      const auto s = corner_signs<Cell>(a);
      bool spans = true;
      for (int k = 0; k < Dim; ++k) {
        const int gi = gk[static_cast<std::size_t>(k)];
        if (gi != 1 && s[static_cast<std::size_t>(k)] + 1 != gi) spans = false;
      }
      if (spans) p.entity[static_cast<std::size_t>(g)][static_cast<std::size_t>(n++)] = a;
    }
    p.entity_size[static_cast<std::size_t>(g)] = n;
  }
  // Child b occupies the sub-cell at offset b_k = (b >> k) & 1 in each direction, with the corner
  // order of the parent, so its Jacobian has the parent's sign.
  for (int b = 0; b < p.corners; ++b)
    for (int a = 0; a < p.corners; ++a) {
      const auto s = corner_signs<Cell>(a);
      int g = 0;
      for (int k = 0, stride = 1; k < Dim; ++k, stride *= 3)
        g += stride * (((b >> k) & 1) + (s[static_cast<std::size_t>(k)] + 1) / 2);
      p.child_corner[static_cast<std::size_t>(b)][static_cast<std::size_t>(a)] = g;
    }
  // A face's corners share one coordinate, its axis; their sign there is its side.
  for (int f = 0; f < Cell::num_faces; ++f) {
    const auto fc = Cell::face_corners(f);
    for (int k = 0; k < Dim; ++k) {
      const int s0 = corner_signs<Cell>(fc[0])[static_cast<std::size_t>(k)];
      bool shared = true;
      for (int c : fc) shared = shared && corner_signs<Cell>(c)[static_cast<std::size_t>(k)] == s0;
      if (shared) {
        p.face_axis[static_cast<std::size_t>(f)] = k;
        p.face_side[static_cast<std::size_t>(f)] = (s0 + 1) / 2;
      }
    }
  }
  return p;
}

template <class Cell>
inline constexpr SplitPattern<Cell> split_pattern = make_split_pattern<Cell>();

inline std::size_t uz(Index i) { return static_cast<std::size_t>(i); }

/// Key of grid point `g` of a cell with corner ids `c`.
template <class Cell>
EntityKey entity_key(const CornerNodes<Cell>& c, int g) {
  const auto& p = split_pattern<Cell>;
  const int n = p.entity_size[static_cast<std::size_t>(g)];
  EntityKey k;
  k.fill(std::numeric_limits<Index>::max());
  for (int i = 0; i < n; ++i)
    k[static_cast<std::size_t>(i)] =
        c[static_cast<std::size_t>(p.entity[static_cast<std::size_t>(g)][static_cast<std::size_t>(i)])];
  std::sort(k.begin(), k.end());  // the padding stays last
  return k;
}

/// Mean of the `n` corners of an entity, summed in the order of the key (increasing node id), so
/// the cells that share the entity compute the same bits.
template <int Dim>
Vec<Dim> entity_centre(const PointMatrix<Dim>& X, const EntityKey& k, int n) {
  Vec<Dim> s = Vec<Dim>::Zero();
  for (int i = 0; i < n; ++i) s += X.col(k[static_cast<std::size_t>(i)]);
  return s / n;
}

/// Shortest edge of a cell with corner ids `c`.
template <int Dim, class Cell>
double shortest_edge(const PointMatrix<Dim>& X, const CornerNodes<Cell>& c) {
  const auto& p = split_pattern<Cell>;
  double h = std::numeric_limits<double>::infinity();
  for (int g = 0; g < p.points; ++g) {
    if (p.entity_size[static_cast<std::size_t>(g)] != 2) continue;
    const auto& e = p.entity[static_cast<std::size_t>(g)];
    h = std::min(
        h, (X.col(c[static_cast<std::size_t>(e[0])]) - X.col(c[static_cast<std::size_t>(e[1])])).norm());
  }
  return h;
}

// De-duplication tolerance and geometric tests, relative to the size of the cell / segment. The
// nearest other node of a grid point is at least half a (finer) edge away, many orders further.
inline constexpr double coincidence_factor = 1e-7;

/// Does an FE element have an existing node at the midpoint of one of its edges or the centre of
/// one of its faces? `node_at(key, n, centre, tol)` answers for one entity.
template <int Dim, class Cell, class NodeAt>
bool has_midpoint_node(const Mesh<Dim, Cell>& mesh, Index e, NodeAt&& node_at) {
  const auto& p = split_pattern<Cell>;
  const auto& c = mesh.cells[uz(e)];
  const double tol = coincidence_factor * shortest_edge<Dim, Cell>(mesh.nodes, c);
  for (int g = 0; g < p.points; ++g) {
    const int n = p.entity_size[static_cast<std::size_t>(g)];
    if (n == 1 || n == p.corners) continue;
    const EntityKey k = entity_key<Cell>(c, g);
    if (node_at(k, n, entity_centre<Dim>(mesh.nodes, k, n), tol)) return true;
  }
  return false;
}

/// The closure pass: convert every candidate FE element with a node at an edge midpoint or face
/// centre, until none is left. Invariant on return: no candidate still FE has such a node.
/// Conversion adds no node, so the second sweep only confirms.
template <int Dim, class Cell, class NodeAt>
Index close_hanging_nodes(const Mesh<Dim, Cell>& mesh, std::vector<char>& is_efg,
                          const std::vector<Index>& candidates, NodeAt&& node_at) {
  Index converted = 0;
  for (bool changed = true; changed;) {
    changed = false;
    for (Index e : candidates)
      if (!is_efg[uz(e)] && has_midpoint_node<Dim>(mesh, e, node_at)) {
        is_efg[uz(e)] = 1;
        ++converted;
        changed = true;
      }
  }
  return converted;
}

/// FE elements (among the first `n_cells` cells) with a corner flagged in `touched`: the only
/// ones a change at the flagged nodes can leave with a hanging node.
template <int Dim, class Cell>
std::vector<Index> fe_elements_touching(const Mesh<Dim, Cell>& mesh, const std::vector<char>& is_efg,
                                        Index n_cells, const std::vector<char>& touched) {
  std::vector<Index> out;
  for (Index e = 0; e < n_cells; ++e) {
    if (is_efg[uz(e)]) continue;
    for (Index id : mesh.cells[uz(e)])
      if (touched[uz(id)]) {
        out.push_back(e);
        break;
      }
  }
  return out;
}

/// Is `x` on the segment `[A, B]` (within `rel_tol |B - A|`)?
template <int Dim>
bool on_segment(const Vec<Dim>& x, const Vec<Dim>& A, const Vec<Dim>& B, double rel_tol) {
  const Vec<Dim> d = B - A;
  const double L2 = d.squaredNorm();
  if (!(L2 > 0.0)) return false;
  const double t = (x - A).dot(d) / L2, eps = rel_tol;
  if (t < -eps || t > 1.0 + eps) return false;
  return (A + t * d - x).squaredNorm() <= rel_tol * rel_tol * L2;
}

/// Is `x` on the boundary of the cell of type `Cell` with corners `Xe` (strictly inside one of its
/// edges or faces, not at a corner)? Inverts the isoparametric map by Newton's method from the
/// centre; the test on `xi` is that of `[-1, 1]^Dim`.
template <class Cell>
bool strictly_on_cell_boundary(const Eigen::Matrix<double, Cell::dim, Cell::num_corners>& Xe,
                               const Vec<Cell::dim>& x, double size) {
  constexpr int Dim = Cell::dim;
  static_assert(
      TensorProductCell<Cell>,
      "meld::elements_with_hanging_nodes: the boundary test is that of [-1, 1]^Dim: the cell type must "
      "model meld::TensorProductCell (see docs/concepts.md#tensorproductcell)");
  ShapeVector<Cell> N;
  ShapeGradients<Cell> dN;
  Vec<Dim> xi = Vec<Dim>::Zero();
  bool converged = false;
  for (int it = 0; it < 50 && !converged; ++it) {
    Cell::shape(xi, N, dN);
    const Mat<Dim> J = Xe * dN.transpose();
    const double detJ = J.determinant();
    if (!(std::abs(detJ) > 0.0) || !std::isfinite(detJ)) return false;
    const Vec<Dim> dxi = J.inverse() * (x - Xe * N);
    xi += dxi;
    if (!(xi.cwiseAbs().maxCoeff() < 4.0)) return false;  // far outside (or NaN)
    converged = dxi.cwiseAbs().maxCoeff() < 1e-13;
  }
  Cell::shape(xi, N, dN);
  if (!((Xe * N - x).norm() <= 1e-9 * size)) return false;
  constexpr double eps = 1e-8;
  int on = 0;
  for (int k = 0; k < Dim; ++k) {
    const double a = std::abs(xi[k]);
    if (a > 1.0 + eps) return false;
    if (a >= 1.0 - eps) ++on;
  }
  return on >= 1 && on < Dim;
}

}  // namespace meld::detail
