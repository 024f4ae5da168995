// Fuzz target: the Gmsh 4.1 reader (mesh/gmsh.hpp), in 3D (hexahedra) and 2D (quadrangles). Any
// input must end in a mesh or a meld::Error; anything else (another exception, a crash, a
// sanitizer report, an allocation above libFuzzer's -malloc_limit_mb) is a finding.

#include <meld/mesh/gmsh.hpp>

#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    std::istringstream in(text);
    (void)meld::read_gmsh<3>(in, "fuzz.msh", size);
  } catch (const meld::Error&) {
  }
  try {
    std::istringstream in(text);
    (void)meld::read_gmsh<2>(in, "fuzz.msh", size);
  } catch (const meld::Error&) {
  }
  return 0;
}
