// The shared parts of the reference examples: progress lines, the study, main()'s error handling.

#include "example.hpp"

#include <meld/io/atomic_file.hpp>
#include <meld/io/csv.hpp>
#include <meld/io/svg_plot.hpp>
#if defined(MELD_HAVE_PETSC)
#include <meld/solve/petsc.hpp>
#endif

#include <meld/adapt/transfer.hpp>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>

namespace example {

namespace {

// fields_step_NNN.bin: "meld-fields 1\n", the number of points (int64), then per point 16 doubles:
// X (3), weight, tau (6), deps (6), in the components of meld::symmetric_components.
constexpr char fields_magic[] = "meld-fields 1\n";
constexpr int fields_columns = 16;

std::filesystem::path fields_file(const std::filesystem::path& dir, int step) {
  char name[40];
  std::snprintf(name, sizeof name, "fields_step_%03d.bin", step);
  return dir / name;
}

void write_fields(const std::filesystem::path& file, const meld::StepFields<3>& f) {
  meld::io::AtomicFile out(file);
  auto& os = out.stream();
  os.write(fields_magic, sizeof fields_magic - 1);
  const std::int64_t n = f.X.cols();
  os.write(reinterpret_cast<const char*>(&n), sizeof n);
  std::array<double, fields_columns> row{};
  for (Eigen::Index q = 0; q < f.X.cols(); ++q) {
    for (int k = 0; k < 3; ++k) row[static_cast<std::size_t>(k)] = f.X(k, q);
    row[3] = f.weight[static_cast<std::size_t>(q)];
    for (int k = 0; k < 6; ++k) {
      row[static_cast<std::size_t>(4 + k)] = f.tau(q, k);
      row[static_cast<std::size_t>(10 + k)] = f.deps(q, k);
    }
    os.write(reinterpret_cast<const char*>(row.data()), sizeof row);
  }
  out.commit();
}

// The reference's points (3 x n) and their fields (n x 12: tau, deps).
std::pair<meld::PointMatrix<3>, Eigen::MatrixXd> read_fields(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in)
    meld::raise("--reference: cannot open '", file.string(), "' (written by a run with --write-fields)");
  std::string magic(sizeof fields_magic - 1, '\0');
  std::int64_t n = -1;
  in.read(magic.data(), static_cast<std::streamsize>(magic.size()));
  in.read(reinterpret_cast<char*>(&n), sizeof n);
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  const auto header = static_cast<std::uintmax_t>(magic.size() + sizeof n);
  if (!in || magic != fields_magic || n < 1 || ec ||
      size != header + static_cast<std::uintmax_t>(n) * fields_columns * sizeof(double))
    meld::raise("--reference: '", file.string(),
                "' is not a fields file of --write-fields (or is truncated)");
  meld::PointMatrix<3> X(3, n);
  Eigen::MatrixXd v(n, 12);
  std::array<double, fields_columns> row{};
  for (Eigen::Index q = 0; q < n; ++q) {
    in.read(reinterpret_cast<char*>(row.data()), sizeof row);
    for (int k = 0; k < 3; ++k) X(k, q) = row[static_cast<std::size_t>(k)];
    for (int k = 0; k < 12; ++k) v(q, k) = row[static_cast<std::size_t>(4 + k)];
  }
  if (!in) meld::raise("--reference: reading '", file.string(), "' failed");
  return {std::move(X), std::move(v)};
}

}  // namespace

void FieldStudy::after_step(const Solver& solver, int step, const meld::AdaptiveStepReport& rep) {
  if (!o_.write_fields && o_.reference.empty()) return;
  // After a change the solver holds the new discretisation, whose step fields start from a
  // transferred state: not the step the estimate was made for.
  if (rep.adapt.changed) return;
  const meld::StepFields<3> f = solver.step_fields();
  if (o_.write_fields) write_fields(fields_file(o_.output, step), f);
  if (o_.reference.empty()) return;
  const auto [Xr, vr] = read_fields(fields_file(o_.reference, step));
  const meld::PointCloudFit<3> fit(Xr);
  const Eigen::MatrixXd ref = fit.fit_all(f.X, vr);
  const meld::ErrorEstimate est = solver.estimate_error();
  const auto& is_efg = solver.discretisation().is_efg;
  double exact[2] = {0.0, 0.0}, estimated[2] = {0.0, 0.0};
  bool present[2] = {false, false};
  for (Eigen::Index q = 0; q < f.X.cols(); ++q) {
    const auto i = static_cast<std::size_t>(q);
    const int z = is_efg[static_cast<std::size_t>(f.cell[i])] ? 1 : 0;
    const Eigen::Matrix<double, 6, 1> dt = (ref.row(q).head<6>() - f.tau.row(q)).transpose();
    const Eigen::Matrix<double, 6, 1> de = (ref.row(q).tail<6>() - f.deps.row(q)).transpose();
    exact[z] += f.weight[i] * meld::double_contraction6(dt, de);
  }
  for (Eigen::Index c = 0; c < est.error2.size(); ++c) {
    const int z = is_efg[static_cast<std::size_t>(c)] ? 1 : 0;
    estimated[z] += std::max(est.error2[c], 0.0);
    present[z] = true;
  }
  const char* names[2] = {"fe", "efg"};
  for (int z = 0; z < 2; ++z)
    if (present[z]) rows_.push_back({step, names[z], estimated[z], exact[z], est.energy * est.energy});
  rows_.push_back({step, "all", estimated[0] + estimated[1], exact[0] + exact[1], est.energy * est.energy});
}

