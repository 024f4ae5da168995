#pragma once
/// @file
/// How the processes that build one discretisation together agree: the one-process model
/// meld::SingleProcess of the concept meld::Collective (core/concepts.hpp; parallel/mpi_collective.hpp
/// has the MPI one), and meld::collectively.
/// The table builders (add_efg_points, apply_vci, build_point_tables) take one, so that widened
/// supports, the sums of the VCI correction and errors are the same on every process, and a
/// process that fails does not leave the others waiting in a collective call.

#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>

#include <concepts>
#include <cstddef>
#include <cstring>
#include <functional>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace meld {

/// One process: nothing to agree with.
struct SingleProcess {
  static constexpr bool distributed = false;
  int rank() const { return 0; }
  int size() const { return 1; }
  void sum(std::span<double>) const {}
  template <class T>
  std::vector<T> all_gather(std::vector<T> mine) const {
    return mine;
  }
};

static_assert(Collective<SingleProcess>);

/// Any meld::Collective, chosen at run time (type-erased): for code that is not templated on the
/// process model, such as a HybridSolver whose stages are shared among processes. It always takes
/// the several-process code paths (`distributed`), which are correct, if a little slower, on one.
class AnyCollective {
 public:
  static constexpr bool distributed = true;

  AnyCollective() : AnyCollective(SingleProcess{}) {}
  template <Collective C>
  requires(!std::same_as<std::remove_cvref_t<C>, AnyCollective>) explicit AnyCollective(C c)
      : rank_(c.rank()),
        size_(c.size()),
        sum_([c](std::span<double> x) { c.sum(x); }),
        gather_([c](std::vector<char> v) { return c.all_gather(std::move(v)); }) {}

  int rank() const { return rank_; }
  int size() const { return size_; }
  void sum(std::span<double> x) const { sum_(x); }
  /// Every process's `mine`, concatenated in rank order (sent as bytes).
  template <class T>
  std::vector<T> all_gather(std::vector<T> mine) const {
    static_assert(std::is_trivially_copyable_v<T>,
                  "AnyCollective::all_gather sends the bytes of its elements");
    if constexpr (std::is_same_v<T, char>) {
      return gather_(std::move(mine));
    } else {
      std::vector<char> bytes(mine.size() * sizeof(T));
      if (!bytes.empty()) std::memcpy(bytes.data(), mine.data(), bytes.size());
      const std::vector<char> all = gather_(std::move(bytes));
      std::vector<T> out(all.size() / sizeof(T));
      if (!out.empty()) std::memcpy(out.data(), all.data(), out.size() * sizeof(T));
      return out;
    }
  }

 private:
  int rank_ = 0, size_ = 1;
  std::function<void(std::span<double>)> sum_;
  std::function<std::vector<char>(std::vector<char>)> gather_;
};

static_assert(Collective<AnyCollective>);

/// Run `f` on every process of `comm` and raise on all of them if it raised on any: the message of
/// the lowest rank that failed (with its rank when there are several processes). With one process
/// `f` simply runs. Call it around work that may raise between two collective calls.
template <Collective Comm, class F>
void collectively(const Comm& comm, F&& f) {
  if constexpr (!Comm::distributed) {
    std::forward<F>(f)();
  } else {
    std::string error;
    try {
      std::forward<F>(f)();
    } catch (const Error& e) {
      error = e.what();
      if (error.empty()) error = "meld::Error";
    }
    std::vector<char> mine(error.begin(), error.end());
    if (!mine.empty()) mine.push_back('\0');
    const auto all = comm.all_gather(std::move(mine));
    if (all.empty()) return;
    // The lowest failing rank's message comes first; its rank is found from the gathered lengths.
    std::vector<char> flag(1, error.empty() ? 0 : 1);
    const auto failed = comm.all_gather(std::move(flag));
    int first = 0;
    while (first < static_cast<int>(failed.size()) && !failed[static_cast<std::size_t>(first)]) ++first;
    raise(all.data(), comm.size() > 1 ? detail::cat(" (rank ", first, ")") : std::string());
  }
}

}  // namespace meld
