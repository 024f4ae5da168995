// Distributed runs at scale (issue 15): the first load step of the all-FE F-bar plate with a hole
// (J2, the example's boundary conditions, u_y = 0.15 / steps) solved by a HybridSolver shared among the
// processes of `mpirun -np P` (meld::petsc_sharing: METIS parts, each process assembling its own
// cells, Newton's forces summed, PETSc across the processes). One benchmark iteration = that step:
// its Newton iterations, each an assembly of the process's points and a distributed linear solve.
//   BM_DistributedStep/<in-plane>/<layers>/<method>/<steps>   method 0 mumps, 1 gamg, 2 hypre
// steps 15: the example's first step (u_y = 0.01, yielding at the hole: 5-6 Newton iterations);
// steps 150: an elastic first step (u_y = 0.001: 2-3 iterations), for the largest case.
// Run under mpirun; every process runs the same benchmarks, a fixed single iteration each (Google
// Benchmark's own iteration count could differ between processes and leave one waiting in a
// collective call), the time is the slowest process's (manual time), and rank 0 reports.
// Counters: equations, newton (iterations of the step), krylov (the last solve's iterations),
// per_newton_s (step time / Newton iterations), assembly_s and linear_s (rank 0's engine timers),
// tables_s (rank 0: point tables and sparsity pattern), rss_max_MB and rss_min_MB (peak resident
// memory over the processes, getrusage, after the step: the whole program's peak).
//   OMPI_MCA_mpi_yield_when_idle=1 OMP_NUM_THREADS=1 mpirun --allow-run-as-root --oversubscribe
//     --bind-to none -np 2 build/bench/benchmarks/meld_bench_distributed --benchmark_filter='/15/17/1'
// The peak memory is the program's: give one benchmark per run (a filter) to read it per case.
// {15, 17} is about 10^6 equations (306k cells, 336k nodes), {17, 20} about 1.5 x 10^6, {8, 9} about
// 1.5 x 10^5.

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/parallel/petsc_sharing.hpp>
#include <meld/solve/petsc.hpp>

#include <benchmark/benchmark.h>
#include <mpi.h>
#include <sys/resource.h>

#include <chrono>
#include <iostream>
#include <string>
#include <vector>

namespace {

using HS = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::Petsc>;

double max_over(double x) {
  double r = x;
  MPI_Allreduce(&x, &r, 1, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
  return r;
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // kB on Linux
}

void BM_DistributedStep(benchmark::State& state) {
  const meld::PlateWithHoleDivisions d{static_cast<int>(state.range(0)), static_cast<int>(state.range(1))};
  const auto method = static_cast<meld::PetscParams::Method>(state.range(2));
  const auto steps = static_cast<double>(state.range(3));
  HS::Params params;
  params.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
  params.adapt.enabled = false;
  params.solver.method = method;
  HS solver(meld::all_fe_discretisation(meld::plate_with_hole_mesh(d)), params);
  solver.share(meld::petsc_sharing<HS>(PETSC_COMM_WORLD));
  solver.fix("symmetry_x", 0);
  solver.fix("symmetry_y", 1);
  solver.fix("symmetry_z", 2);
  solver.prescribe("load", 1, 0.15);
  solver.build();
  int newton = 0;
  for (auto _ : state) {
    MPI_Barrier(PETSC_COMM_WORLD);
    const auto t0 = std::chrono::steady_clock::now();
    const auto rep = solver.advance(1.0 / steps, 1, false);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    newton = rep.iterations();
    state.SetIterationTime(max_over(dt));
  }
  const auto t = solver.timings();
  int ranks = 1;
  MPI_Comm_size(PETSC_COMM_WORLD, &ranks);
  state.counters["ranks"] = ranks;
  state.counters["equations"] = static_cast<double>(solver.engine().dofs().num_equations());
  state.counters["newton"] = newton;
  state.counters["krylov"] = solver.engine().linear_solver().last_iterations();
  state.counters["per_newton_s"] = newton ? max_over(t.assembly + t.linear) / newton : 0.0;
  state.counters["assembly_s"] = t.assembly;
  state.counters["linear_s"] = t.linear;
  state.counters["tables_s"] = t.tables;
  state.counters["rss_max_MB"] = max_over(peak_rss_mb());
  state.counters["rss_min_MB"] = -max_over(-peak_rss_mb());
  state.counters["reaction"] = solver.reaction("load")[1];
}

// 10.6k, 41k, 151k equations with every method, the example's first step; 1.0M and 1.5M equations with
// GAMG (hypre takes 5 times MUMPS's time at 151k; the direct factor reaches this machine's memory
// near 10^6 equations), an elastic first step; and 151k with GAMG on that step too, to relate the two.
void sizes(benchmark::internal::Benchmark* b) {
  for (const auto& [a, l] : {std::pair{3, 4}, std::pair{5, 6}, std::pair{8, 9}})
    for (int m : {0, 1, 2}) b->Args({a, l, m, 15});
  b->Args({8, 9, 1, 150});
  b->Args({15, 17, 1, 150});
  b->Args({17, 20, 1, 150});
}
BENCHMARK(BM_DistributedStep)->Apply(sizes)->Iterations(1)->UseManualTime()->Unit(benchmark::kSecond);

// Ranks other than 0 report nothing.
class Quiet : public benchmark::BenchmarkReporter {
 public:
  bool ReportContext(const Context&) override { return true; }
  void ReportRuns(const std::vector<Run>&) override {}
};

}  // namespace

int main(int argc, char** argv) {
  const meld::PetscSession petsc(argc, argv);  // -meld_* options reach the solver
  benchmark::Initialize(&argc, argv);
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  try {
    if (rank == 0) {
      benchmark::RunSpecifiedBenchmarks();
    } else {
      Quiet quiet;
      benchmark::RunSpecifiedBenchmarks(&quiet);
    }
  } catch (const meld::Error& e) {
    std::cerr << "meld_bench_distributed (rank " << rank << "): " << e.what() << "\n";
    return 1;
  }
  benchmark::Shutdown();
  return 0;
}
