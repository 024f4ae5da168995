#pragma once
/// @file
/// Lines of a text input with two bounds that the file readers (CSV, discretisation files, Gmsh)
/// rely on so that no input can make them grow without limit (issue 17):
///  - a line is at most `max_line` bytes; a longer one (reading /dev/zero, a binary file) is an
///    error after `max_line` bytes, not a string that grows until memory runs out;
///  - the bytes that remain are known where the input's size is (a regular file, a string), so a
///    count in a header ("nodes 1000000000000") is checked against them before anything is
///    allocated from it (check_count); where the size is not known (a pipe, a device) a reader
///    grows its arrays as the records arrive, and reserves at most reservable() of them.

#include <meld/core/error.hpp>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <istream>
#include <limits>
#include <optional>
#include <string>
#include <system_error>

namespace meld {

class LineReader {
 public:
  /// The longest line accepted unless a reader says otherwise: 1 MiB.
  static constexpr std::size_t default_max_line = std::size_t{1} << 20;
  /// What remaining() says when the size of the input is not known.
  static constexpr std::uintmax_t unknown = std::numeric_limits<std::uintmax_t>::max();

  /// Reads `in`, named `name` in messages; `size`: its length in bytes where known.
  LineReader(std::istream& in, std::string name, std::optional<std::uintmax_t> size,
             std::size_t max_line = default_max_line)
      : in_(in), name_(std::move(name)), size_(size), max_line_(max_line) {}

  /// The next line without its '\n' (a '\r' before it is kept); false at the end of the input.
  /// Raises meld::Error "name:line: ..." when the line is longer than the maximum.
  bool next(std::string& line) {
    line.clear();
    auto* buf = in_.rdbuf();
    if (buf == nullptr) return false;
    bool any = false;
    for (;;) {
      const auto c = buf->sbumpc();
      if (c == std::char_traits<char>::eof()) {
        if (any) ++line_;
        return any;
      }
      any = true;
      ++consumed_;
      if (c == '\n') {
        ++line_;
        return true;
      }
      if (line.size() >= max_line_)
        raise(name_, ":", line_ + 1, ": line longer than ", max_line_, " bytes (is this a text file?)");
      line.push_back(static_cast<char>(c));
    }
  }

  /// The number of the line next() returned last (1-based; 0 before the first).
  long line_number() const { return line_; }
  const std::string& name() const { return name_; }
  std::size_t max_line() const { return max_line_; }
  /// Bytes not read yet, or `unknown`.
  std::uintmax_t remaining() const {
    if (!size_) return unknown;
    return *size_ > consumed_ ? *size_ - consumed_ : 0;
  }

  /// Raises meld::Error naming `what` (a plural: "nodes") when `count` is negative or when `count` records of
  /// at least `min_bytes` bytes each (separators included) cannot be held by the `extra` bytes already read
  /// plus those that remain. `line`: the line to name (default: the current one).
  void check_count(long long count, std::uintmax_t min_bytes, const char* what, std::uintmax_t extra = 0,
                   long line = -1) const {
    const long at = line < 0 ? line_ : line;
    if (count < 0) raise(name_, ":", at, ": a negative number of ", what, " (", count, ")");
    const std::uintmax_t left = remaining();
    if (left == unknown || min_bytes == 0) return;
    // The last record may lack its separator: one byte of slack.
    const std::uintmax_t room = (left + extra + 1) / min_bytes;
    if (static_cast<std::uintmax_t>(count) > room)
      raise(name_, ":", at, ": ", count, " ", what, " announced, but the ", left + extra,
            " bytes left in the input hold at most ", room);
  }

  /// How many of `count` records to reserve room for: all of them when the size of the input is
  /// known (check_count has then bounded them), else at most 65536 (the rest grows as read).
  std::size_t reservable(long long count) const {
    if (count <= 0) return 0;
    const auto c = static_cast<std::uintmax_t>(count);
    return static_cast<std::size_t>(size_ ? c : std::min<std::uintmax_t>(c, 65536));
  }

  /// The size of `path` when it is a regular file (what the constructor's `size` wants).
  static std::optional<std::uintmax_t> file_size(const std::filesystem::path& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) return std::nullopt;
    const auto n = std::filesystem::file_size(path, ec);
    if (ec) return std::nullopt;
    return n;
  }

 private:
  std::istream& in_;
  std::string name_;
  std::optional<std::uintmax_t> size_;
  std::size_t max_line_;
  std::uintmax_t consumed_ = 0;
  long line_ = 0;
};

/// Open `path` for reading; raises meld::Error "cannot open <what> '<path>': <system's reason>"
/// (a directory is refused here: reading one would look like an empty file).
inline std::ifstream open_for_reading(const std::filesystem::path& path, const char* what) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    raise("cannot open ", what, " '", path.string(), "': ", std::strerror(EISDIR));
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int err = errno;
    raise("cannot open ", what, " '", path.string(), "': ", err ? std::strerror(err) : "reason unknown");
  }
  return in;
}

}  // namespace meld
