// The shared parts of the reference examples: progress lines, the study, main()'s error handling.

#include "example.hpp"

#include <meld/io/atomic_file.hpp>
#include <meld/io/svg_plot.hpp>
#if defined(MELD_HAVE_PETSC)
#include <meld/solve/petsc.hpp>
#endif

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace example {

void print_header(const Options& o, const std::string& name, const Solver& solver) {
  if (o.quiet) return;
  std::printf("%s: %ld nodes, %ld hex8 cells (%ld FE, %ld EFG), %s, %s, %d steps, solver %s, %s\n",
              name.c_str(), static_cast<long>(solver.num_nodes()),
              static_cast<long>(solver.mesh().num_cells()), static_cast<long>(solver.num_fe_cells()),
              static_cast<long>(solver.num_efg_cells()), o.family.c_str(),
              o.fbar ? "F-bar" : "full integration", o.steps, std::string(solver.solver_name()).c_str(),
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
    const auto r = run(fixed);
    record("fixed: stage after step " + std::to_string(step) + " (" + std::to_string(r.rows.back().nodes) +
               " nodes)",
           r);
  }
  record("adaptive", adaptive);
  summary.commit();
  plot.write(base.output / "study.svg");
  if (!base.quiet) std::printf("wrote %s\n", (base.output / "study.svg").string().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv, const Options& defaults, const meld::io::RecorderOptions& labels,
         const std::function<RunResult(const Options&)>& run) {
  return guarded(argv[0], [&] {
    doing("reading the command line");
    const Options o = parse(argc, argv, defaults);
#if defined(MELD_HAVE_PETSC)
    // PETSc for the whole run (--solver petsc), with the PETSc options of the command line.
    doing("starting PETSc");
    const meld::PetscSession petsc(o.petsc);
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
