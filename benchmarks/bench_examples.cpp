// Whole runs of the reference examples, as a user runs them (15 steps, reaction.csv, SVG and the
// VTU/PVD series written), through the examples' own driver: the speed targets of the FE and the
// adaptivity issues. One iteration per run; use --benchmark_repetitions for more.
//   BM_Example/plate_fe_3905           all-FE plate, --divisions 3,4 (3905 nodes), full integration
//   BM_Example/plate_fe_fbar_3905      the same with F-bar hex8
//   BM_Example/plate_adaptive          the plate's default adaptive run (303 nodes at the start)
//   BM_Example/footing_fe_729          all-FE footing, 729 nodes
//   BM_Example/footing_adaptive        the footing's default adaptive run
// Options after the name are passed as they are (e.g. the solver is the driver's default, auto).

#include "../examples/common/problems.hpp"

#include <benchmark/benchmark.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace {

void BM_Example(benchmark::State& st, bool plate, std::vector<std::string> args) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("meld_bench_example_" + std::to_string(reinterpret_cast<std::uintptr_t>(&st)));
  args.insert(args.begin(), plate ? "plate_with_hole" : "footing_vertical_cut");
  args.insert(args.end(), {"--quiet", "--output", dir.string()});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  for (auto _ : st) {
    const int rc =
        plate
            ? example::main(static_cast<int>(argv.size()), argv.data(), example::plate_with_hole_defaults(),
                            example::plate_with_hole_problem)
            : example::main(static_cast<int>(argv.size()), argv.data(),
                            example::footing_vertical_cut_defaults(), example::footing_vertical_cut_problem);
    if (rc != 0) st.SkipWithError("the example run failed");
  }
  std::filesystem::remove_all(dir);
}

[[maybe_unused]] const bool registered = [] {
  const auto add = [](const char* name, bool plate, std::vector<std::string> args) {
    benchmark::RegisterBenchmark((std::string("BM_Example/") + name).c_str(),
                                 [plate, args](benchmark::State& st) { BM_Example(st, plate, args); })
        ->Iterations(1)
        ->UseRealTime()
        ->Unit(benchmark::kSecond);
  };
  add("plate_fe_3905", true, {"--no-adapt", "--divisions", "3,4"});
  add("plate_fe_fbar_3905", true, {"--no-adapt", "--fbar", "--divisions", "3,4"});
  add("plate_adaptive", true, {});
  add("footing_fe_729", false, {"--no-adapt"});
  add("footing_adaptive", false, {});
  return true;
}();

}  // namespace
