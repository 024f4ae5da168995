// Support search (DESIGN 4): SupportSearch::query over 1e5 random nodes in the unit cube with one
// radius sized so the mean support holds about k nodes, for random query points (items = queries,
// counter `mean_support` = nodes found per query); and the kd-tree build over 1e5 nodes.
#include <meld/approx/support.hpp>
#include <meld/geometry/kdtree.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <random>

namespace {

meld::PointMatrix<3> random_cloud(meld::Index n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  meld::PointMatrix<3> P(3, n);
  for (meld::Index i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) P(k, i) = u(rng);
  return P;
}

void BM_SupportQuery3D(benchmark::State& state) {
  const meld::Index n = 100000;
  const double k = static_cast<double>(state.range(0));
  const meld::KdTree<3> tree(random_cloud(n, 1));
  // k = n * (4/3) pi r^3 in the interior of the unit cube
  const double r = std::cbrt(3.0 * k / (4.0 * std::numbers::pi * static_cast<double>(n)));
  const meld::SupportSearch<3> search(tree, Eigen::VectorXd::Constant(n, r));
  const meld::PointMatrix<3> Q = random_cloud(4096, 2);
  meld::Support<3> s;
  long found = 0, queries = 0;
  Eigen::Index q = 0;
  for (auto _ : state) {
    search.query(Q.col(q), s);
    benchmark::DoNotOptimize(s.nodes.data());
    found += s.n;
    ++queries;
    if (++q == Q.cols()) q = 0;
  }
  state.SetItemsProcessed(queries);
  state.counters["mean_support"] = static_cast<double>(found) / static_cast<double>(queries);
}

void BM_KdTreeBuild3D(benchmark::State& state) {
  const meld::PointMatrix<3> P = random_cloud(state.range(0), 3);
  for (auto _ : state) {
    meld::KdTree<3> tree(P);
    benchmark::DoNotOptimize(&tree);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}

}  // namespace

BENCHMARK(BM_SupportQuery3D)->Arg(8)->Arg(16)->Arg(32)->Arg(64);
BENCHMARK(BM_KdTreeBuild3D)->Arg(100000)->Unit(benchmark::kMillisecond);
