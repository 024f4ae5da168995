// Refinement of EFG background cells with hanging-node closure (adapt/refinement.hpp).
//
// Expectations are computed independently of the implementation: node counts by merging, with a
// tolerance, the old nodes and the images of the reference grid {-1, 0, 1}^Dim of every refined
// cell under its isoparametric map; volumes and face areas by Gauss quadrature; hanging nodes by
// the general geometric check; set membership from the coordinates.

#include <meld/adapt/refinement.hpp>
#include <meld/fe/gauss.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>

#include <doctest/doctest.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace {

using meld::Index;
using meld::Mesh;
template <int Dim>
using CellMatrix = Eigen::Matrix<double, Dim, meld::corners_per_cell<Dim>>;

std::size_t uz(Index i) { return static_cast<std::size_t>(i); }

template <int Dim>
double cell_volume(const Mesh<Dim>& m, Index e) {
  const meld::TensorGauss<Dim> g(2);  // det J of a (tri)linear map has degree <= Dim - 1 per variable
  const auto Xe = m.cell_coordinates(e);
  double v = 0.0;
  for (int q = 0; q < g.size(); ++q)
    v += g.weights[uz(q)] * meld::jacobian_determinant<Dim>(Xe, g.points[uz(q)]);
  return v;
}

template <int Dim>
double total_volume(const Mesh<Dim>& m) {
  double v = 0.0;
  for (Index e = 0; e < m.num_cells(); ++e) v += cell_volume(m, e);
  return v;
}

/// Image of the reference point `xi` under the isoparametric map of the cell with corners `Xe`.
template <int Dim>
meld::Vec<Dim> map_point(const CellMatrix<Dim>& Xe, const meld::Vec<Dim>& xi) {
  Eigen::Matrix<double, meld::corners_per_cell<Dim>, 1> N;
  CellMatrix<Dim> dN;
  meld::reference_shape<Dim>(xi, N, dN);
  return Xe * N;
}

/// The 3^Dim points of the reference grid, xi_k in {-1, 0, 1}, numbered g_0 + 3 g_1 + 9 g_2.
template <int Dim>
std::vector<meld::Vec<Dim>> reference_grid() {
  std::vector<meld::Vec<Dim>> out;
  const int n = Dim == 2 ? 9 : 27;
  for (int g = 0; g < n; ++g) {
    meld::Vec<Dim> xi;
    for (int k = 0, r = g; k < Dim; ++k, r /= 3) xi[k] = r % 3 - 1.0;
    out.push_back(xi);
  }
  return out;
}

/// Number of clusters of points closer than `tol` (greedy, with a kd-tree).
template <int Dim>
Index count_distinct(const meld::PointMatrix<Dim>& X, double tol) {
  const meld::KdTree<Dim> tree(X);
  std::vector<char> seen(uz(X.cols()), 0);
  std::vector<meld::Neighbour> hits;
  Index n = 0;
  for (Index i = 0; i < X.cols(); ++i) {
    if (seen[uz(i)]) continue;
    ++n;
    tree.radius_query(X.col(i), tol, hits);
    for (const auto& h : hits) seen[uz(h.index)] = 1;
  }
  return n;
}

/// Nodes the refinement of `cells` must add to `m`: distinct grid images not at an old node.
template <int Dim>
Index expected_new_nodes(const Mesh<Dim>& m, const std::vector<Index>& cells, double tol) {
  const auto grid = reference_grid<Dim>();
  meld::PointMatrix<Dim> X(Dim, m.num_nodes() + static_cast<Index>(cells.size() * grid.size()));
  X.leftCols(m.num_nodes()) = m.nodes;
  Index k = m.num_nodes();
  for (Index e : cells) {
    const auto Xe = m.cell_coordinates(e);
    for (const auto& xi : grid) X.col(k++) = map_point<Dim>(Xe, xi);
  }
  return count_distinct<Dim>(X, tol) - m.num_nodes();
}

template <int Dim>
double min_node_distance(const Mesh<Dim>& m) {
  const meld::KdTree<Dim> tree(m.nodes);
  std::vector<meld::Neighbour> hits;
  double d2 = 1e300;
  for (Index i = 0; i < m.num_nodes(); ++i) {
    tree.nearest(m.nodes.col(i), 2, hits);
    for (const auto& h : hits)
      if (h.index != i) d2 = std::min(d2, h.dist2);
  }
  return std::sqrt(d2);
}

template <int Dim>
double shortest_edge(const Mesh<Dim>& m) {
  double h = 1e300;
  for (Index e = 0; e < m.num_cells(); ++e) {
    const auto Xe = m.cell_coordinates(e);
    for (int a = 0; a < meld::corners_per_cell<Dim>; ++a)
      for (int b = 0; b < a; ++b) h = std::min(h, (Xe.col(a) - Xe.col(b)).norm());
  }
  return h;
}

/// Box mesh with unit-free cells of size `h`, interior nodes moved by up to 15 % of `h` so that
/// the cells are not parallelograms (the isoparametric positions matter).
template <int Dim>
Mesh<Dim> distorted_box(int n, double h) {
  std::array<int, Dim> div;
  div.fill(n);
  auto m = meld::box_mesh<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Constant(n * h), div);
  for (Index i = 0; i < m.num_nodes(); ++i) {
    bool interior = true;
    for (int k = 0; k < Dim; ++k) interior = interior && m.nodes(k, i) > 1e-9 && m.nodes(k, i) < n * h - 1e-9;
    if (!interior) continue;
    for (int k = 0; k < Dim; ++k)
      m.nodes(k, i) += 0.15 * h * std::sin(1.7 * static_cast<double>(i) + 2.3 * k);
  }
  m.validate();
  return m;
}

