// plate_with_hole: one eighth of a plate with a central hole pulled until it necks (DESIGN.md 10.1).
// Hencky elasticity with von Mises perfect plasticity, 15 displacement steps of the face y = 1.8.
// The problem definition is in examples/common/problems.hpp.

#include "../common/problems.hpp"

int main(int argc, char** argv) {
  return example::main(argc, argv, example::plate_with_hole_defaults(), example::plate_with_hole_problem);
}
