// Whole runs of the reference problems as the examples run them (15 steps; reaction.csv, SVG and the
// VTU/PVD series written by meld::io::StepRecorder), through the library alone: the speed targets
// of the FE and the adaptivity issues. One iteration per run; use --benchmark_repetitions for more.
//   BM_Example/plate_fe_3905           all-FE plate, divisions 3,4 (3905 nodes), full integration
//   BM_Example/plate_fe_fbar_3905      the same with F-bar hex8
//   BM_Example/plate_adaptive          the plate's default adaptive run (303 nodes at the start)
//   BM_Example/footing_fe_729          all-FE footing, 729 nodes
//   BM_Example/footing_adaptive        the footing's default adaptive run (2000-node cap)
// The linear solver is "auto", as in the examples.

#include <meld/io/step_recorder.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/runtime_hybrid_solver.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace {

using Solver = meld::RuntimeHybridSolver<3, meld::J2FiniteStrain>;

/// A reference problem of DESIGN.md 10 as plain data.
struct Problem {
  std::string name;
  meld::Mesh<3> mesh;
  meld::J2FiniteStrain::Params material;
  std::vector<meld::BoundaryCondition> conditions;
  std::string load_set;
  int load_component = 0;
  double load = 0.0;  // prescribed displacement at the last step (magnitude)
};

Problem plate(int in_plane, int layers) {
  return {"plate_with_hole",
          meld::plate_with_hole_mesh(meld::PlateWithHoleDivisions{.in_plane = in_plane, .layers = layers}),
          {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3},
          {{"symmetry_x", 0}, {"symmetry_y", 1}, {"symmetry_z", 2}, {"load", 1, 0.15}},
          "load",
          1,
          0.15};
}

Problem footing() {
  return {"footing_vertical_cut",
          meld::footing_mesh(0),
          {.E = 2.0e4, .nu = 0.3, .sigma_y = 30.0},
          {{"roller_x", 0}, {"roller_y", 1}, {"base", 0}, {"base", 1}, {"base", 2}, {"footing", 2, -0.1}},
          "footing",
          2,
          0.1};
}

void run(const Problem& p, const Solver::Params& params, const std::filesystem::path& dir) {
  Solver solver(meld::all_fe_discretisation(p.mesh), params);
  solver.prescribe(p.conditions);
  solver.build();
  meld::io::StepRecorder recorder({.directory = dir, .name = p.name});
  const int steps = 15;
  for (int step = 1; step <= steps; ++step) {
    const double lambda = static_cast<double>(step) / steps;
    const auto rep = solver.advance(lambda, step);
    recorder.record(solver,
                    {.step = step,
                     .displacement = lambda * p.load,
                     .reaction = std::abs(solver.reaction(p.load_set)[p.load_component]),
                     .newton_iterations = rep.iterations(),
                     .error_percent = rep.estimated ? rep.eta : std::nan("")},
                    rep.adapt.changed);
  }
  recorder.finish(solver);
}

void BM_Example(benchmark::State& st, const Problem& p, const Solver::Params& params) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("meld_bench_example_" + std::to_string(reinterpret_cast<std::uintptr_t>(&st)));
  for (auto _ : st) {
    try {
      run(p, params, dir);
    } catch (const meld::Error& e) {
      st.SkipWithError(e.what());
    }
  }
  std::filesystem::remove_all(dir);
}

[[maybe_unused]] const bool registered = [] {
  const auto add = [](const char* name, Problem p, bool adapt, bool fbar, long max_nodes) {
    Solver::Params params;
    params.material = p.material;
    params.adapt.enabled = adapt;
    params.fbar = fbar;
    params.efg_order = 2;  // the examples' default (examples/common/options.hpp)
    params.adapt.limits.max_level = 2;
    params.adapt.limits.max_nodes = max_nodes;
    benchmark::RegisterBenchmark(
        (std::string("BM_Example/") + name).c_str(),
        [p = std::move(p), params](benchmark::State& st) { BM_Example(st, p, params); })
        ->Iterations(1)
        ->UseRealTime()
        ->Unit(benchmark::kSecond);
  };
  add("plate_fe_3905", plate(3, 4), false, false, 5000);
  add("plate_fe_fbar_3905", plate(3, 4), false, true, 5000);
  add("plate_adaptive", plate(1, 2), true, false, 5000);
  add("footing_fe_729", footing(), false, false, 2000);
  add("footing_adaptive", footing(), true, false, 2000);
  return true;
}();

}  // namespace