void FieldStudy::finish() const {
  if (o_.reference.empty()) return;
  meld::io::AtomicFile out(o_.output / "effectivity.csv");
  auto& os = out.stream();
  os << "step,zone,estimated_error,true_error,effectivity,estimated_percent,true_percent\n";
  for (const auto& r : rows_) {
    const double e = std::sqrt(r.estimated), t = std::sqrt(std::max(r.exact, 0.0)), u = std::sqrt(r.energy);
    os << r.step << ',' << r.zone << ',' << e << ',' << t << ',' << (t > 0.0 ? e / t : NAN) << ','
       << (u > 0.0 ? 100.0 * e / u : NAN) << ',' << (u > 0.0 ? 100.0 * t / u : NAN) << '\n';
  }
  out.commit();
}

namespace {

std::string exact(double x) {
  char text[32];
  std::snprintf(text, sizeof text, "%.17g", x);
  return text;
}

// The options that define the problem and what is written per step: a restart must repeat them.
std::vector<std::pair<std::string, std::string>> problem_options(const Options& o,
                                                                 const std::string& program) {
  const auto on = [](bool b) { return std::string(b ? "on" : "off"); };
  // Comma-separated values (appended one by one: GCC 12 warns, wrongly, about "," + string).
  const auto list = [](const auto& values, const auto& text) {
    std::string s;
    for (const auto& v : values) {
      if (!s.empty()) s += ',';
      s += text(v);
    }
    return s;
  };
  const std::string divisions = list(o.divisions, [](int d) { return std::to_string(d); });
  const std::string region = o.has_efg_region ? list(o.efg_region, exact) : "none";
  return {{"program", program},
          {"--steps", std::to_string(o.steps)},
          {"--refine", std::to_string(o.refine)},
          {"--divisions", divisions.empty() ? "none" : divisions},
          {"--discretisation", o.discretisation.empty() ? "none" : o.discretisation.string()},
          {"--adapt", on(o.adapt)},
          {"--efg-region", region},
          {"--solver", o.solver},
          {"--family", o.family},
          {"--fbar", on(o.fbar)},
          {"--eta-bar", exact(o.eta_bar)},
          {"--max-level", std::to_string(o.max_level)},
          {"--max-nodes", std::to_string(o.max_nodes)},
          {"--efg-order", std::to_string(o.efg_order)},
          {"--stabilisation", exact(o.stabilisation)},
          {"--stabilisation-fit", o.stabilisation_fit},
          {"--after", o.after},
          {"--vtu", on(o.vtu)},
          {"--write-fields", on(o.write_fields)}};
}

}  // namespace

Restart::Restart(const Options& o, const std::string& program)
    : o_(o), problem_(problem_options(o, program)), file_(o.output / meld::io::restart_file_name) {
  if (o.restart.empty()) return;
  const std::string where = "--restart '" + o.restart.string() + "': ";
  std::error_code ec;
  if (!std::filesystem::exists(file_, ec))
    meld::raise(where, "no restart state '", file_.string(),
                "' (a run writes it there after every completed step)");
  doing("reading the restart state " + file_.string());
  state_ = meld::io::read_restart<3>(file_);
  const auto& saved = state_->problem;
  for (const auto& [key, value] : problem_) {
    const auto it = std::find_if(saved.begin(), saved.end(), [&](const auto& kv) { return kv.first == key; });
    const std::string was = it == saved.end() ? "(not recorded)" : it->second;
    if (was == value) continue;
    // The linear solver changes the answer only within its tolerance: a long run may go on with
    // another one (a direct solver that has grown too slow past the peak, say).
    if (key == "--solver") {
      solver_was_ = was;
      continue;
    }
    if (key == "program") meld::raise(where, "the state there is of a ", was, " run, not of ", value);
    meld::raise(where, "the run there was made with ", key, " ", was, ", this command line has ", key, " ",
                value, " (a restart continues the same problem: give the options of that run)");
  }
  if (state_->step > o.steps)
    meld::raise(where, "the state there is of step ", state_->step, ", beyond --steps ", o.steps);
}

