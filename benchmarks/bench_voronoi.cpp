// Voronoi cells + volumes + h_I (DESIGN 4) for n nodes in the unit box: random clouds (2D, 3D),
// a perturbed and an exact lattice (3D), with and without natural neighbours. The cloud and the
// kd-tree are built outside the timed loop. `_1T` variants pin OpenMP to one thread; the others
// use every thread OpenMP offers (counter `threads`).
#include <meld/geometry/kdtree.hpp>
#include <meld/geometry/voronoi.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace {

template <int Dim>
meld::PointMatrix<Dim> random_cloud(meld::Index n, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  meld::PointMatrix<Dim> P(Dim, n);
  for (meld::Index i = 0; i < n; ++i)
    for (int k = 0; k < Dim; ++k) P(k, i) = u(rng);
  return P;
}

/// m^3 cell-centred lattice nodes of the unit box (m^3 closest to n), each moved by up to
/// `jitter` lattice spacings in every direction.
meld::PointMatrix<3> lattice(meld::Index n, double jitter, unsigned seed = 2) {
  const int m = static_cast<int>(std::lround(std::cbrt(static_cast<double>(n))));
  const double a = 1.0 / m;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  meld::PointMatrix<3> P(3, static_cast<meld::Index>(m) * m * m);
  meld::Index c = 0;
  for (int k = 0; k < m; ++k)
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i, ++c)
        for (int d = 0; d < 3; ++d) P(d, c) = (Eigen::Vector3d(i, j, k)[d] + 0.5 + jitter * u(rng)) * a;
  return P;
}

int threads_in_use() {
#if defined(MELD_HAVE_OPENMP)
  return omp_get_max_threads();
#else
  return 1;
#endif
}

template <int Dim>
void run(benchmark::State& state, const meld::PointMatrix<Dim>& P, bool neighbours, bool one_thread) {
  const meld::KdTree<Dim> tree(P);
  const meld::Box<Dim> box;
  meld::VoronoiOptions opt;
  opt.neighbours = neighbours;
#if defined(MELD_HAVE_OPENMP)
  const int saved = omp_get_max_threads();
  if (one_thread) omp_set_num_threads(1);
#else
  (void)one_thread;
#endif
  const int threads = threads_in_use();
  double volume = 0.0;
  for (auto _ : state) {
    const auto vd = meld::voronoi(tree, box, opt);
    benchmark::DoNotOptimize(vd.h.data());
    volume = vd.volume.sum();
  }
#if defined(MELD_HAVE_OPENMP)
  omp_set_num_threads(saved);
#endif
  state.SetItemsProcessed(state.iterations() * P.cols());
  state.counters["threads"] = threads;
  state.counters["volume_error"] = std::abs(volume - 1.0);
}

void BM_Voronoi3D(benchmark::State& state) { run<3>(state, random_cloud<3>(state.range(0)), false, false); }
void BM_Voronoi3D_1T(benchmark::State& state) { run<3>(state, random_cloud<3>(state.range(0)), false, true); }
void BM_Voronoi3D_Neighbours(benchmark::State& state) {
  run<3>(state, random_cloud<3>(state.range(0)), true, false);
}
void BM_Voronoi2D(benchmark::State& state) { run<2>(state, random_cloud<2>(state.range(0)), false, false); }
void BM_Voronoi2D_1T(benchmark::State& state) { run<2>(state, random_cloud<2>(state.range(0)), false, true); }
// Lattice spacing jitter 1e-3 (near-cospherical: many tiny faces) and 0 (exactly cospherical).
void BM_VoronoiPerturbedLattice3D(benchmark::State& state) {
  run<3>(state, lattice(state.range(0), 1e-3), true, false);
}
void BM_VoronoiLattice3D(benchmark::State& state) {
  run<3>(state, lattice(state.range(0), 0.0), true, false);
}

}  // namespace

// Multi-threaded runs: wall time per iteration, CPU time of the whole process.
BENCHMARK(BM_Voronoi3D)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_Voronoi3D_1T)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Voronoi3D_Neighbours)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_Voronoi2D)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_Voronoi2D_1T)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_VoronoiPerturbedLattice3D)
    ->Arg(1000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_VoronoiLattice3D)
    ->Arg(1000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
