#pragma once
// Shared command line, load stepping and output of the two reference examples (DESIGN.md 10.3):
// reaction.csv, a VTU file per step with a PVD index, reaction.svg, and one progress line per step.

#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>
#include <meld/approx/weight.hpp>
#include <meld/core/error.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/io/atomic_file.hpp>
#include <meld/io/svg_plot.hpp>
#include <meld/io/vtu.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/mesh.hpp>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

namespace example {

struct Options {
  int steps = 15;
  int refine = 0;
  bool adapt = true;
  std::filesystem::path output;
  std::string solver = "auto";
  std::string family = "maxent";
  bool fbar = true;
  bool quiet = false;
  bool vtu = true;
  bool has_efg_region = false;
  std::array<double, 6> efg_region{};  // xmin, ymin, zmin, xmax, ymax, zmax
};

inline void usage(const char* prog, const Options& d, std::ostream& os) {
  os << "usage: " << prog << " [options]\n"
     << "  --steps N        number of equal load steps (default " << d.steps << ")\n"
     << "  --refine LEVEL   uniform mesh refinement level, each level 2^3 times the elements (default 0)\n"
     << "  --no-adapt       keep the initial discretisation (no FE-to-EFG conversion or refinement)\n"
     << "  --output DIR     where reaction.csv, reaction.svg and the VTU/PVD files go (default "
     << d.output.string() << ")\n"
     << "  --solver NAME    auto | ldlt | lu | cg"
     <<
#if defined(MELD_HAVE_CHOLMOD)
      " | cholmod"
     <<
#endif
      "  (default auto: lu with F-bar, ldlt without)\n"
     << "  --efg-region xmin,ymin,zmin,xmax,ymax,zmax\n"
     << "                   elements whose centroid lies in this box start as EFG background cells\n"
     << "  --family NAME    maxent | mls, shape functions of the EFG zone (default maxent)\n"
     << "  --no-fbar        fully integrated hex8 without F-bar (locks under plastic flow)\n"
     << "  --no-vtu         skip the VTU/PVD files\n"
     << "  --quiet          no progress lines\n"
     << "  --help           this text\n";
}

inline Options parse(int argc, char** argv, Options o) {
  auto value = [&](int& i) -> std::string {
    if (i + 1 >= argc) meld::raise("option ", argv[i], " needs a value (see --help)");
    return argv[++i];
  };
  auto integer = [&](int& i, int lo, int hi) {
    const std::string opt = argv[i], v = value(i);
    char* end = nullptr;
    const long x = std::strtol(v.c_str(), &end, 10);
    if (end == v.c_str() || *end != '\0' || x < lo || x > hi)
      meld::raise(opt, " expects an integer from ", lo, " to ", hi, ", got '", v, "'");
    return static_cast<int>(x);
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      usage(argv[0], o, std::cout);
      std::exit(0);
    } else if (a == "--steps") {
      o.steps = integer(i, 1, 100000);
    } else if (a == "--refine") {
      o.refine = integer(i, 0, 4);
    } else if (a == "--no-adapt") {
      o.adapt = false;
    } else if (a == "--output") {
      o.output = value(i);
    } else if (a == "--solver") {
      o.solver = value(i);
      if (o.solver != "auto" && o.solver != "ldlt" && o.solver != "lu" && o.solver != "cg"
#if defined(MELD_HAVE_CHOLMOD)
          && o.solver != "cholmod"
#endif
      )
        meld::raise("--solver: unknown solver '", o.solver, "' (see --help)");
    } else if (a == "--family") {
      o.family = value(i);
      if (o.family != "maxent" && o.family != "mls")
        meld::raise("--family expects maxent or mls, got '", o.family, "'");
    } else if (a == "--efg-region") {
      const std::string v = value(i);
      std::size_t pos = 0;
      for (int k = 0; k < 6; ++k) {
        const auto end = v.find(',', pos);
        const std::string part = v.substr(pos, end == std::string::npos ? std::string::npos : end - pos);
        char* stop = nullptr;
        o.efg_region[static_cast<std::size_t>(k)] = std::strtod(part.c_str(), &stop);
        if (part.empty() || *stop != '\0' || (k < 5 && end == std::string::npos) ||
            (k == 5 && end != std::string::npos))
          meld::raise("--efg-region expects six comma-separated numbers xmin,ymin,zmin,xmax,ymax,zmax, got '",
                      v, "'");
        pos = end + 1;
      }
      for (int k = 0; k < 3; ++k)
        if (!(o.efg_region[static_cast<std::size_t>(k)] < o.efg_region[static_cast<std::size_t>(k) + 3]))
          meld::raise("--efg-region: the minimum must be below the maximum in every direction, got '", v,
                      "'");
      o.has_efg_region = true;
    } else if (a == "--no-fbar") {
      o.fbar = false;
    } else if (a == "--no-vtu") {
      o.vtu = false;
    } else if (a == "--quiet") {
      o.quiet = true;
    } else {
      meld::raise("unknown option '", a, "' (see --help)");
    }
  }
  if (o.solver == "auto") o.solver = o.fbar ? "lu" : "ldlt";
  if (o.fbar && (o.solver == "ldlt" || o.solver == "cg" || o.solver == "cholmod"))
    meld::raise("--solver ", o.solver, ": the F-bar tangent is unsymmetric, use --solver lu (or --no-fbar)");
  return o;
}

