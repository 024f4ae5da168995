// Saved discretisations (mesh, sets, zones, levels): exact round trip and file:line errors.

#include <meld/io/discretisation.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

namespace {

std::filesystem::path temp_path(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  std::filesystem::create_directories(dir);
  return dir / name;
}

std::filesystem::path write_temp(const std::string& name, const std::string& text) {
  const auto p = temp_path(name);
  std::ofstream(p) << text;
  return p;
}

const char* small_2d =
    "meld-discretisation 1\n"
    "# a single quad\n"
    "dim 2\n"
    "nodes 4\n"
    "0 0\n1 0\n1 1\n0 1\n"
    "cells 1\n"
    "7 efg 2 0 1 2 3\n"
    "node_set left 2\n0 3\n"
    "face_set bottom 1\n0 0\n"
    "end\n";

}  // namespace

TEST_CASE("discretisation: the plate with its sets, zones and levels survives a round trip exactly") {
  meld::Discretisation<3> d;
  d.mesh = meld::plate_with_hole_mesh(0);
  d.mesh.nodes(0, 5) += 1e-4 / 3.0;  // a coordinate with all 17 digits in use
  d.is_efg.assign(d.mesh.cells.size(), 0);
  d.level.assign(d.mesh.cells.size(), 0);
  for (std::size_t c = 0; c < d.is_efg.size(); c += 3) {
    d.is_efg[c] = 1;
    d.level[c] = static_cast<int>(c % 4);
  }
  const auto p = temp_path("plate.disc");
  meld::io::write_discretisation<3>(p, d);
  const auto r = meld::io::read_discretisation<3>(p);
  CHECK(r.mesh.nodes == d.mesh.nodes);
  CHECK(r.mesh.cells == d.mesh.cells);
  CHECK(r.is_efg == d.is_efg);
  CHECK(r.level == d.level);
  CHECK(r.mesh.node_sets == d.mesh.node_sets);
  CHECK(r.mesh.face_sets == d.mesh.face_sets);
  CHECK(r.mesh.cell_sets == d.mesh.cell_sets);
  for (meld::Index e = 0; e < d.mesh.num_cells(); ++e) CHECK(r.mesh.cell_id(e) == d.mesh.cell_id(e));
}

TEST_CASE("discretisation: a hand-written 2D file reads, and errors name the file and the line") {
  const auto d = meld::io::read_discretisation<2>(write_temp("ok.disc", small_2d));
  CHECK(d.mesh.num_nodes() == 4);
  CHECK(d.mesh.cell_id(0) == 7);
  CHECK(d.is_efg[0] == 1);
  CHECK(d.level[0] == 2);
  CHECK(d.mesh.node_set("left") == std::vector<meld::Index>{0, 3});
  CHECK(d.mesh.face_set("bottom").front() == meld::CellFace{0, 0});

  auto bad = [](const std::string& name, const std::string& from, const std::string& to) {
    std::string text = small_2d;
    text.replace(text.find(from), from.size(), to);
    return write_temp(name, text);
  };
  using meld::io::read_discretisation;
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("magic.disc", "meld-discretisation 1", "gmsh 4")),
                       doctest::Contains("magic.disc:1: not a meld discretisation"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<3>(write_temp("dim.disc", small_2d)),
                       doctest::Contains("dim.disc:3: the file holds a 2D discretisation"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("coord.disc", "1 0\n1 1", "1 x\n1 1")),
                       doctest::Contains("coord.disc:6: node 1: expected 2 coordinates"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("zone.disc", "7 efg", "7 mesh")),
                       doctest::Contains("zone.disc:10: cell 0: zone must be fe or efg"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("record.disc", "node_set left", "edge_set left")),
                       doctest::Contains("record.disc:11: unknown record 'edge_set'"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("range.disc", "0 3\nface", "0 9\nface")),
                       doctest::Contains("range.disc:12: node_set 'left': expected 2 indices below 4"),
                       meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("short.disc", "end\n", "")),
                       doctest::Contains("short.disc:15: unexpected end of file"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(bad("inverted.disc", "0 1 2 3", "0 3 2 1")),
                       doctest::Contains("inverted.disc: element 7 is inverted"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(temp_path("missing.disc")),
                       doctest::Contains("cannot open discretisation file"), meld::Error);
}