void Restart::start(Solver& solver) {
  if (!state_) {
    solver.build();
    return;
  }
  doing("restoring the state of step " + std::to_string(state_->step));
  try {
    solver.restore(std::move(state_->checkpoint));
  } catch (const meld::Error& e) {
    meld::raise("--restart '", o_.restart.string(), "': ", file_.string(),
                " does not fit this run: ", e.what());
  }
  if (o_.quiet) return;
  std::printf("continuing after step %d (%s)", state_->step, file_.string().c_str());
  if (!solver_was_.empty())
    std::printf(", with --solver %s instead of %s", o_.solver.c_str(), solver_was_.c_str());
  std::printf("\n");
}

meld::io::StepRecorder Restart::recorder(meld::io::RecorderOptions out) const {
  if (!state_) return meld::io::StepRecorder(std::move(out));
  return meld::io::StepRecorder(std::move(out), state_->rows, state_->stages);
}

void Restart::save(const Solver& solver, const meld::io::StepRecorder& recorder, int step) const {
  doing("writing the restart state of step " + std::to_string(step));
  meld::io::RestartState<3> s;
  s.problem = problem_;
  s.step = step;
  s.checkpoint = solver.checkpoint();  // over several processes: collective, whole on each
  s.rows = recorder.rows();
  for (const auto& stage : recorder.stages()) s.stages.push_back(stage.first);
  // Under mpirun the first process writes it (the others wait for it in their next collective
  // call); a write that fails there ends that process with its error line, and the others with it.
  if (process_rank() == 0) meld::io::write_restart(file_, s);
  if (const char* kill = std::getenv("MELD_EXAMPLE_KILL_AFTER_STEP");
      kill && std::atoi(kill) == step && process_rank() == 0) {  // mpirun then ends the others
    std::fflush(stdout);
    std::raise(SIGKILL);
  }
}

void print_header(const Options& o, const std::string& name, const Solver& solver) {
  if (o.quiet) return;
  std::printf("%s: %ld nodes, %ld hex8 cells (%ld FE, %ld EFG), %s, %s, %d steps, solver %s, %s\n",
              name.c_str(), static_cast<long>(solver.num_nodes()),
              static_cast<long>(solver.mesh().num_cells()), static_cast<long>(solver.num_fe_cells()),
              static_cast<long>(solver.num_efg_cells()), o.family.c_str(),
              o.fbar ? ("F-bar, EFG stabilisation " + std::to_string(o.stabilisation).substr(0, 5) + " (" +
                        o.stabilisation_fit + " fit)")
                           .c_str()
                     : "full integration",
              o.steps, std::string(solver.solver_name()).c_str(),
              o.adapt ? ("adaptive, eta_bar " + std::to_string(o.eta_bar).substr(0, 5) + " %, max level " +
                         std::to_string(o.max_level) + ", " + o.after)
                            .c_str()
                      : "no adaptivity");
  for (const auto& w : solver.warnings()) std::printf("warning: %s\n", w.c_str());
}

