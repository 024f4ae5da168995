#pragma once
/// @file
/// Mesh generators: graded boxes and the two reference geometries of DESIGN.md section 10
/// (the plate with a hole and the footing at the corner of a vertical cut), each with a
/// refinement level that multiplies the divisions in every direction by 2^level.

#include <meld/core/error.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>

#include <array>
#include <cmath>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

namespace meld {

/// `n` intervals from `a` to `b` whose sizes grow geometrically, last / first = `ratio`.
inline std::vector<double> graded_coordinates(double a, double b, int n, double ratio = 1.0) {
  if (n < 1) raise("graded_coordinates: need at least one interval, got ", n);
  if (!(ratio > 0.0)) raise("graded_coordinates: size ratio must be positive, got ", ratio);
  std::vector<double> x(static_cast<std::size_t>(n) + 1);
  const double q = n > 1 ? std::pow(ratio, 1.0 / (n - 1)) : 1.0;
  double sum = 0.0, h = 1.0;
  for (int i = 0; i < n; ++i, h *= q) sum += h;
  x[0] = a;
  h = (b - a) / sum;
  for (int i = 0; i < n; ++i, h *= q) x[static_cast<std::size_t>(i) + 1] = x[static_cast<std::size_t>(i)] + h;
  x.back() = b;
  return x;
}

namespace detail {

inline const char* axis_name(int k) { return k == 0 ? "x" : (k == 1 ? "y" : "z"); }

/// Merge nodes closer than `tol`, renumber cells; keeps the first of each group.
template <int Dim>
void merge_coincident_nodes(Mesh<Dim>& m, double tol) {
  KdTree<Dim> tree(m.nodes);
  std::vector<Index> map(static_cast<std::size_t>(m.num_nodes()), -1);
  std::vector<Neighbour> hits;
  Index next = 0;
  PointMatrix<Dim> kept(Dim, m.num_nodes());
  for (Index i = 0; i < m.num_nodes(); ++i) {
    if (map[static_cast<std::size_t>(i)] >= 0) continue;
    tree.radius_query(m.nodes.col(i), tol, hits);
    for (const auto& h : hits) map[static_cast<std::size_t>(h.index)] = next;
    kept.col(next++) = m.nodes.col(i);
  }
  m.nodes = kept.leftCols(next);
  for (auto& c : m.cells)
    for (auto& id : c) id = map[static_cast<std::size_t>(id)];
}

/// Reverse cells with a negative Jacobian at the centre (a mapping that flips orientation).
template <int Dim>
void orient_cells(Mesh<Dim>& m) {
  for (Index e = 0; e < m.num_cells(); ++e) {
    if (jacobian_determinant<Dim>(m.cell_coordinates(e), Vec<Dim>::Zero()) >= 0.0) continue;
    auto& c = m.cells[static_cast<std::size_t>(e)];
    std::swap(c[1], c[3]);
    if constexpr (Dim == 3) std::swap(c[5], c[7]);
  }
}

/// Append a mapped block: nodes `map(s, t)` at `s = s_i`, `t = t_j`, quad cells between them.
inline void add_mapped_block(Mesh<2>& m, const std::function<Vec<2>(double, double)>& map,
                             const std::vector<double>& s, const std::vector<double>& t) {
  const Index base = m.num_nodes();
  const auto ns = static_cast<Index>(s.size()), nt = static_cast<Index>(t.size());
  m.nodes.conservativeResize(2, base + ns * nt);
  for (Index j = 0; j < nt; ++j)
    for (Index i = 0; i < ns; ++i)
      m.nodes.col(base + j * ns + i) = map(s[static_cast<std::size_t>(i)], t[static_cast<std::size_t>(j)]);
  for (Index j = 0; j + 1 < nt; ++j)
    for (Index i = 0; i + 1 < ns; ++i) {
      const Index a = base + j * ns + i;
      m.cells.push_back({a, a + 1, a + 1 + ns, a + ns});
    }
}

inline std::vector<double> uniform(int n) { return graded_coordinates(0.0, 1.0, n); }

}  // namespace detail

/// Tensor-product mesh on the grid `coords[0] x coords[1] (x coords[2])`. Face sets (and node sets of
/// the same names) `xmin, xmax, ymin, ymax` (and `zmin, zmax`).
template <int Dim>
Mesh<Dim> tensor_mesh(const std::array<std::vector<double>, Dim>& coords) {
  Mesh<Dim> m;
  std::array<Index, Dim> n{};
  Index total = 1;
  for (int k = 0; k < Dim; ++k) {
    n[k] = static_cast<Index>(coords[k].size());
    if (n[k] < 2) raise("tensor_mesh: direction ", detail::axis_name(k), " needs at least 2 coordinates");
    for (Index i = 1; i < n[k]; ++i)
      if (!(coords[k][i] > coords[k][i - 1]))
        raise("tensor_mesh: ", detail::axis_name(k), " coordinates must increase (position ", i, ")");
    total *= n[k];
  }
  m.nodes.resize(Dim, total);
  auto id = [&](Index i, Index j, Index k) { return i + n[0] * (j + n[1] * k); };
  for (Index c = 0; c < total; ++c) {
    Index r = c;
    for (int k = 0; k < Dim; ++k) {
      m.nodes(k, c) = coords[k][static_cast<std::size_t>(r % n[k])];
      r /= n[k];
    }
  }
  if constexpr (Dim == 2) {
    for (Index j = 0; j + 1 < n[1]; ++j)
      for (Index i = 0; i + 1 < n[0]; ++i)
        m.cells.push_back({id(i, j, 0), id(i + 1, j, 0), id(i + 1, j + 1, 0), id(i, j + 1, 0)});
  } else {
    for (Index k = 0; k + 1 < n[2]; ++k)
      for (Index j = 0; j + 1 < n[1]; ++j)
        for (Index i = 0; i + 1 < n[0]; ++i)
          m.cells.push_back({id(i, j, k), id(i + 1, j, k), id(i + 1, j + 1, k), id(i, j + 1, k),
                             id(i, j, k + 1), id(i + 1, j, k + 1), id(i + 1, j + 1, k + 1),
                             id(i, j + 1, k + 1)});
  }
  const auto boundary = boundary_faces(m);
  for (int k = 0; k < Dim; ++k) {
    const double lo = coords[k].front(), hi = coords[k].back(), tol = 1e-12 * (hi - lo);
    add_boundary_set<Dim>(m, std::string(detail::axis_name(k)) + "min", boundary,
                          [&](const Vec<Dim>& X) { return std::abs(X[k] - lo) <= tol; });
    add_boundary_set<Dim>(m, std::string(detail::axis_name(k)) + "max", boundary,
                          [&](const Vec<Dim>& X) { return std::abs(X[k] - hi) <= tol; });
  }
  return m;
}

/// Box `[lo, hi]` with `divisions[k]` cells in direction k, graded geometrically with
/// last / first cell size `ratios[k]`. Face and node sets as in meld::tensor_mesh.
template <int Dim>
Mesh<Dim> box_mesh(const Vec<Dim>& lo, const Vec<Dim>& hi, const std::array<int, Dim>& divisions,
                   const std::array<double, Dim>& ratios = {}) {
  std::array<std::vector<double>, Dim> c;
  for (int k = 0; k < Dim; ++k) {
    if (!(hi[k] > lo[k])) raise("box_mesh: upper corner must exceed lower corner in ", detail::axis_name(k));
    c[k] = graded_coordinates(lo[k], hi[k], divisions[k], ratios[k] > 0.0 ? ratios[k] : 1.0);
  }
  return tensor_mesh<Dim>(c);
}

/// Extrude a quad mesh along z through the given z coordinates into a hex mesh. Each 2D face set
/// becomes the face set of the side faces above it; new face sets `zmin` and `zmax`.
inline Mesh<3> extrude(const Mesh<2>& m2, const std::vector<double>& z) {
  const auto layers = static_cast<Index>(z.size()) - 1;
  if (layers < 1) raise("extrude: need at least two z coordinates");
  Mesh<3> m;
  const Index n2 = m2.num_nodes();
  m.nodes.resize(3, n2 * (layers + 1));
  for (Index k = 0; k <= layers; ++k)
    for (Index i = 0; i < n2; ++i) m.nodes.col(k * n2 + i) << m2.nodes.col(i), z[static_cast<std::size_t>(k)];
  for (Index k = 0; k < layers; ++k)
    for (const auto& q : m2.cells)
      m.cells.push_back({q[0] + k * n2, q[1] + k * n2, q[2] + k * n2, q[3] + k * n2, q[0] + (k + 1) * n2,
                         q[1] + (k + 1) * n2, q[2] + (k + 1) * n2, q[3] + (k + 1) * n2});
  // 2D edge f (x-, x+, y-, y+ of the quad) is the hex face with the same number.
  const Index c2 = m2.num_cells();
  for (const auto& [name, faces] : m2.face_sets) {
    auto& out = m.face_sets[name];
    for (Index k = 0; k < layers; ++k)
      for (const auto& cf : faces) out.push_back({cf.cell + k * c2, cf.face});
    m.node_set_from_faces(name);
  }
  for (Index e = 0; e < c2; ++e) {
    m.face_sets["zmin"].push_back({e, 4});
    m.face_sets["zmax"].push_back({e + (layers - 1) * c2, 5});
  }
  m.node_set_from_faces("zmin");
  m.node_set_from_faces("zmax");
  return m;
}

/// Geometry of the plate-with-hole reference problem (one eighth of the plate, DESIGN 10.1).
struct PlateWithHoleGeometry {
  double width = 1.0;      ///< x extent (half plate width)
  double length = 1.8;     ///< y extent (half plate length)
  double thickness = 0.1;  ///< z extent (half plate thickness)
  double radius = 0.5;     ///< hole radius, hole axis z through the origin
};

/// Divisions of the plate-with-hole mesh as multiples of the level-0 mesh, for meshes between the
/// refinement levels (e.g. `{3, 4}`: 3905 nodes in 3D, about 11,700 DOFs).
struct PlateWithHoleDivisions {
  int in_plane = 1;  ///< multiplies the divisions around the hole (5 + 5), radially (6) and along y (4)
  int layers = 2;    ///< element layers through the half thickness (3D only)
};

/// Quarter plate with a hole in 2D with the given divisions (meld::PlateWithHoleDivisions; `layers`
/// is ignored). Face / node sets as in the refinement-level overload.
inline Mesh<2> plate_with_hole_mesh_2d(const PlateWithHoleDivisions& d, const PlateWithHoleGeometry& g = {}) {
  if (d.in_plane < 1 || d.in_plane > 64)
    raise("plate_with_hole_mesh: in-plane division factor must be 1..64, got ", d.in_plane);
  if (!(g.radius > 0.0 && g.radius < g.width && g.width < g.length))
    raise("plate_with_hole_mesh: need 0 < radius < width < length");
  const int f = d.in_plane;
  const int nc = 5 * f, nr = 6 * f, ny = 4 * f;
  // Radial grading: sizes grow by 1.25 per element at level 0; the same exponential map at every
  // level, so refined meshes nest.
  const double kappa = 6.0 * std::log(1.25);
  std::vector<double> radial(static_cast<std::size_t>(nr) + 1);
  for (int i = 0; i <= nr; ++i)
    radial[static_cast<std::size_t>(i)] = std::expm1(kappa * i / nr) / std::expm1(kappa);
  const double r = g.radius, W = g.width, pi4 = std::numbers::pi / 4;
  Mesh<2> m;
  // Block A: from the arc (0..45 degrees) to the edge x = W (y from 0 to W).
  detail::add_mapped_block(
      m,
      [&](double s, double t) -> Vec<2> {
        const Vec<2> in(r * std::cos(pi4 * s), r * std::sin(pi4 * s)), out(W, W * s);
        return (1 - t) * in + t * out;
      },
      detail::uniform(nc), radial);
  // Block B: from the arc (45..90 degrees) to the line y = W (x from W to 0).
  detail::add_mapped_block(
      m,
      [&](double s, double t) -> Vec<2> {
        const Vec<2> in(r * std::cos(pi4 * (1 + s)), r * std::sin(pi4 * (1 + s))), out(W * (1 - s), W);
        return (1 - t) * in + t * out;
      },
      detail::uniform(nc), radial);
  // Block C: the straight part W <= y <= length.
  detail::add_mapped_block(
      m,
      [&](double s, double t) -> Vec<2> {
        return {W * s, W + (g.length - W) * t};
      },
      detail::uniform(nc), detail::uniform(ny));
  detail::merge_coincident_nodes(m, 1e-9 * g.length);
  detail::orient_cells(m);
  const auto boundary = boundary_faces(m);
  const double tol = 1e-9 * g.length;
  add_boundary_set<2>(m, "symmetry_x", boundary, [&](const Vec<2>& X) { return std::abs(X[0]) <= tol; });
  add_boundary_set<2>(m, "symmetry_y", boundary, [&](const Vec<2>& X) { return std::abs(X[1]) <= tol; });
  add_boundary_set<2>(m, "free_x", boundary, [&](const Vec<2>& X) { return std::abs(X[0] - W) <= tol; });
  add_boundary_set<2>(m, "load", boundary, [&](const Vec<2>& X) { return std::abs(X[1] - g.length) <= tol; });
  add_boundary_set<2>(m, "hole", boundary, [&](const Vec<2>& X) { return std::abs(X.norm() - r) <= tol; });
  return m;
}

/// Quarter plate with a hole in 2D: three mapped blocks, graded towards the hole. Refinement level 0
/// has 10 cells around the hole, 6 radially and 4 in the straight part (101 nodes); each level
/// doubles every division, and the graded coordinates of a level contain those of the coarser one.
/// Face / node sets: `symmetry_x` (x = 0), `symmetry_y` (y = 0), `free_x` (x = width), `load`
/// (y = length), `hole`.
inline Mesh<2> plate_with_hole_mesh_2d(int refine = 0, const PlateWithHoleGeometry& g = {}) {
  if (refine < 0 || refine > 6) raise("plate_with_hole_mesh: refinement level must be 0..6, got ", refine);
  return plate_with_hole_mesh_2d(PlateWithHoleDivisions{.in_plane = 1 << refine}, g);
}

/// One eighth of the plate with a hole in 3D with the given divisions (meld::PlateWithHoleDivisions).
/// Face / node sets as in the refinement-level overload.
inline Mesh<3> plate_with_hole_mesh(const PlateWithHoleDivisions& d, const PlateWithHoleGeometry& g = {}) {
  if (d.layers < 1 || d.layers > 256) raise("plate_with_hole_mesh: layers must be 1..256, got ", d.layers);
  auto m = extrude(plate_with_hole_mesh_2d(d, g), graded_coordinates(0.0, g.thickness, d.layers));
  auto rename = [&](const std::string& from, const std::string& to) {
    m.face_sets[to] = std::move(m.face_sets[from]);
    m.face_sets.erase(from);
    m.node_sets[to] = std::move(m.node_sets[from]);
    m.node_sets.erase(from);
  };
  rename("zmin", "symmetry_z");
  rename("zmax", "top_z");
  return m;
}

/// One eighth of the plate with a hole in 3D (DESIGN 10.1): the 2D quarter plate extruded through
/// the half thickness in 2 * 2^refine layers. Level 0: 303 nodes, 160 hexahedra. Face / node sets of
/// the 2D mesh plus `symmetry_z` (z = 0) and `top_z` (z = thickness).
inline Mesh<3> plate_with_hole_mesh(int refine = 0, const PlateWithHoleGeometry& g = {}) {
  if (refine < 0 || refine > 6) raise("plate_with_hole_mesh: refinement level must be 0..6, got ", refine);
  return plate_with_hole_mesh(PlateWithHoleDivisions{.in_plane = 1 << refine, .layers = 2 << refine}, g);
}

/// Annular sector `a <= r <= b`, `0 <= theta <= angle` in 2D: a mapped mesh with `n_theta` equal
/// angular divisions and `n_r` radial divisions whose sizes grow geometrically outwards, last /
/// first = `radial_ratio` (the thick-walled cylinder). Nodes lie on the circles, so the boundary is
/// polygonal between them. Face / node sets: `inner` (r = a), `outer` (r = b), `theta_min` (the
/// radial edge on the x axis) and `theta_max` (the radial edge at `angle`); for `angle = pi / 2` the
/// latter two are also named `symmetry_y` (y = 0) and `symmetry_x` (x = 0).
inline Mesh<2> ring_sector_mesh_2d(double a, double b, int n_r, int n_theta,
                                   double angle = std::numbers::pi / 2, double radial_ratio = 1.0) {
  if (!(a > 0.0 && b > a)) raise("ring_sector_mesh_2d: need 0 < a < b, got a = ", a, ", b = ", b);
  if (n_r < 1 || n_theta < 1) raise("ring_sector_mesh_2d: need at least one division in r and theta");
  if (!(angle > 0.0 && angle < 2.0 * std::numbers::pi))
    raise("ring_sector_mesh_2d: the angle must lie in (0, 2 pi), got ", angle);
  Mesh<2> m;
  detail::add_mapped_block(
      m, [&](double r, double t) -> Vec<2> { return r * Vec<2>(std::cos(t * angle), std::sin(t * angle)); },
      graded_coordinates(a, b, n_r, radial_ratio), detail::uniform(n_theta));
  const auto boundary = boundary_faces(m);
  const double tol = 1e-9 * b;
  const Vec<2> end(std::cos(angle), std::sin(angle));
  auto on_radial_line = [&](const Vec<2>& X, const Vec<2>& dir) {
    return std::abs(dir[0] * X[1] - dir[1] * X[0]) <= tol && X.dot(dir) > 0.0;
  };
  add_boundary_set<2>(m, "inner", boundary, [&](const Vec<2>& X) { return std::abs(X.norm() - a) <= tol; });
  add_boundary_set<2>(m, "outer", boundary, [&](const Vec<2>& X) { return std::abs(X.norm() - b) <= tol; });
  add_boundary_set<2>(m, "theta_min", boundary,
                      [&](const Vec<2>& X) { return on_radial_line(X, Vec<2>(1.0, 0.0)); });
  add_boundary_set<2>(m, "theta_max", boundary, [&](const Vec<2>& X) { return on_radial_line(X, end); });
  if (std::abs(angle - std::numbers::pi / 2) <= 1e-12) {
    m.face_sets["symmetry_y"] = m.face_sets["theta_min"];
    m.node_sets["symmetry_y"] = m.node_sets["theta_min"];
    m.face_sets["symmetry_x"] = m.face_sets["theta_max"];
    m.node_sets["symmetry_x"] = m.node_sets["theta_max"];
  }
  return m;
}

/// Soil block of the footing problem (DESIGN 10.2): `0 <= x, y <= size`, `-size <= z <= 0`, a uniform
/// grid of `cells` cells per direction. The footing edge `x = footing_width` (and `y`) must be a grid
/// line. Face / node sets: `cut_x` (x = 0), `cut_y` (y = 0), `roller_x` (x = size), `roller_y`
/// (y = size), `base` (z = -size), `surface` (z = 0), and the node set `footing`: surface nodes with
/// x <= footing_width and y <= footing_width.
inline Mesh<3> footing_mesh_cells(int cells, double size = 4.0, double footing_width = 1.0) {
  if (cells < 1 || cells > 512) raise("footing_mesh: cells per direction must be 1..512, got ", cells);
  if (!(size > 0.0 && footing_width > 0.0 && footing_width < size))
    raise("footing_mesh: need 0 < footing width < size, got ", footing_width, " and ", size);
  const double lines = footing_width / size * cells;
  if (std::abs(lines - std::round(lines)) > 1e-9 * cells)
    raise("footing_mesh: the footing edge x = ", footing_width, " is not a grid line of ", cells,
          " cells over ", size, " (cells must be a multiple of ", size / footing_width, ")");
  auto m = box_mesh<3>(Vec<3>(0, 0, -size), Vec<3>(size, size, 0), {cells, cells, cells});
  const std::pair<const char*, const char*> names[] = {{"xmin", "cut_x"},    {"ymin", "cut_y"},
                                                       {"xmax", "roller_x"}, {"ymax", "roller_y"},
                                                       {"zmin", "base"},     {"zmax", "surface"}};
  for (const auto& [from, to] : names) {
    m.face_sets[to] = std::move(m.face_sets[from]);
    m.face_sets.erase(from);
    m.node_sets[to] = std::move(m.node_sets[from]);
    m.node_sets.erase(from);
  }
  const double tol = 1e-9 * size;
  auto& footing = m.node_sets["footing"];
  for (Index i : m.node_sets["surface"])
    if (m.nodes(0, i) <= footing_width + tol && m.nodes(1, i) <= footing_width + tol) footing.push_back(i);
  return m;
}

/// The footing block at refinement level `refine`: 8 * 2^refine cells per direction (level 0: 729
/// nodes); see meld::footing_mesh_cells.
inline Mesh<3> footing_mesh(int refine = 0, double size = 4.0, double footing_width = 1.0) {
  if (refine < 0 || refine > 5) raise("footing_mesh: refinement level must be 0..5, got ", refine);
  return footing_mesh_cells(8 << refine, size, footing_width);
}

}  // namespace meld
