#pragma once
// What every example's main() does with an exception: one line on stderr, exit status 1 (issue 17).
// meld::Error with its message; a filesystem error with its path and the system's reason; running
// out of memory as "out of memory while <what the program was doing>" (example::doing); anything
// else named. Every message is made printable first (meld::detail::printable), so input echoed in
// it cannot reach the terminal raw and the message stays on one line. Also the memory estimate
// that refuses, up front, a mesh far too large for this machine (example::check_memory).

#include <meld/core/error.hpp>

#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <new>
#include <string>
#include <system_error>

namespace example {

/// What the program is doing now, for the message of an out-of-memory failure.
inline std::string& activity() {
  static std::string what = "starting";
  return what;
}

/// Say what the program is about to do ("building the mesh", "solving step 3").
inline void doing(const std::string& what) { activity() = meld::detail::printable(what); }

/// The line `program: error: message` on stderr, the message made printable.
/// This process's rank in a run over several processes (mpirun; 0 otherwise): only rank 0 prints.
inline int& process_rank() {
  static int rank = 0;
  return rank;
}

inline void print_error(const char* program, const std::string& message) {
  // A run over several processes raises its errors on every process alike: rank 0 tells.
  if (process_rank() != 0) return;
  const std::string line = std::string(program) + ": error: " + meld::detail::printable(message) + "\n";
  std::fputs(line.c_str(), stderr);
}

/// Run `body` (returning the exit status) and turn every exception into one line and status 1.
template <class Body>
int guarded(const char* program, Body&& body) noexcept {
  try {
    try {
      return body();
    } catch (const std::bad_alloc&) {
      // Nothing allocated here: the memory that failed may still be short.
      std::fputs(program, stderr);
      std::fputs(": error: out of memory while ", stderr);
      std::fputs(activity().c_str(), stderr);
      std::fputs("\n", stderr);
    } catch (const meld::Error& e) {
      print_error(program, e.what());
    } catch (const std::filesystem::filesystem_error& e) {
      // "filesystem error: cannot create directories: Not a directory [out/a]": the operation,
      // the system's reason and the paths.
      print_error(program, e.what());
    } catch (const std::system_error& e) {
      print_error(program, std::string("system error: ") + e.code().message() + " (" + e.what() + ")");
    } catch (const std::exception& e) {
      print_error(program, std::string("unexpected error while ") + activity() + ": " + e.what());
    } catch (...) {
      print_error(program, "unexpected exception (not a std::exception) while " + activity());
    }
  } catch (...) {
    std::fputs("error: out of memory while reporting an error\n", stderr);
  }
  return 1;
}

/// Bytes this process may still allocate: MemAvailable of /proc/meminfo, bounded by the address
/// space and data limits (ulimit -v, -d) less what is mapped now; 0 when none of them is known.
inline double available_memory() {
  double bytes = 0.0;
  {
    std::ifstream meminfo("/proc/meminfo");
    std::string key;
    double kb = 0.0;
    std::string unit;
    while (meminfo >> key >> kb >> unit)
      if (key == "MemAvailable:") bytes = kb * 1024.0;
  }
  double mapped = 0.0;
  {
    std::ifstream statm("/proc/self/statm");
    double pages = 0.0;
    if (statm >> pages) mapped = pages * 4096.0;
  }
  for (const int resource : {RLIMIT_AS, RLIMIT_DATA}) {
    rlimit r{};
    if (getrlimit(resource, &r) == 0 && r.rlim_cur != RLIM_INFINITY) {
      const double left = std::max(0.0, static_cast<double>(r.rlim_cur) - mapped);
      bytes = bytes > 0.0 ? std::min(bytes, left) : left;
    }
  }
  return bytes;
}

/// The least memory a run on a hex8 mesh of `nodes` nodes needs: the direct solver's factor of the
/// 3 x nodes equations grows as nodes^(4/3) (nested dissection in 3D). 2400 bytes x nodes^(4/3)
/// is below the peak of every FE-only run measured (footing 4913 nodes: 252 MB, 35937 nodes:
/// 2.85 GB; plate 1805 nodes: 98 MB; UMFPACK, one thread), so a run refused on it could not
/// have run; EFG zones need more.
inline double estimated_memory(double nodes) { return 2400.0 * std::pow(nodes, 4.0 / 3.0); }

/// Raises meld::Error, up front, when a mesh of `nodes` nodes (set by `what`: "--refine 4")
/// needs more memory than the machine has (estimated_memory, available_memory): a clear line
/// instead of an allocation that fails hours later, or the kernel's OOM killer.
inline void check_memory(const std::string& what, long nodes) {
  const double need = estimated_memory(static_cast<double>(nodes)), have = available_memory();
  if (have > 0.0 && need > have)
    meld::raise(what, ": a mesh of ", nodes, " nodes needs an estimated ", std::round(need / 1e8) / 10.0,
                " GB or more (2400 bytes x nodes^(4/3), measured), more than the ",
                std::round(have / 1e8) / 10.0, " GB available; choose a smaller mesh");
}

}  // namespace example
