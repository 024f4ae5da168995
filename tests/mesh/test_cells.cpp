// The element type is a parameter of the mesh: one generic path (validation, volume by the cell's
// Gauss rule, FE points, topology and face sets, point location, ZZ recovery, VTU, Gmsh and
// discretisation files, SVG faces) run for quad4, hex8 and a linear tetrahedron that is defined
// only here. Adding tet4 touches this file and nothing of the algorithms.

#include <meld/adapt/zz_spr.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/fe/element.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/svg_mesh.hpp>
#include <meld/io/vtu.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/gmsh.hpp>
#include <meld/mesh/locate.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace {

using meld::Index;
template <int Dim>
using Vec = meld::Vec<Dim>;

// ---- A third element, defined only here -------------------------------------------------------

/// Linear triangle on the reference triangle (0,0), (1,0), (0,1): the face of Tet4.
struct Tri3 {
  static constexpr int dim = 2;
  static constexpr int num_corners = 3;
  static constexpr const char* name = "tri3";
  static constexpr int vtk_type = 5;
  static constexpr int gmsh_type = 2;

  static constexpr std::array<double, 2> corner(int c) {
    constexpr double x[3] = {0, 1, 0}, y[3] = {0, 0, 1};
    return {x[c], y[c]};
  }
  static void shape(const Vec<2>& xi, Eigen::Matrix<double, 3, 1>& N, Eigen::Matrix<double, 2, 3>& dN) {
    N << 1.0 - xi[0] - xi[1], xi[0], xi[1];
    dN << -1.0, 1.0, 0.0, -1.0, 0.0, 1.0;
  }
  /// Order 1: the centroid (degree 1); higher: the three edge-midpoint rule (degree 2).
  static meld::QuadratureRule<2> gauss(int order) {
    if (order <= 1) return {{Vec<2>(1.0 / 3, 1.0 / 3)}, {0.5}};
    return {{Vec<2>(0.5, 0.0), Vec<2>(0.5, 0.5), Vec<2>(0.0, 0.5)}, {1.0 / 6, 1.0 / 6, 1.0 / 6}};
  }
};

/// Linear tetrahedron on (0,0,0), (1,0,0), (0,1,0), (0,0,1) (VTK_TETRA, Gmsh type 4). Face f is
/// opposite corner 3 - f, its corners counter-clockwise seen from outside.
struct Tet4 {
  static constexpr int dim = 3;
  static constexpr int num_corners = 4;
  static constexpr int num_faces = 4;
  static constexpr const char* name = "tet4";
  static constexpr int vtk_type = 10;
  static constexpr int gmsh_type = 4;
  using Face = Tri3;

