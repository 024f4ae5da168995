#pragma once
/// @file
/// meld::io::StepRecorder: the machine-readable results of a load-stepping run, as DESIGN 10.3
/// specifies them (the contract other tools read):
///  - `reaction.csv`, header `step,displacement,reaction,newton_iterations,nodes,fe_elements,efg_cells,
///    error_percent`, one row per converged step, rewritten after every step;
///  - `reaction.svg`, the reaction against the displacement;
///  - `<name>_NNN.vtu` per step with the index `<name>.pvd` (unless `vtu` is off);
///  - per adaptive stage `discretisation_step_NNN.txt` (io::write_discretisation) and
///    `zones_step_NNN.svg`; at the end `zones.svg` and `plastic_strain.svg` (deformed body).
/// Every file is written to a temporary name and renamed (io::AtomicFile).

#include <meld/core/error.hpp>
#include <meld/io/atomic_file.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/svg_mesh.hpp>
#include <meld/io/svg_plot.hpp>
#include <meld/io/vtu.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <system_error>
#include <type_traits>
#include <utility>
#include <vector>

namespace meld::io {

/// One row of reaction.csv, plus the step's wall-clock time.
struct StepRow {
  int step = 0;
  double displacement = 0.0, reaction = 0.0;  ///< magnitudes, positive
  int newton_iterations = 0;
  Index nodes = 0, fe_elements = 0, efg_cells = 0;
  double error_percent = std::numeric_limits<double>::quiet_NaN();  ///< NaN: not estimated
  double seconds = 0.0;
};

/// Where and how a run is recorded.
struct RecorderOptions {
  std::filesystem::path directory;  ///< created if missing
  std::string name = "run";         ///< file prefix of the VTU series
  bool vtu = true;                  ///< write the VTU/PVD series
  std::string series = "meld";      ///< legend of the curve in reaction.svg
  std::string x_label = "displacement", y_label = "reaction";
  SvgView view{};  ///< how the SVG pictures of the body look at it
  /// false: keep the rows and write nothing (the other processes of a run shared among
  /// processes, whose first process writes); the collective calls (finish()'s fields) still run
  bool write = true;
};

/// Records a run step by step.
class StepRecorder {
 public:
  /// Raises meld::Error if the directory cannot be created (e.g. a file of that name exists).
  explicit StepRecorder(RecorderOptions o)
      : o_(std::move(o)), pvd_(prepare(o_.directory) / (o_.name + ".pvd")) {}

  /// Continue a run that stopped after the steps of `rows` (a restart): the rows, the adaptive
  /// stages (`stage_steps`, the steps after which the discretisation changed, whose files the run
  /// wrote) and the VTU series are taken as written; nothing is written until the next record().
  StepRecorder(RecorderOptions o, std::vector<StepRow> rows, const std::vector<int>& stage_steps)
      : o_(std::move(o)),
        pvd_(prepare(o_.directory) / (o_.name + ".pvd"), series(o_, rows)),
        rows_(std::move(rows)) {
    for (const int step : stage_steps)
      stages_.emplace_back(step, o_.directory / numbered("discretisation_step_", step, ".txt"));
  }

  const RecorderOptions& options() const { return o_; }
  const std::vector<StepRow>& rows() const { return rows_; }
  /// The adaptive stages written so far: (step after which, discretisation file).
  const std::vector<std::pair<int, std::filesystem::path>>& stages() const { return stages_; }
  /// The reaction curve with the origin first: (displacements, reactions).
  std::pair<std::vector<double>, std::vector<double>> curve() const {
    std::vector<double> xs{0.0}, ys{0.0};
    for (const auto& r : rows_) {
      xs.push_back(r.displacement);
      ys.push_back(r.reaction);
    }
    return {xs, ys};
  }

  /// Record a converged step of `solver` (a meld::HybridSolver after advance()): the row, the
  /// tables, the VTU file and, when `adapted`, the new stage's discretisation and picture.
  template <class Hybrid>
  void record(const Hybrid& solver, StepRow row, bool adapted) {
    row.nodes = solver.num_nodes();
    row.fe_elements = solver.num_fe_cells();
    row.efg_cells = solver.num_efg_cells();
    rows_.push_back(row);
    // Every process of a shared run writes its VTU piece (collective); the first writes the rest.
    std::filesystem::path vtu;
    if (o_.vtu) vtu = solver.write_vtu(o_.directory / numbered(o_.name + "_", row.step, ".vtu"));
    if (!o_.write) return;
    write_tables();
    if (adapted) {
      const auto file = o_.directory / numbered("discretisation_step_", row.step, ".txt");
      write_discretisation(file, solver.discretisation());
      stages_.emplace_back(row.step, file);
      write_zones(solver, o_.directory / numbered("zones_step_", row.step, ".svg"), row.step);
    }
    if (o_.vtu) pvd_.add(row.displacement, vtu.filename());
  }

