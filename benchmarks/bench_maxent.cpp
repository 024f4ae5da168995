// Max-ent shape functions: N + grad N per point for supports of k nodes (DESIGN 3.1), cold and
// warm-started Newton. Counters: newton_iters (mean Newton iterations per point) and failed (points
// whose status is not converged; with k = 8 in 3D a few points lie outside the hull of their 8
// nearest nodes).
#include "bench_common.hpp"

#include <meld/approx/maxent.hpp>

#include <benchmark/benchmark.h>

#include <cstddef>
#include <vector>

namespace {

constexpr int n_cases = 400;

template <int Dim>
void run_cold(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const auto cases = meld::bench::make_support_cases<Dim>(k, n_cases);
  const meld::MaxEnt<Dim> maxent;
  meld::ShapeValues<Dim> out;
  long iters = 0, failed = 0, points = 0;
  std::size_t c = 0;
  for (auto _ : state) {
    const auto& sc = cases[c];
    const meld::ShapeStatus st = maxent.evaluate(sc.x, sc.nodes, sc.radii, out);
    benchmark::DoNotOptimize(out.dN().data());
    benchmark::ClobberMemory();
    iters += out.iterations;
    failed += st != meld::ShapeStatus::converged;
    ++points;
    if (++c == cases.size()) c = 0;
  }
  state.SetItemsProcessed(points);
  state.counters["newton_iters"] = static_cast<double>(iters) / static_cast<double>(points);
  state.counters["failed"] = static_cast<double>(failed) / static_cast<double>(points);
}

// Warm start: each case is a pair of points 0.05 apart with the same support, the second started
// from the first one's lambda (as neighbouring integration points of a cell would be). Only the
// second, warm evaluation is timed.
template <int Dim>
void run_warm(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const auto cases = meld::bench::make_support_cases<Dim>(k, n_cases);
  const meld::MaxEnt<Dim> maxent;
  meld::ShapeValues<Dim> out;
  std::vector<meld::Vec<Dim>> x2, lambda0;
  for (const auto& sc : cases) {
    maxent.evaluate(sc.x, sc.nodes, sc.radii, out);
    lambda0.push_back(out.lambda);
    x2.push_back(sc.x + meld::Vec<Dim>::Constant(0.05 / std::sqrt(double(Dim))));
  }
  long iters = 0, failed = 0, points = 0;
  std::size_t c = 0;
  for (auto _ : state) {
    const auto& sc = cases[c];
    const meld::ShapeStatus st = maxent.evaluate(x2[c], sc.nodes, sc.radii, out, lambda0[c]);
    benchmark::DoNotOptimize(out.dN().data());
    benchmark::ClobberMemory();
    iters += out.iterations;
    failed += st != meld::ShapeStatus::converged;
    ++points;
    if (++c == cases.size()) c = 0;
  }
  state.SetItemsProcessed(points);
  state.counters["newton_iters"] = static_cast<double>(iters) / static_cast<double>(points);
  state.counters["failed"] = static_cast<double>(failed) / static_cast<double>(points);
}

void BM_MaxEnt2D(benchmark::State& state) { run_cold<2>(state); }
void BM_MaxEnt3D(benchmark::State& state) { run_cold<3>(state); }
void BM_MaxEnt3DWarm(benchmark::State& state) { run_warm<3>(state); }

}  // namespace

BENCHMARK(BM_MaxEnt2D)->Arg(8)->Arg(16)->Arg(32)->Arg(64)->Arg(128);
BENCHMARK(BM_MaxEnt3D)->Arg(8)->Arg(16)->Arg(32)->Arg(64)->Arg(128);
BENCHMARK(BM_MaxEnt3DWarm)->Arg(32);