/// The edges of a cell as sorted pairs of node ids: corners whose reference coordinates differ in
/// exactly one direction.
template <int Dim>
std::vector<std::pair<Index, Index>> cell_edges(const meld::CellNodes<Dim>& c) {
  std::vector<std::pair<Index, Index>> out;
  for (int a = 0; a < meld::corners_per_cell<Dim>; ++a)
    for (int b = a + 1; b < meld::corners_per_cell<Dim>; ++b) {
      const auto sa = meld::reference_corner<Dim>(a), sb = meld::reference_corner<Dim>(b);
      int differ = 0;
      for (int k = 0; k < Dim; ++k) differ += sa[uz(k)] != sb[uz(k)];
      if (differ == 1) out.push_back(std::minmax(c[uz(a)], c[uz(b)]));
    }
  return out;
}

template <int Dim>
Index box_cell(int n, int i, int j, int k = 0) {
  return Dim == 2 ? i + n * j : i + n * (j + n * k);
}

/// Everything one refinement call must satisfy. `before`, `efg_before`, `levels_before` are the
/// state before the call, `marked` the cells expected to be refined. Returns the number of FE
/// elements the refinement left with a hanging node (the ones the closure had to convert).
template <int Dim>
Index check_refinement(const Mesh<Dim>& before, const std::vector<char>& efg_before,
                       const std::vector<int>& levels_before, const Mesh<Dim>& after,
                       const std::vector<char>& efg_after, const std::vector<int>& levels_after,
                       std::vector<Index> marked, const meld::RefinementReport& rep) {
  constexpr int nc = meld::corners_per_cell<Dim>;
  std::sort(marked.begin(), marked.end());
  marked.erase(std::unique(marked.begin(), marked.end()), marked.end());
  const Index cells0 = before.num_cells(), nodes0 = before.num_nodes();
  const double h = shortest_edge(before), tol = 1e-6 * h;

  CHECK_NOTHROW(after.validate());
  CHECK(rep.cells_refined == static_cast<Index>(marked.size()));
  const Index expected = expected_new_nodes<Dim>(before, marked, tol);
  CHECK(after.num_nodes() == nodes0 + expected);
  CHECK(rep.nodes_added == expected);
  CHECK(after.nodes.leftCols(nodes0) == before.nodes);  // old nodes keep ids and positions
  CHECK(min_node_distance(after) >
        0.2 * h / (1 << *std::max_element(levels_after.begin(), levels_after.end())));

  // Cells, parents, levels, zones, ids.
  REQUIRE(after.num_cells() == cells0 + (nc - 1) * static_cast<Index>(marked.size()));
  REQUIRE(rep.parent.size() == uz(after.num_cells()));
  REQUIRE(efg_after.size() == uz(after.num_cells()));
  REQUIRE(levels_after.size() == uz(after.num_cells()));
  std::map<Index, std::vector<Index>> kids;  // parent -> its cells after the call, child 0 first
  for (Index e = 0; e < after.num_cells(); ++e) {
    const Index p = rep.parent[uz(e)];
    if (e < cells0) {
      CHECK(p == e);
    } else {
      CHECK(std::binary_search(marked.begin(), marked.end(), p));
      CHECK(efg_after[uz(e)] == 1);
    }
    if (std::binary_search(marked.begin(), marked.end(), p)) kids[p].push_back(e);
    const bool split = std::binary_search(marked.begin(), marked.end(), p);
    CHECK(levels_after[uz(e)] == levels_before[uz(p)] + (split ? 1 : 0));
  }
  if (!before.cell_ids.empty()) {
    const Index top = *std::max_element(before.cell_ids.begin(), before.cell_ids.end());
    REQUIRE(after.cell_ids.size() == uz(after.num_cells()));
    for (Index e = cells0; e < after.num_cells(); ++e) CHECK(after.cell_ids[uz(e)] == top + 1 + (e - cells0));
    for (Index e = 0; e < cells0; ++e) CHECK(after.cell_ids[uz(e)] == before.cell_ids[uz(e)]);
  }

  // Each parent is split into the 2^Dim sub-cells of its reference grid, same corner order,
  // volumes adding up.
  const auto grid = reference_grid<Dim>();
  for (const auto& [p, cs] : kids) {
    REQUIRE(cs.size() == uz(nc));
    CHECK(cs[0] == p);
    const auto Xp = before.cell_coordinates(p);
    std::vector<meld::Vec<Dim>> G;
    for (const auto& xi : grid) G.push_back(map_point<Dim>(Xp, xi));
    std::set<int> offsets;
    double v = 0.0;
    for (std::size_t c = 0; c < cs.size(); ++c) {
      const auto Xc = after.cell_coordinates(cs[c]);
      v += cell_volume(after, cs[c]);
      // Grid point of corner 0 gives the offset; every corner must sit at offset + its own corner.
      int off = -1;
      for (int g = 0; g < static_cast<int>(G.size()); ++g)
        if ((G[uz(g)] - Xc.col(0)).norm() < tol) off = g;
      REQUIRE(off >= 0);
      offsets.insert(off);
      for (int a = 0; a < nc; ++a) {
        const auto s = meld::reference_corner<Dim>(a);
        int g = off;
        for (int k = 0, stride = 1; k < Dim; ++k, stride *= 3) g += stride * (s[uz(k)] + 1) / 2;
        CHECK((G[uz(g)] - Xc.col(a)).norm() < tol);
      }
      if (c == 0) CHECK(off == 0);
    }
    CHECK(offsets.size() == uz(nc));
    CHECK(v == doctest::Approx(cell_volume(before, p)).epsilon(1e-12));
  }
  CHECK(total_volume(after) == doctest::Approx(total_volume(before)).epsilon(1e-12));
  for (Index e = 0; e < cells0; ++e)
    if (!kids.count(e)) CHECK(after.cells[uz(e)] == before.cells[uz(e)]);

  // Closure: no FE element with a hanging node is left, and exactly the FE elements the new nodes
  // hang on were converted (flags before the call, children EFG).
  CHECK(meld::elements_with_hanging_nodes<Dim>(after, efg_after).empty());
  std::vector<char> unclosed = efg_before;
  unclosed.resize(uz(after.num_cells()), 1);
  const auto hanging = meld::elements_with_hanging_nodes<Dim>(after, unclosed);
  std::vector<Index> converted;
  for (Index e = 0; e < cells0; ++e)
    if (!efg_before[uz(e)] && efg_after[uz(e)]) converted.push_back(e);
  CHECK(converted == hanging);
  CHECK(rep.cells_converted == static_cast<Index>(converted.size()));
  // Independent of that check (topology only): no element still FE shares an edge with a refined cell.
  std::set<std::pair<Index, Index>> split_edges;
  for (Index p : marked)
    for (const auto& [a, b] : cell_edges<Dim>(before.cells[uz(p)])) split_edges.insert({a, b});
  for (Index e = 0; e < cells0; ++e) {
    if (efg_after[uz(e)]) continue;
    for (const auto& ab : cell_edges<Dim>(after.cells[uz(e)])) CHECK(split_edges.count(ab) == 0);
  }
  CHECK(rep.skipped_level == 0);
  CHECK(rep.skipped_nodes == 0);
  return static_cast<Index>(hanging.size());
}

