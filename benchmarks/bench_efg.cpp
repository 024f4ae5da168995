// EFG zone costs (DESIGN 4-5), 3D, max-ent with the cubic-spline prior, all-EFG unit boxes of n^3
// cells with 3x3x3 Gauss points (27 n^3 integration points; n = 4, 7, 15 give about 1e3, 1e4, 1e5):
//   BM_EfgZone/n/dmax100      EfgZone construction alone: kd-tree, Voronoi spacing, support radii
//   BM_EfgTables/n/dmax100    EfgZone + add_efg_points: Voronoi + support search + N and grad N
//   BM_EfgVci/n/dmax100       apply_vci on those tables (variationally consistent integration)
//   BM_EfgAssembly/n/dmax100  one residual + tangent assembly over the EFG points (J2, elastic state)
// items = integration points; counter `support` = mean nodes per point. dmax100 = 100 d_max:
// 150 is the default (about 9 nodes per point), 235 gives about 32.
//   BM_PlateAssembly/refine/efg_percent  residual + tangent of the 3D plate with a hole
//     (meld::plate_with_hole_mesh), all FE (0) or with the 25 % of its cells nearest the hole as EFG
//     cells (VCI on, as with the default LU solver); items = assemblies, counters for the points.
#include <meld/approx/maxent.hpp>
#include <meld/assemble/assembler.hpp>
#include <meld/assemble/dof_map.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <benchmark/benchmark.h>

#include <algorithm>
#include <numeric>
#include <vector>

namespace {

using Family = meld::MaxEnt<3, meld::CubicSpline>;
constexpr int gauss_order = 3;

meld::Mesh<3> unit_box(int n) {
  return meld::box_mesh<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {n, n, n});
}

std::vector<meld::Index> all_cells(const meld::Mesh<3>& m) {
  std::vector<meld::Index> c(static_cast<std::size_t>(m.num_cells()));
  std::iota(c.begin(), c.end(), meld::Index{0});
  return c;
}

double mean_support(const meld::PointTable<3>& t) {
  return static_cast<double>(t.offset.back()) / static_cast<double>(t.size());
}

void BM_EfgZone(benchmark::State& state) {
  const auto mesh = unit_box(static_cast<int>(state.range(0)));
  const double dmax = static_cast<double>(state.range(1)) / 100.0;
  const auto cells = all_cells(mesh);
  for (auto _ : state) {
    meld::EfgZone<3> zone(mesh, cells, dmax);
    benchmark::DoNotOptimize(zone.spacing().data());
  }
  const auto points = static_cast<std::int64_t>(mesh.num_cells()) * gauss_order * gauss_order * gauss_order;
  state.SetItemsProcessed(state.iterations() * points);
  state.counters["points"] = static_cast<double>(points);
}

void BM_EfgTables(benchmark::State& state) {
  const auto mesh = unit_box(static_cast<int>(state.range(0)));
  const double dmax = static_cast<double>(state.range(1)) / 100.0;
  const auto cells = all_cells(mesh);
  const Family family{};
  meld::Index points = 0;
  double support = 0.0;
  for (auto _ : state) {
    meld::EfgZone<3> zone(mesh, cells, dmax);
    meld::PointTable<3> table;
    meld::add_efg_points<3>(mesh, zone, family, gauss_order, table);
    benchmark::DoNotOptimize(table.N.data());
    points = table.size();
    support = mean_support(table);
  }
  state.SetItemsProcessed(state.iterations() * points);
  state.counters["points"] = static_cast<double>(points);
  state.counters["support"] = support;
}

void BM_EfgVci(benchmark::State& state) {
  const auto mesh = unit_box(static_cast<int>(state.range(0)));
  const double dmax = static_cast<double>(state.range(1)) / 100.0;
  const Family family{};
  meld::EfgZone<3> zone(mesh, all_cells(mesh), dmax);
  meld::PointTable<3> table;
  meld::add_efg_points<3>(mesh, zone, family, gauss_order, table);
  const std::vector<char> is_efg(static_cast<std::size_t>(mesh.num_cells()), 1);
  for (auto _ : state) {
    // apply_vci starts again from dNt = dN, so repeating it on the same table is the same work.
    meld::apply_vci<3>(mesh, is_efg, zone, family, gauss_order, table);
    benchmark::DoNotOptimize(table.dNt.data());
  }
  state.SetItemsProcessed(state.iterations() * table.size());
  state.counters["support"] = mean_support(table);
}

// Residual and tangent with every DOF free, J2 from the virgin state at a small affine stretch
// (elastic everywhere), so the figure is the EFG-specific work around a cheap material update.
struct AssemblyCase {
  meld::PointTable<3> table;
  meld::DofMap<3> dofs;
  Eigen::VectorXd u;
};

