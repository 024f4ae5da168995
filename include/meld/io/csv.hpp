#pragma once
/// @file
/// Reading numeric CSV tables: whole tables (node and point files) and named columns of a table with
/// a header (the examples' reaction.csv). Blank lines and lines starting with '#' are skipped; a
/// UTF-8 byte-order mark at the start of the file is dropped. In read_csv a first line is a header
/// only when none of its fields is a number (so a first data row with a typo is an error, not a
/// header that swallows a node), and it must name as many columns as the rows hold; any other line
/// that does not parse is an error. Every error names the file and the line. A line is at most
/// 1 MiB (meld::LineReader), so no input makes the reader grow without bound.

#include <meld/core/error.hpp>
#include <meld/core/line_reader.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <istream>
#include <optional>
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

/// Drops a UTF-8 byte-order mark (EF BB BF) from the start of `line` (the file's first line).
inline void strip_bom(std::string& line) {
  if (line.size() >= 3 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
}

inline bool parse_double(std::string_view s, double& v) {
  if (s.empty()) return false;
  if (s.front() == '+') s.remove_prefix(1);
  const auto* end = s.data() + s.size();
  const auto res = std::from_chars(s.data(), end, v);
  return res.ec == std::errc() && res.ptr == end;
}

}  // namespace detail

/// Read a CSV table whose rows hold between `min_cols` and `max_cols` numbers from `in`, named
/// `file` in messages (`size`: its length in bytes where known); every row must have the same
/// count as the first. Raises meld::Error "name:line: ..." on any problem.
inline CsvTable read_csv(std::istream& in, const std::string& file, std::optional<std::uintmax_t> size,
                         int min_cols, int max_cols) {
  LineReader reader(in, file, size);
  CsvTable t;
  std::vector<double> data;
  int cols = -1, line_no = 0;
  std::string line;
  bool first_content = true;
  int header_line = 0;
  while (reader.next(line)) {
    if (++line_no == 1) detail::strip_bom(line);
    const auto s = detail::trim(line);
    if (s.empty() || s.front() == '#') continue;
    const auto fields = detail::split(s);
    std::vector<double> row(fields.size());
    std::size_t n_numbers = 0;
    for (std::size_t k = 0; k < fields.size(); ++k) n_numbers += detail::parse_double(fields[k], row[k]);
    if (n_numbers != fields.size()) {
      // A header names columns: none of its fields is a number. A first line with some numbers
      // is a data row with a typo, and reading it as a header would drop a node without a word.
      if (first_content && n_numbers == 0) {
        for (auto f : fields) t.header.emplace_back(f);
        header_line = line_no;
        first_content = false;
        continue;
      }
      std::size_t bad = 0;
      while (bad < fields.size() && detail::parse_double(fields[bad], row[bad])) ++bad;
      raise(file, ":", line_no, ": field ", bad + 1, " ('", std::string(fields[bad]), "') is not a number",
            first_content ? " (a header line has no numbers at all)" : "");
    }
    first_content = false;
    const int n = static_cast<int>(row.size());
    if (cols < 0) {
      if (n < min_cols || n > max_cols) {
        const std::string want =
            min_cols == max_cols ? std::to_string(min_cols) : meld::detail::cat(min_cols, " to ", max_cols);
        raise(file, ":", line_no, ": expected ", want, " numbers per row, found ", n);
      }
      cols = n;
      if (!t.header.empty() && static_cast<int>(t.header.size()) != cols)
        raise(file, ":", line_no, ": ", cols, " numbers, but the header on line ", header_line, " names ",
              t.header.size(), " columns");
    } else if (n != cols) {
      raise(file, ":", line_no, ": expected ", cols, " numbers as on the first row, found ", n);
    }
    for (double v : row)
      if (!std::isfinite(v)) raise(file, ":", line_no, ": non-finite value");
    data.insert(data.end(), row.begin(), row.end());
    t.lines.push_back(line_no);
  }
  if (cols < 0) raise(file, ": no data rows");
  const auto rows = static_cast<Eigen::Index>(t.lines.size());
  t.values = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      data.data(), rows, cols);
  return t;
}

/// read_csv of the file `file`; its messages name the file.
inline CsvTable read_csv(const std::filesystem::path& file, int min_cols, int max_cols) {
  auto in = open_for_reading(file, "CSV file");
  return read_csv(in, file.string(), LineReader::file_size(file), min_cols, max_cols);
}

/// Read the columns named `names`, in that order, of a CSV file whose first line (blank and '#'
/// lines aside) is a header. The other columns may hold anything, empty fields included (as the
/// `error_percent` column of reaction.csv does, DESIGN 10.3). The table's `header` is `names`; a
/// file with a header and no rows gives a table of no rows. Raises meld::Error "file:line: ..." when
/// a name is not in the header, a row has no field for one, or such a field is not a finite number.
/// `in`, `file`, `size`: as in read_csv.
inline CsvTable read_csv_columns(std::istream& in, const std::string& file,
                                 std::optional<std::uintmax_t> size, const std::vector<std::string>& names) {
  MELD_ASSERT(!names.empty(), "read_csv_columns: no column names");
  LineReader reader(in, file, size);
  CsvTable t;
  std::vector<std::size_t> field;  // field of each named column in a row
  std::vector<double> data;
  std::string line;
  for (int line_no = 1; reader.next(line); ++line_no) {
    if (line_no == 1) detail::strip_bom(line);
    const auto s = detail::trim(line);
    if (s.empty() || s.front() == '#') continue;
    const auto fields = detail::split(s);
    if (t.header.empty()) {
      for (const auto& column : names) {
        const auto it = std::find(fields.begin(), fields.end(), column);
        if (it == fields.end())
          raise(file, ":", line_no, ": no column '", column, "' in the header '", std::string(s), "'");
        field.push_back(static_cast<std::size_t>(it - fields.begin()));
      }
      t.header = names;
      continue;
    }
    for (std::size_t k = 0; k < names.size(); ++k) {
      if (field[k] >= fields.size())
        raise(file, ":", line_no, ": ", fields.size(), " fields, so no '", names[k], "' (field ",
              field[k] + 1, ")");
      double v = 0.0;
      if (!detail::parse_double(fields[field[k]], v) || !std::isfinite(v))
        raise(file, ":", line_no, ": ", names[k], " '", std::string(fields[field[k]]),
              "' is not a finite number");
      data.push_back(v);
    }
    t.lines.push_back(line_no);
  }
  if (t.header.empty()) raise(file, ": no header line");
  t.values = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      data.data(), static_cast<Eigen::Index>(t.lines.size()), static_cast<Eigen::Index>(names.size()));
  return t;
}

/// read_csv_columns of the file `file`; its messages name the file.
inline CsvTable read_csv_columns(const std::filesystem::path& file, const std::vector<std::string>& names) {
  auto in = open_for_reading(file, "CSV file");
  return read_csv_columns(in, file.string(), LineReader::file_size(file), names);
}

}  // namespace meld::io
