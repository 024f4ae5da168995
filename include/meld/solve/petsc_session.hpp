#pragma once
/// @file
/// meld::PetscSession, which initialises and finalises PETSc (and MPI) for an application, and
/// meld::petsc_running. Where MELD_HAVE_PETSC is defined (the CMake target meld::petsc); elsewhere
/// this header is empty.

#if defined(MELD_HAVE_PETSC)

#include <meld/core/error.hpp>

#include <petscsys.h>

#include <string>
#include <utility>
#include <vector>

namespace meld {

/// Whether PETSc is initialised and not yet finalised (meld::Petsc can work).
inline bool petsc_running() noexcept {
  PetscBool up = PETSC_FALSE, down = PETSC_FALSE;
  PetscInitialized(&up);
  PetscFinalized(&down);
  return up && !down;
}

/// PETSc (and MPI) for the lifetime of the object: PetscInitialize in the constructor,
/// PetscFinalize in the destructor, both only when PETSc was not initialised before (a session
/// inside an application that initialised PETSc itself does nothing). PETSc reads its options
/// database from the arguments given here (`-ksp_type gmres`, `-meld_pc_type gamg`, ...).
/// Raises meld::Error when PETSc cannot be initialised.
class PetscSession {
 public:
  /// No command-line options.
  PetscSession() : PetscSession(std::vector<std::string>{}) {}
  /// The PETSc options, one word per element: `{"-ksp_type", "gmres", "-ksp_monitor"}`.
  explicit PetscSession(std::vector<std::string> options) : words_(std::move(options)) {
    words_.insert(words_.begin(), "meld");
    start();
  }
  /// The program's command line, as PetscInitialize reads it (every word that PETSc knows is an
  /// option; the others are ignored).
  PetscSession(int argc, char** argv) : words_(argv, argv + argc) { start(); }
  PetscSession(const PetscSession&) = delete;
  PetscSession& operator=(const PetscSession&) = delete;
  ~PetscSession() {
    if (owner_) PetscFinalize();
  }

  /// Whether this session initialised PETSc (and finalises it).
  bool owner() const { return owner_; }

 private:
  void start() {
    PetscBool up = PETSC_FALSE;
    PetscInitialized(&up);
    if (up) return;
    for (auto& w : words_) argv_.push_back(w.data());
    argv_.push_back(nullptr);
    int argc = static_cast<int>(words_.size());
    char** argv = argv_.data();
    if (PetscInitialize(&argc, &argv, nullptr, nullptr) != 0) raise("PETSc could not be initialised");
    owner_ = true;
  }

  std::vector<std::string> words_;
  std::vector<char*> argv_;  // kept alive: PETSc keeps the arguments it was given
  bool owner_ = false;
};

}  // namespace meld

#endif  // MELD_HAVE_PETSC
