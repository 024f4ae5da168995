#include <meld/fe/gauss.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/gmsh.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <optional>
#include <random>
#include <set>
#include <sstream>

namespace {

template <int Dim>
double mesh_volume(const meld::Mesh<Dim>& m) {
  const meld::TensorGauss<Dim> g(2);
  double v = 0.0;
  for (meld::Index e = 0; e < m.num_cells(); ++e) {
    const auto Xe = m.cell_coordinates(e);
    for (int q = 0; q < g.size(); ++q) v += g.weights[q] * meld::jacobian_determinant<Dim>(Xe, g.points[q]);
  }
  return v;
}

std::filesystem::path write_file(const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_mesh";
  std::filesystem::create_directories(dir);
  const auto p = dir / name;
  std::ofstream(p) << text;
  return p;
}

// Two unit hexahedra side by side along x, with physical groups: the volume, the face x = 0 and
// the face x = 2 (a quad), and a point.
const char* two_hexes = R"($MeshFormat
4.1 0 8
$EndMeshFormat
$PhysicalNames
3
2 1 "left"
2 2 "right"
3 3 "body"
$EndPhysicalNames
$Entities
0 0 2 1
1 0 0 0 0 1 1 1 1 1 0
2 2 0 0 2 1 1 1 2 0
1 0 0 0 2 1 1 1 3 0
$EndEntities
$Nodes
1 12 1 12
3 1 0 12
1
2
3
4
5
6
7
8
9
10
11
12
0 0 0
1 0 0
2 0 0
0 1 0
1 1 0
2 1 0
0 0 1
1 0 1
2 0 1
0 1 1
1 1 1
2 1 1
$EndNodes
$Elements
3 4 1 4
3 1 5 2
10 1 2 5 4 7 8 11 10
11 2 3 6 5 8 9 12 11
2 1 3 1
20 1 4 10 7
2 2 3 1
21 3 6 12 9
$EndElements
)";

// two_hexes with the first occurrence of `from` replaced by `to`.
std::string two_hexes_with(const std::string& from, const std::string& to) {
  std::string t = two_hexes;
  const auto pos = t.find(from);
  REQUIRE(pos != std::string::npos);
  return t.replace(pos, from.size(), to);
}

// Reading `content`, written to the file `name`, raises meld::Error with `what` in its message.
void gmsh_fails_with(const std::string& name, const std::string& content, const std::string& what) {
  CHECK_THROWS_WITH_AS(meld::read_gmsh<3>(write_file(name, content)), doctest::Contains(what.c_str()),
                       meld::Error);
}

}  // namespace

TEST_CASE("box mesh: counts, face sets, volume, validation") {
  const auto m = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(2, 1, 3), {4, 2, 3}, {2.0, 1.0, 0.5});
  CHECK(m.num_nodes() == 5 * 3 * 4);
  CHECK(m.num_cells() == 24);
  CHECK(m.face_set("xmin").size() == 6);
  CHECK(m.face_set("zmax").size() == 8);
  CHECK(m.node_set("ymax").size() == 5 * 4);
  CHECK(mesh_volume(m) == doctest::Approx(6.0).epsilon(1e-13));
  CHECK(meld::boundary_faces(m).size() == 2 * (8 + 12 + 6));
  CHECK_NOTHROW(m.validate());
  const auto x = meld::graded_coordinates(0, 1, 4, 8.0);
  CHECK((x[4] - x[3]) / (x[1] - x[0]) == doctest::Approx(8.0));
  CHECK_THROWS_WITH_AS(m.node_set("nope"), doctest::Contains("known: xmax"), meld::Error);
}

TEST_CASE("plate with a hole: the seed's mesh size, geometry, sets and nesting under refinement") {
  const auto m0 = meld::plate_with_hole_mesh(0);
  CHECK(m0.num_nodes() == 303);
  CHECK(m0.num_nodes() >= 250);
  CHECK(m0.num_nodes() <= 400);
  CHECK(m0.num_cells() == 160);
  CHECK_NOTHROW(m0.validate());
  const auto m1 = meld::plate_with_hole_mesh(1);
  CHECK(m1.num_cells() == 8 * 160);
  CHECK_NOTHROW(m1.validate());
  const double exact = (1.0 * 1.8 - std::numbers::pi * 0.25 / 4.0) * 0.1;
  const double e0 = std::abs(mesh_volume(m0) - exact), e1 = std::abs(mesh_volume(m1) - exact);
  CHECK(e0 / exact < 0.01);
  CHECK(e1 < 0.3 * e0);  // the polygonal hole converges at second order
  for (meld::Index i : m1.node_set("hole")) CHECK(m1.nodes.col(i).head<2>().norm() == doctest::Approx(0.5));
  for (meld::Index i : m1.node_set("load")) CHECK(m1.nodes(1, i) == doctest::Approx(1.8));
  for (meld::Index i : m1.node_set("symmetry_z")) CHECK(m1.nodes(2, i) == 0.0);
  CHECK(m0.node_set("load").size() == 6 * 3);
  CHECK(m0.node_set("hole").size() == 11 * 3);
  // Every level-0 node is a level-1 node.
  meld::KdTree<3> tree(m1.nodes);
  std::vector<meld::Neighbour> nn;
  for (meld::Index i = 0; i < m0.num_nodes(); ++i) {
    tree.nearest(m0.nodes.col(i), 1, nn);
    CHECK(std::sqrt(nn[0].dist2) < 1e-12);
  }
}

