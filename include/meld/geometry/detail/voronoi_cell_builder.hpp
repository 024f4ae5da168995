#pragma once
/// @file
/// One Voronoi cell at a time: the neighbour loop (nearest first, security-radius stop, vertex
/// verification), the rebuild with a wider band when the labels are inconsistent, and the
/// outcome as a value (CellFailure) that the public functions turn into meld::Error.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/geometry/box.hpp>
#include <meld/geometry/detail/convex_clip.hpp>
#include <meld/geometry/detail/convex_polygon.hpp>
#include <meld/geometry/detail/convex_polyhedron.hpp>
#include <meld/geometry/kdtree.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <type_traits>
#include <vector>

namespace meld::detail {

/// The part of VoronoiOptions that one cell needs.
struct CellOptions {
  int batch;                     ///< VoronoiOptions::batch
  double coincidence_tolerance;  ///< VoronoiOptions::coincidence_tolerance
};

inline void check_cell_options(const CellOptions& opt) {
  if (opt.batch < 1) raise("voronoi: batch is ", opt.batch, ", expected >= 1");
  if (!(opt.coincidence_tolerance > 0.0) || !(opt.coincidence_tolerance < 1e-2))
    raise("voronoi: coincidence_tolerance is ", opt.coincidence_tolerance, ", expected in (0, 1e-2)");
}

template <int Dim>
void check_voronoi_box(const KdTree<Dim>& tree, Index I, const Box<Dim>& box) {
  if (!box.valid()) raise("voronoi: the box of node ", I, " is empty or not finite (lo must be < hi)");
  const double tol = 1e-12 * box.diagonal();
  if (!box.contains(tree.point(I), tol))
    raise("voronoi: node ", I, " at (", tree.point(I).transpose(), ") lies outside its box [(",
          box.lo.transpose(), "), (", box.hi.transpose(), ")]");
}

/// Why the cell of a node could not be built. Both are input errors; the worker returns them so
/// that the parallel sweep can finish and report the lowest failing node, and raise() says it.
struct CellFailure {
  enum Kind : std::uint8_t {
    kCoincident,    ///< `other` is closer to `node` than `tolerance` (the absolute one)
    kInconsistent,  ///< the labels stayed inconsistent with the widest band; `tolerance` is the
                    ///< relative VoronoiOptions::coincidence_tolerance
  };
  Kind kind;
  Index node;
  Index other = -1;       ///< kCoincident: the node at (nearly) the same place
  double distance = 0.0;  ///< kCoincident: the distance between the two
  double tolerance = 0.0;

  /// The same failure with its distances times 2^e (a cloud that was scaled to be built; the
  /// relative tolerance of kInconsistent does not change).
  CellFailure rescaled(int e) const {
    CellFailure f = *this;
    if (kind == kCoincident) {
      f.distance = std::ldexp(distance, e);
      f.tolerance = std::ldexp(tolerance, e);
    }
    return f;
  }

  /// Throws the meld::Error that names the node(s).
  [[noreturn]] void raise() const {
    if (kind == kCoincident)
      meld::raise("voronoi: nodes ", std::min(node, other), " and ", std::max(node, other),
                  " coincide (distance ", distance, " < ", tolerance, ")");
    meld::raise("voronoi: the cell of node ", node,
                " could not be built consistently; the nodes around it are",
                " degenerate at the scale of coincidence_tolerance = ", tolerance);
  }
};

template <int Dim>
using ConvexCell = std::conditional_t<Dim == 2, ConvexPolygon, ConvexPolyhedron>;

/// Per-thread workspace: builds one cell at a time, reusing all storage.
///
/// The bisectors are clipped in the global order of (distance, node id), whatever the source of
/// the neighbours: a candidate list known to be complete up to some radius is sorted and used
/// first, then the kd-tree is asked for growing radii, each shell sorted. The sequence of clips,
/// and so the cell to the last bit, is therefore a function of the node alone.
template <int Dim>
class VoronoiCellBuilder {
 public:
  VoronoiCellBuilder(const KdTree<Dim>& tree, const CellOptions& opt) : tree_(tree), opt_(opt) {}

