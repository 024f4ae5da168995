// Unsymmetric direct solvers on large F-bar plate tangents (issue 14): the cost of one Newton
// iteration (numerical factorisation with the analysis reused, then one solve) and of the symbolic
// analysis (once per sparsity pattern), side by side in one program. The plate with a hole at
// divisions {3, 4} / {5, 6} / {8, 9}: 10.6k / 41k / 151k equations, tangent at an iterate of the
// third load step (benchmarks/plate_case.hpp), F-bar (unsymmetric).
//   BM_Scale/<solver>/<equations>/iteration   factorize + solve
//   BM_Scale/<solver>/<equations>/analyze     symbolic analysis
// solver = umfpack (meld::Umfpack: the 64-bit interface, AMD or METIS, whichever is cheaper),
// umfpack_2 (the same with two BLAS threads), umfpack_amd (the same with AMD only), umfpack_legacy (the
// policy before issue 14: Eigen's UmfPackLU on the 32-bit interface with UMFPACK's default ordering, AMD), lu
// (Eigen's SparseLU, 10.6k only), mumps and gamg (meld::Petsc: MUMPS LU; GMRES + GAMG on all DOFs with a new
// hierarchy each time and the forcing term's first tolerance, 1e-4), cholmod_gmres and
// cholmod_gmres_1e-4 (meld::CholmodGmres: GMRES on the Cholesky factorisation of the symmetric part,
// a new factorisation every time, to 1e-10 and to 1e-4). Counters: equations, nnz, flops
// (UMFPACK's estimate), peak_MB (UMFPACK's peak memory of the factorisation), rel_residual. Large cases take
// minutes to set up; filter them:
//   meld_bench_scale --benchmark_filter='/41'

#include "plate_case.hpp"

#include <meld/solve/linear_solvers.hpp>

#include <benchmark/benchmark.h>

#include <map>
#include <string>
#include <type_traits>
#include <utility>

#if defined(MELD_HAVE_UMFPACK)
#include <Eigen/UmfPackSupport>
#endif
#if defined(MELD_HAVE_PETSC)
#include <meld/solve/petsc.hpp>
#endif

