// footing_vertical_cut: a smooth rigid square footing at the corner of a vertical cut, pushed into
// a von Mises (undrained) soil block to its limit load (DESIGN.md 10.2).
//
// The same seven parts as examples/plate_with_hole/main.cpp (read that one first); what differs is
// a geomechanics problem: a uniform grid, a soft material, rollers and a fixed base, and a
// settlement prescribed under the footing only in the vertical direction (a smooth footing).

#include "../common/example.hpp"

#include <meld/mesh/generators.hpp>

#include <chrono>
#include <cmath>
#include <limits>

namespace {

// The soil block 0 <= x, y <= 4, -4 <= z <= 0; the cut faces x = 0 and y = 0 are free; the footing
// 0 <= x, y <= 1 on the ground surface z = 0 settles by 0.1 in equal steps.
constexpr double settlement = 0.1;

meld::io::RecorderOptions labels() {
  meld::io::RecorderOptions r;
  r.name = "footing_vertical_cut";
  r.x_label = "settlement of the footing";
  r.y_label = "vertical force on the footing";
  r.view = {.towards_viewer = {-1.0, -0.8, 0.9}, .up = {0.0, 0.0, 1.0}};  // the cut faces and the footing
  return r;
}

example::RunResult run(const example::Options& o) {
  // With --restart, the saved state of the run to continue (its options checked against these).
  example::Restart restart(o, labels().name);

  // 1. The mesh: a uniform 8 x 8 x 8 grid of hexahedra at level 0 (`--divisions N`: N per
  //    direction, a multiple of 4). Node sets: roller_x, roller_y, base, footing.
  //    A mesh too large for this machine is refused before it is made.
  if (o.divisions.size() > 1) meld::raise("--divisions: the footing takes one number (cells per direction)");
  const long cells = o.divisions.empty() ? 8L << o.refine : o.divisions[0];
  if (o.discretisation.empty())
    example::check_memory(example::size_option(o), (cells + 1) * (cells + 1) * (cells + 1));
  example::doing("building the mesh (" + example::size_option(o) + ")");
  meld::Mesh<3> mesh =
      o.discretisation.empty() ? meld::footing_mesh_cells(static_cast<int>(cells)) : meld::Mesh<3>{};

  // 2. The material: undrained clay as von Mises, c = sigma_y / sqrt(3).
  example::Solver::Params params;
  params.material = {.E = 2.0e4, .nu = 0.3, .sigma_y = 30.0};

  // 3. The policies and the adaptive parameters (as in the plate; see there).
  params.family = o.family;
  params.solver = o.solver;
  params.fbar = o.fbar;
  params.efg_order = o.efg_order;
  params.efg_stabilisation = o.stabilisation;  // volume stabilisation of the F-bar EFG cells
  params.efg_stabilisation_fit =
      o.stabilisation_fit == "mean" ? meld::StabilisationFit::mean : meld::StabilisationFit::linear;
  params.adapt.enabled = o.adapt;
  params.adapt.error.eta_bar = o.eta_bar;
  params.adapt.limits.max_level = o.max_level;
  params.adapt.limits.max_nodes = o.max_nodes;
  params.adapt.after = example::after_adaptation(o);

  // 4. The solver on its starting discretisation.
  example::doing("reading the starting discretisation");
  meld::Discretisation<3> start = o.discretisation.empty()
                                      ? meld::all_fe_discretisation(std::move(mesh))
                                      : meld::io::read_discretisation<3>(o.discretisation);
  example::check_memory(example::size_option(o), static_cast<long>(start.mesh.num_nodes()));
  if (o.has_efg_region) {
    const auto& r = o.efg_region;
    meld::Box<3> box;
    box.lo = meld::Vec<3>(r[0], r[1], r[2]);
    box.hi = meld::Vec<3>(r[3], r[4], r[5]);
    if (meld::convert_region_to_efg(start, box) == 0)
      meld::raise("--efg-region: no element centroid lies in the box");
  }
  example::Solver solver(std::move(start), params);
  example::share(solver);  // under mpirun: each process builds and assembles its own cells

  // 5. Boundary conditions: rollers on x = 4 and y = 4, the base fixed, and the footing's nodes
  //    pushed down; their horizontal components stay free (no friction under the footing).
  const std::vector<meld::BoundaryCondition> conditions{
      {.node_set = "roller_x", .component = 0},  // x = 4: u_x = 0
      {.node_set = "roller_y", .component = 1},  // y = 4: u_y = 0
      {.node_set = "base", .component = 0},      // z = -4: fixed
      {.node_set = "base", .component = 1},
      {.node_set = "base", .component = 2},
      {.node_set = "footing", .component = 2, .amplitude = -settlement},
  };
  solver.prescribe(conditions);
  example::doing("building the discretisation (" + std::to_string(solver.num_nodes()) +
                 " nodes: shape-function tables, sparsity pattern)");
  restart.start(solver);  // build(), or the state of the step the run stopped after

  // 6. The output of DESIGN.md 10.3.
  meld::io::RecorderOptions out = labels();
  out.directory = o.output;
  out.vtu = o.vtu;
  out.write = example::process_rank() == 0;  // under mpirun, the first process writes
  out.series = o.adapt ? "meld (adaptive)" : "meld (fixed discretisation)";
  meld::io::StepRecorder recorder = restart.recorder(out);
  example::FieldStudy fields(o);
  example::print_header(o, out.name, solver);

  // 7. The load steps; the reaction is the total vertical force on the footing's nodes.
  const auto clock_start = std::chrono::steady_clock::now();
  for (int step = restart.first_step(); step <= o.steps; ++step) {
    const auto t0 = std::chrono::steady_clock::now();
    const double lambda = static_cast<double>(step) / o.steps;
    example::doing("solving step " + std::to_string(step) + " (" + std::to_string(solver.num_nodes()) +
                   " nodes)");
    const meld::AdaptiveStepReport rep = solver.advance(lambda, step);
    meld::io::StepRow row;
    row.step = step;
    row.displacement = lambda * settlement;
    row.reaction = std::abs(solver.reaction("footing")[2]);
    row.newton_iterations = rep.iterations();
    row.error_percent = rep.estimated ? rep.eta : std::numeric_limits<double>::quiet_NaN();
    row.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    example::doing("writing the output of step " + std::to_string(step));
    recorder.record(solver, row, rep.adapt.changed);
    fields.after_step(solver, step, rep);
    example::print_progress(o, recorder.rows().back(), rep, solver);
    restart.save(solver, recorder, step);  // restart.bin: what --restart continues from
  }
  example::RunResult result{
      recorder.rows(), recorder.stages(), solver.timings(),
      std::chrono::duration<double>(std::chrono::steady_clock::now() - clock_start).count()};
  recorder.finish(solver);
  fields.finish();
  example::print_summary(o, result);
  return result;
}

}  // namespace

int main(int argc, char** argv) {
  example::Options defaults;
  defaults.output = "footing_vertical_cut_output";
  // The footing edge is singular and the marking keeps asking for nodes there; the cap allows the
  // seed's final stage (2950 nodes) and keeps the cost at minutes. Two levels leave the limit load
  // 9 % above the converged one. A third level along the singular edges (--max-level 3) brings it
  // within 4 %, but its cells at the footing's corner are smaller than the settlement and a point
  // there can invert (its fixed stage stops in step 13; docs/examples/footing_vertical_cut.md), so
  // it is not the default.
  defaults.max_nodes = 3000;
  return example::main(argc, argv, defaults, labels(), run);
}
