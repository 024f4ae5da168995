// A consumer program: a 2 x 2 system solved with the default linear solver and, when meld was built
// with it, with CHOLMOD, so the package must carry its optional dependencies to the consumer.
#include <meld/core/types.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <cmath>
#include <cstdio>

template <class Solver>
bool solves(const Eigen::SparseMatrix<double>& K, const Eigen::VectorXd& b) {
  Solver s;
  Eigen::VectorXd x;
  const bool ok = s.analyze(K) == meld::SolverStatus::ok && s.factorize(K) == meld::SolverStatus::ok &&
                  s.solve(b, x) == meld::SolverStatus::ok;
  return ok && (K * x - b).norm() < 1e-12;
}

int main() {
  Eigen::SparseMatrix<double> K(2, 2);
  K.insert(0, 0) = 4.0;
  K.insert(0, 1) = 1.0;
  K.insert(1, 0) = 1.0;
  K.insert(1, 1) = 3.0;
  const Eigen::VectorXd b = meld::Vec<2>(1.0, 2.0);
  bool ok = solves<meld::SimplicialLDLT>(K, b);
#if defined(MELD_HAVE_CHOLMOD)
  ok = ok && solves<meld::Cholmod>(K, b);
  std::printf("meld consumer: solved with ldlt and cholmod\n");
#else
  std::printf("meld consumer: solved with ldlt (no CHOLMOD)\n");
#endif
  return ok ? 0 : 1;
}
