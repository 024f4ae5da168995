# The optional SuiteSparse backends of meld's linear-solver policies, one CMake component each:
#
#   component  target          policy          header                 macro
#   cholmod    meld::cholmod   meld::Cholmod   meld/solve/cholmod.hpp MELD_HAVE_CHOLMOD
#   umfpack    meld::umfpack   meld::Umfpack   meld/solve/umfpack.hpp MELD_HAVE_UMFPACK
#
# A component target carries meld::meld, the module's include path and libraries, and the macro
# (=1). meld::meld itself carries none of them. Used by meld's own CMakeLists.txt and by the
# installed meldConfig.cmake, so an installed meld finds the backends again on the consumer's
# machine; quiet when a module is not found.
#
# Hints: MELD_<MODULE>_ROOT (CMake or environment variable, e.g. MELD_UMFPACK_ROOT) or
# MELD_SUITESPARSE_ROOT for the whole of SuiteSparse, or the cache variables
# MELD_<MODULE>_INCLUDE_DIR and MELD_<MODULE>_LIBRARY.

include_guard(GLOBAL)

# The components this file knows, in the order meld::linear_solver_names lists them.
set(MELD_SUITESPARSE_COMPONENTS cholmod umfpack)

# meld_find_suitesparse(<MODULE> HEADER <file> [LINKS <lib>...] [NEEDS <lib>...]
#                       [STATIC_NEEDS LAPACK|BLAS])
# Find the SuiteSparse module <MODULE> (CHOLMOD, UMFPACK): SuiteSparse 7's CMake package when
# present, else <file> (also under include/suitesparse, where Debian and most distributions put it)
# and lib<module> with the SuiteSparse libraries LINKS names (linked where they exist, since a
# shared library records them itself and a static one does not; NEEDS names those that must exist).
# A static library also needs the STATIC_NEEDS package. Sets, in the caller's scope,
# MELD_<MODULE>_FOUND and, when found, MELD_<MODULE>_INCLUDE_DIRS and MELD_<MODULE>_LINK.
function(meld_find_suitesparse module)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "HEADER;STATIC_NEEDS" "LINKS;NEEDS")
  set(MELD_${module}_FOUND FALSE PARENT_SCOPE)
  string(TOLOWER ${module} lib)

  find_package(${module} CONFIG QUIET)
  if(TARGET SuiteSparse::${module})
    set(MELD_${module}_INCLUDE_DIRS "" PARENT_SCOPE)
    set(MELD_${module}_LINK SuiteSparse::${module} PARENT_SCOPE)
    set(MELD_${module}_FOUND TRUE PARENT_SCOPE)
    return()
  endif()

  set(hints ${MELD_${module}_ROOT} $ENV{MELD_${module}_ROOT} ${MELD_SUITESPARSE_ROOT} $ENV{MELD_SUITESPARSE_ROOT})
  find_path(MELD_${module}_INCLUDE_DIR ${arg_HEADER} HINTS ${hints}
            PATH_SUFFIXES include/suitesparse include suitesparse
            DOC "Directory that holds ${arg_HEADER} (SuiteSparse ${module})")
  find_library(MELD_${module}_LIBRARY ${lib} HINTS ${hints} PATH_SUFFIXES lib lib64
               DOC "The ${module} library (SuiteSparse)")
  mark_as_advanced(MELD_${module}_INCLUDE_DIR MELD_${module}_LIBRARY)
  if(NOT MELD_${module}_INCLUDE_DIR OR NOT MELD_${module}_LIBRARY)
    return()
  endif()

  set(libs ${MELD_${module}_LIBRARY})
  foreach(dep IN LISTS arg_LINKS)
    string(TOUPPER ${dep} DEP)
    find_library(MELD_${DEP}_LIBRARY ${dep} HINTS ${hints} PATH_SUFFIXES lib lib64)
    mark_as_advanced(MELD_${DEP}_LIBRARY)
    if(MELD_${DEP}_LIBRARY)
      list(APPEND libs ${MELD_${DEP}_LIBRARY})
    elseif(dep IN_LIST arg_NEEDS)
      return()
    endif()
  endforeach()
  if(arg_STATIC_NEEDS AND MELD_${module}_LIBRARY MATCHES "\\${CMAKE_STATIC_LIBRARY_SUFFIX}$")
    find_package(${arg_STATIC_NEEDS} QUIET)
    if(NOT ${arg_STATIC_NEEDS}_FOUND)
      return()
    endif()
    list(APPEND libs ${${arg_STATIC_NEEDS}_LIBRARIES})
  endif()

  set(MELD_${module}_INCLUDE_DIRS ${MELD_${module}_INCLUDE_DIR} PARENT_SCOPE)
  set(MELD_${module}_LINK ${libs} PARENT_SCOPE)
  set(MELD_${module}_FOUND TRUE PARENT_SCOPE)
endfunction()

# meld_add_suitesparse_component(<component> [IMPORTED])
# Define the target meld::<component> (one of MELD_SUITESPARSE_COMPONENTS) when its module is
# found: an INTERFACE library with the alias meld::<component> in meld's own build, an INTERFACE
# IMPORTED one (IMPORTED) in the installed config. Nothing when the module is not found or the
# target exists already.
function(meld_add_suitesparse_component component)
  cmake_parse_arguments(PARSE_ARGV 1 arg "IMPORTED" "" "")
  if(TARGET meld::${component})
    return()
  endif()
  if(component STREQUAL "cholmod")
    # CHOLMOD's orderings and SuiteSparse's common library; a static CHOLMOD needs LAPACK and BLAS
    # for its supernodal factorisation.
    meld_find_suitesparse(CHOLMOD HEADER cholmod.h LINKS amd colamd camd ccolamd suitesparseconfig
                          NEEDS suitesparseconfig STATIC_NEEDS LAPACK)
  elseif(component STREQUAL "umfpack")
    # A static UMFPACK needs BLAS for its frontal matrices.
    meld_find_suitesparse(UMFPACK HEADER umfpack.h LINKS amd cholmod colamd suitesparseconfig
                          NEEDS amd suitesparseconfig STATIC_NEEDS BLAS)
  else()
    message(FATAL_ERROR "meld_add_suitesparse_component: unknown component '${component}' "
                        "(known: ${MELD_SUITESPARSE_COMPONENTS})")
  endif()
  string(TOUPPER ${component} MODULE)
  if(NOT MELD_${MODULE}_FOUND)
    return()
  endif()

  if(arg_IMPORTED)
    set(target meld::${component})
    add_library(${target} INTERFACE IMPORTED)
  else()
    set(target meld_${component})
    add_library(${target} INTERFACE)
    add_library(meld::${component} ALIAS ${target})
  endif()
  # SYSTEM, as an imported target's include path is: SuiteSparse's headers are not ours to warn on.
  if(MELD_${MODULE}_INCLUDE_DIRS)
    target_include_directories(${target} SYSTEM INTERFACE ${MELD_${MODULE}_INCLUDE_DIRS})
  endif()
  target_link_libraries(${target} INTERFACE meld::meld ${MELD_${MODULE}_LINK})
  target_compile_definitions(${target} INTERFACE MELD_HAVE_${MODULE}=1)
endfunction()
