// Fuzz target: the CSV readers (io/csv.hpp): a table of 2 or 3 numbers per row (node and point
// files) and the named columns of reaction.csv. A table whose shape matches what was asked, or a
// meld::Error.

#include <meld/io/csv.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    std::istringstream in(text);
    const auto t = meld::io::read_csv(in, "fuzz.csv", size, 2, 3);
    // The promise: 2 or 3 finite numbers per row, one source line per row.
    if (t.values.cols() < 2 || t.values.cols() > 3 || t.values.rows() < 1 || !t.values.allFinite() ||
        static_cast<std::size_t>(t.values.rows()) != t.lines.size())
      __builtin_trap();
  } catch (const meld::Error&) {
  }
  try {
    std::istringstream in(text);
    const auto t = meld::io::read_csv_columns(in, "reaction.csv", size, {"displacement", "reaction"});
    if (t.values.cols() != 2 || !t.values.allFinite() ||
        static_cast<std::size_t>(t.values.rows()) != t.lines.size())
      __builtin_trap();
  } catch (const meld::Error&) {
  }
  return 0;
}
