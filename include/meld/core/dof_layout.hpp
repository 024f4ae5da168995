#pragma once
/// @file
/// meld::DofLayout: how the equations of the reduced tangent system sit on the nodes, for a linear
/// solver that wants more than the reduced matrix (the optional hook meld::DofLayoutAware).

#include <meld/core/types.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <vector>

namespace meld {

/// The DOF layout of a discretisation: `dim` displacement components per node, DOF `d = I * dim + k`
/// (node `I`, component `k`), and the equation of each DOF in the reduced system `K x = b` that the
/// Newton driver hands to its LinearSolver (free DOFs only). An algebraic multigrid uses it to
/// rebuild the node blocks (all `dim * n_nodes` DOFs, identity rows for the constrained ones) and
/// the rigid-body modes from the coordinates.
struct DofLayout {
  int dim = 0;
  /// Reference coordinates of the nodes, `dim x n_nodes`.
  Eigen::MatrixXd coordinates;
  /// Per DOF, its equation (`0 <= eq < num_equations()`) or -1 when it is prescribed.
  std::vector<Index> equation;

  Index num_nodes() const { return coordinates.cols(); }
  Index num_dofs() const { return static_cast<Index>(equation.size()); }
  Index num_equations() const {
    return static_cast<Index>(
        std::count_if(equation.begin(), equation.end(), [](Index q) { return q >= 0; }));
  }
};

}  // namespace meld
