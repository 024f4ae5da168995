// Instantiates meld::HybridSolver with a linear solver that does not model meld::LinearSolver: it
// has analyze() and solve() but no factorize(), which every Newton iteration calls. Built only by
// the CTest test of CMakeLists.txt next to this file, which expects the build to fail with
// HybridSolver's static_assert message. With MELD_FAILTEST_GOOD defined the solver has its
// factorize() and the bundle must compile (the control).

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>

#include <Eigen/SparseLU>

#include <memory>
#include <string_view>

namespace {

// Eigen's sparse LU with the statuses of the concept (held by pointer: Eigen's solvers cannot be
// copied or moved, a LinearSolver is moved into the Newton driver).
class Lu {
 public:
  struct Params {};
  static constexpr std::string_view name = "lu_test";
  static constexpr bool symmetric_only = false;
  Lu() = default;
  explicit Lu(Params) {}

  meld::SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    lu_->analyzePattern(K);
    return meld::SolverStatus::ok;
  }
#if defined(MELD_FAILTEST_GOOD)
  meld::SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    lu_->factorize(K);
    return lu_->info() == Eigen::Success ? meld::SolverStatus::ok : meld::SolverStatus::factorization_failed;
  }
#endif
  meld::SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    x = lu_->solve(b);
    return lu_->info() == Eigen::Success ? meld::SolverStatus::ok : meld::SolverStatus::invalid;
  }

 private:
  std::unique_ptr<Eigen::SparseLU<Eigen::SparseMatrix<double>>> lu_ =
      std::make_unique<Eigen::SparseLU<Eigen::SparseMatrix<double>>>();
};

using Bundle = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, meld::Hencky, Lu>;

}  // namespace

// Completing the class type evaluates its static_asserts.
int main() { return sizeof(Bundle) > 0 ? 0 : 1; }
