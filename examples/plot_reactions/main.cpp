// plot_reactions: the reaction-displacement curves of several runs in one SVG, read from their
// reaction.csv files (the examples' format, DESIGN.md 10.3: columns `displacement` and `reaction`
// by name). For comparing runs that --study does not combine, e.g. mesh levels:
//   plot_reactions levels.svg "footing, F-bar FE" "settlement" "force" "8^3=run8/reaction.csv" ...
// Errors (unreadable file, missing column, a value that is not a number) name the file and line.

#include "../common/guard.hpp"

#include <meld/core/error.hpp>
#include <meld/io/csv.hpp>
#include <meld/io/svg_plot.hpp>

#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace {

// (displacement, reaction) of a reaction.csv, with the origin first.
std::pair<std::vector<double>, std::vector<double>> read_curve(const std::string& file) {
  const auto t = meld::io::read_csv_columns(file, {"displacement", "reaction"});
  std::vector<double> x{0.0}, y{0.0};
  for (Eigen::Index r = 0; r < t.values.rows(); ++r) {
    x.push_back(t.values(r, 0));
    y.push_back(t.values(r, 1));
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
  return example::guarded(argv[0], [&] {
    meld::io::SvgPlot plot(argv[2], argv[3], argv[4]);
    for (int a = 5; a < argc; ++a) {
      const std::string arg = argv[a];
      const auto eq = arg.find('=');
      if (eq == std::string::npos || eq == 0) meld::raise("'", arg, "': expected NAME=FILE");
      example::doing("reading '" + arg.substr(eq + 1) + "'");
      auto [x, y] = read_curve(arg.substr(eq + 1));
      plot.add_series(arg.substr(0, eq), std::move(x), std::move(y));
    }
    example::doing("writing the plot");
    plot.write(argv[1]);
    std::printf("wrote %s\n", meld::detail::printable(argv[1]).c_str());
    return 0;
  });
}
