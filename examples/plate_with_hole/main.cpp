// plate_with_hole: one eighth of a plate with a central hole, pulled until it necks (DESIGN.md 10.1).
//
// A tutorial of meld's HybridSolver API, in the order a new analysis is set up:
//   1. the mesh, 2. the material, 3. the policies and their parameters, 4. the solver and the
//   zones it starts with, 5. the boundary conditions, 6. the output, 7. the load-step loop.
// The command line (examples/common/options.hpp, `--help`) only changes the choices made below.

#include "../common/example.hpp"

#include <meld/mesh/generators.hpp>

#include <chrono>
#include <cmath>
#include <limits>

namespace {

// The seed problem: plate 2.0 wide, 3.6 long, 0.2 thick, hole radius 0.5. One eighth is modelled,
// 0 <= x <= 1.0, 0 <= y <= 1.8, 0 <= z <= 0.1, with three symmetry planes; the face y = 1.8 is
// pulled by u_y = 0.15 in equal steps.
constexpr double pull = 0.15;

meld::io::RecorderOptions labels() {
  meld::io::RecorderOptions r;
  r.name = "plate_with_hole";
  r.x_label = "prescribed displacement u_y on y = 1.8";
  r.y_label = "reaction force on y = 1.8";
  r.view = {.towards_viewer = {0.3, -0.45, 1.0}, .up = {0.0, 1.0, 0.0}};  // the top face, y upwards
  return r;
}

example::RunResult run(const example::Options& o) {
  // With --restart, the saved state of the run to continue (its options checked against these).
  example::Restart restart(o, labels().name);

  // 1. The mesh: hexahedra graded towards the hole, about 300 nodes at level 0. The generator names
  //    the node and face sets used below (symmetry_x, symmetry_y, symmetry_z, load). A mesh too
  //    large for this machine is refused before it is made: the generator's layout has
  //    80 f^2 + 20 f + 1 nodes in each of its layers + 1 planes (f the in-plane factor).
  const meld::PlateWithHoleDivisions divisions =
      o.divisions.empty() ? meld::PlateWithHoleDivisions{.in_plane = 1 << o.refine, .layers = 2 << o.refine}
                          : meld::PlateWithHoleDivisions{
                                .in_plane = o.divisions[0],
                                .layers = o.divisions.size() > 1 ? o.divisions[1] : 2 * o.divisions[0]};
  if (o.discretisation.empty() && divisions.in_plane <= 64 && divisions.layers <= 256) {
    const long f = divisions.in_plane;
    example::check_memory(example::size_option(o), (80 * f * f + 20 * f + 1) * (divisions.layers + 1));
  }
  example::doing("building the mesh (" + example::size_option(o) + ")");
  meld::Mesh<3> mesh = o.discretisation.empty() ? meld::plate_with_hole_mesh(divisions) : meld::Mesh<3>{};

  // 2. The material: Hencky elasticity with von Mises perfect plasticity at finite strain
  //    (meld::J2FiniteStrain, exponential-map return, Kirchhoff stress).
  example::Solver::Params params;
  params.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};

  // 3. The policies. In C++ they are template parameters,
  //      meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::J2FiniteStrain, meld::Umfpack>,
  //    here chosen by name: meld::RuntimeHybridSolver holds one such bundle. "auto" picks the linear
  //    solver the tangent needs (LU-type for F-bar and the variationally consistent EFG zone).
  params.family = o.family;
  params.solver = o.solver;
  params.fbar = o.fbar;                        // F-bar hex8 against volumetric locking, or full integration
  params.efg_order = o.efg_order;              // Gauss points per direction in EFG background cells
  params.efg_stabilisation = o.stabilisation;  // volume stabilisation of the F-bar EFG cells
  params.efg_stabilisation_fit =
      o.stabilisation_fit == "mean" ? meld::StabilisationFit::mean : meld::StabilisationFit::linear;
  params.adapt.enabled = o.adapt;  // estimate, convert and refine after every step
  params.adapt.error.eta_bar = o.eta_bar;
  params.adapt.limits.max_level = o.max_level;
  params.adapt.limits.max_nodes = o.max_nodes;
  params.adapt.after = example::after_adaptation(o);

  // 4. The solver on its starting discretisation: the mesh all FE, or a stage saved by an earlier
  //    adaptive run. Elements can also start as EFG background cells (same nodes, same DOFs).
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

  // 5. Boundary conditions, plain data: u_k = amplitude * lambda on a node set (0: fixed). Then the
  //    discretisation is built (tables, supports, sparsity): zones and conditions are fixed now.
  const std::vector<meld::BoundaryCondition> conditions{
      {.node_set = "symmetry_x", .component = 0},               // u_x = 0 on x = 0
      {.node_set = "symmetry_y", .component = 1},               // u_y = 0 on y = 0
      {.node_set = "symmetry_z", .component = 2},               // u_z = 0 on z = 0
      {.node_set = "load", .component = 1, .amplitude = pull},  // u_y = 0.15 on y = 1.8 at the end
  };
  solver.prescribe(conditions);
  example::doing("building the discretisation (" + std::to_string(solver.num_nodes()) +
                 " nodes: shape-function tables, sparsity pattern)");
  restart.start(solver);  // build(), or the state of the step the run stopped after

  // 6. The output of DESIGN.md 10.3: reaction.csv, reaction.svg, a VTU file per step with a PVD
  //    index, and the discretisation and a picture of every adaptive stage.
  meld::io::RecorderOptions out = labels();
  out.directory = o.output;
  out.vtu = o.vtu;
  out.write = example::process_rank() == 0;  // under mpirun, the first process writes
  out.series = o.adapt ? "meld (adaptive)" : "meld (fixed discretisation)";
  meld::io::StepRecorder recorder = restart.recorder(out);
  example::FieldStudy fields(o);
  example::print_header(o, out.name, solver);

  // 7. The load steps. advance() solves the step with Newton (consistent tangent, line search,
  //    cut-backs), estimates the incremental error and, where it is too large, converts and refines,
  //    transfers the history and restores equilibrium at the same load.
  const auto clock_start = std::chrono::steady_clock::now();
  for (int step = restart.first_step(); step <= o.steps; ++step) {
    const auto t0 = std::chrono::steady_clock::now();
    const double lambda = static_cast<double>(step) / o.steps;
    example::doing("solving step " + std::to_string(step) + " (" + std::to_string(solver.num_nodes()) +
                   " nodes)");
    const meld::AdaptiveStepReport rep = solver.advance(lambda, step);
    meld::io::StepRow row;
    row.step = step;
    row.displacement = lambda * pull;
    row.reaction = std::abs(solver.reaction("load")[1]);  // the sum of the internal forces f_y on y = 1.8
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
  fields.finish();  // zones.svg and plastic_strain.svg of the final state
  example::print_summary(o, result);
  return result;
}

}  // namespace

int main(int argc, char** argv) {
  example::Options defaults;
  defaults.output = "plate_with_hole_output";
  // The permissible error from the error-against-nodes study (docs/examples/plate_with_hole.md):
  // at the seed's 25 % the plate never adapts (its eta is 8-16 % with the locking-free zones) and
  // keeps the coarse mesh's answer; at 8 % it refines the ligament to about 2,500 nodes and follows
  // the converged curve (peak +1.4 %, u_y = 0.05 +0.4 %); 10 % refines too little, 7 % overshoots.
  defaults.eta_bar = 8.0;
  return example::main(argc, argv, defaults, labels(), run);
}