namespace {

struct System {
  Eigen::SparseMatrix<double> K;
  Eigen::VectorXd b;
  meld::DofLayout layout;  // for the solvers with the DofLayoutAware hook (AMG on all DOFs)
};

const System& plate_system(meld::PlateWithHoleDivisions d) {
  static std::map<std::pair<int, int>, System> cache;
  auto it = cache.find({d.in_plane, d.layers});
  if (it != cache.end()) return it->second;
  bench::PlateCase& c = bench::plate_case(d, true);
  meld::Assembler<3> asmb(c.points, c.fbar_centres(), c.dofs());
  auto trial = c.states();
  Eigen::VectorXd f;
  asmb.assemble(bench::plate_material, c.u_iterate, c.states(), trial, f);
  meld::DofLayout layout;
  layout.dim = 3;
  layout.coordinates = c.mesh.nodes;
  for (meld::Index k = 0; k < c.dofs().num_dofs(); ++k) layout.equation.push_back(c.dofs().eq(k));
  return cache[{d.in_plane, d.layers}] = System{asmb.matrix(), -c.dofs().restrict(f), std::move(layout)};
}

#if defined(MELD_HAVE_UMFPACK)
/// meld::Umfpack as it was before issue 14, for the comparison: Eigen's UmfPackLU on an `int`
/// matrix (UMFPACK's 32-bit interface), the symmetric strategy, UMFPACK's default ordering (AMD),
/// no iterative refinement.
class UmfpackLegacy
    : public meld::detail::DirectSolver<UmfpackLegacy, Eigen::UmfPackLU<Eigen::SparseMatrix<double>>,
                                        meld::UmfpackParams> {
 public:
  static constexpr std::string_view name = "umfpack_legacy";
  static constexpr bool symmetric_only = false;
  using DirectSolver::DirectSolver;

 private:
  friend DirectSolver;
  static void configure(Engine& s, const Params& p) {
    s.umfpackControl()(UMFPACK_STRATEGY) = UMFPACK_STRATEGY_SYMMETRIC;
    s.umfpackControl()(UMFPACK_IRSTEP) = p.refinement_steps;
  }
};

struct UmfpackAmd : meld::Umfpack {
  UmfpackAmd() : meld::Umfpack({.ordering = meld::UmfpackOrdering::amd}) {}
};
struct UmfpackTwoThreads : meld::Umfpack {
  UmfpackTwoThreads() : meld::Umfpack({.blas_threads = 2}) {}
};
#endif
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
/// meld::CholmodGmres solving to 1e-10 every time (no forcing), as accurate as a direct solve
/// needs to be for Newton's last iterations, with a new factorisation every time (no reuse: the
/// matrices here differ by a factor only, which would leave the Krylov iterations unchanged).
struct CholmodGmresTight : meld::CholmodGmres {
  CholmodGmresTight() : meld::CholmodGmres({.forcing = false, .reuse_iterations = 0}) {}
};
/// The same to 1e-4, the forcing term's first tolerance.
struct CholmodGmresLoose : meld::CholmodGmres {
  CholmodGmresLoose() : meld::CholmodGmres({.rtol = 1e-4, .forcing = false, .reuse_iterations = 0}) {}
};
#endif

#if defined(MELD_HAVE_PETSC)
/// meld::Petsc with its defaults (MUMPS LU), PETSc initialised on first use.
struct PetscMumps : meld::Petsc {
  PetscMumps() : meld::Petsc(session()) {}
  static const meld::PetscParams& session() {
    static const meld::PetscSession petsc;
    static const meld::PetscParams p{};
    return p;
  }
};
/// meld::Petsc with GMRES + GAMG on all DOFs (the layout: node blocks, rigid-body modes) and the
/// Newton driver's forcing term (here, with the same right-hand side each time, the first solve
/// of a load step's tolerance, 1e-4), but a new hierarchy for every factorisation (no reuse).
struct PetscGamg : meld::Petsc {
  PetscGamg() : meld::Petsc(params()) {}
  static const meld::PetscParams& params() {
    PetscMumps::session();
    static const meld::PetscParams p{.method = meld::PetscParams::Method::gamg, .reuse = false};
    return p;
  }
};
#endif

enum class Phase { iteration, analyze };

template <class Solver>
void BM_Scale(benchmark::State& st, meld::PlateWithHoleDivisions d, Phase phase) {
  const System& sys = plate_system(d);
  Solver s;
  if constexpr (meld::DofLayoutAware<Solver>) s.set_dof_layout(sys.layout);
  Eigen::VectorXd x;
  s.analyze(sys.K);
  if (const auto f = s.factorize(sys.K); f != meld::SolverStatus::ok) {
    st.SkipWithError(("factorisation failed: " + std::string(meld::describe(f))).c_str());
    return;
  }
  if (s.solve(sys.b, x) != meld::SolverStatus::ok) {
    st.SkipWithError("the solve failed");
    return;
  }
  // New values on the same pattern (and the same storage, so the analysis is kept) for every
  // factorisation, as in a Newton iteration: a backend may skip the work for unchanged values
  // (PETSc does when the matrix's state has not changed).
  Eigen::SparseMatrix<double> K = sys.K;
  bool scaled = false;
  for (auto _ : st) {
    meld::SolverStatus r = meld::SolverStatus::ok;
    if (phase == Phase::analyze) {
      r = s.analyze(K);
    } else {
      const double f = scaled ? 1.0 / 1.25 : 1.25;
      for (Eigen::Index k = 0; k < K.nonZeros(); ++k) K.valuePtr()[k] *= f;
      scaled = !scaled;
      r = s.factorize(K);
      if (r == meld::SolverStatus::ok) r = s.solve(sys.b, x);
    }
    if (r != meld::SolverStatus::ok) {
      st.SkipWithError("a repeated call failed");
      return;
    }
    benchmark::DoNotOptimize(x.data());
  }
  st.counters["equations"] = static_cast<double>(sys.K.rows());
  st.counters["nnz"] = static_cast<double>(sys.K.nonZeros());
  if (phase == Phase::iteration) st.counters["rel_residual"] = (K * x - sys.b).norm() / sys.b.norm();
#if defined(MELD_HAVE_UMFPACK)
  if constexpr (std::is_base_of_v<meld::Umfpack, Solver>) {
    if (phase == Phase::iteration) {
      const auto& info = s.statistics();
      st.counters["peak_MB"] = info[UMFPACK_PEAK_MEMORY] * info[UMFPACK_SIZE_OF_UNIT] / 1.0e6;
      st.counters["flops"] = info[UMFPACK_FLOPS];
      st.counters["metis"] = info[UMFPACK_ORDERING_USED] == UMFPACK_ORDERING_METIS ? 1.0 : 0.0;
    }
  }
#endif
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
  if constexpr (std::is_base_of_v<meld::CholmodGmres, Solver>) {
    st.counters["gmres_its"] = s.last_iterations();
    st.counters["lu"] = s.lu() ? 1.0 : 0.0;
  }
#endif
}

template <class Solver>
void register_solver(const std::string& label, meld::PlateWithHoleDivisions d, const std::string& size) {
  for (const auto& [name, phase] :
       {std::pair{"iteration", Phase::iteration}, std::pair{"analyze", Phase::analyze}})
    benchmark::RegisterBenchmark(("BM_Scale/" + label + "/" + size + "/" + name).c_str(),
                                 [d, phase = phase](benchmark::State& st) { BM_Scale<Solver>(st, d, phase); })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime()
        ->Iterations(phase == Phase::analyze ? 1 : 2);
}

[[maybe_unused]] const bool registered = [] {
  const std::pair<meld::PlateWithHoleDivisions, const char*> sizes[] = {
      {{3, 4}, "10k"}, {{5, 6}, "41k"}, {{8, 9}, "151k"}};
  for (const auto& [d, size] : sizes) {
#if defined(MELD_HAVE_UMFPACK)
    register_solver<meld::Umfpack>("umfpack", d, size);
    register_solver<UmfpackTwoThreads>("umfpack_2", d, size);
    register_solver<UmfpackAmd>("umfpack_amd", d, size);
    register_solver<UmfpackLegacy>("umfpack_legacy", d, size);
#endif
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
    register_solver<CholmodGmresTight>("cholmod_gmres", d, size);
    register_solver<CholmodGmresLoose>("cholmod_gmres_1e-4", d, size);
#endif
#if defined(MELD_HAVE_PETSC)
    register_solver<PetscMumps>("mumps", d, size);
    register_solver<PetscGamg>("gamg", d, size);
#endif
    if (d.in_plane == 3) register_solver<meld::SparseLU>("lu", d, size);
  }
  return true;
}();

}  // namespace