/// A mesh with its zones and levels, refined call after call and checked after each call.
template <int Dim>
struct Stage {
  Mesh<Dim> mesh;
  std::vector<char> efg;
  std::vector<int> levels;
  Index last_hanging = 0;
  meld::RefinementReport last;

  /// Refine `cells`; checks and returns the report.
  const meld::RefinementReport& refine(const std::vector<Index>& cells) {
    const Mesh<Dim> m0 = mesh;
    const auto efg0 = efg;
    const auto lev0 = levels;
    last = meld::refine_cells<Dim>(mesh, efg, levels, cells);
    last_hanging = check_refinement<Dim>(m0, efg0, lev0, mesh, efg, levels, cells, last);
    return last;
  }
};

/// `n^Dim` distorted box of cells 0.5; the cells with i < n / 2 are EFG.
template <int Dim>
Stage<Dim> half_efg_box(int n) {
  Stage<Dim> s{distorted_box<Dim>(n, 0.5), {}, {}, 0, {}};
  s.efg.assign(uz(s.mesh.num_cells()), 0);
  s.levels.assign(uz(s.mesh.num_cells()), 0);
  for (Index e = 0; e < s.mesh.num_cells(); ++e)
    if (e % n < n / 2) s.efg[uz(e)] = 1;
  return s;
}

template <int Dim>
double face_area(const Mesh<Dim>& m, const meld::CellFace& cf) {
  const auto fc = meld::face_corners<Dim>(cf.face);
  const auto& c = m.cells[uz(cf.cell)];
  if constexpr (Dim == 2) {
    return (m.nodes.col(c[uz(fc[0])]) - m.nodes.col(c[uz(fc[1])])).norm();
  } else {
    // Bilinear patch, 2 x 2 Gauss: exact for planar faces (all faces of these meshes are planar).
    const meld::TensorGauss<2> g(2);
    double A = 0.0;
    const meld::Vec<3> P0 = m.nodes.col(c[uz(fc[0])]), P1 = m.nodes.col(c[uz(fc[1])]),
                       P2 = m.nodes.col(c[uz(fc[2])]), P3 = m.nodes.col(c[uz(fc[3])]);
    for (int q = 0; q < g.size(); ++q) {
      const double u = g.points[uz(q)][0], v = g.points[uz(q)][1];
      const meld::Vec<3> du = 0.25 * ((1 - v) * (P1 - P0) + (1 + v) * (P2 - P3));
      const meld::Vec<3> dv = 0.25 * ((1 - u) * (P3 - P0) + (1 + u) * (P2 - P1));
      A += g.weights[uz(q)] * du.cross(dv).norm();
    }
    return A;
  }
}

template <int Dim>
std::map<std::string, double> face_set_areas(const Mesh<Dim>& m) {
  std::map<std::string, double> out;
  for (const auto& [name, faces] : m.face_sets) {
    double a = 0.0;
    for (const auto& cf : faces) a += face_area(m, cf);
    out[name] = a;
  }
  return out;
}

