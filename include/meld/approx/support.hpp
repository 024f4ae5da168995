#pragma once
/// @file
/// Support search: which nodes' influence domains contain a point, gathered for a shape-function
/// family. Variable radii `d_I = d_max h_I` (DESIGN.md section 4).

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/geometry/kdtree.hpp>

#include <algorithm>
#include <cmath>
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

/// Nodes with individual support radii over a kd-tree: answers "which supports contain x".
/// The tree is referenced, not owned, and must outlive this object.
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
    radii2_ = radii_.array().square();
    max_r2_ = radii2_.size() ? radii2_.maxCoeff() : 0.0;
  }

  const KdTree<Dim>& tree() const { return *tree_; }
  const Eigen::VectorXd& radii() const { return radii_; }
  double max_radius() const { return std::sqrt(max_r2_); }

  /// Fill `s` with every node I such that `|x - X_I| < d_I`, ids ascending, gathered.
  void query(const Vec<Dim>& x, Support<Dim>& s) const {
    tree_->containing(x, radii2_.data(), max_r2_, s.hits);
    std::sort(s.hits.begin(), s.hits.end(),
              [](const Neighbour& a, const Neighbour& b) { return a.index < b.index; });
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

 private:
  const KdTree<Dim>* tree_ = nullptr;
  Eigen::VectorXd radii_, radii2_;
  double max_r2_ = 0.0;
};

}  // namespace meld
