// The SVG writers: line plots (io/svg_plot.hpp) and pictures of hexahedral meshes
// (io/svg_mesh.hpp): the faces that bound a body with hanging interfaces inside, and what an SVG
// picture of them contains.

#include <meld/adapt/refinement.hpp>
#include <meld/io/svg_mesh.hpp>
#include <meld/io/svg_plot.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace {

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

double face_area(const meld::Mesh<3>& m, const meld::CellFace& cf) {
  const auto fc = meld::face_corners<3>(cf.face);
  auto X = [&](int a) {
    return m.nodes.col(m.cells[static_cast<std::size_t>(cf.cell)]
                              [static_cast<std::size_t>(fc[static_cast<std::size_t>(a)])]);
  };
  return 0.5 * (X(2) - X(0)).cross(X(3) - X(1)).norm();
}

}  // namespace

TEST_CASE("outer_faces: the surface of a box with refined cells at a corner and inside") {
  auto m = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(1, 1, 1), {4, 4, 4});
  std::vector<char> efg(static_cast<std::size_t>(m.num_cells()), 1);
  std::vector<int> levels(efg.size(), 0);
  // Cell 0 touches three faces of the box; the cell at (1, 1, 1) of the 4^3 grid none.
  const std::vector<meld::Index> marked{0, 1 + 4 * 1 + 16 * 1};
  const auto rr = meld::refine_cells<3>(m, efg, levels, marked);
  REQUIRE(rr.cells_refined == 2);
  const auto all = meld::boundary_faces(m);
  const auto outer = meld::io::outer_faces(m);
  double area = 0.0;
  for (const auto& cf : outer) {
    area += face_area(m, cf);
    const meld::Vec<3> c = meld::face_centroid<3>(m, cf);
    const double to_surface = std::min(c.minCoeff(), 1.0 - c.maxCoeff());
    CHECK(to_surface <= 1e-12);
  }
  MESSAGE("boundary_faces " << all.size() << " (hanging interfaces included), outer_faces " << outer.size());
  // 6 * 16 faces of the box, three of them replaced by their four quarters.
  CHECK(outer.size() == 6 * 16 - 3 + 12);
  CHECK(area == doctest::Approx(6.0).epsilon(1e-12));
  // Hanging interfaces: cell 0 has three interior neighbours, the inner cell six, each with one
  // coarse face and four fine ones.
  CHECK(all.size() == outer.size() + (3 + 6) * 5);
}

TEST_CASE("write_faces_svg: the faces turned towards the viewer, coloured, with a legend") {
  const auto m = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(2, 1, 1), {1, 1, 1});
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  std::filesystem::create_directories(dir);
  const auto faces = meld::io::cell_faces(m, {1.0});
  REQUIRE(faces.size() == 6);
  const meld::io::SvgView view{.towards_viewer = {1.0, -1.0, 1.0}};
  meld::io::write_faces_svg(dir / "cube.svg", "one cell <zones>", m.nodes, faces,
                            {.categories = {"FE element", "EFG cell, level 0"}}, view);
  const std::string text = read_text(dir / "cube.svg");
  // Seen from (+x, -y, +z): the faces x = 2, y = 0 and z = 1.
  CHECK(count(text, "<polygon") == 3);
  CHECK(count(text, "EFG cell, level 0") == 1);
  CHECK(count(text, "one cell &lt;zones&gt;") == 1);
  CHECK(count(text, "</svg>") == 1);
  // Seen from below, the face z = 0 only.
  meld::io::write_faces_svg(dir / "below.svg", "below", m.nodes, faces, {.label = "value"},
                            {.towards_viewer = {0.0, 0.0, -1.0}, .up = {0.0, 1.0, 0.0}});
  CHECK(count(read_text(dir / "below.svg"), "<polygon") == 1);
}

TEST_CASE("write_faces_svg: bad input is an error and leaves no file") {
  const auto m = meld::box_mesh<3>(meld::Vec<3>(0, 0, 0), meld::Vec<3>(1, 1, 1), {1, 1, 1});
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  std::filesystem::create_directories(dir);
  auto faces = meld::io::cell_faces(m, {0.0});
  faces[2].nodes[1] = 8;
  std::filesystem::remove(dir / "bad.svg");
  CHECK_THROWS_WITH_AS(meld::io::write_faces_svg(dir / "bad.svg", "bad", m.nodes, faces, {}),
                       doctest::Contains("face 2 refers to node 8 of 8"), meld::Error);
  CHECK_FALSE(std::filesystem::exists(dir / "bad.svg"));
  CHECK_THROWS_AS(meld::io::write_faces_svg(dir / "bad.svg", "bad", m.nodes, meld::io::cell_faces(m, {0.0}),
                                            {}, {.towards_viewer = {0.0, 0.0, 2.0}, .up = {0.0, 0.0, 1.0}}),
                  meld::Error);
  CHECK_THROWS_WITH_AS(meld::io::cell_faces(m, {0.0, 1.0}), doctest::Contains("2 cell values for 1 cells"),
                       meld::Error);
}

TEST_CASE("SvgPlot: one polyline per series, the legend off the curves, bad series rejected") {
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  std::filesystem::create_directories(dir);
  meld::io::SvgPlot plot("reaction <N>", "u", "F");
  // Both curves rise steeply and then run along the top: the free corner is the bottom right.
  plot.add_series("fast", {0.0, 0.01, 0.5, 1.0}, {0.0, 1.0, 1.0, 0.98});
  plot.add_series("slow", {0.0, 0.02, 0.5, 1.0}, {0.0, 0.9, 0.95, 0.9});
  plot.write(dir / "plot.svg");
  const std::string text = read_text(dir / "plot.svg");
  CHECK(count(text, "<polyline") == 2);
  CHECK(count(text, "reaction &lt;N&gt;") == 1);
  const auto at = text.find("fill-opacity=\"0.85\"");
  REQUIRE(at != std::string::npos);
  const auto rect = text.rfind("<rect", at);
  const auto number = [&](const std::string& key) {
    const auto k = text.find(key + "=\"", rect);
    return std::stod(text.substr(k + key.size() + 2));
  };
  MESSAGE("legend at x = " << number("x") << ", y = " << number("y"));
  CHECK(number("x") > 360.0);  // right half of the 720 x 480 picture
  CHECK(number("y") > 240.0);  // bottom half
  CHECK_THROWS_WITH_AS(plot.add_series("bad", {0.0, 1.0}, {0.0}),
                       doctest::Contains("series 'bad' has 2 x and 1 y"), meld::Error);
}
