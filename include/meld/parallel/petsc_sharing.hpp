#pragma once
/// @file
/// meld::petsc_sharing: how a HybridSolver whose linear solver is meld::Petsc shares its stages
/// among the processes of an MPI communicator (HybridSolver::share; docs/design.md#distributed-runs).
/// MPI comes with the CMake component meld::petsc (MELD_HAVE_PETSC); elsewhere this header is empty.

#if defined(MELD_HAVE_PETSC)

#include <meld/assemble/dof_map.hpp>
#include <meld/core/collective.hpp>
#include <meld/parallel/mpi_collective.hpp>
#include <meld/parallel/partition.hpp>
#include <meld/solve/petsc.hpp>

#include <mpi.h>

#include <type_traits>

namespace meld {

/// The HybridSolver::Sharing of `HS` (whose linear solver must be meld::Petsc) over the processes
/// of `comm` (not owned: the application creates and frees it, after PetscInitialize): each
/// process's Petsc is distributed over `comm` with the equations of the nodes it owns and a
/// replicated right-hand side. Every process of `comm` calls it and HybridSolver::share.
template <class HS>
typename HS::Sharing petsc_sharing(MPI_Comm comm) {
  static_assert(std::is_same_v<typename HS::LinearSolverPolicy, Petsc>,
                "meld::petsc_sharing: the HybridSolver's linear solver must be meld::Petsc");
  const MpiCollective mpi(comm);
  return {AnyCollective(mpi),
          [comm, rank = mpi.rank()](const PetscParams& p, const auto& dofs, const Partition& part) {
            const auto [first, last] = owned_equations(dofs, part, rank);
            PetscDistribution d{comm, first, last};
            d.replicated_rhs = true;
            return Petsc(p, d);
          }};
}

}  // namespace meld

#endif  // MELD_HAVE_PETSC