/// Cells with a face in face set `name`, sorted and unique.
template <int Dim>
std::vector<Index> cells_on(const Mesh<Dim>& m, const std::string& name) {
  std::vector<Index> out;
  for (const auto& cf : m.face_set(name)) out.push_back(cf.cell);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

/// After refining: every face-set-backed node set is the node set of its (split) faces, each
/// face of the set was split into 2^(Dim-1) faces, and the areas are unchanged.
template <int Dim>
void check_face_sets(const Mesh<Dim>& before, const Mesh<Dim>& after, const std::vector<Index>& refined) {
  const auto a0 = face_set_areas(before), a1 = face_set_areas(after);
  for (const auto& [name, faces] : before.face_sets) {
    CAPTURE(name);
    CHECK(a1.at(name) == doctest::Approx(a0.at(name)).epsilon(1e-12));
    std::size_t split = 0;
    for (const auto& cf : faces) split += std::binary_search(refined.begin(), refined.end(), cf.cell);
    CHECK(after.face_set(name).size() == faces.size() + split * ((1u << (Dim - 1)) - 1));
    if (after.node_sets.count(name)) CHECK(after.node_set(name) == after.face_set_nodes(name));
    // No face listed twice.
    std::set<meld::CellFace> unique(after.face_set(name).begin(), after.face_set(name).end());
    CHECK(unique.size() == after.face_set(name).size());
  }
  for (const auto& [name, ids] : after.node_sets) {
    CAPTURE(name);
    CHECK(std::is_sorted(ids.begin(), ids.end()));
    CHECK(std::adjacent_find(ids.begin(), ids.end()) == ids.end());
  }
}

/// New nodes on the plane X_k = value are exactly the new nodes of node set `name`.
template <int Dim>
void check_plane_set(const Mesh<Dim>& after, Index nodes0, const std::string& name, int k, double value) {
  CAPTURE(name);
  const auto& set = after.node_set(name);
  Index on_plane = 0;
  for (Index i = nodes0; i < after.num_nodes(); ++i) {
    const bool on = std::abs(after.nodes(k, i) - value) < 1e-9;
    on_plane += on;
    CHECK(on == std::binary_search(set.begin(), set.end(), i));
  }
  CHECK(on_plane > 0);
}

}  // namespace

TEST_CASE_TEMPLATE(
    "refine_cells splits a block of EFG cells; the FE neighbours sharing an edge or face are closed", D,
    std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = D::value;
  auto s = half_efg_box<Dim>(Dim == 2 ? 6 : 4);
  const int n = Dim == 2 ? 6 : 4;
  std::vector<Index> block;
  if constexpr (Dim == 2) {
    for (int j = 2; j <= 3; ++j)
      for (int i = 1; i <= 2; ++i) block.push_back(box_cell<2>(n, i, j));
  } else {
    for (int k = 1; k <= 2; ++k)
      for (int j = 1; j <= 2; ++j)
        for (int i = 0; i <= 1; ++i) block.push_back(box_cell<3>(n, i, j, k));
  }
  const auto& rep = s.refine(block);
  // 2 x 2 block: 5 x 5 - 3 x 3 grid points; 2 x 2 x 2: 5^3 - 3^3.
  CHECK(rep.nodes_added == (Dim == 2 ? 16 : 98));
  // 2D: the two FE cells across x = 1.5; 3D: 4 across the face x = 1 and 8 sharing one of its edges.
  CHECK(rep.cells_converted == (Dim == 2 ? 2 : 12));
  CHECK(s.last_hanging == rep.cells_converted);
}

TEST_CASE_TEMPLATE("refine_cells on a checkerboard of EFG cells de-duplicates the nodes of shared edges", D,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = D::value;
  const int n = Dim == 2 ? 6 : 4;
  auto s = half_efg_box<Dim>(n);
  std::vector<Index> board;
  for (Index e = 0; e < s.mesh.num_cells(); ++e) {
    const int i = static_cast<int>(e % n), j = static_cast<int>((e / n) % n),
              k = static_cast<int>(e / (n * n));
    if (s.efg[uz(e)] && (i + j + (Dim == 3 ? k : 0)) % 2 == 0) board.push_back(e);
  }
  const auto& rep = s.refine(board);
  if constexpr (Dim == 2) {
    // 9 cells sharing corners only: 5 new nodes each; 3 FE cells across x = 1.5.
    CHECK(board.size() == 9);
    CHECK(rep.nodes_added == 45);
    CHECK(rep.cells_converted == 3);
  } else {
    // 16 cells; diagonal neighbours in a plane share an edge (its midpoint is counted once):
    // 16 * 19 - 42 shared edges (18 in the planes x = const, 12 in each of y, z = const).
    CHECK(board.size() == 16);
    CHECK(rep.nodes_added == 16 * 19 - 42);
    CHECK(rep.cells_converted > 0);
  }
}

TEST_CASE_TEMPLATE("refine_cells on a single cell, then on its first child again, reaches level 2", D,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = D::value;
  const int n = Dim == 2 ? 6 : 4;
  auto s = half_efg_box<Dim>(n);
  const Index c = Dim == 2 ? box_cell<2>(n, 2, 3) : box_cell<3>(n, 1, 1, 2);
  const Index cells0 = s.mesh.num_cells();
  auto rep = s.refine({c});
  CHECK(rep.nodes_added == (Dim == 2 ? 5 : 19));
  CHECK(rep.cells_converted == (Dim == 2 ? 1 : 1 + 4));  // 3D: the face neighbour and 4 edge neighbours
  CHECK(s.levels[uz(c)] == 1);
  CHECK(s.efg[uz(c)] == 1);

  // Child 0 (at the parent's corner 0) keeps the index: refine it again.
  rep = s.refine({c});
  CHECK(rep.nodes_added == (Dim == 2 ? 5 : 19));  // every grid point of child 0 is new
  CHECK(rep.cells_converted == 0);                // its neighbours across the parent's faces are EFG
  CHECK(s.levels[uz(c)] == 2);
  const Index grandchildren = meld::corners_per_cell<Dim> - 1;
  CHECK(s.mesh.num_cells() == cells0 + 2 * grandchildren);
  for (Index e = s.mesh.num_cells() - grandchildren; e < s.mesh.num_cells(); ++e) {
    CHECK(s.levels[uz(e)] == 2);
    CHECK(s.last.parent[uz(e)] == c);
  }
  for (Index e = cells0; e < cells0 + grandchildren; ++e) CHECK(s.levels[uz(e)] == 1);
}

