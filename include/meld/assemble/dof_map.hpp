#pragma once
/// @file
/// Degrees of freedom: `Dim` displacement components per node, each either free (an equation of
/// the reduced system) or prescribed.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>

#include <vector>

namespace meld {

/// Numbering of the free DOFs. DOF `node * Dim + k` is component k of node `node`; free DOFs get
/// consecutive equation numbers in DOF order, prescribed ones get -1.
template <int Dim>
class DofMap {
 public:
  DofMap() = default;
  explicit DofMap(Index n_nodes) : eq_(static_cast<std::size_t>(n_nodes * Dim), 0), n_eq_(n_nodes * Dim) {
    renumber();
  }

  Index num_nodes() const { return static_cast<Index>(eq_.size()) / Dim; }
  Index num_dofs() const { return static_cast<Index>(eq_.size()); }
  Index num_equations() const {
    MELD_ASSERT(!dirty_, "DofMap: call finalize() after constrain()");
    return n_eq_;
  }

  /// Prescribe component `k` of node `node`.
  void constrain(Index node, int k) {
    if (node < 0 || node >= num_nodes()) raise("DofMap: node ", node, " does not exist");
    if (k < 0 || k >= Dim) raise("DofMap: component ", k, " does not exist in ", Dim, "D");
    eq_[static_cast<std::size_t>(node * Dim + k)] = -1;
    dirty_ = true;
  }
  /// Number the free DOFs after the last constrain(); required before eq() and the vector maps.
  void finalize() {
    if (dirty_) renumber();
  }
  bool is_constrained(Index dof) const { return eq_[static_cast<std::size_t>(dof)] < 0; }
  /// Equation number of DOF `dof`, or -1 if prescribed.
  Index eq(Index dof) const {
    MELD_ASSERT(!dirty_, "DofMap: call finalize() after constrain()");
    return eq_[static_cast<std::size_t>(dof)];
  }
  Index eq(Index node, int k) const { return eq(node * Dim + k); }

  /// Gather the free part of a full DOF vector.
  Eigen::VectorXd restrict(const Eigen::VectorXd& full) const {
    Eigen::VectorXd r(n_eq_);
    for (Index d = 0; d < num_dofs(); ++d)
      if (eq(d) >= 0) r[eq(d)] = full[d];
    return r;
  }
  /// Add a free-DOF vector into a full DOF vector.
  void add_free(const Eigen::VectorXd& free, Eigen::VectorXd& full, double scale = 1.0) const {
    for (Index d = 0; d < num_dofs(); ++d)
      if (eq(d) >= 0) full[d] += scale * free[eq(d)];
  }

 private:
  void renumber() {
    Index n = 0;
    for (auto& e : eq_) e = e < 0 ? -1 : n++;
    n_eq_ = n;
    dirty_ = false;
  }
  std::vector<Index> eq_;
  Index n_eq_ = 0;
  bool dirty_ = false;
};

}  // namespace meld