void print_progress(const Options& o, const meld::io::StepRow& row, const meld::AdaptiveStepReport& rep,
                    const Solver& solver) {
  if (o.quiet) return;
  char eta_text[32] = "-";
  if (rep.estimated) std::snprintf(eta_text, sizeof eta_text, "%.1f%%", rep.eta);
  std::string changes;
  if (rep.adapt.changed)
    changes = "  [+" + std::to_string(rep.adapt.converted + rep.adapt.closure_converted) + " EFG, " +
              std::to_string(rep.adapt.refined) + " refined, +" + std::to_string(rep.adapt.nodes_added) +
              " nodes, equilibrium " + std::to_string(rep.adapt.equilibrium.iterations) + " iterations" +
              (rep.adapt.resolved ? ", step solved again" : "") + "]";
  if (rep.adapt.rejected)
    changes = "  [adaptation rejected, previous discretisation kept: " + rep.adapt.failure + "]";
  if (changes.empty() && rep.refused > 0)
    changes = "  [" + std::to_string(rep.refused) +
              " marked cells left as they are: their adaptation was rejected]";
  if (rep.deferred > 0)
    changes = "  [" + std::to_string(rep.deferred) + " marked cells deferred: fewer than the minimum batch]";
  std::printf(
      "step %3d/%d  load %.5g  reaction %.6g  newton %2d  residual %.2e%s  eta %s  nodes %ld  fe %ld  "
      "efg %ld  %.2f s%s\n",
      row.step, o.steps, row.displacement, row.reaction, rep.iterations(),
      rep.solve.last.residuals.empty() ? 0.0 : rep.solve.last.residuals.back(),
      rep.solve.cutbacks ? (" (" + std::to_string(rep.solve.cutbacks) + " cut-backs)").c_str() : "", eta_text,
      static_cast<long>(solver.num_nodes()), static_cast<long>(solver.num_fe_cells()),
      static_cast<long>(solver.num_efg_cells()), row.seconds, changes.c_str());
  if (o.verbose) {
    const auto sequence = [](const char* what, const meld::NewtonReport& nr) {
      std::printf("    %s:", what);
      for (double r : nr.residuals) std::printf(" %.2e", r);
      std::printf("\n");
    };
    sequence("relative residuals", rep.solve.last);
    if (const auto& f = rep.solve.first_failure; !f.failure.empty()) {
      std::printf("    first cut-back: %s\n", f.failure.c_str());
      sequence("its relative residuals", f);
    }
    if (rep.adapt.resolved)
      std::printf("    equilibrium failed: %s\n", rep.adapt.equilibrium_failure.c_str());
    if (rep.adapt.changed) sequence("equilibrium, relative residuals", rep.adapt.equilibrium.last);
  }
  std::fflush(stdout);
}

void print_summary(const Options& o, const RunResult& r) {
  if (o.quiet) return;
  const auto& t = r.timings;
  std::printf(
      "time %.2f s: tables %.2f, assembly %.2f, linear solves %.2f, estimation %.2f, refinement %.2f, "
      "transfer %.2f\n",
      r.seconds, t.tables, t.assembly, t.linear, t.estimation, t.refinement, t.transfer);
  std::printf("wrote %s\n", (o.output / "reaction.csv").string().c_str());
}

namespace {

// The rows a run wrote to `dir`/reaction.csv before it stopped (none if it wrote nothing).
RunResult completed_rows(const std::filesystem::path& dir) {
  RunResult r;
  const auto file = dir / "reaction.csv";
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return r;
  const auto t = meld::io::read_csv_columns(
      file, {"step", "displacement", "reaction", "newton_iterations", "nodes", "fe_elements", "efg_cells"});
  for (Eigen::Index i = 0; i < t.values.rows(); ++i) {
    meld::io::StepRow row;
    row.step = static_cast<int>(t.values(i, 0));
    row.displacement = t.values(i, 1);
    row.reaction = t.values(i, 2);
    row.newton_iterations = static_cast<int>(t.values(i, 3));
    row.nodes = static_cast<meld::Index>(t.values(i, 4));
    row.fe_elements = static_cast<meld::Index>(t.values(i, 5));
    row.efg_cells = static_cast<meld::Index>(t.values(i, 6));
    r.rows.push_back(row);
  }
  return r;
}

// The seed's comparison: FE only, the adaptive run, and a fixed run from every adaptive stage.
int study(const Options& base, const std::function<RunResult(const Options&)>& run,
          const meld::io::RecorderOptions& labels) {
  meld::io::SvgPlot plot(labels.name + ": FE, adaptive and fixed hybrid discretisations", labels.x_label,
                         labels.y_label);
  meld::io::AtomicFile summary(base.output / "study.csv");
  summary << "run,nodes,fe_elements,efg_cells,peak_reaction,final_reaction,seconds\n";
  auto record = [&](const std::string& what, const RunResult& r) {
    std::vector<double> xs{0.0}, ys{0.0};
    for (const auto& row : r.rows) {
      xs.push_back(row.displacement);
      ys.push_back(row.reaction);
    }
    plot.add_series(what, xs, ys);
    const double peak = *std::max_element(ys.begin(), ys.end());
    const auto& last = r.rows.back();
    summary << what << ',' << last.nodes << ',' << last.fe_elements << ',' << last.efg_cells << ',' << peak
            << ',' << last.reaction << ',' << r.seconds << '\n';
    if (!base.quiet)
      std::printf("study: %s done, peak %.6g, final %.6g\n\n", what.c_str(), peak, last.reaction);
  };
  std::vector<std::string> stopped;  // the fixed stages that did not reach the last step, and why
  Options fe = base;
  fe.adapt = false;
  fe.output = base.output / "fe_only";
  record("FE only", run(fe));
  Options ad = base;
  ad.adapt = true;
  ad.output = base.output / "adaptive";
  const RunResult adaptive = run(ad);
  for (const auto& [step, file] : adaptive.stages) {
    Options fixed = base;
    fixed.adapt = false;
    fixed.discretisation = file;
    fixed.has_efg_region = false;
    char dir[32];
    std::snprintf(dir, sizeof dir, "stage_step_%03d", step);
    fixed.output = base.output / dir;
    const std::string what = "fixed: stage after step " + std::to_string(step);
    try {
      const auto r = run(fixed);
      record(what + " (" + std::to_string(r.rows.back().nodes) + " nodes)", r);
    } catch (const meld::Error& e) {
      // A fixed stage that cannot follow the whole load history (a point of a fine cell inverts)
      // still shows its curve up to where it stopped; the study goes on and says so at the end.
      RunResult r = completed_rows(fixed.output);
      const std::string why = e.what();
      stopped.push_back(what + ": " + why);
      if (!base.quiet) std::printf("study: %s stopped: %s\n\n", what.c_str(), why.c_str());
      if (!r.rows.empty())
        record(what + " (" + std::to_string(r.rows.back().nodes) + " nodes, to step " +
                   std::to_string(r.rows.back().step) + ")",
               r);
    }
  }
  record("adaptive", adaptive);
  summary.commit();
  plot.write(base.output / "study.svg");
  if (!base.quiet) std::printf("wrote %s\n", (base.output / "study.svg").string().c_str());
  if (!stopped.empty())
    meld::raise(
        "study: ", stopped.size(), " fixed stage", stopped.size() > 1 ? "s" : "",
        " stopped before the last step (their curves up to there are in study.svg): ", stopped.front());
  return 0;
}

}  // namespace

