// The doctest main of the PETSc tests: PETSc (and MPI) around the whole run, as an application
// initialises it (meld::PetscSession). PETSc reads no options from doctest's command line; a test
// that needs an option sets it in the options database itself.
#define DOCTEST_CONFIG_IMPLEMENT
#include <meld/solve/petsc.hpp>

#include <doctest/doctest.h>

int main(int argc, char** argv) {
  const meld::PetscSession petsc;
  doctest::Context context(argc, argv);
  return context.run();
}