TEST_CASE_TEMPLATE(
    "refine_cells on neighbouring cells in one call and in successive calls shares their nodes", D,
    std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = D::value;
  const int n = Dim == 2 ? 6 : 4;
  const Index a = Dim == 2 ? box_cell<2>(n, 1, 2) : box_cell<3>(n, 0, 1, 1);
  const Index b = a + 1;  // its neighbour along x, on the FE boundary
  const Index single = Dim == 2 ? 5 : 19, shared = Dim == 2 ? 1 : 5;  // the common edge (face and 4 edges)

  SUBCASE("same call") {
    auto s = half_efg_box<Dim>(n);
    const auto& rep = s.refine({b, a});
    CHECK(rep.nodes_added == 2 * single - shared);
  }
  SUBCASE("successive calls") {
    auto s = half_efg_box<Dim>(n);
    CHECK(s.refine({a}).nodes_added == single);
    CHECK(s.refine({b}).nodes_added == single - shared);  // found among the nodes of the first call
  }
  SUBCASE("a cell converted by the closure, refined in the next call") {
    auto s = half_efg_box<Dim>(n);
    const Index fe = b + 1;
    REQUIRE(s.efg[uz(fe)] == 0);
    const auto& rep = s.refine({b});
    CHECK(rep.cells_converted >= 1);
    CHECK(s.last_hanging == rep.cells_converted);
    CHECK(s.efg[uz(fe)] == 1);
    CHECK(s.refine({fe}).nodes_added == single - shared);
    CHECK(s.last.cells_converted >= 1);  // its FE neighbour further along x
  }
}

TEST_CASE("refine_cells keeps cell ids, cell sets and marked duplicates consistent") {
  auto s = half_efg_box<2>(4);
  for (Index e = 0; e < s.mesh.num_cells(); ++e) s.mesh.cell_ids.push_back(100 + 3 * e);
  s.mesh.cell_sets["left"] = {0, 4, 8};
  s.mesh.cell_sets["other"] = {2, 3};
  const Index cells0 = s.mesh.num_cells();
  const auto& rep = s.refine({4, 0, 4});  // duplicates are ignored
  CHECK(rep.cells_refined == 2);
  // cell ids continue after the largest one (100 + 3 * 15 = 145)
  CHECK(s.mesh.cell_ids[uz(cells0)] == 146);
  CHECK(s.mesh.cell_ids.back() == 151);
  std::vector<Index> left{0, 4, 8};
  for (Index e = cells0; e < s.mesh.num_cells(); ++e) left.push_back(e);
  CHECK(s.mesh.cell_sets["left"] == left);
  CHECK(s.mesh.cell_sets["other"] == std::vector<Index>{2, 3});
}

TEST_CASE("refine_cells on the 3D plate with a hole: new nodes join the node sets of the faces they lie on") {
  auto m = meld::plate_with_hole_mesh(0);
  const auto m0 = m;
  std::vector<char> efg(uz(m.num_cells()), 0);
  std::vector<int> levels(uz(m.num_cells()), 0);
  auto marked = cells_on(m, "load");
  const auto hole = cells_on(m, "hole");
  marked.insert(marked.end(), hole.begin(), hole.end());
  std::sort(marked.begin(), marked.end());
  for (Index e : marked) efg[uz(e)] = 1;
  const auto efg0 = efg;
  const auto levels0 = levels;
  CHECK(marked.size() == 30);  // 5 x 2 cells under the load, 10 x 2 around the hole
  const auto rep = meld::refine_cells<3>(m, efg, levels, marked);
  check_refinement<3>(m0, efg0, levels0, m, efg, levels, marked, rep);
  check_face_sets<3>(m0, m, marked);
  const Index n0 = m0.num_nodes();
  check_plane_set<3>(m, n0, "load", 1, 1.8);
  check_plane_set<3>(m, n0, "symmetry_x", 0, 0.0);
  check_plane_set<3>(m, n0, "symmetry_y", 1, 0.0);
  check_plane_set<3>(m, n0, "symmetry_z", 2, 0.0);
  check_plane_set<3>(m, n0, "top_z", 2, 0.1);
  check_plane_set<3>(m, n0, "free_x", 0, 1.0);
  // Hole faces are flat between nodes on the circle: their new nodes lie within r of the axis,
  // every other node beyond it.
  const auto& hs = m.node_set("hole");
  Index on_hole = 0;
  for (Index i = n0; i < m.num_nodes(); ++i) {
    const bool in = m.nodes.col(i).head<2>().norm() < 0.5 + 1e-9;
    on_hole += in;
    CHECK(in == std::binary_search(hs.begin(), hs.end(), i));
  }
  // 10 x 2 hole faces split into 4: a 21 x 5 grid on the hole surface instead of 11 x 3.
  CHECK(on_hole == 21 * 5 - 11 * 3);
  // The load face: 5 x 2 faces, a 11 x 5 grid instead of 6 x 3.
  CHECK(m.node_set("load").size() == 11 * 5);
}

