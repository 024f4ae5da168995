// meld::Partition without MPI: every cell in one part, each node owned by the lowest part among its
// cells, owned nodes and equations one contiguous block per part that together cover everything,
// the renumbered mesh the same body, and a ghost layer that holds every node a part's integration
// points read (FE corners and EFG supports) while staying a proper subset of the nodes.

#include <meld/approx/maxent.hpp>
#include <meld/assemble/dof_map.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/parallel/partition.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

namespace {

using meld::Index;

meld::Mesh<3> cube(int n) { return meld::box_mesh<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {n, n, n}); }

// The partition's invariants, checked from the mesh alone.
void check_partition(const meld::Mesh<3>& mesh, const meld::Partition& P, int parts) {
  const Index nc = mesh.num_cells(), nn = mesh.num_nodes();
  REQUIRE(P.parts == parts);
  REQUIRE(P.num_cells() == nc);
  REQUIRE(P.num_nodes() == nn);
  // Every cell in exactly one part, every part holding cells (the meshes here are big enough).
  std::vector<Index> per_part(static_cast<std::size_t>(parts), 0);
  for (int p : P.cell_part) {
    REQUIRE(p >= 0);
    REQUIRE(p < parts);
    ++per_part[static_cast<std::size_t>(p)];
  }
  Index listed = 0;
  for (int p = 0; p < parts; ++p) {
    CHECK(per_part[static_cast<std::size_t>(p)] > 0);
    const auto cells = P.cells_of(p);
    listed += static_cast<Index>(cells.size());
    for (Index e : cells) CHECK(P.cell_part[static_cast<std::size_t>(e)] == p);
  }
  CHECK(listed == nc);
  // The numbering is a permutation, and the owned blocks tile [0, nn) in part order.
  for (Index I = 0; I < nn; ++I)
    CHECK(P.old_id[static_cast<std::size_t>(P.new_id[static_cast<std::size_t>(I)])] == I);
  REQUIRE(P.node_begin.size() == static_cast<std::size_t>(parts) + 1);
  CHECK(P.node_begin.front() == 0);
  CHECK(P.node_begin.back() == nn);
  CHECK(std::is_sorted(P.node_begin.begin(), P.node_begin.end()));
  // Ownership: the lowest part among the node's cells, recomputed here.
  std::vector<int> lowest(static_cast<std::size_t>(nn), parts);
  for (Index e = 0; e < nc; ++e)
    for (Index I : mesh.cells[static_cast<std::size_t>(e)])
      lowest[static_cast<std::size_t>(I)] =
          std::min(lowest[static_cast<std::size_t>(I)], P.cell_part[static_cast<std::size_t>(e)]);
  Index wrong = 0;
  for (Index I = 0; I < nn; ++I) {
    const Index id = P.new_id[static_cast<std::size_t>(I)];
    const auto [b, e] = P.owned_nodes(lowest[static_cast<std::size_t>(I)]);
    wrong += !(id >= b && id < e) || P.owner(id) != lowest[static_cast<std::size_t>(I)];
  }
  CHECK(wrong == 0);
  // Within a block the old order is kept.
  for (int p = 0; p < parts; ++p) {
    const auto [b, e] = P.owned_nodes(p);
    for (Index id = b + 1; id < e; ++id)
      CHECK(P.old_id[static_cast<std::size_t>(id - 1)] < P.old_id[static_cast<std::size_t>(id)]);
  }
}

}  // namespace

TEST_CASE("partition: every cell in one part, nodes owned by their lowest part in contiguous blocks") {
  const auto mesh = cube(6);
  for (const bool metis : {true, false})
    for (int parts = 1; parts <= 5; ++parts) {
      CAPTURE(metis);
      CAPTURE(parts);
      const auto P = meld::partition_cells(mesh, parts, {.use_metis = metis});
      CHECK(P.method == (metis && meld::metis_available() && parts > 1 ? meld::PartitionMethod::metis
                                                                       : meld::PartitionMethod::bisection));
      check_partition(mesh, P, parts);
      // Balanced: bisection to within a cell per cut, METIS within its 3 % imbalance (and a cell).
      const double mean = static_cast<double>(mesh.num_cells()) / parts;
      for (int p = 0; p < parts; ++p) {
        const auto n = static_cast<double>(P.cells_of(p).size());
        CHECK(std::abs(n - mean) <= (P.method == meld::PartitionMethod::metis ? 0.05 * mean + 1 : 3.0));
      }
    }
}

TEST_CASE("partition: weighted bisection balances the weights, not the counts") {
  const auto mesh = cube(6);
  std::vector<double> w(static_cast<std::size_t>(mesh.num_cells()));
  for (Index e = 0; e < mesh.num_cells(); ++e)
    w[static_cast<std::size_t>(e)] = mesh.centroid(e)[0] < 0.5 ? 4.0 : 1.0;
  const auto P = meld::partition_cells(mesh, 2, {.use_metis = false}, w);
  check_partition(mesh, P, 2);
  double W[2] = {0.0, 0.0};
  for (Index e = 0; e < mesh.num_cells(); ++e)
    W[P.cell_part[static_cast<std::size_t>(e)]] += w[static_cast<std::size_t>(e)];
  CHECK(std::abs(W[0] - W[1]) <= 4.0);  // at most one heavy cell apart
  CHECK(P.cells_of(0).size() != P.cells_of(1).size());
  CHECK_THROWS_AS(meld::partition_cells(mesh, 2, {}, std::vector<double>(3, 1.0)), meld::Error);
  CHECK_THROWS_AS(meld::partition_cells(mesh, 0), meld::Error);
  std::vector<int> bad(static_cast<std::size_t>(mesh.num_cells()), 0);
  bad[5] = 2;
  CHECK_THROWS_AS(meld::partition_from_cell_parts(mesh, 2, bad), meld::Error);
}

