#pragma once
/// @file
/// Support search: which nodes' influence domains contain a point, gathered for a shape-function
/// family. Variable radii `d_I = d_max h_I` (DESIGN.md section 4).

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/geometry/kdtree.hpp>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace meld {

/// The support of one evaluation point: node ids (ascending) with their positions and radii
/// gathered contiguously, ready for `family.evaluate(x, s.X(), s.d(), values)`. Storage is reused
/// between queries, so a loop over many points allocates nothing once it has grown.
template <int Dim>
struct Support {
  std::vector<Index> nodes;  ///< node ids, ascending
  int n = 0;

  auto X() const { return X_.leftCols(n); }  ///< `Dim x n` node positions
  auto d() const { return d_.head(n); }      ///< support radii `d_a`

  void resize(int n_nodes) {
    n = n_nodes;
    nodes.resize(static_cast<std::size_t>(n_nodes));
    if (X_.cols() < n_nodes) {
      const Eigen::Index cap = std::max<Eigen::Index>(n_nodes, 2 * X_.cols());
      X_.resize(Dim, cap);
      d_.resize(cap);
    }
  }
  PointMatrix<Dim> X_;
  Eigen::VectorXd d_;
  std::vector<Neighbour> hits;  ///< kd-tree scratch
};

/// The nodes that can belong to the support of some point of a ball `B(c, r)`: every node I with
/// `|c - X_I| < r + d_I`, ids ascending, positions and squared radii gathered. One kd-tree query per
/// ball; the support of each point of the ball is then a scan of these few nodes
/// (SupportSearch::mask and gather), with the same result as a query of its own.
template <int Dim>
struct SupportCandidates {
  std::vector<Index> nodes;  ///< node ids, ascending
  /// `size() x Dim`: column d holds the d-th coordinates, in the search's working coordinates
  /// (the input's times 2^SupportSearch::scale_exponent(), which is 0 unless the scale is extreme)
  Eigen::Matrix<double, Eigen::Dynamic, Dim> X;
  Eigen::VectorXd r2;           ///< squared radii `d_I^2`, in the same working coordinates
  std::vector<Neighbour> hits;  ///< kd-tree scratch
  int size() const { return static_cast<int>(nodes.size()); }
  /// Words of a membership mask over the candidates (one bit per candidate).
  int words() const { return (size() + 63) / 64; }
};

/// Nodes with individual support radii over a kd-tree: answers "which supports contain x".
/// The tree is referenced, not owned, and must outlive this object.
///
/// Distances are compared squared, which underflows for radii below about 1e-150 (no node would
/// contain anything) and overflows above about 1e150 (every node would contain everything). When
/// the largest radius lies outside [2^-64, 2^64] the search keeps its own copy of the tree in
/// coordinates scaled by the power of two 2^e that brings that radius into [1, 2), and scales
/// each query point the same way; scaling by a power of two is exact, so the supports are those
/// of the same cloud at scale 1, for any finite input. Support::X() and Support::d() are always
/// the input's positions and radii.
template <int Dim>
class SupportSearch {
 public:
  SupportSearch() = default;

  /// @param tree kd-tree over the node positions; @param radii `d_I`, one per node, > 0.
  SupportSearch(const KdTree<Dim>& tree, Eigen::VectorXd radii) : tree_(&tree) {
    set_radii(std::move(radii));
  }

  void set_radii(Eigen::VectorXd radii) {
    MELD_ASSERT(tree_ != nullptr, "SupportSearch::set_radii before a tree was given");
    if (radii.size() != tree_->size())
      raise("SupportSearch: ", radii.size(), " radii for ", tree_->size(), " nodes");
    for (Eigen::Index i = 0; i < radii.size(); ++i)
      if (!(radii[i] > 0.0) || !std::isfinite(radii[i]))
        raise("SupportSearch: support radius of node ", i, " is ", radii[i], ", expected a positive number");
    radii_ = std::move(radii);
    const double max_r = radii_.size() ? radii_.maxCoeff() : 0.0;
    e_ = max_r > 0.0 && (max_r < 0x1p-64 || max_r > 0x1p64) ? -std::ilogb(max_r) : 0;
    scaled_.reset();
    if (e_ != 0) {
      PointMatrix<Dim> P = tree_->points();
      for (Index j = 0; j < P.cols(); ++j)
        for (int k = 0; k < Dim; ++k) P(k, j) = std::ldexp(P(k, j), e_);
      scaled_ = std::make_shared<const KdTree<Dim>>(std::move(P));
    }
    work_radii_ = radii_;
    if (e_ != 0)
      for (Eigen::Index i = 0; i < work_radii_.size(); ++i) work_radii_[i] = std::ldexp(radii_[i], e_);
    radii2_ = work_radii_.array().square();
    max_r2_ = radii2_.size() ? radii2_.maxCoeff() : 0.0;
  }

  /// The working coordinates are the input's times 2^scale_exponent() (0 unless the radii are
  /// below 2^-64 or above 2^64).
  int scale_exponent() const { return e_; }

  const KdTree<Dim>& tree() const { return *tree_; }
  const Eigen::VectorXd& radii() const { return radii_; }
  double max_radius() const { return std::ldexp(std::sqrt(max_r2_), -e_); }

  /// Fill `s` with every node I such that `|x - X_I| < d_I`, ids ascending, gathered.
  void query(const Vec<Dim>& x, Support<Dim>& s) const {
    work_tree().containing(to_work(x), radii2_.data(), max_r2_, s.hits);
    std::sort(s.hits.begin(), s.hits.end(), Neighbour::by_index);
    const int n = static_cast<int>(s.hits.size());
    s.resize(n);
    const auto& P = tree_->points();
    for (int a = 0; a < n; ++a) {
      const Index I = s.hits[static_cast<std::size_t>(a)].index;
      s.nodes[static_cast<std::size_t>(a)] = I;
      s.X_.col(a) = P.col(I);
      s.d_[a] = radii_[I];
    }
  }

  /// Fill `c` with the nodes whose supports reach the ball `B(centre, r)`, `|centre - X_I| < r + d_I`
  /// (a superset of query(x) for every x with `|x - centre| <= r`).
  void candidates(const Vec<Dim>& centre, double r, SupportCandidates<Dim>& c) const {
    work_tree().reaching(to_work(centre), std::ldexp(r, e_), work_radii_.data(), std::sqrt(max_r2_), c.hits);
    std::sort(c.hits.begin(), c.hits.end(), Neighbour::by_index);
    const auto n = static_cast<Eigen::Index>(c.hits.size());
    c.nodes.resize(c.hits.size());
    c.X.resize(n, Dim);
    c.r2.resize(n);
    const auto& P = work_tree().points();
    for (Eigen::Index a = 0; a < n; ++a) {
      const Index I = c.hits[static_cast<std::size_t>(a)].index;
      c.nodes[static_cast<std::size_t>(a)] = I;
      c.X.row(a) = P.col(I).transpose();
      c.r2[a] = radii2_[I];
    }
  }

  /// Which candidates' supports contain `x` (a point of the ball `c` was gathered for): bit a of
  /// `bits` (`c.words()` words) for candidate a. Returns their number. The squared distance is
  /// summed coordinate by coordinate as the kd-tree sums it, so the set is the one query(x) finds.
  int mask(const Vec<Dim>& x_in, const SupportCandidates<Dim>& c, std::uint64_t* bits) const {
    const Vec<Dim> x = to_work(x_in);
    const int n = c.size();
    int count = 0;
    double d2[64];
    for (int w = 0; w * 64 < n; ++w) {
      const int a0 = 64 * w, m = std::min(64, n - a0);
      for (int j = 0; j < m; ++j) d2[j] = 0.0;
      for (int d = 0; d < Dim; ++d) {
        const double* Xd = c.X.col(d).data() + a0;
        const double xd = x[d];
        for (int j = 0; j < m; ++j) {
          const double diff = xd - Xd[j];
          d2[j] += diff * diff;
        }
      }
      const double* r2 = c.r2.data() + a0;
      std::uint64_t word = 0;
      for (int j = 0; j < m; ++j) word |= static_cast<std::uint64_t>(d2[j] < r2[j]) << j;
      bits[w] = word;
      count += std::popcount(word);
    }
    return count;
  }

  /// The support given by a mask of mask() over the candidate ids `candidates` (`c.nodes` of the
  /// candidates the mask was made with): the nodes whose bits are set, in order, gathered.
  void gather(std::span<const Index> candidates, const std::uint64_t* bits, Support<Dim>& s) const {
    const auto words = (candidates.size() + 63) / 64;
    int n = 0;
    for (std::size_t w = 0; w < words; ++w) n += std::popcount(bits[w]);
    s.resize(n);
    const auto& P = tree_->points();
    int k = 0;
    for (std::size_t w = 0; w < words; ++w)
      for (std::uint64_t word = bits[w]; word != 0; word &= word - 1) {
        const Index I = candidates[64 * w + static_cast<std::size_t>(std::countr_zero(word))];
        s.nodes[static_cast<std::size_t>(k)] = I;
        s.X_.col(k) = P.col(I);
        s.d_[k] = radii_[I];
        ++k;
      }
  }

 private:
  const KdTree<Dim>& work_tree() const { return scaled_ ? *scaled_ : *tree_; }
  Vec<Dim> to_work(const Vec<Dim>& x) const {
    if (e_ == 0) return x;
    Vec<Dim> y;
    for (int k = 0; k < Dim; ++k) y[k] = std::ldexp(x[k], e_);
    return y;
  }

  const KdTree<Dim>* tree_ = nullptr;
  std::shared_ptr<const KdTree<Dim>> scaled_;  // the tree in working coordinates, when e_ != 0
  int e_ = 0;
  Eigen::VectorXd radii_, work_radii_, radii2_;  // radii2_ and work_radii_ in working coordinates
  double max_r2_ = 0.0;
};

}  // namespace meld