TEST_CASE("refine_cells on the 2D plate with a hole: loaded and symmetry edges") {
  auto m = meld::plate_with_hole_mesh_2d(0);
  const auto m0 = m;
  std::vector<char> efg(uz(m.num_cells()), 1);
  std::vector<int> levels(uz(m.num_cells()), 0);
  auto marked = cells_on(m, "load");
  const auto sx = cells_on(m, "symmetry_x");
  marked.insert(marked.end(), sx.begin(), sx.end());
  std::sort(marked.begin(), marked.end());
  marked.erase(std::unique(marked.begin(), marked.end()), marked.end());
  const auto rep = meld::refine_cells<2>(m, efg, levels, marked);
  check_refinement<2>(m0, std::vector<char>(uz(m0.num_cells()), 1), std::vector<int>(uz(m0.num_cells()), 0),
                      m, efg, levels, marked, rep);
  check_face_sets<2>(m0, m, marked);
  check_plane_set<2>(m, m0.num_nodes(), "load", 1, 1.8);
  check_plane_set<2>(m, m0.num_nodes(), "symmetry_x", 0, 0.0);
  CHECK(m.node_set("load").size() == 11);  // 5 edges split in two
}

TEST_CASE("refine_cells on the footing: the footing node set gets the new surface nodes with x, y <= 1") {
  auto m = meld::footing_mesh(0);
  REQUIRE(m.face_sets.count("footing") == 0);  // a node set without a face set
  std::vector<char> efg(uz(m.num_cells()), 0);
  std::vector<int> levels(uz(m.num_cells()), 0);
  for (Index e = 0; e < m.num_cells(); ++e) {
    const auto c = m.centroid(e);
    if (c[0] < 2 && c[1] < 2 && c[2] > -2) efg[uz(e)] = 1;
  }
  m.cell_sets["near_footing"] = {};
  // The 3 x 3 top cells at the corner: 0 <= x, y <= 1.5, -0.5 <= z <= 0.
  std::vector<Index> top;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) top.push_back(box_cell<3>(8, i, j, 7));
  m.cell_sets["near_footing"] = top;
  auto footing_by_position = [](const Mesh<3>& mm) {
    std::vector<Index> out;
    for (Index i = 0; i < mm.num_nodes(); ++i)
      if (std::abs(mm.nodes(2, i)) < 1e-9 && mm.nodes(0, i) <= 1 + 1e-9 && mm.nodes(1, i) <= 1 + 1e-9)
        out.push_back(i);
    return out;
  };
  REQUIRE(m.node_set("footing") == footing_by_position(m));

  auto call = [&](const std::vector<Index>& marked) {
    const auto m0 = m;
    const auto efg0 = efg;
    const auto levels0 = levels;
    const auto rep = meld::refine_cells<3>(m, efg, levels, marked);
    check_refinement<3>(m0, efg0, levels0, m, efg, levels, marked, rep);
    auto sorted = marked;
    std::sort(sorted.begin(), sorted.end());
    check_face_sets<3>(m0, m, sorted);
    check_plane_set<3>(m, m0.num_nodes(), "surface", 2, 0.0);
    check_plane_set<3>(m, m0.num_nodes(), "cut_x", 0, 0.0);
    check_plane_set<3>(m, m0.num_nodes(), "cut_y", 1, 0.0);
    CHECK(m.node_set("footing") == footing_by_position(m));
    return m0.num_nodes();
  };
  const auto footing0 = m.node_set("footing").size();
  const Index n0 = call(top);
  // Surface grid over [0, 1.5]^2: 7 x 7 instead of 4 x 4; under the footing 5 x 5 instead of 3 x 3.
  Index surface_new = 0;
  for (Index i = n0; i < m.num_nodes(); ++i) surface_new += std::abs(m.nodes(2, i)) < 1e-9;
  CHECK(surface_new == 49 - 16);
  CHECK(m.node_set("footing").size() == footing0 + 25 - 9);
  // Children join the cell set of their parent.
  CHECK(m.cell_sets["near_footing"].size() == 9 * 8);

  // Again on every child at the surface (level 1 -> 2): 13 x 13 surface grid, 9 x 9 under the footing.
  std::vector<Index> surface_children;
  for (Index e : m.cell_sets["near_footing"])
    if (m.centroid(e)[2] > -0.25) surface_children.push_back(e);
  CHECK(surface_children.size() == 36);
  call(surface_children);
  CHECK(m.node_set("footing").size() == 81);
  CHECK(m.cell_sets["near_footing"].size() == 9 * 8 + 36 * 7);
}

