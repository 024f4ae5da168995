// MLS shape functions: N + grad N per evaluation point for supports of k nodes (randomly perturbed
// lattice, every node with a non-zero weight). One item = one point.
//   meld_bench_mls --benchmark_filter=BM_MLS3D/32
#include <meld/approx/mls.hpp>

#include "bench_common.hpp"

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <vector>

namespace {

template <int Dim>
void bench_mls(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const auto cases = meld::bench::make_support_cases<Dim>(k, 256);
  const meld::MLS<Dim> mls;
  meld::ShapeValues<Dim> out;
  std::size_t i = 0, failed = 0;
  for (auto _ : state) {
    const auto& c = cases[i];
    if (mls.evaluate(c.x, c.nodes, c.radii, out) != meld::ShapeStatus::converged) ++failed;
    benchmark::DoNotOptimize(out.dN().data());
    benchmark::ClobberMemory();
    if (++i == cases.size()) i = 0;
  }
  if (failed) state.SkipWithError("an MLS evaluation did not converge");
  state.SetItemsProcessed(state.iterations());
}

void BM_MLS2D(benchmark::State& state) { bench_mls<2>(state); }
void BM_MLS3D(benchmark::State& state) { bench_mls<3>(state); }

}  // namespace

BENCHMARK(BM_MLS2D)->Arg(8)->Arg(16)->Arg(32)->Arg(64)->Arg(128);
BENCHMARK(BM_MLS3D)->Arg(8)->Arg(16)->Arg(32)->Arg(64)->Arg(128);
