// footing_vertical_cut: a smooth rigid square footing at the corner of a vertical cut, pushed into
// a von Mises (undrained) soil block to its limit load (DESIGN.md 10.2). The problem definition is
// in examples/common/problems.hpp.

#include "../common/problems.hpp"

int main(int argc, char** argv) {
  return example::main(argc, argv, example::footing_vertical_cut_defaults(),
                       example::footing_vertical_cut_problem);
}