TEST_CASE("refine_cells respects max_level and max_nodes and reports what it skipped") {
  auto m = distorted_box<2>(6, 0.5);  // 49 nodes, 36 cells
  std::vector<char> efg(uz(m.num_cells()), 1);
  std::vector<int> levels(uz(m.num_cells()), 0);

  SUBCASE("max_level") {
    levels[0] = 4;
    levels[7] = 3;
    const auto rep = meld::refine_cells<2>(m, efg, levels, std::vector<Index>{0, 7});
    CHECK(rep.skipped_level == 1);
    CHECK(rep.cells_refined == 1);
    CHECK(levels[0] == 4);
    CHECK(levels[7] == 4);
    const auto again = meld::refine_cells<2>(m, efg, levels, std::vector<Index>{7}, {.max_level = 4});
    CHECK(again.skipped_level == 1);
    CHECK(again.cells_refined == 0);
    CHECK(again.nodes_added == 0);
    CHECK(again.parent.size() == uz(m.num_cells()));
    const auto lower = meld::refine_cells<2>(m, efg, levels, std::vector<Index>{7, 14}, {.max_level = 1});
    CHECK(lower.skipped_level == 1);  // 7 is at level 4 > 1, 14 at level 0 is refined
    CHECK(lower.cells_refined == 1);
    CHECK(levels[14] == 1);
  }
  SUBCASE("max_nodes") {
    // Four cells that share no edge, 5 new nodes each, and one at the level limit.
    const std::vector<Index> marked{box_cell<2>(6, 0, 0), box_cell<2>(6, 2, 0), box_cell<2>(6, 4, 0),
                                    box_cell<2>(6, 0, 2), box_cell<2>(6, 2, 2)};
    levels[uz(marked.back())] = 4;
    const auto m0 = m;
    const auto rep = meld::refine_cells<2>(m, efg, levels, marked, {.max_nodes = 49 + 12});
    CHECK(rep.cells_refined == 2);  // 59 nodes; a third cell would make 64
    CHECK(rep.nodes_added == 10);
    CHECK(m.num_nodes() == 59);
    CHECK(rep.skipped_nodes == 2);
    CHECK(rep.skipped_level == 1);
    CHECK(levels[uz(marked[2])] == 0);
    CHECK(levels[uz(marked[3])] == 0);
    CHECK_NOTHROW(m.validate());
    // The limit is inclusive: exactly 10 more nodes allowed refines exactly two cells.
    auto m2 = m0;
    std::vector<char> efg2(uz(m0.num_cells()), 1);
    std::vector<int> levels2(uz(m0.num_cells()), 0);
    const auto rep2 = meld::refine_cells<2>(m2, efg2, levels2, marked, {.max_nodes = 59});
    CHECK(rep2.cells_refined == 2);
    CHECK(rep2.skipped_nodes == 3);
    CHECK(m2.num_nodes() == 59);
  }
  SUBCASE("max_nodes: the budget goes to the cells listed first, a repeat counts once") {
    // The same four cells, listed from the last to the first (the order of their errors in the
    // adaptive loop), the first one repeated at the end.
    const std::vector<Index> by_priority{box_cell<2>(6, 2, 2), box_cell<2>(6, 0, 2), box_cell<2>(6, 4, 0),
                                         box_cell<2>(6, 2, 0), box_cell<2>(6, 2, 2)};
    const auto rep = meld::refine_cells<2>(m, efg, levels, by_priority, {.max_nodes = 49 + 10});
    CHECK(rep.cells_refined == 2);
    CHECK(levels[uz(by_priority[0])] == 1);
    CHECK(levels[uz(by_priority[1])] == 1);
    CHECK(levels[uz(by_priority[2])] == 0);
    CHECK(levels[uz(by_priority[3])] == 0);
    CHECK(rep.skipped_nodes == 2);
    CHECK_NOTHROW(m.validate());
  }
}

TEST_CASE(
    "refine_cells raises meld::Error naming a marked FE element or a nonexistent cell, changing nothing") {
  auto m = distorted_box<3>(3, 1.0);
  for (Index e = 0; e < m.num_cells(); ++e) m.cell_ids.push_back(500 + e);
  std::vector<char> efg(uz(m.num_cells()), 1);
  efg[4] = 0;
  std::vector<int> levels(uz(m.num_cells()), 0);
  const auto m0 = m;
  const auto efg0 = efg;
  auto message = [&](const std::vector<Index>& marked) -> std::string {
    try {
      meld::refine_cells<3>(m, efg, levels, marked);
    } catch (const meld::Error& err) {
      return err.what();
    }
    return "no error";
  };
  const std::string fe = message({1, 4});
  CHECK(fe.find("element 504") != std::string::npos);
  CHECK(fe.find("FE") != std::string::npos);
  const std::string missing = message({2, 27});
  CHECK(missing.find("cell 27 does not exist") != std::string::npos);
  CHECK(message({-1}).find("cell -1 does not exist") != std::string::npos);
  CHECK(m.num_nodes() == m0.num_nodes());
  CHECK(m.cells == m0.cells);
  CHECK(efg == efg0);
  CHECK(levels == std::vector<int>(uz(m.num_cells()), 0));
  CHECK_THROWS_AS(meld::convert_cells<3>(m, efg, std::vector<Index>{30}), meld::Error);
}

TEST_CASE_TEMPLATE("elements_with_hanging_nodes finds nodes strictly inside edges and faces of FE elements",
                   D, std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = D::value;
  // A coarse cell (x in [0, 1], the other directions [0, 2]) next to 2^(Dim-1) unit cells with
  // x in [1, 2]: their nodes inside the face x = 1 (edge midpoints and, in 3D, the face centre) hang
  // on the coarse cell.
  auto fine = meld::box_mesh<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Constant(2.0), [] {
    std::array<int, Dim> d;
    d.fill(2);
    return d;
  }());
  Mesh<Dim> m;
  m.nodes = fine.nodes;
  // The cells of `fine` with i = 1, plus one coarse cell over i = 0 (corners of the 3^Dim grid).
  auto id = [](int i, int j, int k) { return static_cast<Index>(i + 3 * (j + 3 * k)); };
  for (Index e = 0; e < fine.num_cells(); ++e)
    if (e % 2 == 1) m.cells.push_back(fine.cells[uz(e)]);
  if constexpr (Dim == 2) {
    // A 1 x 2 cell: x in [0, 1], y in [0, 2]; the node (1, 1) lies on its edge x = 1.
    m.cells.push_back({id(0, 0, 0), id(1, 0, 0), id(1, 2, 0), id(0, 2, 0)});
  } else {
    m.cells.push_back({id(0, 0, 0), id(1, 0, 0), id(1, 2, 0), id(0, 2, 0), id(0, 0, 2), id(1, 0, 2),
                       id(1, 2, 2), id(0, 2, 2)});
  }
  // The grid nodes at x = 0 inside the coarse cell's face are used by no cell: drop them.
  std::vector<Index> used(uz(m.num_nodes()), -1);
  Index next = 0;
  for (auto& c : m.cells)
    for (auto& v : c) {
      if (used[uz(v)] < 0) used[uz(v)] = next++;
      v = used[uz(v)];
    }
  meld::PointMatrix<Dim> X(Dim, next);
  for (Index i = 0; i < m.num_nodes(); ++i)
    if (used[uz(i)] >= 0) X.col(used[uz(i)]) = m.nodes.col(i);
  m.nodes = X;
  m.validate();
  const Index coarse = m.num_cells() - 1;
  std::vector<char> all_fe(uz(m.num_cells()), 0);
  CHECK(meld::elements_with_hanging_nodes<Dim>(m, all_fe) == std::vector<Index>{coarse});
  std::vector<char> coarse_efg = all_fe;
  coarse_efg[uz(coarse)] = 1;
  CHECK(meld::elements_with_hanging_nodes<Dim>(m, coarse_efg).empty());

  // convert_cells: converting one fine cell adjacent to the coarse FE element closes it (a
  // hanging node that existed before), and counts it beyond the cells asked for.
  std::vector<char> z = all_fe;
  CHECK(meld::convert_cells<Dim>(m, z, std::vector<Index>{0}) == 1);
  CHECK(z[0] == 1);
  CHECK(z[uz(coarse)] == 1);
  CHECK(meld::elements_with_hanging_nodes<Dim>(m, z).empty());
}

