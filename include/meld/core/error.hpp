#pragma once
/// @file
/// Error reporting. Two kinds, kept apart on purpose:
///  - meld::Error: bad input from a user (constants, meshes, files, a load that never converges).
///    Always active; the message names what was wrong and where.
///  - MELD_ASSERT: misuse by the programmer (sizes, call order). Active when MELD_ENABLE_ASSERTS is
///    defined (debug builds of meld's own targets) and then throws meld::AssertionError, so tests
///    can check it.
///
/// A meld::Error message is always one printable line: control characters, DEL, the C1 controls
/// and bytes that are not valid UTF-8 (raw input echoed in a message: a file's bytes, a name) are
/// shown as `\xNN` (meld::detail::printable), so no message can move a terminal's cursor or
/// change its colours.

#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace meld {

namespace detail {

/// `s` with every byte a terminal could act on written as `\xNN`: C0 controls (newlines included),
/// DEL, UTF-8 encoded C1 controls (U+0080 to U+009F) and bytes outside a valid UTF-8 sequence.
/// Valid UTF-8 text (accented file names) and backslashes are kept, so printable(printable(s)) ==
/// printable(s).
inline std::string printable(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  const auto escape = [&out](unsigned char c) {
    constexpr char hex[] = "0123456789abcdef";
    out += "\\x";
    out += hex[c >> 4];
    out += hex[c & 15];
  };
  const auto continuation = [&s](std::size_t i) {
    return i < s.size() && (static_cast<unsigned char>(s[i]) & 0xC0) == 0x80;
  };
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      if (c < 0x20 || c == 0x7F)
        escape(c);
      else
        out += static_cast<char>(c);
      ++i;
      continue;
    }
    // The length of a well-formed UTF-8 sequence starting with c (RFC 3629: no overlong forms,
    // no surrogates, nothing above U+10FFFF), 0 when c cannot start one.
    std::size_t n = 0;
    const auto c1 = i + 1 < s.size() ? static_cast<unsigned char>(s[i + 1]) : 0;
    if (c >= 0xC2 && c <= 0xDF)
      n = 2;
    else if (c >= 0xE0 && c <= 0xEF)
      n = (c == 0xE0 && c1 < 0xA0) || (c == 0xED && c1 > 0x9F) ? 0 : 3;
    else if (c >= 0xF0 && c <= 0xF4)
      n = (c == 0xF0 && c1 < 0x90) || (c == 0xF4 && c1 > 0x8F) ? 0 : 4;
    bool valid = n > 0;
    for (std::size_t k = 1; valid && k < n; ++k) valid = continuation(i + k);
    if (valid && c == 0xC2 && c1 <= 0x9F) valid = false;  // a C1 control
    if (!valid) {
      escape(c);
      ++i;
      continue;
    }
    out.append(s.substr(i, n));
    i += n;
  }
  return out;
}

}  // namespace detail

/// Bad user input or an unrecoverable numerical failure, with a message saying what and where,
/// made printable (detail::printable).
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(detail::printable(what)) {}
};

/// A violated programming contract (wrong sizes, wrong call order); see MELD_ASSERT.
class AssertionError : public std::logic_error {
 public:
  explicit AssertionError(const std::string& what) : std::logic_error(what) {}
};

namespace detail {

/// Concatenate streamable parts into a string: `cat("node ", 3, " at x = ", 0.5)`.
template <class... Parts>
std::string cat(const Parts&... parts) {
  std::ostringstream os;
  os.precision(10);
  (os << ... << parts);
  return os.str();
}

[[noreturn]] inline void assertion_failed(const char* cond, const std::string& msg, const char* file,
                                          int line) {
  throw AssertionError(cat(file, ":", line, ": assertion `", cond, "` failed: ", msg));
}

}  // namespace detail

/// Throw meld::Error with a message built from streamable parts.
template <class... Parts>
[[noreturn]] void raise(const Parts&... parts) {
  throw Error(detail::cat(parts...));
}

}  // namespace meld

#if defined(MELD_ENABLE_ASSERTS)
#define MELD_ASSERT(cond, msg)                                                     \
  do {                                                                             \
    if (!(cond)) ::meld::detail::assertion_failed(#cond, msg, __FILE__, __LINE__); \
  } while (false)
#else
#define MELD_ASSERT(cond, msg) \
  do {                         \
  } while (false)
#endif
