#pragma once
/// @file
/// Error reporting. Two kinds, kept apart on purpose:
///  - meld::Error: bad input from a user (constants, meshes, files, a load that never converges).
///    Always active; the message names what was wrong and where.
///  - MELD_ASSERT: misuse by the programmer (sizes, call order). Active when MELD_ENABLE_ASSERTS is
///    defined (debug builds of meld's own targets) and then throws meld::AssertionError, so tests
///    can check it.

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace meld {

/// Bad user input or an unrecoverable numerical failure, with a message saying what and where.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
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