  /// Builds the cell of node `I` in `box` (the caller checked that the node lies in it) from
  /// `candidates`, which must hold every node closer than `sqrt(rho2)` to `X_I` (more is fine, their
  /// `dist2` is not used). On a failure cell() holds no valid cell.
  /// @return std::nullopt, or why the cell could not be built
  std::optional<CellFailure> build(Index I, const Box<Dim>& box, std::span<const Neighbour> candidates,
                                   double rho2) {
    const Vec<Dim> x = tree_.point(I);
    const double tc = opt_.coincidence_tolerance * box.diagonal();
    double eps = 0.25 * tc;
    for (int attempt = 0; attempt < 4; ++attempt, eps *= 16.0) {
      switch (run(I, x, box, tc, eps, candidates, rho2)) {
        case Outcome::kBuilt:
          cell_.finish(eps);
          return std::nullopt;
        case Outcome::kCoincident:
          return CellFailure{CellFailure::kCoincident, I, clash_.index, std::sqrt(clash_.dist2), tc};
        case Outcome::kInconsistent:
          break;  // again, with a band 16 times wider
      }
    }
    return CellFailure{CellFailure::kInconsistent, I, -1, 0.0, opt_.coincidence_tolerance};
  }

  /// Builds the cell of node `I`, starting from its `batch` nearest nodes.
  std::optional<CellFailure> build(Index I, const Box<Dim>& box) {
    const int k = std::max(opt_.batch, 1) + 1;
    tree_.nearest(tree_.point(I), k, own_);
    const double rho2 = static_cast<int>(own_.size()) < k ? std::numeric_limits<double>::infinity()
                                                          : own_.back().dist2 * (1.0 - 1e-12);
    return build(I, box, own_, rho2);
  }

  const ConvexCell<Dim>& cell() const { return cell_; }
  double h() const { return std::sqrt(cell_.max_r2()); }

 private:
  enum class Outcome : std::uint8_t { kBuilt, kCoincident, kInconsistent };

  /// One attempt at the cell with the band `eps`; on kCoincident the offending node is clash_.
  /// Out of line on purpose: inlined into the sweep's group loop, GCC 12 compiles the candidate
  /// gathering worse (2 % more instructions per 2D cell, measured with callgrind).
  [[gnu::noinline]] Outcome run(Index I, const Vec<Dim>& x, const Box<Dim>& box, double tc, double eps,
                                std::span<const Neighbour> candidates, double rho2) {
    const auto& P = tree_.points();
    cell_.reset(box.lo - x, box.hi - x);
    double R2 = cell_.max_r2();
    auto by_distance = [](const Neighbour& a, const Neighbour& b) {
      return a.dist2 < b.dist2 || (a.dist2 == b.dist2 && a.index < b.index);
    };
    // Gathers the nodes with lo2 <= d2 < hi2 (d2 computed here, the same way for every source).
    auto gather = [&](std::span<const Neighbour> from, double lo2, double hi2) {
      fresh_.clear();
      for (const Neighbour& nb : from) {
        const double d2 = (P.col(nb.index) - x).squaredNorm();
        if (d2 >= lo2 && d2 < hi2 && nb.index != I) fresh_.push_back({nb.index, d2});
      }
    };
    // Clips the gathered nodes nearest first. Sorting goes in chunks: the nearest few first, then
    // only what is still inside the security ball.
    enum Status { kStopped, kExhausted, kTooMany, kBroken };
    int tested = 0;
    auto clip_all = [&]() {
      auto first = fresh_.begin(), end = fresh_.end();
      while (first != end) {
        auto last = end;
        if (last - first > kChunk) {
          last = first + kChunk;
          std::nth_element(first, last - 1, end, by_distance);
        }
        std::sort(first, last, by_distance);
        for (auto it = first; it != last; ++it) {
          if (it->dist2 > 4.0 * R2) return kStopped;
          if (tested++ == kMaxTested) return kTooMany;
          const Clip c = cell_.clip(P.col(it->index) - x, it->dist2, it->index, eps);
          if (c != Clip::kUnchanged) {
            if (c == Clip::kInconsistent) return kBroken;
            R2 = cell_.max_r2();
          }
        }
        // What lies beyond the security radius now can never cut: drop it.
        end = std::partition(last, end, [&](const Neighbour& nb) { return nb.dist2 <= 4.0 * R2; });
        first = last;
      }
      return end == fresh_.end() ? kExhausted : kStopped;
    };
    // A gathered node closer than tc is coincident with X_I, whichever round gathered it.
    auto clash = [&]() {
      if (fresh_.empty()) return false;
      const auto nearest = std::min_element(fresh_.begin(), fresh_.end(), by_distance);
      if (!(nearest->dist2 < tc * tc)) return false;
      clash_ = *nearest;
      return true;
    };
    gather(candidates, 0.0, rho2);
    if (clash()) return Outcome::kCoincident;
    Status status = clip_all();
    // Everything closer than sqrt(covered2) is done; grow until the security ball is inside. Each
    // round reaches at least 2 tc (and the smallest normal double) further: rho2 is 0 when the
    // squared distances to the nearest nodes underflow (nodes 1e-200 apart in a cloud 1e-20 wide,
    // found by fuzzing), and growing 0 by a factor never ended.
    constexpr double inf = std::numeric_limits<double>::infinity();
    const double floor2 = std::max(4.0 * tc * tc, std::numeric_limits<double>::min());
    double covered2 = rho2;
    while (status == kExhausted && 4.0 * R2 >= covered2 && covered2 < inf) {
      const double r2 =
          std::max({std::min(4.0 * R2 * (1.0 + 1e-9), kRadiusGrowth2 * covered2), covered2 * 1.0625, floor2});
      tree_.radius_query(x, std::sqrt(r2), hits_);
      const double next2 = r2 * (1.0 - 1e-12);  // the query is strict and rounds its own way
      gather(hits_, covered2, next2);
      if (clash()) return Outcome::kCoincident;
      status = clip_all();
      covered2 = next2;
    }
    if (status == kBroken) return Outcome::kInconsistent;
    if (status == kTooMany && !verify_vertices(I, x, eps)) return Outcome::kInconsistent;
    return Outcome::kBuilt;
  }

