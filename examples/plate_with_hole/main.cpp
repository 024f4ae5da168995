// plate_with_hole: one eighth of a plate with a central hole pulled until it necks (DESIGN.md 10.1).
// Hencky elasticity with von Mises perfect plasticity, 15 displacement steps of the face y = 1.8.

#include "../common/driver.hpp"

#include <meld/mesh/generators.hpp>

int main(int argc, char** argv) {
  example::Options defaults;
  defaults.output = "plate_with_hole_output";
  return example::main(argc, argv, defaults, [](const example::Options& o) {
    example::Problem p;
    p.name = "plate_with_hole";
    p.mesh = meld::plate_with_hole_mesh(o.refine);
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
    return p;
  });
}