void time_assembly(benchmark::State& state, AssemblyCase& c, const meld::PointMatrix<3>& X) {
  const meld::J2FiniteStrain material{};
  c.dofs.finalize();
  meld::Assembler<3> assembler(c.table, nullptr, c.dofs);
  c.u.setZero(c.dofs.num_dofs());
  for (meld::Index i = 0; i < X.cols(); ++i)
    c.u.segment<3>(3 * i) = 0.002 * meld::Vec<3>(1.0, -0.3, 0.5).cwiseProduct(X.col(i));
  std::vector<meld::J2FiniteStrain::State> old_states(static_cast<std::size_t>(c.table.size()),
                                                      material.initial_state());
  auto new_states = old_states;
  Eigen::VectorXd f;
  for (auto _ : state) {
    const auto rep = assembler.assemble(material, c.u, old_states, new_states, f);
    benchmark::DoNotOptimize(rep.status);
    benchmark::DoNotOptimize(assembler.matrix().valuePtr());
  }
  state.counters["nnz"] = static_cast<double>(assembler.matrix().nonZeros());
}

void BM_EfgAssembly(benchmark::State& state) {
  const auto mesh = unit_box(static_cast<int>(state.range(0)));
  const double dmax = static_cast<double>(state.range(1)) / 100.0;
  AssemblyCase c{{}, meld::DofMap<3>(mesh.num_nodes()), {}};
  meld::EfgZone<3> zone(mesh, all_cells(mesh), dmax);
  meld::add_efg_points<3>(mesh, zone, Family{}, gauss_order, c.table);
  c.table.shrink();
  time_assembly(state, c, mesh.nodes);
  state.SetItemsProcessed(state.iterations() * c.table.size());
  state.counters["support"] = mean_support(c.table);
}

void BM_PlateAssembly(benchmark::State& state) {
  const auto mesh = meld::plate_with_hole_mesh(static_cast<int>(state.range(0)));
  const double fraction = static_cast<double>(state.range(1)) / 100.0;
  // The cells nearest the hole axis (x = y = 0) become EFG cells.
  std::vector<meld::Index> order = all_cells(mesh);
  std::sort(order.begin(), order.end(), [&](meld::Index a, meld::Index b) {
    return mesh.centroid(a).head<2>().norm() < mesh.centroid(b).head<2>().norm();
  });
  const auto n_efg = static_cast<std::size_t>(fraction * static_cast<double>(mesh.num_cells()) + 0.5);
  std::vector<meld::Index> efg(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n_efg));
  std::vector<meld::Index> fe(order.begin() + static_cast<std::ptrdiff_t>(n_efg), order.end());
  std::sort(efg.begin(), efg.end());
  std::sort(fe.begin(), fe.end());
  AssemblyCase c{{}, meld::DofMap<3>(mesh.num_nodes()), {}};
  meld::add_fe_points<3>(mesh, fe, 2, c.table);
  const meld::Index fe_points = c.table.size();
  meld::EfgZone<3> zone(mesh, efg, 1.5);
  if (!zone.empty()) {
    const Family family{};
    meld::add_efg_points<3>(mesh, zone, family, gauss_order, c.table);
    std::vector<char> is_efg(static_cast<std::size_t>(mesh.num_cells()), 0);
    for (meld::Index e : efg) is_efg[static_cast<std::size_t>(e)] = 1;
    meld::apply_vci<3>(mesh, is_efg, zone, family, gauss_order, c.table);
  }
  c.table.shrink();
  time_assembly(state, c, mesh.nodes);
  state.SetItemsProcessed(state.iterations());
  state.counters["nodes"] = static_cast<double>(mesh.num_nodes());
  state.counters["fe_points"] = static_cast<double>(fe_points);
  state.counters["efg_points"] = static_cast<double>(c.table.size() - fe_points);
  state.counters["efg_cells"] = static_cast<double>(n_efg);
}

// Variants to be compared run next to each other (the machine is shared and noisy).
[[maybe_unused]] const bool registered = [] {
  for (int n : {4, 7, 15})
    for (int d : {150, 235}) {
      benchmark::RegisterBenchmark("BM_EfgZone", BM_EfgZone)->Args({n, d})->Unit(benchmark::kMillisecond);
      benchmark::RegisterBenchmark("BM_EfgTables", BM_EfgTables)->Args({n, d})->Unit(benchmark::kMillisecond);
      benchmark::RegisterBenchmark("BM_EfgVci", BM_EfgVci)->Args({n, d})->Unit(benchmark::kMillisecond);
      benchmark::RegisterBenchmark("BM_EfgAssembly", BM_EfgAssembly)
          ->Args({n, d})
          ->Unit(benchmark::kMillisecond);
    }
  for (int level : {1, 2})
    for (int percent : {0, 25})
      benchmark::RegisterBenchmark("BM_PlateAssembly", BM_PlateAssembly)
          ->Args({level, percent})
          ->Unit(benchmark::kMillisecond);
  return true;
}();

}  // namespace