TEST_CASE("footing mesh: 8x8x8 grid with the footing under the corner") {
  const auto m = meld::footing_mesh(0);
  CHECK(m.num_nodes() == 729);
  CHECK(m.num_cells() == 512);
  CHECK(m.node_set("footing").size() == 9);
  for (meld::Index i : m.node_set("footing")) {
    CHECK(m.nodes(2, i) == 0.0);
    CHECK(m.nodes(0, i) <= 1.0 + 1e-12);
    CHECK(m.nodes(1, i) <= 1.0 + 1e-12);
  }
  CHECK(m.face_set("base").size() == 64);
  CHECK(mesh_volume(m) == doctest::Approx(64.0));
  CHECK(meld::footing_mesh(1).num_nodes() == 17 * 17 * 17);
}

TEST_CASE("footing mesh with any multiple of 4 cells per direction; other counts are refused") {
  const auto m = meld::footing_mesh_cells(12);
  CHECK(m.num_nodes() == 13 * 13 * 13);
  CHECK(m.node_set("footing").size() == 16);  // 4 x 4 surface nodes on 0 <= x, y <= 1
  CHECK(mesh_volume(m) == doctest::Approx(64.0));
  CHECK_THROWS_WITH_AS(meld::footing_mesh_cells(10), doctest::Contains("not a grid line of 10 cells"),
                       meld::Error);
  CHECK_THROWS_WITH_AS(meld::footing_mesh_cells(0), doctest::Contains("cells per direction"), meld::Error);
}

TEST_CASE("mesh validation names the element or node that is wrong") {
  auto base = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(1, 1, 1), {2, 1, 1});
  {
    auto m = base;
    std::swap(m.cells[1][0], m.cells[1][4]);  // turns the cell inside out
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("element 1 is inverted"), meld::Error);
  }
  {
    auto m = base;
    m.cells[0][3] = m.cells[0][2];
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("element 0 is degenerate"), meld::Error);
  }
  {
    auto m = base;
    m.cells.push_back(m.cells[0]);
    std::rotate(m.cells.back().begin(), m.cells.back().begin() + 1, m.cells.back().end());
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("elements 0 and 2 are duplicates"), meld::Error);
  }
  {
    auto m = base;
    m.cells[1][6] = 99;
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("element 1: corner 6 refers to node 99"),
                         meld::Error);
  }
  {
    auto m = base;
    // Collapse a cell onto a plane: det J = 0 everywhere.
    for (int a = 4; a < 8; ++a) m.nodes(2, m.cells[0][a]) = 0.0;
    CHECK_THROWS_AS(m.validate(), meld::Error);
  }
  {
    auto m = base;
    m.nodes.conservativeResize(3, m.num_nodes() + 1);
    m.nodes.col(m.num_nodes() - 1) = m.nodes.col(3);
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("coincide"), meld::Error);
  }
  {
    meld::Mesh<2> m = meld::box_mesh<2>(meld::Vec<2>(0, 0), meld::Vec<2>(1, 1), {2, 2});
    m.cell_ids = {10, 11, 12, 13};
    std::swap(m.cells[2][1], m.cells[2][3]);  // clockwise quad
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("element 12 is inverted"), meld::Error);
  }
}

TEST_CASE("mesh validation is scale-aware: a good cube is good at any scale, an overflowing det J says so") {
  const meld::Mesh<3> unit = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(1, 1, 1), {2, 1, 1});
  for (const double scale : {1e-100, 1e-30, 1.0, 1e30, 1e100}) {
    CAPTURE(scale);
    auto m = unit;
    m.nodes *= scale;
    CHECK_NOTHROW(m.validate());
  }
  // Issue 17: a cube scaled by 1e110 was "degenerate with det J = inf". Its shape is fine; det J
  // (h^3 / 8 = 1.25e329) is beyond double precision, and the message says that.
  auto big = unit;
  big.nodes *= 1e110;
  CHECK_THROWS_WITH_AS(big.validate(),
                       doctest::Contains("element 0: det J = inf at its centre overflows double precision"),
                       meld::Error);
  auto tiny = unit;
  tiny.nodes *= 1e-110;
  CHECK_THROWS_WITH_AS(tiny.validate(), doctest::Contains("underflows double precision"), meld::Error);
  // Corners whose distance is not a double.
  auto huge = unit;
  huge.nodes *= 1e300;
  huge.nodes.row(0) *= -1.0;
  huge.nodes.row(0).array() += 1e308;
  CHECK_THROWS_AS(huge.validate(), meld::Error);
  // Inverted stays inverted at any scale.
  for (const double scale : {1e-100, 1.0, 1e100}) {
    auto m = unit;
    m.nodes *= scale;
    std::swap_ranges(m.cells[0].begin(), m.cells[0].begin() + 4, m.cells[0].begin() + 4);  // mirror in z
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("element 0 is inverted"), meld::Error);
  }
}