  static constexpr std::array<double, 3> corner(int c) {
    constexpr double x[4] = {0, 1, 0, 0}, y[4] = {0, 0, 1, 0}, z[4] = {0, 0, 0, 1};
    return {x[c], y[c], z[c]};
  }
  static constexpr std::array<int, 3> face_corners(int f) {
    constexpr int t[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
    return {t[f][0], t[f][1], t[f][2]};
  }
  static void shape(const Vec<3>& xi, Eigen::Matrix<double, 4, 1>& N, Eigen::Matrix<double, 3, 4>& dN) {
    N << 1.0 - xi.sum(), xi[0], xi[1], xi[2];
    dN << -1.0, 1.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 1.0;
  }
  /// Order 1: the centroid (degree 1); higher: the 4-point rule (degree 2).
  static meld::QuadratureRule<3> gauss(int order) {
    if (order <= 1) return {{Vec<3>::Constant(0.25)}, {1.0 / 6}};
    const double a = 0.5854101966249685, b = 0.1381966011250105;
    return {{Vec<3>(a, b, b), Vec<3>(b, a, b), Vec<3>(b, b, a), Vec<3>(b, b, b)},
            {1.0 / 24, 1.0 / 24, 1.0 / 24, 1.0 / 24}};
  }
  static bool contains(const Vec<3>& xi, double tolerance) {
    return xi.minCoeff() >= -tolerance && xi.sum() <= 1.0 + tolerance;
  }
};

static_assert(meld::ReferenceShape<Tri3>);
static_assert(meld::ReferenceCell<Tet4>);
static_assert(!meld::TensorProductCell<Tet4>);
static_assert(meld::TensorProductCell<meld::Quad4> && meld::TensorProductCell<meld::Hex8>);
static_assert(!meld::ReferenceCell<meld::Line2>);  // a shape without faces
static_assert(std::is_same_v<meld::Mesh<3>, meld::Mesh<3, meld::Hex8>>);
static_assert(std::is_same_v<meld::Mesh<2>, meld::Mesh<2, meld::Quad4>>);
static_assert(std::is_same_v<meld::CellNodes<3>, meld::CornerNodes<meld::Hex8>>);

/// The box [lo, hi] (graded hexahedra) with each hexahedron split into the six tetrahedra around its
/// diagonal from corner 0 to corner 6 (Kuhn's split, conforming between neighbours).
meld::Mesh<3, Tet4> tet_box(const Vec<3>& lo, const Vec<3>& hi, const std::array<int, 3>& div) {
  const auto hexes = meld::box_mesh<3>(lo, hi, div, {1.5, 1.0, 2.0});
  meld::Mesh<3, Tet4> m;
  m.nodes = hexes.nodes;
  // Hex corner at (x, y, z) bits, VTK order.
  constexpr int at[2][2][2] = {{{0, 4}, {3, 7}}, {{1, 5}, {2, 6}}};
  std::array<int, 3> axes{0, 1, 2};
  for (const auto& h : hexes.cells) {
    std::sort(axes.begin(), axes.end());
    do {
      std::array<int, 3> bit{0, 0, 0};
      meld::CornerNodes<Tet4> t{};
      t[0] = h[0];
      for (int s = 0; s < 3; ++s) {
        bit[static_cast<std::size_t>(axes[static_cast<std::size_t>(s)])] = 1;
        t[static_cast<std::size_t>(s) + 1] = h[static_cast<std::size_t>(at[bit[0]][bit[1]][bit[2]])];
      }
      m.cells.push_back(t);
      if (meld::jacobian_determinant<3, Tet4>(m.cell_coordinates(m.num_cells() - 1), Vec<3>::Zero()) < 0.0)
        std::swap(m.cells.back()[1], m.cells.back()[2]);
    } while (std::next_permutation(axes.begin(), axes.end()));
  }
  return m;
}

// ---- The reference cell on its own --------------------------------------------------------------

template <meld::ReferenceShape S>
void check_shape_functions() {
  CAPTURE(S::name);
  meld::ShapeVector<S> N, Np, Nm;
  meld::ShapeGradients<S> dN, dNp, dNm;
  for (int c = 0; c < S::num_corners; ++c) {  // N_a(corner b) = delta_ab
    S::shape(meld::reference_point<S>(c), N, dN);
    for (int a = 0; a < S::num_corners; ++a)
      CHECK(N[a] == doctest::Approx(a == c ? 1.0 : 0.0).epsilon(1e-14));
  }
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    // A random convex combination of the corners: a point of the cell.
    Vec<S::dim> xi = Vec<S::dim>::Zero();
    double total = 0.0;
    for (int c = 0; c < S::num_corners; ++c) {
      const double w = u(rng);
      xi += w * meld::reference_point<S>(c);
      total += w;
    }
    xi /= total;
    S::shape(xi, N, dN);
    CHECK(N.sum() == doctest::Approx(1.0).epsilon(1e-14));
    CHECK(dN.rowwise().sum().norm() <= 1e-14);
    const double h = 1e-6;
    for (int k = 0; k < S::dim; ++k) {
      Vec<S::dim> xp = xi, xm = xi;
      xp[k] += h;
      xm[k] -= h;
      S::shape(xp, Np, dNp);
      S::shape(xm, Nm, dNm);
      CHECK(((Np - Nm) / (2 * h) - dN.row(k).transpose()).norm() <= 1e-8);
    }
  }
  // Every rule integrates the constant and the coordinates: measure and centroid of the cell.
  for (int order = 1; order <= 3; ++order) {
    const auto rule = S::gauss(order);
    double m = 0.0;
    Vec<S::dim> first = Vec<S::dim>::Zero();
    for (int q = 0; q < rule.size(); ++q) {
      m += rule.weights[static_cast<std::size_t>(q)];
      first += rule.weights[static_cast<std::size_t>(q)] * rule.points[static_cast<std::size_t>(q)];
    }
    CHECK(m == doctest::Approx(meld::reference_measure<S>()).epsilon(1e-14));
    CHECK((first / m - meld::reference_centre<S>()).norm() <= 1e-14);
  }
}

