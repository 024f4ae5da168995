// The doctest main of the distributed tests, run under mpirun: PETSc (and MPI) around the whole
// run (meld::PetscSession), every rank running every test case. Assertions compare quantities
// reduced over all ranks, so the ranks pass or fail together and none is left waiting in a
// collective call. Ranks other than 0 print only when something failed on them.
#define DOCTEST_CONFIG_IMPLEMENT
#include <meld/solve/petsc.hpp>

#include <doctest/doctest.h>

#include <iostream>
#include <sstream>

int main(int argc, char** argv) {
  const meld::PetscSession petsc;
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  doctest::Context context(argc, argv);
  std::ostringstream quiet;
  if (rank > 0) context.setCout(&quiet);
  const int failed = context.run();
  if (failed && rank > 0) std::cerr << "[rank " << rank << "]\n" << quiet.str();
  return failed;
}