TEST_CASE_TEMPLATE("discretisation: refined EFG cells relabelled FE are rejected, naming the elements", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // Issue 17: such a file ran to the end with 2.5 times the correct reaction. The centre cell of a
  // 3 x 3 grid is refined; the closure converts its eight neighbours, each of which has a new
  // node on an edge or face (in 2D only the four edge neighbours). Relabelling all of them FE
  // leaves those with hanging nodes.
  constexpr int Dim = T::value;
  std::array<int, Dim> div;
  div.fill(3);
  if constexpr (Dim == 3) div[2] = 1;
  meld::Discretisation<Dim> d;
  d.mesh = meld::box_mesh<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Ones(), div);
  d.mesh.cell_ids.resize(d.mesh.cells.size());
  for (std::size_t e = 0; e < d.mesh.cells.size(); ++e)
    d.mesh.cell_ids[e] = 100 + static_cast<meld::Index>(e);
  d.is_efg.assign(d.mesh.cells.size(), 0);
  d.level.assign(d.mesh.cells.size(), 0);
  d.is_efg[4] = 1;
  const std::vector<meld::Index> marked{4};
  const auto rep = meld::refine_cells(d.mesh, d.is_efg, d.level, marked);
  REQUIRE(rep.cells_refined == 1);
  REQUIRE(rep.cells_converted == (Dim == 3 ? 8 : 4));
  const std::string all = Dim == 3 ? "100, 101, 102, 103, 105, 106, 107, 108" : "101, 103, 105, 107";
  const std::string rest = Dim == 3 ? "100, 102, 103, 105, 106, 107, 108" : "103, 105, 107";
  const auto good = temp_path("refined.disc");
  meld::io::write_discretisation<Dim>(good, d);
  CHECK_NOTHROW(meld::io::read_discretisation<Dim>(good));  // as refine_cells left it: valid

  std::fill(d.is_efg.begin(), d.is_efg.end(), char(0));  // every cell FE: the refined ones too
  const auto bad = temp_path("relabelled.disc");
  meld::io::write_discretisation<Dim>(bad, d);
  CHECK_THROWS_WITH_AS(
      meld::io::read_discretisation<Dim>(bad),
      doctest::Contains(("relabelled.disc: FE elements " + all + " have hanging nodes").c_str()),
      meld::Error);
  // One of them EFG again: the message names the others.
  d.is_efg[1] = 1;
  meld::io::write_discretisation<Dim>(bad, d);
  CHECK_THROWS_WITH_AS(meld::io::read_discretisation<Dim>(bad),
                       doctest::Contains(("FE elements " + rest + " have").c_str()), meld::Error);
  // The check itself, as the solver's gate (validated_layout) calls it for a discretisation built in code.
  CHECK_THROWS_WITH_AS(meld::check_no_hanging_nodes(d, "here: "),
                       doctest::Contains(("here: FE elements " + rest).c_str()), meld::Error);
}

TEST_CASE("discretisation: counts beyond what the file holds, lines without end and directories are errors") {
  using meld::io::read_discretisation;
  // Issue 17: "nodes 1e12" was a bad_alloc, a 57-byte file claiming 4e7 cells touched 2.9 GB.
  const std::string head = "meld-discretisation 1\ndim 3\n";
  const auto nodes = write_temp("many_nodes.disc", head + "nodes 1000000000000\n0 0 0\n");
  CHECK_THROWS_WITH_AS(
      read_discretisation<3>(nodes),
      doctest::Contains("many_nodes.disc:3: 1000000000000 nodes announced, but the 6 bytes left"),
      meld::Error);
  const auto cells = write_temp("many_cells.disc", head + "nodes 1\n0 0 0\ncells 40000000\n");
  CHECK(std::filesystem::file_size(cells) == 57);
  CHECK_THROWS_WITH_AS(read_discretisation<3>(cells),
                       doctest::Contains("many_cells.disc:5: 40000000 cells announced"), meld::Error);
  const auto negative = write_temp("negative.disc", head + "nodes -3\n");
  CHECK_THROWS_WITH_AS(read_discretisation<3>(negative),
                       doctest::Contains("negative.disc:3: expected a non-negative number of nodes"),
                       meld::Error);
  const auto set =
      write_temp("many_entries.disc",
                 std::string(small_2d).replace(std::string(small_2d).find("left 2"), 6, "left 99999999999"));
  CHECK_THROWS_WITH_AS(read_discretisation<2>(set), doctest::Contains("99999999999 set entries announced"),
                       meld::Error);
  // A stream of unknown size: the records are read as they come, the count cannot run ahead.
  std::istringstream unsized(head + "nodes 1000000000000\n0 0 0\n");
  CHECK_THROWS_WITH_AS(read_discretisation<3>(unsized, "pipe", std::nullopt),
                       doctest::Contains("pipe:5: unexpected end of file"), meld::Error);
  std::istringstream unsized_set(
      std::string(small_2d).replace(std::string(small_2d).find("left 2"), 6, "left 999999999999"));
  CHECK_THROWS_WITH_AS(read_discretisation<2>(unsized_set, "pipe", std::nullopt),
                       doctest::Contains("do not fit on one line"), meld::Error);
  // /dev/zero has no newline and no end: the line limit ends it.
  if (std::filesystem::exists("/dev/zero"))
    CHECK_THROWS_WITH_AS(read_discretisation<3>("/dev/zero"),
                         doctest::Contains("/dev/zero:1: line longer than 268435456 bytes"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<3>(std::filesystem::temp_directory_path()),
                       doctest::Contains("Is a directory"), meld::Error);
  CHECK_THROWS_WITH_AS(read_discretisation<2>(temp_path("missing.disc")),
                       doctest::Contains("No such file or directory"), meld::Error);
}