/// The area vector `int n dA` of a face with corners `Xf` (columns, in the face's order) by the
/// face's own shape functions and Gauss rule, and its area.
template <int Dim, meld::ReferenceShape Face>
Vec<Dim> face_area_vector(const Eigen::Matrix<double, Dim, Face::num_corners>& Xf, double& area) {
  meld::ShapeVector<Face> N;
  meld::ShapeGradients<Face> dN;
  const auto rule = Face::gauss(2);
  Vec<Dim> a = Vec<Dim>::Zero();
  area = 0.0;
  for (int q = 0; q < rule.size(); ++q) {
    Face::shape(rule.points[static_cast<std::size_t>(q)], N, dN);
    const Eigen::Matrix<double, Dim, Dim - 1> J = Xf * dN.transpose();
    Vec<Dim> n;
    if constexpr (Dim == 2)
      n << J(1, 0), -J(0, 0);  // the tangent turned clockwise
    else
      n = J.col(0).cross(J.col(1));
    a += rule.weights[static_cast<std::size_t>(q)] * n;
    area += rule.weights[static_cast<std::size_t>(q)] * n.norm();
  }
  return a;
}

template <meld::ReferenceCell Cell>
void check_reference_faces() {
  CAPTURE(Cell::name);
  constexpr int Dim = Cell::dim;
  using Face = typename Cell::Face;
  const Vec<Dim> centre = meld::reference_centre<Cell>();
  Vec<Dim> closed = Vec<Dim>::Zero();
  for (int f = 0; f < Cell::num_faces; ++f) {
    Eigen::Matrix<double, Dim, Face::num_corners> Xf;
    Vec<Dim> mid = Vec<Dim>::Zero();
    const auto fc = Cell::face_corners(f);
    for (int a = 0; a < Face::num_corners; ++a) {
      Xf.col(a) = meld::reference_point<Cell>(fc[static_cast<std::size_t>(a)]);
      mid += Xf.col(a) / Face::num_corners;
    }
    double area = 0.0;
    const Vec<Dim> n = face_area_vector<Dim, Face>(Xf, area);
    CHECK(area > 0.0);
    CHECK(n.dot(mid - centre) > 0.0);  // outward
    CHECK(Cell::contains(mid, 1e-12));
    CHECK_FALSE(Cell::contains(mid + 0.01 * n / area, 1e-12));
    closed += n;
  }
  CHECK(closed.norm() <= 1e-14);  // a closed surface
  CHECK(Cell::contains(centre, 0.0));
}

// ---- The same path for every cell type ---------------------------------------------------------

