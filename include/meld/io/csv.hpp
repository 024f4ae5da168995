#pragma once
/// @file
/// Reading numeric CSV tables (node and point files). Blank lines and lines starting with '#' are
/// skipped; a first line that is not numeric is taken as a header. Every error names the file and
/// the line.

#include <meld/core/error.hpp>

#include <Eigen/Core>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

namespace meld::io {

/// A numeric table read from CSV: `rows x cols` values and the header (empty if none).
struct CsvTable {
  std::vector<std::string> header;
  Eigen::MatrixXd values;
  std::vector<int> lines;  ///< source line of each row (1-based), for later error messages
};

namespace detail {

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

inline std::vector<std::string_view> split(std::string_view line, char sep = ',') {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (;;) {
    const auto pos = line.find(sep, start);
    out.push_back(trim(line.substr(start, pos == std::string_view::npos ? pos : pos - start)));
    if (pos == std::string_view::npos) break;
    start = pos + 1;
  }
  return out;
}

inline bool parse_double(std::string_view s, double& v) {
  if (s.empty()) return false;
  if (s.front() == '+') s.remove_prefix(1);
  const auto* end = s.data() + s.size();
  const auto res = std::from_chars(s.data(), end, v);
  return res.ec == std::errc() && res.ptr == end;
}

}  // namespace detail

/// Read a CSV file whose rows hold between `min_cols` and `max_cols` numbers; every row must
/// have the same count as the first. Raises meld::Error "file:line: ..." on any problem.
inline CsvTable read_csv(const std::filesystem::path& file, int min_cols, int max_cols) {
  std::ifstream in(file);
  if (!in) raise("cannot open '", file.string(), "' for reading");
  CsvTable t;
  std::vector<double> data;
  int cols = -1, line_no = 0;
  std::string line;
  bool first_content = true;
  while (std::getline(in, line)) {
    ++line_no;
    const auto s = detail::trim(line);
    if (s.empty() || s.front() == '#') continue;
    const auto fields = detail::split(s);
    std::vector<double> row(fields.size());
    bool numeric = true;
    for (std::size_t k = 0; k < fields.size(); ++k)
      numeric = numeric && detail::parse_double(fields[k], row[k]);
    if (!numeric) {
      if (first_content) {
        for (auto f : fields) t.header.emplace_back(f);
        first_content = false;
        continue;
      }
      std::size_t bad = 0;
      while (bad < fields.size() && detail::parse_double(fields[bad], row[bad])) ++bad;
      raise(file.string(), ":", line_no, ": field ", bad + 1, " ('", std::string(fields[bad]),
            "') is not a number");
    }
    first_content = false;
    const int n = static_cast<int>(row.size());
    if (cols < 0) {
      if (n < min_cols || n > max_cols) {
        const std::string want =
            min_cols == max_cols ? std::to_string(min_cols) : meld::detail::cat(min_cols, " to ", max_cols);
        raise(file.string(), ":", line_no, ": expected ", want, " numbers per row, found ", n);
      }
      cols = n;
    } else if (n != cols) {
      raise(file.string(), ":", line_no, ": expected ", cols, " numbers as on the first row, found ", n);
    }
    for (double v : row)
      if (!std::isfinite(v)) raise(file.string(), ":", line_no, ": non-finite value");
    data.insert(data.end(), row.begin(), row.end());
    t.lines.push_back(line_no);
  }
  if (cols < 0) raise(file.string(), ": no data rows");
  const auto rows = static_cast<Eigen::Index>(t.lines.size());
  t.values = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      data.data(), rows, cols);
  return t;
}

}  // namespace meld::io
