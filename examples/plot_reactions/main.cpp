// plot_reactions: the reaction-displacement curves of several runs in one SVG, read from their
// reaction.csv files (the examples' format, DESIGN.md 10.3: columns `displacement` and `reaction`
// by name). For comparing runs that --study does not combine, e.g. mesh levels:
//   plot_reactions levels.svg "footing, F-bar FE" "settlement" "force" "8^3=run8/reaction.csv" ...
// Errors (unreadable file, missing column, a value that is not a number) name the file and line.

#include <meld/core/error.hpp>
#include <meld/io/svg_plot.hpp>

#include <charconv>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string f;
  while (std::getline(ss, f, ',')) out.push_back(f);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

double number(const std::string& text, const std::string& file, int line) {
  double v = 0.0;
  const auto* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v);
  if (text.empty() || r.ec != std::errc() || r.ptr != end)
    meld::raise(file, ":", line, ": '", text, "' is not a number");
  return v;
}

// (displacement, reaction) of a reaction.csv, with the origin first.
std::pair<std::vector<double>, std::vector<double>> read_curve(const std::string& file) {
  std::ifstream in(file);
  if (!in) meld::raise("cannot open '", file, "' for reading");
  std::string line;
  if (!std::getline(in, line)) meld::raise(file, ": empty file");
  const auto header = split(line);
  int ix = -1, iy = -1;
  for (int k = 0; k < static_cast<int>(header.size()); ++k) {
    if (header[static_cast<std::size_t>(k)] == "displacement") ix = k;
    if (header[static_cast<std::size_t>(k)] == "reaction") iy = k;
  }
  if (ix < 0 || iy < 0) meld::raise(file, ":1: no 'displacement' and 'reaction' columns in '", line, "'");
  std::vector<double> x{0.0}, y{0.0};
  for (int n = 2; std::getline(in, line); ++n) {
    if (line.empty()) continue;
    const auto f = split(line);
    if (static_cast<int>(f.size()) <= std::max(ix, iy)) meld::raise(file, ":", n, ": too few columns");
    x.push_back(number(f[static_cast<std::size_t>(ix)], file, n));
    y.push_back(number(f[static_cast<std::size_t>(iy)], file, n));
  }
  return {x, y};
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 6) {
    std::fprintf(stderr,
                 "usage: %s OUT.svg TITLE X_LABEL Y_LABEL NAME=reaction.csv [NAME=reaction.csv ...]\n",
                 argv[0]);
    return 2;
  }
  try {
    meld::io::SvgPlot plot(argv[2], argv[3], argv[4]);
    for (int a = 5; a < argc; ++a) {
      const std::string arg = argv[a];
      const auto eq = arg.find('=');
      if (eq == std::string::npos || eq == 0) meld::raise("'", arg, "': expected NAME=FILE");
      auto [x, y] = read_curve(arg.substr(eq + 1));
      plot.add_series(arg.substr(0, eq), std::move(x), std::move(y));
    }
    plot.write(argv[1]);
    std::printf("wrote %s\n", argv[1]);
  } catch (const meld::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