  /// The security ball is blind to direction: next to a much finer region it holds thousands of
  /// nodes that cannot cut. Then each vertex v is checked instead: a node cuts v exactly when it is
  /// closer to v than X_I is, so the nearest node to v either cuts (clip by it) or proves that no
  /// node ever will (v is final). Ends when every vertex is final: the cell is exact.
  /// @return false if a clip found inconsistent labels
  bool verify_vertices(Index I, const Vec<Dim>& x, double eps) {
    const auto& P = tree_.points();
    for (int v = cell_.next_unverified(); v >= 0; v = cell_.next_unverified()) {
      const Vec<Dim> q = cell_.vertex(v);
      tree_.nearest(x + q, 2, nn_);
      const Neighbour* nb = nullptr;
      for (const Neighbour& h : nn_)
        if (h.index != I) {
          nb = &h;
          break;
        }
      if (nb != nullptr) {
        const Vec<Dim> p = P.col(nb->index) - x;
        const double d2 = p.squaredNorm();
        if (p.dot(q) - 0.5 * d2 > eps * std::sqrt(d2)) {
          if (cell_.clip(p, d2, nb->index, eps) == Clip::kInconsistent) return false;
          continue;
        }
      }
      cell_.set_verified(v);
    }
    return true;
  }

  // Nodes sorted at a time before the security radius is re-applied.
  static constexpr std::ptrdiff_t kChunk = Dim == 2 ? 12 : 24;
  // Nodes tried inside the security ball before switching to vertex verification (a typical
  // cell tries ~18 in 2D, ~41 in 3D).
  static constexpr int kMaxTested = Dim == 2 ? 64 : 160;
  // Each radius round reaches at most this factor (squared) beyond the last.
  static constexpr double kRadiusGrowth2 = Dim == 2 ? 4.0 : 2.5;

  const KdTree<Dim>& tree_;
  CellOptions opt_;
  ConvexCell<Dim> cell_;
  std::vector<Neighbour> own_, hits_, fresh_, nn_;
  Neighbour clash_{};
};

}  // namespace meld::detail
