#pragma once
// The command line of the reference examples (DESIGN.md 10.3: --steps, --refine, --no-adapt,
// --output, --solver, --quiet, --help and the study options). Only parsing lives here; what the
// options mean is in each example's main.cpp.

#include <meld/core/error.hpp>
#include <meld/solve/solver_choice.hpp>

#include <array>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

namespace example {

/// "auto | ldlt | lu | ...": the linear solvers of this build.
inline std::string solver_names() {
  std::string s = "auto";
  for (const auto n : meld::linear_solver_names) s += " | " + std::string(n);
  return s;
}

struct Options {
  int steps = 15;
  int refine = 0;
  std::vector<int> divisions;  // --divisions A[,B]: the example's mesh divisions instead of --refine
  bool adapt = true;
  std::filesystem::path output;
  std::string solver = "auto";
  std::string family = "maxent";
  bool fbar = true;  // F-bar hex8 and F-bar EFG cells; --no-fbar: the seed's fully integrated, plain-F run
  bool quiet = false;
  bool verbose = false;  // Newton's residual sequences after each progress line
  bool vtu = true;
  bool has_efg_region = false;
  std::array<double, 6> efg_region{};      // xmin, ymin, zmin, xmax, ymax, zmax
  double eta_bar = 25.0;                   // permissible error, percent
  int max_level = 2;                       // refinement levels of EFG cells (the seed's two stages)
  long max_nodes = 5000;                   // refinement stops before the node count exceeds this
  int efg_order = 2;                       // Gauss points per direction in EFG background cells
  double stabilisation = 0.4;              // volume stabilisation of the F-bar EFG cells (x yield stress)
  std::string stabilisation_fit = "mean";  // what it holds the points' ln J to: mean | linear
  std::string after = "equilibrate";       // after an adaptation: equilibrate | resolve (the step again)
  bool write_fields = false;               // fields_step_NNN.bin: the fields the error is measured in
  std::filesystem::path reference;         // measure the estimate against these fields (effectivity.csv)
  std::filesystem::path discretisation;    // start from this saved discretisation
  bool study = false;                      // FE only, adaptive, and each adaptive stage fixed
  std::filesystem::path restart;           // continue the run whose output directory this is
  std::vector<std::string> petsc;          // built with PETSc: the single-dash options, for PETSc
};

/// Whether `a` is a PETSc option ("-ksp_type", "-meld_pc_type"): one dash, then a letter (not -h).
inline bool is_petsc_option(const std::string& a) {
  return a.size() > 1 && a[0] == '-' && std::isalpha(static_cast<unsigned char>(a[1])) && a != "-h";
}

inline void usage(const char* prog, const Options& d, std::ostream& os) {
  os << "usage: " << prog << " [options]\n"
     << "  --steps N        number of equal load steps (default " << d.steps << ")\n"
     << "  --refine LEVEL   uniform mesh refinement level, each level 2^3 times the elements (default 0)\n"
     << "  --divisions A[,B]\n"
     << "                   mesh divisions instead of --refine (plate: in-plane factor A and B layers\n"
     << "                   through the half thickness, level L is 2^L,2^(L+1); footing: A cells per\n"
     << "                   direction, a multiple of 4, level L is 8*2^L)\n"
     << "  --no-adapt       keep the initial discretisation (no FE-to-EFG conversion or refinement)\n"
     << "  --output DIR     where reaction.csv, reaction.svg and the VTU/PVD files go (default "
     << d.output.string() << ")\n"
     << "  --solver NAME    " << solver_names() << "  (default auto: where PETSc was found, petsc over\n"
     << "                   several processes and from 200000 equations on, MUMPS while its factor fits\n"
     << "                   in memory, else GMRES + GAMG; otherwise umfpack where SuiteSparse was found,\n"
     << "                   else lu, for the unsymmetric tangents of F-bar and of the consistently\n"
     << "                   integrated EFG zone; cholmod where found, else ldlt, for a fixed all-FE\n"
     << "                   run without F-bar, whose tangent is symmetric)\n"
     << "  --efg-region xmin,ymin,zmin,xmax,ymax,zmax\n"
     << "                   elements whose centroid lies in this box start as EFG background cells\n"
     << "  --family NAME    maxent | mls, shape functions of the EFG zone (default maxent)\n"
     << "  --eta-bar P      permissible global error in percent (default " << d.eta_bar << ")\n"
     << "  --max-level L    refinement levels of EFG cells (default " << d.max_level << ")\n"
     << "  --max-nodes N    no refinement beyond N nodes (default " << d.max_nodes << ")\n"
     << "  --efg-order N    Gauss points per direction in EFG background cells (default " << d.efg_order
     << "; the library's default is 3)\n"
     << "  --stabilisation A\n"
     << "                   volume stabilisation of the F-bar EFG cells: the points' own ln det F are held\n"
     << "                   to their cell's by a modulus A times the yield stress (default "
     << d.stabilisation << ";\n"
     << "                   0: the unstabilised cell mean, whose points invert in large plastic flow)\n"
     << "  --stabilisation-fit mean | linear\n"
     << "                   what the stabilisation holds the points' ln det F to: the cell's mean, or\n"
     << "                   the cell's linear least-squares fit of it (only the spread beyond a linear\n"
     << "                   field costs energy: less stiff, but a linear spurious spread stays free)\n"
     << "                   (default " << d.stabilisation_fit << ")\n"
     << "  --after MODE     what follows an adaptation: equilibrate (the converged state transferred,\n"
     << "                   equilibrium at the same load) | resolve (the state of the start of the\n"
     << "                   step transferred, the step solved again) (default " << d.after << ")\n"
     << "  --write-fields   write fields_step_NNN.bin per step: the points' positions, weights, Kirchhoff\n"
     << "                   stress and incremental log strain, the fields the error estimate integrates\n"
     << "                   (of a fine run, as the reference of --reference)\n"
     << "  --reference DIR  measure the error estimate of each step against the fields a finer run wrote\n"
     << "                   with --write-fields into DIR: effectivity.csv (estimated and true error per\n"
     << "                   zone; steps whose discretisation changed are left out)\n"
     << "  --discretisation FILE\n"
     << "                   start from a saved discretisation (an adaptive run writes one per stage,\n"
     << "                   discretisation_step_NNN.txt); combine with --no-adapt to keep it fixed\n"
     << "  --restart DIR    continue the run whose output directory is DIR after its last completed\n"
     << "                   step (it writes DIR/restart.bin after every step); give the options of\n"
     << "                   that run again (the ones that define the problem must agree; --solver may\n"
     << "                   change, the answer then differs within the solver's tolerance); the output\n"
     << "                   goes to DIR, and reaction.csv ends as an uninterrupted run's\n"
     << "  --study          the whole study: FE only, adaptive, and every adaptive stage without\n"
     << "                   adaptivity, one sub-directory each, all curves in study.svg\n"
     << "  --fbar           F-bar against volumetric locking: F-bar hex8 elements, and EFG points whose\n"
     << "                   J is averaged over their background cell (the default)\n"
     << "  --no-fbar        the seed's discretisation: fully integrated hex8 and plain-F EFG points,\n"
     << "                   which lock under plastic flow (for comparison with the seed paper)\n"
     << "  --no-vtu         skip the VTU/PVD files\n"
     << "  --quiet          no progress lines\n"
     << "  --verbose        the relative residuals of every Newton iteration after each progress line,\n"
     << "                   and the reason and residuals of the first attempt a step cut back\n"
     << "  --help           this text\n";
#if defined(MELD_HAVE_PETSC)
  os << "  -OPTION [VALUE]  a PETSc option, for --solver petsc (MUMPS LU by default): -meld_method\n"
     << "                   mumps | gamg | hypre, -ksp_type gmres, -pc_type gamg, -meld_ksp_rtol 1e-8,\n"
     << "                   -ksp_monitor, -options_left, ... (the -meld_ ones win over the plain ones)\n";
#endif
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
  bool output_given = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      usage(argv[0], o, std::cout);
      std::exit(0);
    } else if (a == "--steps") {
      o.steps = integer(i, 1, 100000);
    } else if (a == "--refine") {
      o.refine = integer(i, 0, 4);
    } else if (a == "--divisions") {
      const std::string v = value(i);
      o.divisions.clear();
      std::size_t pos = 0;
      while (true) {
        const auto end = v.find(',', pos);
        const std::string part = v.substr(pos, end == std::string::npos ? std::string::npos : end - pos);
        char* stop = nullptr;
        const long x = std::strtol(part.c_str(), &stop, 10);
        if (part.empty() || *stop != '\0' || x < 1 || x > 512 || o.divisions.size() == 2)
          meld::raise("--divisions expects one or two comma-separated integers from 1 to 512, got '", v, "'");
        o.divisions.push_back(static_cast<int>(x));
        if (end == std::string::npos) break;
        pos = end + 1;
      }
    } else if (a == "--no-adapt") {
      o.adapt = false;
    } else if (a == "--output") {
      o.output = value(i);
      output_given = true;
    } else if (a == "--solver") {
      o.solver = value(i);
      meld::check_linear_solver(o.solver, {});  // a known name; whether it suits the run: the library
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
    } else if (a == "--eta-bar") {
      const std::string v = value(i);
      char* stop = nullptr;
      o.eta_bar = std::strtod(v.c_str(), &stop);
      if (v.empty() || *stop != '\0' || !(o.eta_bar > 0.0 && o.eta_bar < 1000.0))
        meld::raise("--eta-bar expects a percentage above 0, got '", v, "'");
    } else if (a == "--max-level") {
      o.max_level = integer(i, 0, 8);
    } else if (a == "--max-nodes") {
      o.max_nodes = integer(i, 1, 100000000);
    } else if (a == "--efg-order") {
      o.efg_order = integer(i, 1, 8);
    } else if (a == "--stabilisation") {
      const std::string v = value(i);
      char* stop = nullptr;
      o.stabilisation = std::strtod(v.c_str(), &stop);
      if (v.empty() || *stop != '\0' || !(o.stabilisation >= 0.0 && o.stabilisation <= 100.0))
        meld::raise("--stabilisation expects a number from 0 to 100 (a fraction of the yield stress), got '",
                    v, "'");
    } else if (a == "--stabilisation-fit") {
      o.stabilisation_fit = value(i);
      if (o.stabilisation_fit != "linear" && o.stabilisation_fit != "mean")
        meld::raise("--stabilisation-fit expects mean or linear, got '", o.stabilisation_fit, "'");
    } else if (a == "--after") {
      o.after = value(i);
      if (o.after != "equilibrate" && o.after != "resolve")
        meld::raise("--after expects equilibrate or resolve, got '", o.after, "'");
    } else if (a == "--write-fields") {
      o.write_fields = true;
    } else if (a == "--reference") {
      o.reference = value(i);
    } else if (a == "--discretisation") {
      o.discretisation = value(i);
    } else if (a == "--restart") {
      o.restart = value(i);
      if (o.restart.empty()) meld::raise("--restart expects a directory, got ''");
    } else if (a == "--study") {
      o.study = true;
    } else if (a == "--no-fbar") {
      o.fbar = false;
    } else if (a == "--fbar") {
      o.fbar = true;
    } else if (a == "--no-vtu") {
      o.vtu = false;
    } else if (a == "--quiet") {
      o.quiet = true;
    } else if (a == "--verbose") {
      o.verbose = true;
#if defined(MELD_HAVE_PETSC)
    } else if (is_petsc_option(a)) {
      // PETSc's own syntax: the option, then its value unless the next word is an option too.
      o.petsc.push_back(a);
      if (i + 1 < argc && !is_petsc_option(argv[i + 1]) && std::string(argv[i + 1]).rfind("--", 0) != 0)
        o.petsc.push_back(argv[++i]);
#endif
    } else {
      meld::raise("unknown option '", a, "' (see --help)");
    }
  }
  if (!o.restart.empty()) {
    if (o.study) meld::raise("--restart continues one run, not a --study (restart its runs one by one)");
    if (!o.reference.empty())
      meld::raise("--restart does not continue a --reference measurement (run it again whole)");
    if (output_given && o.output != o.restart)
      meld::raise("--restart writes to the run's own directory '", o.restart.string(), "', not --output '",
                  o.output.string(), "'");
    o.output = o.restart;
  }
  return o;
}

}  // namespace example