TEST_CASE("Gmsh 4.1 reader: hexahedra, physical groups as node, face and cell sets") {
  const auto p = write_file("two_hexes.msh", two_hexes);
  const auto m = meld::read_gmsh<3>(p);
  CHECK(m.num_nodes() == 12);
  REQUIRE(m.num_cells() == 2);
  CHECK(m.cell_id(0) == 10);
  CHECK(m.cell_id(1) == 11);
  REQUIRE(m.face_set("left").size() == 1);
  CHECK(m.face_set("left")[0] == meld::CellFace{0, 0});
  CHECK(m.face_set("right")[0] == meld::CellFace{1, 1});
  CHECK(m.node_set("left") == std::vector<meld::Index>{0, 3, 6, 9});
  CHECK(m.node_set("body").size() == 12);
  CHECK(m.cell_sets.at("body") == std::vector<meld::Index>{0, 1});
  CHECK(mesh_volume(m) == doctest::Approx(2.0));
}

TEST_CASE("Gmsh reader: malformed files raise meld::Error with the file line") {
  const std::string text = two_hexes;
  const auto replaced = two_hexes_with;
  const auto fails_with = gmsh_fails_with;
  fails_with("bad_number.msh", replaced("1 1 0\n2 1 0", "1 1 0\n2 x 0"),
             "bad_number.msh:36: expected a node coordinate");
  fails_with("dangling.msh", replaced("10 1 2 5 4", "10 1 2 55 4"), "element 10 refers to node 55");
  fails_with("tetra.msh", replaced("3 1 5 2\n", "3 1 4 1\n12 1 2 4 7\n3 1 5 1\n").replace(0, 0, ""),
             "is a tetrahedron");
  fails_with("binary.msh", replaced("4.1 0 8", "4.1 1 8"), "binary MSH files are not supported");
  fails_with("old.msh", replaced("4.1 0 8", "2.2 0 8"), "MSH format 2.2 is not supported");
  fails_with("inverted.msh", replaced("10 1 2 5 4 7 8 11 10", "10 7 8 11 10 1 2 5 4"),
             "element 10 is inverted");
  fails_with("truncated.msh", text.substr(0, text.find("$Elements") + 30), "unexpected end of file");
  fails_with("face.msh", replaced("20 1 4 10 7", "20 1 5 11 7"), "is not a face of any hexahedron");
  fails_with("notgmsh.msh", "hello world\n", "notgmsh.msh:1: expected a section");
  CHECK_THROWS_WITH_AS(meld::read_gmsh<3>("/nonexistent.msh"), doctest::Contains("cannot open"), meld::Error);
}

TEST_CASE(
    "Gmsh reader: counts beyond the file, negative counts and endless lines are errors, not allocations") {
  const auto replaced = two_hexes_with;
  const auto fails_with = gmsh_fails_with;
  // Issue 17: the $Nodes counts were allocation sizes (1e12 nodes: bad_alloc; -1: length_error).
  const std::string many_nodes = replaced("$Nodes\n1 12 1 12\n", "$Nodes\n1 1000000000000 1 12\n");
  fails_with("many_nodes.msh", many_nodes, "many_nodes.msh:17: 1000000000000 nodes announced, but the");
  fails_with("many_in_block.msh", replaced("\n3 1 0 12\n", "\n3 1 0 1000000000000\n"),
             "many_in_block.msh:18: 1000000000000 nodes announced");
  fails_with("negative_block.msh", replaced("\n3 1 0 12\n", "\n3 1 0 -1\n"),
             "negative_block.msh:18: a negative number of nodes (-1)");
  if (std::filesystem::exists("/dev/zero"))
    CHECK_THROWS_WITH_AS(meld::read_gmsh<3>("/dev/zero"), doctest::Contains("/dev/zero:1: line longer than"),
                         meld::Error);
  // From a stream of unknown size the node records are read as they come.
  std::istringstream unsized(many_nodes);
  CHECK_THROWS_WITH_AS(meld::read_gmsh<3>(unsized, "pipe", std::nullopt),
                       doctest::Contains("the $Nodes header announced"), meld::Error);
}

