#pragma once
// The two reference problems of DESIGN.md section 10 as example::Problem definitions, shared by the
// examples' main programs and the benchmark of whole example runs (benchmarks/bench_examples.cpp).

#include "driver.hpp"

#include <meld/mesh/generators.hpp>

namespace example {

/// examples/plate_with_hole: one eighth of a plate with a central hole pulled until it necks
/// (DESIGN.md 10.1). `--divisions A[,B]`: in-plane factor A, B layers through the half thickness
/// (default 2A).
inline Options plate_with_hole_defaults() {
  Options d;
  d.output = "plate_with_hole_output";
  return d;
}

inline Problem plate_with_hole_problem(const Options& o) {
  Problem p;
  p.name = "plate_with_hole";
  if (o.divisions.empty()) {
    p.mesh = meld::plate_with_hole_mesh(o.refine);
  } else {
    const int layers = o.divisions.size() > 1 ? o.divisions[1] : 2 * o.divisions[0];
    p.mesh = meld::plate_with_hole_mesh(
        meld::PlateWithHoleDivisions{.in_plane = o.divisions[0], .layers = layers});
  }
  p.material = {.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3};
  p.load_set = "load";
  p.load_component = 1;
  p.load_amplitude = 0.15;
  p.boundary_conditions = [](auto bc) {
    bc("symmetry_x", 0, 0.0);  // u_x = 0 on x = 0
    bc("symmetry_y", 1, 0.0);  // u_y = 0 on y = 0
    bc("symmetry_z", 2, 0.0);  // u_z = 0 on z = 0
    bc("load", 1, 0.15);       // u_y = 0.15 on y = 1.8 at the last step
  };
  p.x_label = "prescribed displacement u_y on y = 1.8";
  p.y_label = "reaction force on y = 1.8";
  p.view = {.towards_viewer = {0.3, -0.45, 1.0}, .up = {0.0, 1.0, 0.0}};  // the top face, y upwards
  return p;
}

/// examples/footing_vertical_cut: a smooth rigid square footing at the corner of a vertical cut,
/// pushed into a von Mises (undrained) soil block to its limit load (DESIGN.md 10.2).
/// `--divisions N`: N cells per direction (a multiple of 4).
inline Options footing_vertical_cut_defaults() {
  Options d;
  d.output = "footing_vertical_cut_output";
  // The footing edge is singular: eta stays near 40 % and the marking keeps asking for nodes there;
  // the cap keeps a default run near the seed's final stage (2950 nodes) and its cost at minutes.
  d.max_nodes = 2000;
  return d;
}

inline Problem footing_vertical_cut_problem(const Options& o) {
  Problem p;
  p.name = "footing_vertical_cut";
  if (o.divisions.size() > 1) meld::raise("--divisions: the footing takes one number (cells per direction)");
  p.mesh = o.divisions.empty() ? meld::footing_mesh(o.refine) : meld::footing_mesh_cells(o.divisions[0]);
  p.material = {.E = 2.0e4, .nu = 0.3, .sigma_y = 30.0};
  p.load_set = "footing";
  p.load_component = 2;
  p.load_amplitude = -0.1;
  p.boundary_conditions = [](auto bc) {
    bc("roller_x", 0, 0.0);  // x = 4: u_x = 0
    bc("roller_y", 1, 0.0);  // y = 4: u_y = 0
    bc("base", 0, 0.0);      // z = -4: fixed
    bc("base", 1, 0.0);
    bc("base", 2, 0.0);
    bc("footing", 2, -0.1);  // smooth footing: u_z only, the other components free
  };
  p.x_label = "settlement of the footing";
  p.y_label = "vertical force on the footing";
  p.view = {.towards_viewer = {-1.0, -0.8, 0.9}, .up = {0.0, 0.0, 1.0}};  // the cut faces and the footing
  return p;
}

}  // namespace example