std::filesystem::path temp_dir() {
  const auto d = std::filesystem::temp_directory_path() / "meld_test_cells";
  std::filesystem::create_directories(d);
  return d;
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// The integers of the VTU DataArray called `name`.
std::vector<long long> vtu_integers(const std::string& text, const std::string& name) {
  const auto at = text.find("Name=\"" + name + "\"");
  REQUIRE(at != std::string::npos);
  const auto begin = text.find('>', at) + 1, end = text.find("</DataArray>", begin);
  std::istringstream in(text.substr(begin, end - begin));
  std::vector<long long> v;
  for (long long x; in >> x;) v.push_back(x);
  return v;
}

/// A Gmsh 4.1 file of the mesh: one volume entity with the cells, one boundary entity (physical
/// group "boundary") with the given faces as elements of the face's type.
template <int Dim, meld::ReferenceCell Cell>
std::string gmsh_text(const meld::Mesh<Dim, Cell>& m, const std::vector<meld::CellFace>& faces) {
  std::ostringstream s;
  s.precision(17);
  const Index nc = m.num_cells(), nf = static_cast<Index>(faces.size());
  s << "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n2\n"
    << Dim - 1 << " 1 \"boundary\"\n"
    << Dim << " 2 \"body\"\n$EndPhysicalNames\n$Entities\n0 " << (Dim == 3 ? "0 1 1\n" : "1 1 0\n");
  s << "1 0 0 0 1 1 1 1 1 0\n1 0 0 0 1 1 1 1 2 0\n$EndEntities\n";
  s << "$Nodes\n1 " << m.num_nodes() << " 1 " << m.num_nodes() << '\n'
    << Dim << " 1 0 " << m.num_nodes() << '\n';
  for (Index i = 0; i < m.num_nodes(); ++i) s << i + 1 << '\n';
  for (Index i = 0; i < m.num_nodes(); ++i)
    s << m.nodes(0, i) << ' ' << m.nodes(1, i) << ' ' << (Dim == 3 ? m.nodes(Dim - 1, i) : 0.0) << '\n';
  s << "$EndNodes\n$Elements\n2 " << nc + nf << " 1 " << nc + nf << '\n'
    << Dim << " 1 " << Cell::gmsh_type << ' ' << nc << '\n';
  for (Index e = 0; e < nc; ++e) {
    s << e + 1;
    for (Index I : m.cells[static_cast<std::size_t>(e)]) s << ' ' << I + 1;
    s << '\n';
  }
  s << Dim - 1 << " 1 " << Cell::Face::gmsh_type << ' ' << nf << '\n';
  for (Index f = 0; f < nf; ++f) {
    s << nc + f + 1;
    for (Index I : m.face_nodes(faces[static_cast<std::size_t>(f)])) s << ' ' << I + 1;
    s << '\n';
  }
  s << "$EndElements\n";
  return s.str();
}

/// Everything a mesh of `Cell` goes through, checked against the box [lo, hi] it fills.
template <int Dim, meld::ReferenceCell Cell>
void check_mesh_path(meld::Mesh<Dim, Cell> mesh, const Vec<Dim>& lo, const Vec<Dim>& hi) {
  CAPTURE(Cell::name);
  const Vec<Dim> extent = hi - lo;
  const double volume = extent.prod();
  double surface = 0.0;
  for (int k = 0; k < Dim; ++k) surface += 2.0 * volume / extent[k];
  REQUIRE_NOTHROW(mesh.validate());

  // Volume with the cell's Gauss rule, and the FE integration points.
  const auto rule = Cell::gauss(2);
  double v = 0.0;
  for (Index e = 0; e < mesh.num_cells(); ++e)
    for (int q = 0; q < rule.size(); ++q)
      v += rule.weights[static_cast<std::size_t>(q)] *
           meld::jacobian_determinant<Dim, Cell>(mesh.cell_coordinates(e),
                                                 rule.points[static_cast<std::size_t>(q)]);
  CHECK(v == doctest::Approx(volume).epsilon(1e-12));
  std::vector<Index> all(static_cast<std::size_t>(mesh.num_cells()));
  std::iota(all.begin(), all.end(), Index(0));
  meld::PointTable<Dim> points, centres;
  meld::add_fe_points(mesh, all, 2, points, &centres);
  CHECK(points.size() == mesh.num_cells() * rule.size());
  CHECK(centres.size() == mesh.num_cells());
  double w = 0.0, wc = 0.0;
  for (Index q = 0; q < points.size(); ++q) {
    w += points.weight[static_cast<std::size_t>(q)];
    CHECK(points.values(q).sum() == doctest::Approx(1.0).epsilon(1e-14));
    CHECK(points.grads(q).rowwise().sum().norm() <= 1e-12);
  }
  for (Index q = 0; q < centres.size(); ++q) wc += centres.weight[static_cast<std::size_t>(q)];
  CHECK(w == doctest::Approx(volume).epsilon(1e-12));
  CHECK(wc == doctest::Approx(volume).epsilon(1e-12));  // boxes and tetrahedra: det J constant enough

  // Topology: the boundary is closed, its faces point outwards, its area is the box's surface.
  const auto boundary = meld::boundary_faces(mesh);
  double area = 0.0;
  Vec<Dim> closed = Vec<Dim>::Zero();
  for (const auto& cf : boundary) {
    Eigen::Matrix<double, Dim, Cell::Face::num_corners> Xf;
    const auto ids = mesh.face_nodes(cf);
    for (int a = 0; a < Cell::Face::num_corners; ++a)
      Xf.col(a) = mesh.nodes.col(ids[static_cast<std::size_t>(a)]);
    double a_f = 0.0;
    const Vec<Dim> n = face_area_vector<Dim, typename Cell::Face>(Xf, a_f);
    CHECK(n.dot(meld::face_centroid(mesh, cf) - mesh.centroid(cf.cell)) > 0.0);
    area += a_f;
    closed += n;
  }
  CHECK(area == doctest::Approx(surface).epsilon(1e-12));
  CHECK(closed.norm() <= 1e-12 * surface);
  const std::size_t n_xmin = meld::add_boundary_set<Dim>(
      mesh, "xmin", boundary, [&](const Vec<Dim>& X) { return std::abs(X[0] - lo[0]) <= 1e-12; });
  CHECK(n_xmin > 0);
  for (Index I : mesh.node_set("xmin")) CHECK(mesh.nodes(0, I) == doctest::Approx(lo[0]));

  // Point location: each cell's centroid is found in that cell, and the map takes xi back to it.
  const meld::CellLocator<Dim, Cell> locator(mesh);
  for (Index e = 0; e < mesh.num_cells(); ++e) {
    const auto [c, xi] = locator.locate(mesh.centroid(e));
    CHECK(c == e);
    CHECK((meld::cell_map<Dim, Cell>(mesh.cell_coordinates(e), xi) - mesh.centroid(e)).norm() <= 1e-12);
  }
  CHECK(locator.locate(hi + extent).first == -1);

  // ZZ recovery with the linear basis reproduces a field linear in X at every node.
  const std::vector<char> is_fe(all.size(), 1);
  Eigen::MatrixXd values(points.size(), 1);
  auto affine = [&](const Vec<Dim>& X) { return 1.0 + X.dot(Vec<Dim>::LinSpaced(0.5, 2.0)); };
  for (Index q = 0; q < points.size(); ++q) values(q, 0) = affine(points.X[static_cast<std::size_t>(q)]);
  const auto zz = meld::zz_recover(mesh, is_fe, points, values);
  for (Index I = 0; I < mesh.num_nodes(); ++I) {
    CHECK(zz.valid[static_cast<std::size_t>(I)]);
    CHECK(zz.nodal(I, 0) == doctest::Approx(affine(mesh.nodes.col(I))).epsilon(1e-10));
  }

  // VTU: the cell type and the connectivity as written.
  const auto dir = temp_dir();
  const auto vtu = dir / (std::string(Cell::name) + ".vtu");
  Eigen::MatrixXd ids(1, mesh.num_cells());
  for (Index e = 0; e < mesh.num_cells(); ++e) ids(0, e) = static_cast<double>(e);
  meld::io::write_vtu<Dim, Cell>(vtu, mesh.nodes, mesh.cells, {{"X", mesh.nodes}}, {{"id", ids}});
  const std::string text = read_text(vtu);
  CHECK(text.find("NumberOfCells=\"" + std::to_string(mesh.num_cells()) + "\"") != std::string::npos);
  const auto types = vtu_integers(text, "types"), offsets = vtu_integers(text, "offsets");
  const auto connectivity = vtu_integers(text, "connectivity");
  REQUIRE(types.size() == mesh.cells.size());
  CHECK(std::all_of(types.begin(), types.end(), [](long long t) { return t == Cell::vtk_type; }));
  CHECK(offsets.back() == mesh.num_cells() * Cell::num_corners);
  REQUIRE(connectivity.size() == mesh.cells.size() * Cell::num_corners);
  for (std::size_t e = 0; e < mesh.cells.size(); ++e)
    for (std::size_t a = 0; a < Cell::num_corners; ++a)
      CHECK(connectivity[e * Cell::num_corners + a] == mesh.cells[e][a]);

  // Gmsh: cells of the cell's type, boundary elements of the face's type matched to their faces.
  const auto msh = dir / (std::string(Cell::name) + ".msh");
  std::ofstream(msh) << gmsh_text(mesh, boundary);
  const auto read = meld::read_gmsh<Dim, Cell>(msh);
  CHECK(read.cells == mesh.cells);
  CHECK(read.face_set("boundary") == boundary);
  CHECK((read.nodes - mesh.nodes).norm() <= 1e-14);

  // Discretisation file round trip.
  meld::Discretisation<Dim, Cell> d{mesh, std::vector<char>(all.size(), 0), std::vector<int>(all.size(), 0)};
  const auto disc = dir / (std::string(Cell::name) + ".disc");
  meld::io::write_discretisation(disc, d);
  const auto back = meld::io::read_discretisation<Dim, Cell>(disc);
  CHECK(back.mesh.cells == mesh.cells);
  CHECK(back.mesh.face_sets == mesh.face_sets);
  CHECK(back.mesh.nodes == mesh.nodes);

  // SVG pictures of a 3D mesh: a conforming mesh's outer faces are its boundary faces.
  if constexpr (Dim == 3) {
    const auto faces = meld::io::cell_faces(mesh, std::vector<double>(all.size(), 1.0));
    CHECK(faces.size() == boundary.size());
    for (const auto& f : faces) CHECK(f.nodes.size() == static_cast<std::size_t>(Cell::Face::num_corners));
    const auto svg = dir / (std::string(Cell::name) + ".svg");
    meld::io::write_faces_svg(svg, Cell::name, mesh.nodes, faces, {.label = "one"});
    CHECK(read_text(svg).find("<polygon") != std::string::npos);
  }
}

}  // namespace

