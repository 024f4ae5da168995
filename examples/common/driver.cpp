// The load-stepping loop of the reference examples, instantiated once for every shape family and
// linear solver the command line can choose (compiled once, linked into both examples).

#include "driver.hpp"

#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>
#include <meld/approx/weight.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/io/atomic_file.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/svg_mesh.hpp>
#include <meld/io/svg_plot.hpp>
#include <meld/io/vtu.hpp>

#include <cmath>
#include <limits>

namespace example {
namespace {

struct Row {
  int step, iterations;
  double displacement, reaction, seconds, eta;  // eta NaN: not estimated
  long nodes, fe, efg;
};

/// One run: its rows and the adaptive stages it wrote.
struct RunResult {
  std::vector<Row> rows;
  std::vector<std::pair<int, std::filesystem::path>> stages;  // (step after which, file)
  meld::HybridTimings timings;
  double seconds = 0.0;
};

std::pair<std::vector<double>, std::vector<double>> curve(const std::vector<Row>& rows) {
  std::vector<double> xs{0.0}, ys{0.0};
  for (const auto& r : rows) {
    xs.push_back(r.displacement);
    ys.push_back(r.reaction);
  }
  return {xs, ys};
}

template <template <int, class> class Shape, class Solver>
RunResult run(const Options& o, const Problem& p) {
  using Hybrid = meld::HybridSolver<3, meld::CubicSpline, Shape, meld::J2FiniteStrain, Solver>;
  typename Hybrid::Params params;
  params.material = p.material;
  params.fe.fbar = o.fbar;
  params.adapt.enabled = o.adapt;
  params.adapt.error.eta_bar = o.eta_bar;
  params.adapt.limits.max_level = o.max_level;
  params.adapt.limits.max_nodes = o.max_nodes;
  params.efg.gauss_order = o.efg_order;
  auto make = [&] {
    if (o.discretisation.empty()) return Hybrid(p.mesh, params);
    return Hybrid(meld::io::read_discretisation<3>(o.discretisation), params);
  };
  Hybrid solver = make();
  if (o.has_efg_region) {
    meld::Box<3> box;
    box.lo = meld::Vec<3>(o.efg_region[0], o.efg_region[1], o.efg_region[2]);
    box.hi = meld::Vec<3>(o.efg_region[3], o.efg_region[4], o.efg_region[5]);
    if (solver.convert_region_to_efg(box) == 0)
      meld::raise("--efg-region: no element centroid lies in the box");
  }
  p.boundary_conditions([&](const std::string& set, int k, double amplitude) {
    if (amplitude == 0.0)
      solver.fix(set, k);
    else
      solver.prescribe(set, k, amplitude);
  });
  std::filesystem::create_directories(o.output);
  meld::io::PvdIndex pvd(o.output / (p.name + ".pvd"));
  RunResult result;
  auto& rows = result.rows;
  // The discretisation on the reference body: FE elements and EFG cells by refinement level.
  auto write_zones = [&](const std::filesystem::path& file, int step) {
    std::vector<double> zone(static_cast<std::size_t>(solver.mesh().num_cells()));
    int top = 0;
    for (std::size_t c = 0; c < zone.size(); ++c) {
      const bool efg = solver.zones()[c] == meld::Zone::efg;
      zone[c] = efg ? 1.0 + solver.levels()[c] : 0.0;
      if (efg) top = std::max(top, 1 + solver.levels()[c]);
    }
    std::vector<std::string> names{"FE element"};
    for (int l = 0; l < top; ++l) names.push_back("EFG cell, level " + std::to_string(l));
    char title[160];
    std::snprintf(title, sizeof title, "%s after step %d: %ld nodes, %ld FE, %ld EFG", p.name.c_str(), step,
                  static_cast<long>(solver.num_nodes()), static_cast<long>(solver.num_fe_cells()),
                  static_cast<long>(solver.num_efg_cells()));
    meld::io::write_faces_svg(file, title, solver.mesh().nodes, meld::io::cell_faces(solver.mesh(), zone),
                              {.categories = names}, p.view);
  };
  auto write_tables = [&] {
    meld::io::AtomicFile csv(o.output / "reaction.csv");
    csv << "step,displacement,reaction,newton_iterations,nodes,fe_elements,efg_cells,error_percent\n";
    for (const auto& r : rows) {
      csv << r.step << ',' << r.displacement << ',' << r.reaction << ',' << r.iterations << ',' << r.nodes
          << ',' << r.fe << ',' << r.efg << ',';
      if (std::isfinite(r.eta)) csv << r.eta;
      csv << '\n';
    }
    csv.commit();
    meld::io::SvgPlot plot(p.name + ": reaction versus prescribed displacement", p.x_label, p.y_label);
    const auto [xs, ys] = curve(rows);
    plot.add_series(o.adapt ? "meld (adaptive)" : "meld (fixed discretisation)", xs, ys);
    plot.write(o.output / "reaction.svg");
  };
  if (!o.quiet)
    std::printf("%s: %ld nodes, %ld hex8 cells (%ld FE, %ld EFG), %s, %s, %d steps, solver %s, %s\n",
                p.name.c_str(), static_cast<long>(solver.num_nodes()),
                static_cast<long>(solver.mesh().num_cells()), static_cast<long>(solver.num_fe_cells()),
                static_cast<long>(solver.num_efg_cells()), o.family.c_str(),
                o.fbar ? "F-bar" : "full integration", o.steps, o.solver.c_str(),
                o.adapt ? ("adaptive, eta_bar " + std::to_string(o.eta_bar).substr(0, 5) + " %").c_str()
                        : "no adaptivity");
  if (!o.quiet)
    for (const auto& w : solver.warnings()) std::printf("warning: %s\n", w.c_str());
  const auto start = std::chrono::steady_clock::now();
  for (int step = 1; step <= o.steps; ++step) {
    const auto t0 = std::chrono::steady_clock::now();
    const double lambda = static_cast<double>(step) / o.steps;
    const auto rep = solver.advance(lambda, step);
    const double reaction = std::abs(solver.reaction(p.load_set)[p.load_component]);
    const double disp = std::abs(lambda * p.load_amplitude);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double eta = rep.estimated ? rep.eta : std::numeric_limits<double>::quiet_NaN();
    rows.push_back({step, rep.iterations(), disp, reaction, secs, eta, static_cast<long>(solver.num_nodes()),
                    static_cast<long>(solver.num_fe_cells()), static_cast<long>(solver.num_efg_cells())});
    write_tables();
    if (rep.adapt.changed) {
      char name[64];
      std::snprintf(name, sizeof name, "discretisation_step_%03d.txt", step);
      meld::io::write_discretisation<3>(o.output / name, solver.discretisation());
      result.stages.emplace_back(step, o.output / name);
      std::snprintf(name, sizeof name, "zones_step_%03d.svg", step);
      write_zones(o.output / name, step);
    }
    if (o.vtu) {
      char name[64];
      std::snprintf(name, sizeof name, "%s_%03d.vtu", p.name.c_str(), step);
      solver.write_vtu(o.output / name);
      pvd.add(disp, name);
    }
    if (!o.quiet) {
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
      std::printf(
          "step %3d/%d  load %.5g  reaction %.6g  newton %2d  residual %.2e%s  eta %s  nodes %ld  fe %ld  "
          "efg %ld  %.2f s%s\n",
          step, o.steps, disp, reaction, rep.iterations(),
          rep.solve.last.residuals.empty() ? 0.0 : rep.solve.last.residuals.back(),
          rep.solve.cutbacks ? (" (" + std::to_string(rep.solve.cutbacks) + " cut-backs)").c_str() : "",
          eta_text, static_cast<long>(solver.num_nodes()), static_cast<long>(solver.num_fe_cells()),
          static_cast<long>(solver.num_efg_cells()), secs, changes.c_str());
    }
    if (o.verbose && !o.quiet) {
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
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.timings = solver.timings();
  write_zones(o.output / "zones.svg", o.steps);
  {
    // Effective plastic strain on the deformed body (displacements drawn to scale).
    const Eigen::MatrixXd cells = solver.cell_fields();
    std::vector<double> eps_p(static_cast<std::size_t>(cells.cols()));
    for (std::size_t c = 0; c < eps_p.size(); ++c) eps_p[c] = cells(0, static_cast<Eigen::Index>(c));
    Eigen::Matrix3Xd x = solver.mesh().nodes;
    x += solver.nodal_displacements();
    char title[160];
    std::snprintf(title, sizeof title, "%s: effective plastic strain after step %d (deformed, true scale)",
                  p.name.c_str(), o.steps);
    meld::io::write_faces_svg(o.output / "plastic_strain.svg", title, x,
                              meld::io::cell_faces(solver.mesh(), eps_p),
                              {.label = "effective plastic strain", .min = 0.0}, p.view);
  }
  if (!o.quiet) {
    const auto& t = result.timings;
    std::printf(
        "time %.2f s: tables %.2f, assembly %.2f, linear solves %.2f, estimation %.2f, refinement %.2f, "
        "transfer %.2f\n",
        result.seconds, t.tables, t.assembly, t.linear, t.estimation, t.refinement, t.transfer);
    std::printf("wrote %s\n", (o.output / "reaction.csv").string().c_str());
  }
  return result;
}

template <template <int, class> class Shape>
RunResult run_solver(const Options& o, const Problem& p) {
  if (o.solver == "lu") return run<Shape, meld::SparseLU>(o, p);
  if (o.solver == "cg") return run<Shape, meld::ConjugateGradient>(o, p);
#if defined(MELD_HAVE_CHOLMOD)
  if (o.solver == "cholmod") return run<Shape, meld::Cholmod>(o, p);
#endif
#if defined(MELD_HAVE_UMFPACK)
  if (o.solver == "umfpack") return run<Shape, meld::Umfpack>(o, p);
#endif
  return run<Shape, meld::SimplicialLDLT>(o, p);
}

RunResult run_any(const Options& o, const Problem& p) {
  if (o.family == "mls") return run_solver<meld::MLS>(o, p);
  return run_solver<meld::MaxEnt>(o, p);
}

// The seed's comparison: FE only, the adaptive run, and a fixed run from every adaptive stage.
int study(const Options& base, const Problem& p) {
  meld::io::SvgPlot plot(p.name + ": FE, adaptive and fixed hybrid discretisations", p.x_label, p.y_label);
  meld::io::AtomicFile summary(base.output / "study.csv");
  summary << "run,nodes,fe_elements,efg_cells,peak_reaction,final_reaction,seconds\n";
  auto record = [&](const std::string& name, const RunResult& r) {
    const auto [xs, ys] = curve(r.rows);
    plot.add_series(name, xs, ys);
    double peak = 0.0;
    for (double y : ys) peak = std::max(peak, y);
    const auto& last = r.rows.back();
    summary << name << ',' << last.nodes << ',' << last.fe << ',' << last.efg << ',' << peak << ','
            << last.reaction << ',' << r.seconds << '\n';
    if (!base.quiet)
      std::printf("study: %s done, peak %.6g, final %.6g\n\n", name.c_str(), peak, last.reaction);
  };
  Options fe = base;
  fe.adapt = false;
  fe.output = base.output / "fe_only";
  record("FE only", run_any(fe, p));
  Options ad = base;
  ad.adapt = true;
  ad.output = base.output / "adaptive";
  const RunResult adaptive = run_any(ad, p);
  for (const auto& [step, file] : adaptive.stages) {
    Options fixed = base;
    fixed.adapt = false;
    fixed.discretisation = file;
    fixed.has_efg_region = false;
    char dir[32];
    std::snprintf(dir, sizeof dir, "stage_step_%03d", step);
    fixed.output = base.output / dir;
    const auto r = run_any(fixed, p);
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

int main(int argc, char** argv, const Options& defaults, const std::function<Problem(const Options&)>& make) {
  try {
    const Options o = parse(argc, argv, defaults);
    const Problem p = make(o);
    if (o.study) return study(o, p);
    run_any(o, p);
    return 0;
  } catch (const meld::Error& e) {
    std::cerr << argv[0] << ": error: " << e.what() << '\n';
    return 1;
  }
}

}  // namespace example
