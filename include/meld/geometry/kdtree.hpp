#pragma once
/// @file
/// kd-tree over a fixed point set (nanoflann). This is the only meld header that includes
/// nanoflann, and it hides the API difference between nanoflann 1.4 (Debian 12) and 1.5+.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>

#include <nanoflann.hpp>

#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

namespace meld {

/// One hit of a kd-tree query: point index and squared distance to the query point.
struct Neighbour {
  Index index;
  double dist2;
  /// Order by point index (supports list their nodes ascending).
  static bool by_index(const Neighbour& a, const Neighbour& b) { return a.index < b.index; }
};

namespace detail {

#if defined(NANOFLANN_VERSION) && NANOFLANN_VERSION >= 0x150
using NanoflannSearchParams = nanoflann::SearchParameters;
#else
using NanoflannSearchParams = nanoflann::SearchParams;
#endif

/// nanoflann dataset adaptor over a `Dim x n` column-major point matrix.
template <int Dim>
struct PointCloudAdaptor {
  const PointMatrix<Dim>* pts;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(pts->cols()); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const {
    return (*pts)(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(i));
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};

/// Result set: every point with dist2 < radius2 (fixed radius), appended to a reused vector.
class FixedRadiusSet {
 public:
  using DistanceType = double;
  using IndexType = std::uint32_t;
  FixedRadiusSet(double radius2, std::vector<Neighbour>& out) : r2_(radius2), out_(out) {}
  bool addPoint(double d2, IndexType i) {
    if (d2 < r2_) out_.push_back({static_cast<Index>(i), d2});
    return true;
  }
  double worstDist() const { return r2_; }
  bool full() const { return true; }
  std::size_t size() const { return out_.size(); }

 private:
  double r2_;
  std::vector<Neighbour>& out_;
};

/// Result set: the points whose own radius contains the query, |x - X_I|^2 < r_I^2.
class VariableRadiusSet {
 public:
  using DistanceType = double;
  using IndexType = std::uint32_t;
  VariableRadiusSet(const double* radii2, double max_radius2, std::vector<Neighbour>& out)
      : r2_(radii2), rmax2_(max_radius2), out_(out) {}
  bool addPoint(double d2, IndexType i) {
    if (d2 < r2_[i]) out_.push_back({static_cast<Index>(i), d2});
    return true;
  }
  double worstDist() const { return rmax2_; }
  bool full() const { return true; }
  std::size_t size() const { return out_.size(); }

 private:
  const double* r2_;
  double rmax2_;
  std::vector<Neighbour>& out_;
};

/// Result set: the points whose own radius, grown by `r`, contains the query point:
/// |x - X_I| < r + radii[I] (with a relative margin, so that rounding never drops a point).
class InflatedRadiusSet {
 public:
  using DistanceType = double;
  using IndexType = std::uint32_t;
  InflatedRadiusSet(const double* radii, double r, double max_radius, std::vector<Neighbour>& out)
      : radii_(radii), r_(r), worst_((r + max_radius) * (r + max_radius) * margin), out_(out) {}
  bool addPoint(double d2, IndexType i) {
    const double reach = r_ + radii_[i];
    if (d2 < reach * reach * margin) out_.push_back({static_cast<Index>(i), d2});
    return true;
  }
  double worstDist() const { return worst_; }
  bool full() const { return true; }
  std::size_t size() const { return out_.size(); }

 private:
  static constexpr double margin = 1.0 + 1e-10;
  const double* radii_;
  double r_, worst_;
  std::vector<Neighbour>& out_;
};

}  // namespace detail

/// A kd-tree over a fixed set of points in `Dim` dimensions. It owns a copy of the points, is
/// movable, and its queries are const and thread-safe. Query outputs are vectors the caller
/// reuses: after they have grown to the largest result, a loop of queries allocates nothing.
template <int Dim>
class KdTree {
  static_assert(is_supported_dim<Dim>, "meld::KdTree: Dim must be 2 or 3");
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<
      nanoflann::L2_Simple_Adaptor<double, detail::PointCloudAdaptor<Dim>>, detail::PointCloudAdaptor<Dim>,
      Dim, std::uint32_t>;

 public:
  KdTree() = default;

  /// Build over `points` (`Dim x n`); `leaf_size` is nanoflann's maximum leaf size.
  explicit KdTree(PointMatrix<Dim> points, int leaf_size = 10) { build(std::move(points), leaf_size); }

