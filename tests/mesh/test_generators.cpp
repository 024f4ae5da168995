// Generators added for the FE verification problems: the annular sector (thick-walled cylinder) and
// plate-with-hole meshes between the refinement levels.

#include <meld/fe/gauss.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <numbers>

namespace {

double polygon_area(const meld::Mesh<2>& m) {
  const meld::TensorGauss<2> g(2);
  double v = 0.0;
  for (meld::Index e = 0; e < m.num_cells(); ++e)
    for (int q = 0; q < g.size(); ++q)
      v += g.weights[static_cast<std::size_t>(q)] *
           meld::jacobian_determinant<2>(m.cell_coordinates(e), g.points[static_cast<std::size_t>(q)]);
  return v;
}

}  // namespace

TEST_CASE("ring sector mesh: sizes, orientation, radii, grading, sets and the polygonal area") {
  const double a = 1.0, b = 2.0;
  const auto m = meld::ring_sector_mesh_2d(a, b, 6, 8, std::numbers::pi / 2, 3.0);
  CHECK(m.num_nodes() == 7 * 9);
  CHECK(m.num_cells() == 6 * 8);
  CHECK_NOTHROW(m.validate());  // positive orientation, no coincident nodes
  REQUIRE(m.node_set("inner").size() == 9);
  REQUIRE(m.node_set("outer").size() == 9);
  for (meld::Index i : m.node_set("inner")) CHECK(m.nodes.col(i).norm() == doctest::Approx(a));
  for (meld::Index i : m.node_set("outer")) CHECK(m.nodes.col(i).norm() == doctest::Approx(b));
  CHECK(m.node_set("symmetry_y").size() == 7);
  CHECK(m.node_set("symmetry_x").size() == 7);
  for (meld::Index i : m.node_set("symmetry_y")) CHECK(std::abs(m.nodes(1, i)) < 1e-14);
  for (meld::Index i : m.node_set("symmetry_x")) CHECK(std::abs(m.nodes(0, i)) < 1e-14);
  // Radial sizes grow outwards by the requested ratio (along the x axis).
  std::vector<double> r;
  for (meld::Index i : m.node_set("symmetry_y")) r.push_back(m.nodes(0, i));
  std::sort(r.begin(), r.end());
  CHECK((r[6] - r[5]) / (r[1] - r[0]) == doctest::Approx(3.0));
  // Area of the polygonal sector: 8 trapezoids between the chords of the circles r = a and r = b.
  const double dt = std::numbers::pi / 2 / 8;
  CHECK(polygon_area(m) == doctest::Approx(8 * 0.5 * std::sin(dt) * (b * b - a * a)).epsilon(1e-12));
  // Other angles name only theta_min / theta_max; bad input raises.
  const auto third = meld::ring_sector_mesh_2d(a, b, 2, 3, std::numbers::pi / 3);
  CHECK_NOTHROW(third.validate());
  CHECK(third.node_sets.count("symmetry_x") == 0);
  CHECK(third.node_set("theta_max").size() == 3);
  CHECK_THROWS_AS(meld::ring_sector_mesh_2d(2.0, 1.0, 2, 2), meld::Error);
  CHECK_THROWS_AS(meld::ring_sector_mesh_2d(1.0, 2.0, 0, 2), meld::Error);
}

TEST_CASE("plate with a hole by divisions: level meshes reproduced, intermediate sizes valid") {
  const auto m0 = meld::plate_with_hole_mesh(0);
  const auto d0 = meld::plate_with_hole_mesh(meld::PlateWithHoleDivisions{.in_plane = 1, .layers = 2});
  CHECK(d0.num_nodes() == m0.num_nodes());
  CHECK(d0.nodes == m0.nodes);
  CHECK(d0.node_set("load") == m0.node_set("load"));
  const auto m = meld::plate_with_hole_mesh(meld::PlateWithHoleDivisions{.in_plane = 3, .layers = 4});
  CHECK(m.num_nodes() == 3905);  // 781 nodes in the plane x 5
  CHECK(m.num_cells() == 9 * 80 * 4);
  CHECK_NOTHROW(m.validate());
  for (meld::Index i : m.node_set("hole")) CHECK(m.nodes.col(i).head<2>().norm() == doctest::Approx(0.5));
  CHECK(m.node_set("top_z").size() == 781);
  CHECK_THROWS_AS(meld::plate_with_hole_mesh(meld::PlateWithHoleDivisions{.in_plane = 0}), meld::Error);
  CHECK_THROWS_AS(meld::plate_with_hole_mesh(meld::PlateWithHoleDivisions{.in_plane = 2, .layers = 0}),
                  meld::Error);
}
