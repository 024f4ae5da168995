// FE assembly and Newton iterations on the plate with a hole (DESIGN 10.1), hex8, J2FiniteStrain.
//   BM_Assembly/fbar:F/plastic:P/tangent:T/threads:N
//       one assembly pass over the level-1 plate (1280 hex8, 2x2x2 Gauss) from the virgin state at
//       a uniform 3% stretch (P = 1: every point returns plastically) or 0.3% (P = 0: elastic);
//       T = 1 forms the tangent, T = 0 the residual only. items = elements.
//   BM_NewtonIteration/size:S/fbar:F
//       one Newton iteration as StaticSolver runs it: assembly with the tangent at an iterate of the
//       third load step, numerical factorisation (analysis reused) and one solve. S = 0, 1, 2:
//       the level-0 (303 nodes), level-1 (1805 nodes) and {3, 4}-division (3905 nodes) meshes.
//       F = 1: F-bar with SparseLU (the examples' default); F = 0: full integration with SimplicialLDLT.

#include "plate_case.hpp"

#include <meld/solve/linear_solvers.hpp>

#include <benchmark/benchmark.h>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace {

void BM_Assembly(benchmark::State& st) {
  const bool fbar = st.range(0) != 0, plastic = st.range(1) != 0;
  const auto tangent = st.range(2) != 0 ? meld::Tangent::compute : meld::Tangent::skip;
  const int threads = static_cast<int>(st.range(3));
#if defined(MELD_HAVE_OPENMP)
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
#else
  if (threads > 1) {
    st.SkipWithError("built without OpenMP");
    return;
  }
#endif
  static const auto mesh = meld::plate_with_hole_mesh(1);
  meld::PointTable<3> points, centres;
  std::vector<meld::Index> cells(static_cast<std::size_t>(mesh.num_cells()));
  std::iota(cells.begin(), cells.end(), meld::Index{0});
  meld::add_fe_points<3>(mesh, cells, 2, points, fbar ? &centres : nullptr);
  meld::DofMap<3> dofs(mesh.num_nodes());
  for (meld::Index i : mesh.node_set("symmetry_y")) dofs.constrain(i, 1);
  dofs.finalize();
  meld::Assembler<3> asmb(points, fbar ? &centres : nullptr, dofs);
  const double e = plastic ? 0.03 : 0.003;
  Eigen::VectorXd u(dofs.num_dofs()), f;
  for (meld::Index i = 0; i < mesh.num_nodes(); ++i)
    u.segment<3>(3 * i) =
        meld::Vec<3>(-0.3 * e * mesh.nodes(0, i), e * mesh.nodes(1, i), -0.3 * e * mesh.nodes(2, i));
  const std::vector<meld::J2FiniteStrain::State> old(static_cast<std::size_t>(points.size()));
  auto trial = old;
  meld::AssemblyReport rep;
  for (auto _ : st) {
    rep = asmb.assemble(bench::plate_material, u, old, trial, f, tangent);
    benchmark::DoNotOptimize(f.data());
    benchmark::ClobberMemory();
  }
#if defined(MELD_HAVE_OPENMP)
  omp_set_num_threads(saved);
#endif
  st.SetItemsProcessed(st.iterations() * asmb.num_cells());
  st.counters["plastic_pts"] = static_cast<double>(rep.plastic_points);
  // Time per integration point (printed in seconds with an SI prefix).
  st.counters["per_point"] = benchmark::Counter(static_cast<double>(points.size() * st.iterations()),
                                                benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Assembly)
    ->ArgNames({"fbar", "plastic", "tangent", "threads"})
    ->ArgsProduct({{0, 1}, {1}, {0, 1}, {1, 2}})
    ->Args({1, 0, 1, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

template <class Solver>
void newton_iteration(benchmark::State& st, meld::PlateWithHoleDivisions d, bool fbar) {
  bench::PlateCase& c = bench::plate_case(d, fbar);
  meld::Assembler<3> asmb(c.points, c.fbar_centres(), c.dofs());
  Solver solver;
  solver.analyze(asmb.matrix());
  auto trial = c.states();
  Eigen::VectorXd f, rhs, du;
  for (auto _ : st) {
    const auto rep = asmb.assemble(bench::plate_material, c.u_iterate, c.states(), trial, f);
    rhs = -c.dofs().restrict(f);
    const auto s1 = solver.factorize(asmb.matrix());
    const auto s2 = solver.solve(rhs, du);
    if (!rep.ok() || s1 != meld::SolverStatus::ok || s2 != meld::SolverStatus::ok) {
      st.SkipWithError("assembly or linear solve failed");
      break;
    }
    benchmark::DoNotOptimize(du.data());
  }
  st.counters["nodes"] = static_cast<double>(c.mesh.num_nodes());
  st.counters["equations"] = static_cast<double>(c.dofs().num_equations());
  st.counters["nnz"] = static_cast<double>(asmb.matrix().nonZeros());
}

void BM_NewtonIteration(benchmark::State& st) {
  static const meld::PlateWithHoleDivisions sizes[] = {{1, 2}, {2, 4}, {3, 4}};
  const auto d = sizes[st.range(0)];
  if (st.range(1) != 0)
    newton_iteration<meld::SparseLU>(st, d, true);
  else
    newton_iteration<meld::SimplicialLDLT>(st, d, false);
}
BENCHMARK(BM_NewtonIteration)
    ->ArgNames({"size", "fbar"})
    ->ArgsProduct({{0, 1, 2}, {1, 0}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
