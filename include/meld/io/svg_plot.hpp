#pragma once
/// @file
/// A small line-plot writer (SVG): one or more (x, y) series with axes, ticks, labels and a legend.
/// Used for reaction-displacement curves.

#include <meld/core/error.hpp>
#include <meld/io/atomic_file.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

namespace meld::io {

namespace detail {

/// Text for SVG/XML element content: <, > and & escaped.
inline std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

}  // namespace detail

/// Line plot; the legend goes into the corner of the plot area that covers the fewest points of the
/// curves.
class SvgPlot {
 public:
  SvgPlot(std::string title, std::string xlabel, std::string ylabel)
      : title_(std::move(title)), xlabel_(std::move(xlabel)), ylabel_(std::move(ylabel)) {}

  void add_series(std::string name, std::vector<double> x, std::vector<double> y) {
    if (x.size() != y.size())
      raise("SvgPlot: series '", name, "' has ", x.size(), " x and ", y.size(), " y values");
    series_.push_back({std::move(name), std::move(x), std::move(y)});
  }

  void write(const std::filesystem::path& path) const {
    const double W = 720, H = 480, ml = 80, mr = 20, mt = 40, mb = 60;
    double x0 = 0, x1 = 0, y0 = 0, y1 = 0;  // include the origin
    for (const auto& s : series_)
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        x0 = std::min(x0, s.x[i]);
        x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]);
        y1 = std::max(y1, s.y[i]);
      }
    if (x1 <= x0) x1 = x0 + 1;
    if (y1 <= y0) y1 = y0 + 1;
    const double dx = nice_step((x1 - x0) / 6), dy = nice_step((y1 - y0) / 6);
    x1 = std::ceil(x1 / dx - 1e-9) * dx;
    y1 = std::ceil(y1 / dy - 1e-9) * dy;
    x0 = std::floor(x0 / dx + 1e-9) * dx;
    y0 = std::floor(y0 / dy + 1e-9) * dy;
    auto px = [&](double x) { return ml + (x - x0) / (x1 - x0) * (W - ml - mr); };
    auto py = [&](double y) { return H - mb - (y - y0) / (y1 - y0) * (H - mt - mb); };
    AtomicFile out(path);
    auto& os = out.stream();
    os.precision(6);
    os << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H
       << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" "
          "fill=\"white\"/>\n";
    os << "<text x=\"" << W / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">" << escape(title_)
       << "</text>\n";
    for (double t = x0; t <= x1 + 1e-9 * dx; t += dx) {
      os << "<line x1=\"" << px(t) << "\" y1=\"" << py(y0) << "\" x2=\"" << px(t) << "\" y2=\"" << py(y1)
         << "\" stroke=\"#ddd\"/>\n<text x=\"" << px(t) << "\" y=\"" << py(y0) + 16
         << "\" text-anchor=\"middle\">" << clean(t) << "</text>\n";
    }
    for (double t = y0; t <= y1 + 1e-9 * dy; t += dy) {
      os << "<line x1=\"" << px(x0) << "\" y1=\"" << py(t) << "\" x2=\"" << px(x1) << "\" y2=\"" << py(t)
         << "\" stroke=\"#ddd\"/>\n<text x=\"" << px(x0) - 6 << "\" y=\"" << py(t) + 4
         << "\" text-anchor=\"end\">" << clean(t) << "</text>\n";
    }
    os << "<rect x=\"" << ml << "\" y=\"" << mt << "\" width=\"" << W - ml - mr << "\" height=\""
       << H - mt - mb << "\" fill=\"none\" stroke=\"black\"/>\n";
    os << "<text x=\"" << (ml + W - mr) / 2 << "\" y=\"" << H - 18 << "\" text-anchor=\"middle\">"
       << escape(xlabel_) << "</text>\n<text transform=\"translate(18," << (mt + H - mb) / 2
       << ") rotate(-90)\" text-anchor=\"middle\">" << escape(ylabel_) << "</text>\n";
    static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e",
                                    "#9467bd", "#8c564b", "#e377c2"};
    // Legend box (about 6.5 pixels per character) in the corner with the fewest samples of the
    // curves under it: top left, top right, bottom right, bottom left.
    std::size_t longest = 0;
    for (const auto& s : series_) longest = std::max(longest, s.name.size());
    const double lw = 52 + 6.5 * static_cast<double>(longest),
                 lh = 10 + 18 * static_cast<double>(series_.size());
    double lx = ml + 6, ly0 = mt + 6, fewest = std::numeric_limits<double>::infinity();
    for (int corner = 0; corner < 4; ++corner) {
      const double bx = (corner == 1 || corner == 2) ? W - mr - 6 - lw : ml + 6;
      const double by = corner >= 2 ? H - mb - 6 - lh : mt + 6;
      double covered = 0;
      for (const auto& s : series_)
        for (std::size_t i = 0; i < s.x.size(); ++i) {
          // The point and, towards the next one, a sample every 4 pixels of the segment.
          const double X0 = px(s.x[i]), Y0 = py(s.y[i]);
          const double X1 = i + 1 < s.x.size() ? px(s.x[i + 1]) : X0;
          const double Y1 = i + 1 < s.x.size() ? py(s.y[i + 1]) : Y0;
          const int samples = 1 + static_cast<int>(std::hypot(X1 - X0, Y1 - Y0) / 4.0);
          for (int k = 0; k < samples; ++k) {
            const double t = static_cast<double>(k) / samples;
            const double X = X0 + t * (X1 - X0), Y = Y0 + t * (Y1 - Y0);
            covered += X >= bx && X <= bx + lw && Y >= by && Y <= by + lh;
          }
        }
      if (covered < fewest) fewest = covered, lx = bx, ly0 = by;
    }
    os << "<rect x=\"" << lx << "\" y=\"" << ly0 << "\" width=\"" << lw << "\" height=\"" << lh
       << "\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#bbb\"/>\n";
    for (std::size_t k = 0; k < series_.size(); ++k) {
      const auto& s = series_[k];
      const char* col = colours[k % 7];
      os << "<polyline fill=\"none\" stroke=\"" << col << "\" stroke-width=\"2\" points=\"";
      for (std::size_t i = 0; i < s.x.size(); ++i) os << px(s.x[i]) << ',' << py(s.y[i]) << ' ';
      os << "\"/>\n";
      for (std::size_t i = 0; i < s.x.size(); ++i)
        os << "<circle cx=\"" << px(s.x[i]) << "\" cy=\"" << py(s.y[i]) << "\" r=\"2.5\" fill=\"" << col
           << "\"/>\n";
      const double ly = ly0 + 14 + 18 * static_cast<double>(k);
      os << "<line x1=\"" << lx + 8 << "\" y1=\"" << ly << "\" x2=\"" << lx + 32 << "\" y2=\"" << ly
         << "\" stroke=\"" << col << "\" stroke-width=\"2\"/>\n<text x=\"" << lx + 38 << "\" y=\"" << ly + 4
         << "\">" << escape(s.name) << "</text>\n";
    }
    os << "</svg>\n";
    out.commit();
  }

 private:
  struct Series {
    std::string name;
    std::vector<double> x, y;
  };
  static double nice_step(double raw) {
    const double p = std::pow(10.0, std::floor(std::log10(raw)));
    const double m = raw / p;
    return (m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10) * p;
  }
  static std::string clean(double v) {
    if (std::abs(v) < 1e-12) v = 0.0;
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
  }
  static std::string escape(const std::string& s) { return detail::xml_escape(s); }
  std::string title_, xlabel_, ylabel_;
  std::vector<Series> series_;
};

}  // namespace meld::io
