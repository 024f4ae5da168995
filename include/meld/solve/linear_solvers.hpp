#pragma once
/// @file
/// Every linear-solver policy of this build (concept meld::LinearSolver): Eigen's SimplicialLDLT,
/// SparseLU and ConjugateGradient (solve/eigen_solvers.hpp), and the optional SuiteSparse
/// backends where their CMake components are linked: meld::Cholmod (solve/cholmod.hpp, target
/// meld::cholmod, MELD_HAVE_CHOLMOD), meld::Umfpack (solve/umfpack.hpp, target meld::umfpack,
/// MELD_HAVE_UMFPACK) and meld::Petsc (solve/petsc.hpp, target meld::petsc, MELD_HAVE_PETSC; the
/// application initialises PETSc, e.g. with a meld::PetscSession). Each keeps its symbolic
/// analysis while the sparsity pattern is unchanged and reports a failed factorisation or solve as
/// a status, never by throwing (solve/direct_solver.hpp). solve/solver_choice.hpp chooses among them by name.

#include <meld/core/concepts.hpp>
#include <meld/solve/eigen_solvers.hpp>

#if defined(MELD_HAVE_CHOLMOD)
#include <meld/solve/cholmod.hpp>
#endif
#if defined(MELD_HAVE_UMFPACK)
#include <meld/solve/umfpack.hpp>
#endif
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
#include <meld/solve/cholmod_gmres.hpp>
#endif
#if defined(MELD_HAVE_PETSC)
#include <meld/solve/petsc.hpp>
#endif
