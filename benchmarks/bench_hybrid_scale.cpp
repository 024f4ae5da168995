// The hybrid cost wall at scale (issue 14): one Newton iteration of the plate with a hole with a
// quarter of its cells as EFG background cells (the quarter nearest the net section y = 0, where
// the plate yields and the adaptive loop converts first) against the same mesh all-FE, both with
// F-bar and UMFPACK, at about 4k and 20k nodes.
//   BM_HybridIteration/<zone>/<nodes>   factorisation + solve of the tangent, new values each time
// zone = fe (all-FE) or efg25 (25 % EFG, max-ent, 2 x 2 x 2 Gauss points per cell as the
// examples). Counters: equations, nnz, nnz_per_row, assembly_s (assembly of the tangent and
// residual, per Newton iteration of the set-up step), peak_MB (UMFPACK). The set-up solves one small
// elastic step (u_y = 1e-4), which takes minutes at 20k nodes; filter the sizes:
//   meld_bench_hybrid_scale --benchmark_filter='/4k'

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <benchmark/benchmark.h>

#include <algorithm>
#include <map>
#include <memory>
#include <numeric>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#if defined(MELD_HAVE_UMFPACK)

namespace {

using Plate = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::Umfpack>;

struct Case {
  Eigen::SparseMatrix<double> K;
  Eigen::VectorXd b;
  double assembly_per_iteration = 0.0;
  meld::Index nodes = 0;
};

const Case& plate_case(meld::PlateWithHoleDivisions d, bool hybrid) {
  static std::map<std::tuple<int, int, bool>, Case> cache;
  const auto key = std::tuple{d.in_plane, d.layers, hybrid};
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  Plate::Params p;
  p.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
  p.efg.gauss_order = 2;
  p.adapt.enabled = false;
  Plate s(meld::plate_with_hole_mesh(d), p);
  if (hybrid) {
    // The quarter of the cells with the smallest centroid y.
    const auto& m = s.mesh();
    std::vector<meld::Index> cells(static_cast<std::size_t>(m.num_cells()));
    std::iota(cells.begin(), cells.end(), meld::Index{0});
    std::sort(cells.begin(), cells.end(),
              [&](meld::Index a, meld::Index c) { return m.centroid(a)[1] < m.centroid(c)[1]; });
    cells.resize(cells.size() / 4);
    s.convert_to_efg(cells);
  }
  s.fix("symmetry_x", 0);
  s.fix("symmetry_y", 1);
  s.fix("symmetry_z", 2);
  s.prescribe("load", 1, 1.0e-4);
  s.solve_to(1.0, 1);
  auto& e = s.engine();
  Case c;
  c.K = e.assembler().matrix();
  c.b = Eigen::VectorXd::LinSpaced(c.K.rows(), -1.0, 1.0);
  c.assembly_per_iteration =
      e.timings().assembly / static_cast<double>(std::max<meld::Index>(1, e.timings().factorizations + 1));
  c.nodes = s.num_nodes();
  return cache[key] = std::move(c);
}

void BM_HybridIteration(benchmark::State& st, meld::PlateWithHoleDivisions d, bool hybrid) {
  const Case& c = plate_case(d, hybrid);
  Eigen::SparseMatrix<double> K = c.K;
  meld::Umfpack s;
  Eigen::VectorXd x;
  s.analyze(K);
  bool scaled = false;
  for (auto _ : st) {
    const double f = scaled ? 1.0 / 1.25 : 1.25;
    for (Eigen::Index k = 0; k < K.nonZeros(); ++k) K.valuePtr()[k] *= f;
    scaled = !scaled;
    auto r = s.factorize(K);
    if (r == meld::SolverStatus::ok) r = s.solve(c.b, x);
    if (r != meld::SolverStatus::ok) {
      st.SkipWithError(std::string(meld::describe(r)).c_str());
      return;
    }
    benchmark::DoNotOptimize(x.data());
  }
  st.counters["nodes"] = static_cast<double>(c.nodes);
  st.counters["equations"] = static_cast<double>(K.rows());
  st.counters["nnz"] = static_cast<double>(K.nonZeros());
  st.counters["nnz_per_row"] = static_cast<double>(K.nonZeros()) / static_cast<double>(K.rows());
  st.counters["assembly_s"] = c.assembly_per_iteration;
  const auto& info = s.statistics();
  st.counters["peak_MB"] = info[UMFPACK_PEAK_MEMORY] * info[UMFPACK_SIZE_OF_UNIT] / 1.0e6;
}

[[maybe_unused]] const bool registered = [] {
  const std::pair<meld::PlateWithHoleDivisions, const char*> sizes[] = {{{3, 4}, "4k"}, {{6, 6}, "20k"}};
  for (const auto& [d, size] : sizes)
    for (const bool hybrid : {false, true})
      benchmark::RegisterBenchmark(
          (std::string("BM_HybridIteration/") + (hybrid ? "efg25/" : "fe/") + size).c_str(),
          [d = d, hybrid](benchmark::State& st) { BM_HybridIteration(st, d, hybrid); })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime()
          ->Iterations(2);
  return true;
}();

}  // namespace

#endif  // MELD_HAVE_UMFPACK
