// The linear-solver policies on a plate tangent of about 11,700 equations: the plate with a hole at
// {3, 4} divisions (3905 nodes), tangent at an iterate of the third load step (plastic zone
// flowing), full integration (symmetric, so every solver applies) unless noted.
//   BM_Solver/S/analyze     symbolic analysis (ordering, elimination tree); once per pattern
//   BM_Solver/S/factorize   numerical factorisation with the analysis reused (once per iteration)
//   BM_Solver/S/solve       one solve with the factors (CG: the preconditioned iterations)
//   BM_Solver/lu_fbar/...   SparseLU on the unsymmetric F-bar tangent of the same mesh and state
// S = ldlt (SimplicialLDLT), lu (SparseLU), cg (ConjugateGradient + incomplete Cholesky), and
// cholmod (CHOLMOD supernodal LL^T, AMD or METIS ordering, whichever fills less; cholmod_amd with
// CHOLMOD's default ordering, cholmod_2 with two BLAS threads instead of one) and umfpack /
// umfpack_fbar (UMFPACK multifrontal LU) when meld was configured with them.

#include "plate_case.hpp"

#include <meld/solve/linear_solvers.hpp>

#include <benchmark/benchmark.h>

#include <map>
#include <string>
#include <type_traits>
#include <utility>

namespace {

struct System {
  Eigen::SparseMatrix<double> K;
  Eigen::VectorXd b;
};

const System& plate_system(bool fbar) {
  static std::map<bool, System> cache;
  auto it = cache.find(fbar);
  if (it != cache.end()) return it->second;
  bench::PlateCase& c = bench::plate_case({3, 4}, fbar);
  meld::Assembler<3> asmb(c.points, c.fbar_centres(), c.dofs());
  auto trial = c.states();
  Eigen::VectorXd f;
  asmb.assemble(bench::plate_material, c.u_iterate, c.states(), trial, f);
  return cache[fbar] = System{asmb.matrix(), -c.dofs().restrict(f)};
}

#if defined(MELD_HAVE_CHOLMOD)
struct CholmodTwoThreads : meld::Cholmod {
  CholmodTwoThreads() : meld::Cholmod({.blas_threads = 2}) {}
};
struct CholmodAmd : meld::Cholmod {
  CholmodAmd() : meld::Cholmod({.try_metis = false}) {}
};
#endif

enum class Phase { analyze, factorize, solve };

template <class Solver>
void BM_Solver(benchmark::State& st, Phase phase, bool fbar) {
  const System& sys = plate_system(fbar);
  Solver s;
  Eigen::VectorXd x;
  s.analyze(sys.K);
  if (s.factorize(sys.K) != meld::SolverStatus::ok || s.solve(sys.b, x) != meld::SolverStatus::ok) {
    st.SkipWithError("the solver failed on the plate tangent");
    return;
  }
  for (auto _ : st) {
    meld::SolverStatus r = meld::SolverStatus::ok;
    switch (phase) {
      case Phase::analyze:
        r = s.analyze(sys.K);
        break;
      case Phase::factorize:
        r = s.factorize(sys.K);
        break;
      case Phase::solve:
        r = s.solve(sys.b, x);
        break;
    }
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(x.data());
  }
  st.counters["equations"] = static_cast<double>(sys.K.rows());
  st.counters["nnz"] = static_cast<double>(sys.K.nonZeros());
  if (phase == Phase::solve) st.counters["rel_residual"] = (sys.K * x - sys.b).norm() / sys.b.norm();
  if constexpr (std::is_same_v<Solver, meld::ConjugateGradient>)
    if (phase == Phase::solve) st.counters["cg_iterations"] = s.iterations();
}

template <class Solver>
void register_solver(const std::string& label, bool fbar) {
  const std::pair<const char*, Phase> phases[] = {
      {"analyze", Phase::analyze}, {"factorize", Phase::factorize}, {"solve", Phase::solve}};
  for (const auto& [name, phase] : phases)
    benchmark::RegisterBenchmark(("BM_Solver/" + label + "/" + name).c_str(), [phase = phase,
                                                                               fbar](benchmark::State& st) {
      BM_Solver<Solver>(st, phase, fbar);
    })->Unit(benchmark::kMillisecond);
}

[[maybe_unused]] const bool registered = [] {
  register_solver<meld::SimplicialLDLT>("ldlt", false);
  register_solver<meld::SparseLU>("lu", false);
  register_solver<meld::ConjugateGradient>("cg", false);
#if defined(MELD_HAVE_CHOLMOD)
  register_solver<meld::Cholmod>("cholmod", false);
  register_solver<CholmodTwoThreads>("cholmod_2", false);
  register_solver<CholmodAmd>("cholmod_amd", false);
#endif
  register_solver<meld::SparseLU>("lu_fbar", true);
#if defined(MELD_HAVE_UMFPACK)
  register_solver<meld::Umfpack>("umfpack", false);
  register_solver<meld::Umfpack>("umfpack_fbar", true);
#endif
  return true;
}();

}  // namespace