TEST_CASE("mesh validation rejects overlapping cells with distinct nodes, naming both") {
  SUBCASE("3D: an extra hex8 over two cells of a grid") {
    auto m = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(3, 2, 1), {3, 2, 1});
    m.cell_ids.resize(static_cast<std::size_t>(m.num_cells()));
    for (meld::Index e = 0; e < m.num_cells(); ++e) m.cell_ids[static_cast<std::size_t>(e)] = 100 + e;
    REQUIRE_NOTHROW(m.validate());
    // A unit cube shifted by half a cell in x: its own eight nodes, inside cells 100 and 101.
    const meld::Index first = m.num_nodes();
    m.nodes.conservativeResize(3, first + 8);
    for (int a = 0; a < 8; ++a) {
      const auto xi = meld::reference_point<meld::Hex8>(a);
      m.nodes.col(first + a) = meld::Vec<3>(1.0 + 0.5 * xi[0], 0.5 + 0.5 * xi[1], 0.5 + 0.5 * xi[2]);
    }
    meld::CornerNodes<meld::Hex8> c;
    for (int a = 0; a < 8; ++a) c[static_cast<std::size_t>(a)] = first + a;
    m.cells.push_back(c);
    m.cell_ids.push_back(7);
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("elements 100 and 7 overlap"), meld::Error);
  }
  SUBCASE("3D: a sliver overlap between two unconnected cells, and a touching one that is fine") {
    meld::Mesh<3> m;
    m.nodes.resize(3, 16);
    for (int a = 0; a < 8; ++a) {
      const auto xi = meld::reference_point<meld::Hex8>(a);
      const meld::Vec<3> p(0.5 * (xi[0] + 1), 0.5 * (xi[1] + 1), 0.5 * (xi[2] + 1));
      m.nodes.col(a) = p;
      m.nodes.col(8 + a) = p + meld::Vec<3>(0.999, 0.3, 0.2);  // overlaps by 1e-3 in x
    }
    m.cells = {{0, 1, 2, 3, 4, 5, 6, 7}, {8, 9, 10, 11, 12, 13, 14, 15}};
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("elements 0 and 1 overlap"), meld::Error);
    for (int a = 0; a < 8; ++a) m.nodes(0, 8 + a) += 0.001;  // now they touch along x = 1
    CHECK_NOTHROW(m.validate());
  }
  SUBCASE("3D: a cell turned 45 degrees about z, overlapping at a corner or clear of the other") {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(std::numbers::pi / 4, meld::Vec<3>::UnitZ()).toRotationMatrix();
    for (const double shift : {1.2, 2.5}) {
      CAPTURE(shift);
      meld::Mesh<3> m;
      m.nodes.resize(3, 16);
      for (int a = 0; a < 8; ++a) {
        const auto xi = meld::reference_point<meld::Hex8>(a);
        const meld::Vec<3> p(xi[0], xi[1], xi[2]);
        m.nodes.col(a) = p;
        m.nodes.col(8 + a) = R * p + meld::Vec<3>(shift, 0.0, 0.3);
      }
      m.cells = {{0, 1, 2, 3, 4, 5, 6, 7}, {8, 9, 10, 11, 12, 13, 14, 15}};
      if (shift < 2.0)
        CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("elements 0 and 1 overlap"), meld::Error);
      else
        CHECK_NOTHROW(m.validate());
    }
  }
  SUBCASE("2D: an extra quad4 across an edge of a grid, cell ids from a file") {
    auto m = meld::box_mesh<2>(meld::Vec<2>(0, 0), meld::Vec<2>(2, 2), {2, 2});
    m.cell_ids = {10, 11, 12, 13};
    const meld::Index first = m.num_nodes();
    m.nodes.conservativeResize(2, first + 4);
    m.nodes.col(first + 0) = meld::Vec<2>(0.5, 0.6);
    m.nodes.col(first + 1) = meld::Vec<2>(1.5, 0.6);
    m.nodes.col(first + 2) = meld::Vec<2>(1.5, 1.4);
    m.nodes.col(first + 3) = meld::Vec<2>(0.5, 1.4);
    m.cells.push_back({first, first + 1, first + 2, first + 3});
    m.cell_ids.push_back(20);
    CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("elements 10 and 20 overlap"), meld::Error);
  }
  SUBCASE("a jittered grid (warped hex faces) is not reported") {
    auto m = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(1, 1, 1), {5, 5, 5});
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.04, 0.04);
    for (meld::Index i = 0; i < m.num_nodes(); ++i)
      for (int k = 0; k < 3; ++k) m.nodes(k, i) += u(rng);
    CHECK_NOTHROW(m.validate());
  }
}
