// A consumer program: a 2 x 2 system solved with every linear solver the program was built with,
// chosen by name. Linked with meld::meld alone it has Eigen's solvers only; linked with a
// component target (meld::cholmod, meld::umfpack, meld::petsc) it has that backend too, and "auto"
// takes the SuiteSparse ones. With PETSc, the program initialises it (meld::PetscSession).
#include <meld/solve/solver_choice.hpp>
#if defined(MELD_HAVE_PETSC)
#include <meld/solve/petsc.hpp>
#endif

#include <cstdio>
#include <type_traits>

#if defined(MELD_CONSUMER_BASE) && (defined(MELD_HAVE_CHOLMOD) || defined(MELD_HAVE_UMFPACK))
#error "meld::meld alone must not carry SuiteSparse (that is what meld::cholmod and meld::umfpack are for)"
#endif
#if defined(MELD_CONSUMER_BASE) && defined(MELD_HAVE_PETSC)
#error "meld::meld alone must not carry PETSc (that is what meld::petsc is for)"
#endif
#if defined(MELD_CONSUMER_EXPECT_PETSC) != defined(MELD_HAVE_PETSC)
#error "meld::petsc must define MELD_HAVE_PETSC, and nothing else must"
#endif
#if defined(MELD_CONSUMER_EXPECT_CHOLMOD) != defined(MELD_HAVE_CHOLMOD)
#error "meld::cholmod must define MELD_HAVE_CHOLMOD, and nothing else must"
#endif
#if defined(MELD_CONSUMER_EXPECT_UMFPACK) != defined(MELD_HAVE_UMFPACK)
#error "meld::umfpack must define MELD_HAVE_UMFPACK, and nothing else must"
#endif

int main() {
#if defined(MELD_HAVE_PETSC)
  const meld::PetscSession petsc;
#endif
  Eigen::SparseMatrix<double> K(2, 2);
  K.insert(0, 0) = 4.0;
  K.insert(0, 1) = 1.0;
  K.insert(1, 0) = 1.0;
  K.insert(1, 1) = 3.0;
  const Eigen::VectorXd b = meld::Vec<2>(1.0, 2.0);
  bool ok = true;
  for (const auto name : meld::linear_solver_names) {
    const bool solved = meld::with_linear_solver(name, [&]<class S>(std::type_identity<S>) {
      S s;
      Eigen::VectorXd x;
      return s.analyze(K) == meld::SolverStatus::ok && s.factorize(K) == meld::SolverStatus::ok &&
             s.solve(b, x) == meld::SolverStatus::ok && (K * x - b).norm() < 1e-12;
    });
    std::printf("meld consumer: %.*s %s\n", static_cast<int>(name.size()), name.data(),
                solved ? "solved" : "FAILED");
    ok = ok && solved;
  }
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
  ok = ok && meld::auto_linear_solver({.unsymmetric = true}) == "cholmod_gmres";
#elif defined(MELD_HAVE_UMFPACK)
  ok = ok && meld::auto_linear_solver({.unsymmetric = true}) == "umfpack";
#else
  ok = ok && meld::auto_linear_solver({.unsymmetric = true}) == "lu";
#endif
  return ok ? 0 : 1;
}
