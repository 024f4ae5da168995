// Fuzz target: the discretisation reader (io/discretisation.hpp), 3D and 2D, from a sized input
// (a file) and from one of unknown size (a pipe). A discretisation or a meld::Error, nothing else.

#include <meld/io/discretisation.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (const bool sized : {true, false}) {
    const std::optional<std::uintmax_t> bytes = sized ? std::optional<std::uintmax_t>(size) : std::nullopt;
    try {
      std::istringstream in(text);
      (void)meld::io::read_discretisation<3>(in, "fuzz.txt", bytes);
    } catch (const meld::Error&) {
    }
    try {
      std::istringstream in(text);
      (void)meld::io::read_discretisation<2>(in, "fuzz.txt", bytes);
    } catch (const meld::Error&) {
    }
  }
  return 0;
}