TEST_CASE(
    "reference cells: shape functions, Gauss rules and outward faces of line2, quad4, hex8, tri3, tet4") {
  check_shape_functions<meld::Line2>();
  check_shape_functions<meld::Quad4>();
  check_shape_functions<meld::Hex8>();
  check_shape_functions<Tri3>();
  check_shape_functions<Tet4>();
  check_reference_faces<meld::Quad4>();
  check_reference_faces<meld::Hex8>();
  check_reference_faces<Tet4>();
}

TEST_CASE("the legacy Dim-based names are the default cell's") {
  for (int f = 0; f < meld::faces_per_cell<3>; ++f)
    CHECK(meld::face_corners<3>(f) == meld::Hex8::face_corners(f));
  for (int c = 0; c < meld::corners_per_cell<2>; ++c)
    CHECK(meld::reference_corner<2>(c) == std::array<int, 2>{static_cast<int>(meld::Quad4::corner(c)[0]),
                                                             static_cast<int>(meld::Quad4::corner(c)[1])});
  CHECK(meld::corners_per_face<3> == 4);
  CHECK(meld::corners_per_face<2> == 2);
}

TEST_CASE("one path for every cell type: quad4 and hex8 boxes, and a box of tetrahedra") {
  const Vec<2> lo2(0.0, -1.0), hi2(2.0, 0.5);
  check_mesh_path(meld::box_mesh<2>(lo2, hi2, {3, 2}, {1.5, 2.0}), lo2, hi2);
  const Vec<3> lo3(0.0, 0.0, -1.0), hi3(2.0, 1.0, 0.5);
  check_mesh_path(meld::box_mesh<3>(lo3, hi3, {3, 2, 2}, {1.5, 1.0, 2.0}), lo3, hi3);
  const auto tets = tet_box(lo3, hi3, {3, 2, 2});
  CHECK(tets.num_cells() == 6 * 12);
  check_mesh_path(tets, lo3, hi3);
}

TEST_CASE("a tetrahedral mesh: inverted cells are named, the multilinear ZZ basis is refused") {
  auto m = tet_box(Vec<3>(0, 0, 0), Vec<3>(1, 1, 1), {1, 1, 1});
  std::vector<Index> all{0, 1, 2, 3, 4, 5};
  meld::PointTable<3> points;
  meld::add_fe_points(m, all, 1, points);
  CHECK(points.size() == 6);
  CHECK_THROWS_WITH_AS(meld::zz_recover(m, std::vector<char>(6, 1), points, Eigen::MatrixXd::Zero(6, 1),
                                        {.basis = meld::ZzBasis::multilinear}),
                       doctest::Contains("not of tet4"), meld::Error);
  std::swap(m.cells[2][1], m.cells[2][2]);
  CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("element 2 is inverted"), meld::Error);
}