namespace {

int& process_count() {
  static int n = 1;
  return n;
}

// A run over several processes: what it cannot do yet is refused on every process alike, before
// anything is built; "auto" takes petsc (its automatic method); the processes other than rank 0
// print nothing.
Options for_processes(Options o) {
  if (process_count() == 1) return o;
  const std::string why = " (a run over " + std::to_string(process_count()) + " processes, mpirun)";
  if (o.study) meld::raise("--study runs on one process only", why);
  if (o.write_fields || !o.reference.empty())
    meld::raise("--write-fields and --reference run on one process only", why);
  if (o.solver == "auto") {
    // petsc, with its automatic method (MUMPS while its factor fits in memory, GAMG beyond) unless
    // the command line names one (-meld_method).
    o.solver = "petsc";
    PetscBool given = PETSC_FALSE;
    PetscOptionsHasName(nullptr, "meld_", "-method", &given);
    if (!given) PetscOptionsSetValue(nullptr, "-meld_method", "auto");
  }
  if (o.solver != "petsc")
    meld::raise("--solver ", o.solver, " runs on one process only", why, ": use --solver petsc");
  if (process_rank() != 0) o.quiet = true;
  return o;
}

}  // namespace

void share([[maybe_unused]] Solver& solver) {
#if defined(MELD_HAVE_PETSC)
  if (process_count() > 1) solver.share(PETSC_COMM_WORLD);
#endif
}

int main(int argc, char** argv, const Options& defaults, const meld::io::RecorderOptions& labels,
         const std::function<RunResult(const Options&)>& run) {
  return guarded(argv[0], [&] {
    doing("reading the command line");
    Options o = parse(argc, argv, defaults);
#if defined(MELD_HAVE_PETSC)
    // PETSc for the whole run (--solver petsc), with the PETSc options of the command line.
    doing("starting PETSc");
    const meld::PetscSession petsc(o.petsc);
    MPI_Comm_rank(PETSC_COMM_WORLD, &process_rank());
    MPI_Comm_size(PETSC_COMM_WORLD, &process_count());
    o = for_processes(std::move(o));
#endif
    if (!o.study) {
      run(o);
      return 0;
    }
    return study(o, run, labels);
  });
}

std::string size_option(const Options& o) {
  if (!o.discretisation.empty()) return "--discretisation " + o.discretisation.string();
  if (!o.divisions.empty()) {
    std::string d = "--divisions " + std::to_string(o.divisions[0]);
    if (o.divisions.size() > 1) d += "," + std::to_string(o.divisions[1]);
    return d;
  }
  return "--refine " + std::to_string(o.refine);
}

}  // namespace example