/// What an example defines: its mesh, material, boundary conditions and the reaction it reports.
struct Problem {
  std::string name;  // file prefix
  meld::Mesh<3> mesh;
  meld::J2FiniteStrain::Params material;
  std::function<void(std::function<void(const std::string&, int, double)>)> boundary_conditions;
  std::string load_set;  // node set whose reaction is reported
  int load_component = 0;
  double load_amplitude = 0.0;  // prescribed displacement magnitude at the last step
  std::string x_label, y_label;
};

struct Row {
  int step, iterations;
  double displacement, reaction, seconds;
  long nodes, fe, efg;
};

template <template <int, class> class Shape, class Solver>
int run(const Options& o, Problem& p) {
  using Hybrid = meld::HybridSolver<3, meld::CubicSpline, Shape, meld::J2FiniteStrain, Solver>;
  typename Hybrid::Params params;
  params.material = p.material;
  params.fe.fbar = o.fbar;
  Hybrid solver(std::move(p.mesh), params);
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
  std::vector<Row> rows;
  auto write_tables = [&] {
    meld::io::AtomicFile csv(o.output / "reaction.csv");
    csv << "step,displacement,reaction,newton_iterations,nodes,fe_elements,efg_cells,error_percent\n";
    std::vector<double> xs{0.0}, ys{0.0};
    for (const auto& r : rows) {
      csv << r.step << ',' << r.displacement << ',' << r.reaction << ',' << r.iterations << ',' << r.nodes
          << ',' << r.fe << ',' << r.efg << ",\n";
      xs.push_back(r.displacement);
      ys.push_back(r.reaction);
    }
    csv.commit();
    meld::io::SvgPlot plot(p.name + ": reaction versus prescribed displacement", p.x_label, p.y_label);
    plot.add_series(o.adapt ? "meld" : "meld (fixed discretisation)", xs, ys);
    plot.write(o.output / "reaction.svg");
  };
  if (!o.quiet)
    std::printf(
        "%s: %ld nodes, %ld hex8 elements (%ld FE, %ld EFG, %s), %s, %d steps, solver %s%s\n", p.name.c_str(),
        static_cast<long>(solver.num_nodes()), static_cast<long>(solver.mesh().num_cells()),
        static_cast<long>(solver.num_fe_cells()), static_cast<long>(solver.num_efg_cells()), o.family.c_str(),
        o.fbar ? "F-bar" : "full integration", o.steps, o.solver.c_str(), o.adapt ? "" : ", no adaptivity");
  if (!o.quiet)
    for (const auto& w : solver.warnings()) std::printf("warning: %s\n", w.c_str());
  for (int step = 1; step <= o.steps; ++step) {
    const auto t0 = std::chrono::steady_clock::now();
    const double lambda = static_cast<double>(step) / o.steps;
    const auto rep = solver.solve_to(lambda, step);
    const double reaction = std::abs(solver.reaction(p.load_set)[p.load_component]);
    const double disp = std::abs(lambda * p.load_amplitude);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    rows.push_back({step, rep.iterations, disp, reaction, secs, static_cast<long>(solver.num_nodes()),
                    static_cast<long>(solver.num_fe_cells()), static_cast<long>(solver.num_efg_cells())});
    write_tables();
    if (o.vtu) {
      char name[64];
      std::snprintf(name, sizeof name, "%s_%03d.vtu", p.name.c_str(), step);
      solver.write_vtu(o.output / name);
      pvd.add(disp, name);
    }
    if (!o.quiet)
      std::printf(
          "step %3d/%d  load %.5g  reaction %.6g  newton %2d  residual %.2e%s  eta -  nodes %ld  fe %ld  "
          "efg %ld  %.2f s\n",
          step, o.steps, disp, reaction, rep.iterations,
          rep.last.residuals.empty() ? 0.0 : rep.last.residuals.back(),
          rep.cutbacks ? (" (" + std::to_string(rep.cutbacks) + " cut-backs)").c_str() : "",
          static_cast<long>(solver.num_nodes()), static_cast<long>(solver.num_fe_cells()),
          static_cast<long>(solver.num_efg_cells()), secs);
    std::fflush(stdout);
  }
  if (!o.quiet) std::printf("wrote %s\n", (o.output / "reaction.csv").string().c_str());
  return 0;
}

template <template <int, class> class Shape>
int run_solver(const Options& o, Problem& p) {
  if (o.solver == "lu") return run<Shape, meld::SparseLU>(o, p);
  if (o.solver == "cg") return run<Shape, meld::ConjugateGradient>(o, p);
#if defined(MELD_HAVE_CHOLMOD)
  if (o.solver == "cholmod") return run<Shape, meld::Cholmod>(o, p);
#endif
  return run<Shape, meld::SimplicialLDLT>(o, p);
}

/// Parse the command line and run; returns the process exit code. Errors are printed, not thrown.
inline int main(int argc, char** argv, const Options& defaults,
                const std::function<Problem(const Options&)>& make) {
  try {
    const Options o = parse(argc, argv, defaults);
    Problem p = make(o);
    if (o.family == "mls") return run_solver<meld::MLS>(o, p);
    return run_solver<meld::MaxEnt>(o, p);
  } catch (const meld::Error& e) {
    std::cerr << argv[0] << ": error: " << e.what() << '\n';
    return 1;
  }
}

}  // namespace example