TEST_CASE("convert_cells on a conforming mesh converts exactly the cells asked for") {
  auto m = distorted_box<3>(3, 1.0);
  std::vector<char> efg(uz(m.num_cells()), 0);
  CHECK(meld::convert_cells<3>(m, efg, std::vector<Index>{13, 0, 13}) == 0);
  for (Index e = 0; e < m.num_cells(); ++e) CHECK(efg[uz(e)] == (e == 0 || e == 13));
  CHECK(meld::elements_with_hanging_nodes<3>(m, efg).empty());
}

TEST_CASE("the split pass on its own: grid nodes shared by key within a pass and by position across calls") {
  using Splitter = meld::detail::CellSplitter<2>;
  const int n = 4;
  const Index a = box_cell<2>(n, 1, 1), b = a + 1;  // neighbours along x, sharing one edge
  auto m = distorted_box<2>(n, 0.5);
  std::vector<char> efg(uz(m.num_cells()), 1);
  std::vector<int> levels(uz(m.num_cells()), 0);
  std::vector<Index> parent(uz(m.num_cells()));
  for (Index e = 0; e < m.num_cells(); ++e) parent[uz(e)] = e;
  const auto m0 = m;
  const auto grid = reference_grid<2>();
  const Index nodes0 = m0.num_nodes();

  // Where the planned node of every grid point of `cell` is, old or kept aside by the splitter.
  auto check_at_grid = [&](const Splitter& s, const Splitter::GridNodes& p, Index cell) {
    const auto Xe = m0.cell_coordinates(cell);
    for (std::size_t g = 0; g < grid.size(); ++g) {
      if (p.id[g] < 0) continue;
      const meld::Vec<2> X =
          p.id[g] < nodes0 ? meld::Vec<2>(m0.nodes.col(p.id[g])) : s.nodes().X[uz(p.id[g] - nodes0)];
      CHECK((X - map_point<2>(Xe, grid[g])).norm() < 1e-12);
    }
  };

  Splitter s(m, efg, levels, parent);
  auto pa = s.grid_nodes(a);
  CHECK(pa.fresh == 5);  // 4 edge midpoints and the centre
  CHECK(s.nodes_after(pa) == nodes0 + 5);
  CHECK(m.cells == m0.cells);  // looking up changes nothing
  check_at_grid(s, pa, a);
  s.split(a, pa);
  CHECK(m.num_nodes() == nodes0);  // new nodes kept aside until append_nodes
  CHECK(m.num_cells() == m0.num_cells() + 3);
  CHECK(s.nodes().count() == 5);
  check_at_grid(s, pa, a);

  auto pb = s.grid_nodes(b);
  CHECK(pb.fresh == 4);  // the midpoint of the shared edge was made for a
  CHECK(s.nodes_after(pb) == nodes0 + 9);
  std::set<Index> made_for_a(pa.id.begin(), pa.id.end()), shared;
  for (Index id : pb.id)
    if (id >= nodes0 && made_for_a.count(id)) shared.insert(id);
  CHECK(shared.size() == 1);
  check_at_grid(s, pb, b);
  s.split(b, pb);
  s.append_nodes();
  CHECK(m.num_nodes() == nodes0 + 9);
  CHECK(s.cells().refined == std::vector<Index>{a, b});
  CHECK(s.cells().corners_before(m, a) == m0.cells[uz(a)]);
  CHECK(s.cells().corners_before(m, b) == m0.cells[uz(b)]);
  CHECK(s.cells().position(a + 2) == -1);
  CHECK(levels[uz(a)] == 1);
  CHECK(parent.size() == uz(m.num_cells()));
  CHECK_NOTHROW(m.validate());

  // A second splitter, over the refined mesh, finds the nodes of the first by position (kd-tree):
  // b's upper neighbour shares b's top edge, whose midpoint is an old node now.
  const Index above_b = b + n;
  const auto m1 = m;
  Splitter t(m, efg, levels, parent);
  const auto pc = t.grid_nodes(above_b);
  CHECK(pc.fresh == 4);  // the midpoint of its bottom edge is an old node now
  Index old_new = 0;
  for (Index id : pc.id) old_new += id >= nodes0 && id < m1.num_nodes();
  CHECK(old_new == 1);
}