TEST_CASE("partition: the renumbered mesh is the same body, and each part owns one block of equations") {
  auto mesh = cube(5);
  const auto P = meld::partition_cells(mesh, 3);
  const auto m = meld::renumbered(mesh, P);
  m.validate();
  for (Index e = 0; e < mesh.num_cells(); ++e)
    CHECK((m.cell_coordinates(e) - mesh.cell_coordinates(e)).norm() == 0.0);
  for (const auto& [name, ids] : mesh.node_sets) {
    const auto& mapped = m.node_sets.at(name);
    REQUIRE(mapped.size() == ids.size());
    CHECK(std::is_sorted(mapped.begin(), mapped.end()));
    for (Index I : ids)
      CHECK(std::binary_search(mapped.begin(), mapped.end(), P.new_id[static_cast<std::size_t>(I)]));
  }
  // Constraints on three faces: the blocks must still be contiguous, in part order, and covering.
  meld::DofMap<3> dofs(m.num_nodes());
  for (Index I : m.node_set("zmin"))
    for (int k = 0; k < 3; ++k) dofs.constrain(I, k);
  for (Index I : m.node_set("xmax")) dofs.constrain(I, 0);
  for (Index I : m.node_set("ymax")) dofs.constrain(I, 1);
  dofs.finalize();
  Index expected = 0;
  for (int p = 0; p < 3; ++p) {
    const auto [b, e] = meld::owned_equations(dofs, P, p);
    CHECK(b == expected);
    CHECK(e >= b);
    expected = e;
    const auto [n0, n1] = P.owned_nodes(p);
    Index free = 0;
    for (Index I = n0; I < n1; ++I)
      for (int k = 0; k < 3; ++k)
        if (const Index q = dofs.eq(I, k); q >= 0) {
          ++free;
          CHECK(q >= b);
          CHECK(q < e);
        }
    CHECK(free == e - b);
  }
  CHECK(expected == dofs.num_equations());
}

TEST_CASE("partition: the ghost layer holds every node the part's points read, and is not everything") {
  // 8 x 8 x 8 cells, an EFG zone in the half x + y < 1 (across any cut of a balanced partition).
  const auto mesh0 = cube(8);
  const auto P = meld::partition_cells(mesh0, 3);
  const auto mesh = meld::renumbered(mesh0, P);
  std::vector<char> is_efg(static_cast<std::size_t>(mesh.num_cells()), 0);
  std::vector<Index> fe, efg;
  for (Index e = 0; e < mesh.num_cells(); ++e) {
    const auto c = mesh.centroid(e);
    is_efg[static_cast<std::size_t>(e)] = c[0] + c[1] < 1.0;
    (is_efg[static_cast<std::size_t>(e)] ? efg : fe).push_back(e);
  }
  meld::EfgZone<3> zone(mesh, efg, 1.5);
  meld::PointTable<3> points, centres;
  meld::add_fe_points<3>(mesh, fe, 2, points, &centres);
  meld::add_efg_points<3>(mesh, zone, meld::MaxEnt<3, meld::CubicSpline>(), 3, points);
  const Index nn = mesh.num_nodes();
  Index efg_parts = 0;
  for (int p = 0; p < 3; ++p) {
    CAPTURE(p);
    const auto g = meld::ghost_layer(mesh, P, p, is_efg, zone);
    CHECK(std::is_sorted(g.ghosts.begin(), g.ghosts.end()));
    for (Index I : g.ghosts) CHECK(!g.owns(I));
    // Every node of every point of the part's cells, FE and EFG, F-bar centres included.
    Index missing = 0, read = 0, efg_points = 0;
    std::vector<char> corner(static_cast<std::size_t>(nn), 0);
    for (Index e : P.cells_of(p))
      for (Index I : mesh.cells[static_cast<std::size_t>(e)]) corner[static_cast<std::size_t>(I)] = 1;
    Index beyond_corners = 0;
    for (Index q = 0; q < points.size(); ++q) {
      if (P.cell_part[static_cast<std::size_t>(points.cell[static_cast<std::size_t>(q)])] != p) continue;
      efg_points += is_efg[static_cast<std::size_t>(points.cell[static_cast<std::size_t>(q)])];
      for (Index I : points.nodes(q)) {
        ++read;
        missing += !g.contains(I);
        beyond_corners += !corner[static_cast<std::size_t>(I)];
      }
    }
    for (Index z = 0; z < centres.size(); ++z)
      if (P.cell_part[static_cast<std::size_t>(centres.cell[static_cast<std::size_t>(z)])] == p)
        for (Index I : centres.nodes(z)) missing += !g.contains(I);
    CHECK(read > 0);
    CHECK(missing == 0);
    // A proper subset: the part reads a fraction of the nodes, with ghosts from the other parts.
    MESSAGE("part ", p, ": ", g.owned_end - g.owned_begin, " owned + ", g.ghosts.size(), " ghost nodes of ",
            nn, " (", 100.0 * static_cast<double>(g.size()) / static_cast<double>(nn), " %), ", efg_points,
            " EFG points");
    CHECK(!g.ghosts.empty());
    CHECK(g.size() < nn);
    CHECK(static_cast<double>(g.size()) < 0.8 * static_cast<double>(nn));
    // EFG supports reach past the corners of the part's cells: the layer must be wider than them.
    if (efg_points > 0) {
      ++efg_parts;
      CHECK(beyond_corners > 0);
    }
  }
  CHECK(efg_parts >= 2);  // the zone crosses a partition boundary
}
