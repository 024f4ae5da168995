#pragma once
// What the two reference examples share besides the library: the command line (options.hpp), the
// progress line of DESIGN.md 10.3, the seed's study (FE only, adaptive, every adaptive stage fixed)
// and the error handling of main(). The policy bundles a command line can choose are compiled
// once, in bundles.cpp.

#include "guard.hpp"
#include "options.hpp"

#include <meld/io/restart.hpp>
#include <meld/io/step_recorder.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/runtime_hybrid_solver.hpp>

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

// Compiled once in bundles.cpp, not in every example.
extern template class meld::RuntimeHybridSolver<3, meld::J2FiniteStrain>;

namespace example {

using Solver = meld::RuntimeHybridSolver<3, meld::J2FiniteStrain>;

/// What one run leaves behind, for the study.
struct RunResult {
  std::vector<meld::io::StepRow> rows;
  std::vector<std::pair<int, std::filesystem::path>> stages;  // (step after which, discretisation file)
  meld::HybridTimings timings;
  double seconds = 0.0;
};

/// The --after option as the library's mode.
inline meld::AfterAdaptation after_adaptation(const Options& o) {
  return o.after == "resolve" ? meld::AfterAdaptation::resolve : meld::AfterAdaptation::equilibrate;
}

/// The estimator against a reference (--write-fields, --reference): after every step, the fields
/// the error is measured in are written, or the true error against a finer run's fields is
/// measured per zone; finish() writes effectivity.csv.
class FieldStudy {
 public:
  explicit FieldStudy(const Options& o) : o_(o) {}
  /// After step `step` (rep: what advance() reported).
  void after_step(const Solver& solver, int step, const meld::AdaptiveStepReport& rep);
  void finish() const;

 private:
  struct Row {
    int step;
    std::string zone;
    double estimated, exact, energy;
  };
  const Options& o_;
  std::vector<Row> rows_;
};

/// The restart state of a run: DIR/restart.bin after every completed step, and with --restart DIR
/// the run continued from it (the options that define the problem checked against the saved ones).
/// A test hook: with the environment variable MELD_EXAMPLE_KILL_AFTER_STEP=k the process kills
/// itself (SIGKILL) right after it saved step k, as a run killed there would stop.
class Restart {
 public:
  /// `program`: the example's name. With --restart, reads the state and checks the options
  /// (meld::Error naming the first that differs).
  Restart(const Options& o, const std::string& program);
  /// The first step to solve: 1, or the one after the saved step.
  int first_step() const { return state_ ? state_->step + 1 : 1; }
  /// Build the solver's discretisation, or restore the saved state onto it (after the boundary
  /// conditions).
  void start(Solver& solver);
  /// The recorder of the run: a new one, or one that holds the rows and stages of the steps done.
  meld::io::StepRecorder recorder(meld::io::RecorderOptions out) const;
  /// After step `step` is recorded: write restart.bin.
  void save(const Solver& solver, const meld::io::StepRecorder& recorder, int step) const;

 private:
  const Options& o_;
  std::vector<std::pair<std::string, std::string>> problem_;
  std::filesystem::path file_;
  std::optional<meld::io::RestartState<3>> state_;
  std::string solver_was_;  // the saved run's --solver where this one differs
};

/// With several processes: share the analysis of `solver` among them (RuntimeHybridSolver::share;
/// main() has checked the options). After the solver is made, before its discretisation is built.
void share(Solver& solver);

/// The first line of a run: the discretisation and the choices made.
void print_header(const Options& o, const std::string& name, const Solver& solver);
/// The progress line of a step (DESIGN.md 10.3), and with --verbose Newton's residuals.
void print_progress(const Options& o, const meld::io::StepRow& row, const meld::AdaptiveStepReport& rep,
                    const Solver& solver);
/// The last lines: the time split and where the table went.
void print_summary(const Options& o, const RunResult& r);

/// The option that set the size of the starting mesh ("--refine 2", "--divisions 16",
/// "--discretisation FILE"), for messages about it.
std::string size_option(const Options& o);

/// Parse the command line, then run the example once (`run`) or, with --study, the whole study
/// (`labels`: the example's name and axis labels for study.svg); returns the process exit code.
/// Every exception becomes one line on stderr and exit status 1 (guarded).
int main(int argc, char** argv, const Options& defaults, const meld::io::RecorderOptions& labels,
         const std::function<RunResult(const Options&)>& run);

}  // namespace example
