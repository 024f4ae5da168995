#pragma once
/// @file
/// meld::MpiCollective: the meld::Collective of the processes of an MPI communicator, for the
/// table builders of a distributed run (build_point_tables). MPI comes with the CMake component
/// meld::petsc (MELD_HAVE_PETSC); elsewhere this header is empty.

#if defined(MELD_HAVE_PETSC)

#include <meld/core/collective.hpp>
#include <meld/core/error.hpp>

#include <mpi.h>

#include <algorithm>
#include <climits>
#include <cstring>
#include <span>
#include <type_traits>
#include <vector>

namespace meld {

/// The processes of `comm` (not owned: the application creates and frees it). Every member is
/// collective over `comm`. An MPI failure aborts as MPI's error handler decides (MPI_ERRORS_ARE_FATAL
/// by default), so a failed exchange never leaves the other processes waiting.
class MpiCollective {
 public:
  static constexpr bool distributed = true;

  explicit MpiCollective(MPI_Comm comm) : comm_(comm) {
    MPI_Comm_rank(comm_, &rank_);
    MPI_Comm_size(comm_, &size_);
  }

  MPI_Comm comm() const { return comm_; }
  int rank() const { return rank_; }
  int size() const { return size_; }

  /// Element-wise sum over the processes, in place.
  void sum(std::span<double> x) const {
    for (std::size_t done = 0; done < x.size();) {
      const int n = static_cast<int>(std::min<std::size_t>(x.size() - done, INT_MAX / 2));
      MPI_Allreduce(MPI_IN_PLACE, x.data() + done, n, MPI_DOUBLE, MPI_SUM, comm_);
      done += static_cast<std::size_t>(n);
    }
  }

  /// Every process's `mine`, concatenated in rank order.
  template <class T>
  std::vector<T> all_gather(std::vector<T> mine) const {
    static_assert(std::is_trivially_copyable_v<T>,
                  "MpiCollective::all_gather sends the bytes of its elements");
    const std::size_t bytes = mine.size() * sizeof(T);
    // Sizes first; one too large is sent as -1, so that every process raises, not just this one.
    const int n = bytes > static_cast<std::size_t>(INT_MAX) ? -1 : static_cast<int>(bytes);
    std::vector<int> counts(static_cast<std::size_t>(size_)), offsets(static_cast<std::size_t>(size_) + 1, 0);
    MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_);
    long long total = 0;
    for (int c : counts) total += c < 0 ? static_cast<long long>(INT_MAX) + 1 : c;
    if (total > INT_MAX) raise("MpiCollective::all_gather: more than ", INT_MAX, " bytes to gather");
    for (std::size_t p = 0; p < counts.size(); ++p) offsets[p + 1] = offsets[p] + counts[p];
    std::vector<unsigned char> buffer(static_cast<std::size_t>(offsets.back()));
    MPI_Allgatherv(mine.data(), n, MPI_BYTE, buffer.data(), counts.data(), offsets.data(), MPI_BYTE, comm_);
    std::vector<T> all(buffer.size() / sizeof(T));
    if (!buffer.empty()) std::memcpy(all.data(), buffer.data(), buffer.size());
    return all;
  }

  /// Whether `flag` holds on any process.
  bool any(bool flag) const {
    int in = flag ? 1 : 0, out = 0;
    MPI_Allreduce(&in, &out, 1, MPI_INT, MPI_MAX, comm_);
    return out != 0;
  }

 private:
  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
};

static_assert(Collective<MpiCollective>);

}  // namespace meld

#endif  // MELD_HAVE_PETSC