  /// The final pictures: `zones.svg` and `plastic_strain.svg` on the deformed body (true scale).
  /// (The pictures are of 3D bodies; a 2D run writes the tables and VTU files only.)
  template <class Hybrid>
  void finish([[maybe_unused]] const Hybrid& solver) {
    if constexpr (dim_of<Hybrid> == 3) finish_pictures(solver);
  }

 private:
  template <class Hybrid>
  static constexpr int dim_of =
      std::remove_cvref_t<decltype(std::declval<const Hybrid&>().mesh().nodes)>::RowsAtCompileTime;

  template <class Hybrid>
  void finish_pictures(const Hybrid& solver) {
    const int step = rows_.empty() ? 0 : rows_.back().step;
    const Eigen::MatrixXd cells = solver.cell_fields();  // collective on a shared solver
    if (!o_.write) return;
    write_zones(solver, o_.directory / "zones.svg", step);
    std::vector<double> eps_p(static_cast<std::size_t>(cells.cols()));
    for (std::size_t c = 0; c < eps_p.size(); ++c) eps_p[c] = cells(0, static_cast<Eigen::Index>(c));
    Eigen::Matrix3Xd x = solver.mesh().nodes;
    x += solver.nodal_displacements();
    write_faces_svg(
        o_.directory / "plastic_strain.svg",
        o_.name + ": effective plastic strain after step " + std::to_string(step) + " (deformed, true scale)",
        x, cell_faces(solver.mesh(), eps_p), {.label = "effective plastic strain", .min = 0.0}, o_.view);
  }

 private:
  static const std::filesystem::path& prepare(const std::filesystem::path& dir) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec || !std::filesystem::is_directory(dir, ec))
      raise("output directory '", dir.string(), "' cannot be created",
            ec ? ": " + ec.message() : std::string(": a file of that name exists"));
    return dir;
  }
  // The VTU series of the steps `rows` (none unless `o.vtu`), as record() adds them.
  static std::vector<std::pair<double, std::string>> series(const RecorderOptions& o,
                                                            const std::vector<StepRow>& rows) {
    std::vector<std::pair<double, std::string>> entries;
    if (o.vtu)
      for (const auto& r : rows) entries.emplace_back(r.displacement, numbered(o.name + "_", r.step, ".vtu"));
    return entries;
  }
  static std::string numbered(const std::string& prefix, int step, const char* suffix) {
    char n[16];
    std::snprintf(n, sizeof n, "%03d", step);
    return prefix + n + suffix;
  }

  void write_tables() const {
    AtomicFile csv(o_.directory / "reaction.csv");
    csv << "step,displacement,reaction,newton_iterations,nodes,fe_elements,efg_cells,error_percent\n";
    for (const auto& r : rows_) {
      csv << r.step << ',' << r.displacement << ',' << r.reaction << ',' << r.newton_iterations << ','
          << r.nodes << ',' << r.fe_elements << ',' << r.efg_cells << ',';
      if (std::isfinite(r.error_percent)) csv << r.error_percent;
      csv << '\n';
    }
    csv.commit();
    SvgPlot plot(o_.name + ": reaction versus prescribed displacement", o_.x_label, o_.y_label);
    const auto [xs, ys] = curve();
    plot.add_series(o_.series, xs, ys);
    plot.write(o_.directory / "reaction.svg");
  }

  // The discretisation on the reference body: FE elements and EFG cells by refinement level.
  template <class Hybrid>
  void write_zones([[maybe_unused]] const Hybrid& solver, [[maybe_unused]] const std::filesystem::path& file,
                   [[maybe_unused]] int step) const {
    if constexpr (dim_of<Hybrid> == 3) {
      const auto& d = solver.discretisation();
      std::vector<double> zone(d.is_efg.size());
      int top = 0;
      for (std::size_t c = 0; c < zone.size(); ++c) {
        zone[c] = d.is_efg[c] ? 1.0 + d.level[c] : 0.0;
        if (d.is_efg[c]) top = std::max(top, 1 + d.level[c]);
      }
      std::vector<std::string> names{"FE element"};
      for (int l = 0; l < top; ++l) names.push_back("EFG cell, level " + std::to_string(l));
      char title[160];
      std::snprintf(title, sizeof title, "%s after step %d: %ld nodes, %ld FE, %ld EFG", o_.name.c_str(),
                    step, static_cast<long>(solver.num_nodes()), static_cast<long>(solver.num_fe_cells()),
                    static_cast<long>(solver.num_efg_cells()));
      write_faces_svg(file, title, d.mesh.nodes, cell_faces(d.mesh, zone), {.categories = names}, o_.view);
    }
  }

  RecorderOptions o_;
  PvdIndex pvd_;
  std::vector<StepRow> rows_;
  std::vector<std::pair<int, std::filesystem::path>> stages_;
};

}  // namespace meld::io
