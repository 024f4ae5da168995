# The optional PETSc backend of meld's linear-solver policies, one CMake component:
#
#   component  target       policy       header               macro
#   petsc      meld::petsc  meld::Petsc  meld/solve/petsc.hpp MELD_HAVE_PETSC
#
# The target carries meld::meld, PETSc (found through its pkg-config file, PETSc >= 3.18: Debian's
# petsc-dev) and MPI's C interface (find_package(MPI COMPONENTS C)), and MELD_HAVE_PETSC=1; meld::meld
# carries none of them. Used by meld's own CMakeLists.txt and by the installed meldConfig.cmake, so
# an installed meld finds PETSc again on the consumer's machine; quiet when PETSc, pkg-config or MPI
# is not found.
#
# Hints: PKG_CONFIG_PATH (environment) for a PETSc of your own, e.g. $PETSC_DIR/$PETSC_ARCH/lib/pkgconfig.

include_guard(GLOBAL)

# meld_find_petsc()
# Look for PETSc's pkg-config module (sets MELD_PETSC_FOUND, MELD_PETSC_INCLUDE_DIRS and
# MELD_PETSC_LINK_LIBRARIES in the caller's scope) and, when it is there, enable the C language
# that find_package(MPI COMPONENTS C) needs. A macro: enable_language must run at file scope.
macro(meld_find_petsc)
  find_package(PkgConfig QUIET)
  if(PKG_CONFIG_FOUND)
    pkg_check_modules(MELD_PETSC QUIET PETSc>=3.18)
  endif()
  if(MELD_PETSC_FOUND AND NOT CMAKE_C_COMPILER_LOADED)
    enable_language(C)
  endif()
endmacro()

# meld_add_petsc_component([IMPORTED])
# After meld_find_petsc: define the target meld::petsc when PETSc and MPI are found: an INTERFACE library with the alias
# meld::petsc in meld's own build, an INTERFACE IMPORTED one (IMPORTED) in the installed config.
# Nothing when they are not found or the target exists already.
function(meld_add_petsc_component)
  cmake_parse_arguments(PARSE_ARGV 0 arg "IMPORTED" "" "")
  if(TARGET meld::petsc)
    return()
  endif()
  if(NOT MELD_PETSC_FOUND OR NOT CMAKE_C_COMPILER_LOADED)
    return()
  endif()
  # PETSc's headers include mpi.h; MPI's C interface is all PETSc and meld call.
  find_package(MPI QUIET COMPONENTS C)
  if(NOT MPI_C_FOUND)
    return()
  endif()

  if(arg_IMPORTED)
    set(target meld::petsc)
    add_library(${target} INTERFACE IMPORTED)
  else()
    set(target meld_petsc)
    add_library(${target} INTERFACE)
    add_library(meld::petsc ALIAS ${target})
  endif()
  # The include path and libraries of the pkg-config file, not its compile flags (Debian's carry
  # -D_FORTIFY_SOURCE=2, which warns in unoptimised builds): the user's flags are the user's.
  # SYSTEM: PETSc's headers are not ours to warn on.
  target_include_directories(${target} SYSTEM INTERFACE ${MELD_PETSC_INCLUDE_DIRS})
  target_link_libraries(${target} INTERFACE meld::meld ${MELD_PETSC_LINK_LIBRARIES} MPI::MPI_C)
  target_compile_definitions(${target} INTERFACE MELD_HAVE_PETSC=1)
endfunction()
