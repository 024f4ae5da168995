// footing_vertical_cut: a smooth rigid square footing at the corner of a vertical cut, pushed into
// a von Mises (undrained) soil block to its limit load (DESIGN.md 10.2).

#include "../common/driver.hpp"

#include <meld/mesh/generators.hpp>

int main(int argc, char** argv) {
  example::Options defaults;
  defaults.output = "footing_vertical_cut_output";
  // The footing edge is singular: eta stays near 40 % and the marking keeps asking for nodes there;
  // the cap keeps a default run near the seed's final stage (2950 nodes) and its cost at minutes.
  defaults.max_nodes = 2000;
  return example::main(argc, argv, defaults, [](const example::Options& o) {
    example::Problem p;
    p.name = "footing_vertical_cut";
    p.mesh = meld::footing_mesh(o.refine);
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
    return p;
  });
}