  /// (Re)build over new points.
  void build(PointMatrix<Dim> points, int leaf_size = 10) {
    if (points.cols() >= static_cast<Eigen::Index>(std::numeric_limits<std::uint32_t>::max()))
      raise("KdTree: ", points.cols(), " points exceed the 32-bit index range");
    for (Eigen::Index i = 0; i < points.cols(); ++i)
      if (!points.col(i).allFinite()) raise("KdTree: point ", i, " has a non-finite coordinate");
    impl_ = std::make_unique<Impl>(std::move(points), leaf_size);
  }

  Index size() const noexcept { return impl_ ? static_cast<Index>(impl_->pts.cols()) : 0; }
  bool empty() const noexcept { return size() == 0; }
  /// The points, `Dim x n`.
  const PointMatrix<Dim>& points() const {
    MELD_ASSERT(impl_, "KdTree::points on an empty tree");
    return impl_->pts;
  }
  Vec<Dim> point(Index i) const { return impl_->pts.col(i); }

  /// All points with `|x - X_I| < radius` (strict), in no particular order. `out` is cleared.
  void radius_query(const Vec<Dim>& x, double radius, std::vector<Neighbour>& out) const {
    out.clear();
    if (!impl_ || impl_->pts.cols() == 0) return;
    detail::FixedRadiusSet set(radius * radius, out);
    impl_->tree.findNeighbors(set, x.data(), detail::NanoflannSearchParams());
  }

  /// The `k` nearest points, nearest first (fewer if the tree holds fewer). `out` is overwritten.
  void nearest(const Vec<Dim>& x, int k, std::vector<Neighbour>& out) const {
    out.clear();
    if (!impl_ || k <= 0) return;
    const auto n = static_cast<std::size_t>(std::min<Index>(k, size()));
    if (n == 0) return;
    idx_buf().resize(n);
    d2_buf().resize(n);
    nanoflann::KNNResultSet<double, std::uint32_t> set(n);
    set.init(idx_buf().data(), d2_buf().data());
    impl_->tree.findNeighbors(set, x.data(), detail::NanoflannSearchParams());
    const std::size_t found = set.size();
    out.resize(found);
    for (std::size_t j = 0; j < found; ++j) out[j] = {static_cast<Index>(idx_buf()[j]), d2_buf()[j]};
  }

  /// The points whose own radius contains `x`: `|x - X_I|^2 < radii2[I]`. `radii2` holds the
  /// squared radii (size n) and `max_radius2` their maximum. Unordered; `out` is cleared.
  void containing(const Vec<Dim>& x, const double* radii2, double max_radius2,
                  std::vector<Neighbour>& out) const {
    out.clear();
    if (!impl_ || impl_->pts.cols() == 0) return;
    detail::VariableRadiusSet set(radii2, max_radius2, out);
    impl_->tree.findNeighbors(set, x.data(), detail::NanoflannSearchParams());
  }

  /// The points whose radius grown by `r` contains `x`, `|x - X_I| < r + radii[I]` (plus a relative
  /// margin of 1e-10 on the squares): every point whose own ball can contain some point of the
  /// ball `B(x, r)`. `radii` holds n radii and `max_radius` their maximum. Unordered; `out` cleared.
  void reaching(const Vec<Dim>& x, double r, const double* radii, double max_radius,
                std::vector<Neighbour>& out) const {
    out.clear();
    if (!impl_ || impl_->pts.cols() == 0) return;
    detail::InflatedRadiusSet set(radii, r, max_radius, out);
    impl_->tree.findNeighbors(set, x.data(), detail::NanoflannSearchParams());
  }

 private:
  struct Impl {
    PointMatrix<Dim> pts;
    detail::PointCloudAdaptor<Dim> adaptor;
    Tree tree;
    Impl(PointMatrix<Dim> p, int leaf)
        : pts(std::move(p)),
          adaptor{&pts},
          tree(Dim, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf))) {}
  };
  // Per-thread scratch for k-nearest queries (nanoflann's KNN set writes to raw arrays).
  static std::vector<std::uint32_t>& idx_buf() {
    thread_local std::vector<std::uint32_t> b;
    return b;
  }
  static std::vector<double>& d2_buf() {
    thread_local std::vector<double> b;
    return b;
  }
  std::unique_ptr<Impl> impl_;
};

}  // namespace meld
