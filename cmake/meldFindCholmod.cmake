# Optional SuiteSparse CHOLMOD for the meld::Cholmod linear-solver policy (through Eigen's
# CholmodSupport). Looks for cholmod.h (also under include/suitesparse, where Debian and most
# distributions put it) and libcholmod with the SuiteSparse libraries it is built on. Quiet when
# nothing is found. Defines MELD_CHOLMOD_FOUND and, when found, the target meld::cholmod.
#
# Hints: MELD_CHOLMOD_ROOT (or the cache variables MELD_CHOLMOD_INCLUDE_DIR and
# MELD_CHOLMOD_LIBRARY). Also used by meldConfig.cmake, so installed consumers re-find the same.
set(MELD_CHOLMOD_FOUND FALSE)
if(TARGET meld::cholmod)
  set(MELD_CHOLMOD_FOUND TRUE)
  return()
endif()

# SuiteSparse 7 ships CMake packages; prefer them when present.
find_package(CHOLMOD CONFIG QUIET)
if(TARGET SuiteSparse::CHOLMOD)
  add_library(meld::cholmod INTERFACE IMPORTED)
  set_target_properties(meld::cholmod PROPERTIES INTERFACE_LINK_LIBRARIES SuiteSparse::CHOLMOD)
  set(MELD_CHOLMOD_FOUND TRUE)
  return()
endif()

find_path(MELD_CHOLMOD_INCLUDE_DIR cholmod.h
          HINTS ${MELD_CHOLMOD_ROOT} ENV MELD_CHOLMOD_ROOT
          PATH_SUFFIXES include/suitesparse include suitesparse
          DOC "Directory that holds cholmod.h (SuiteSparse)")
find_library(MELD_CHOLMOD_LIBRARY cholmod
             HINTS ${MELD_CHOLMOD_ROOT} ENV MELD_CHOLMOD_ROOT PATH_SUFFIXES lib lib64
             DOC "The CHOLMOD library (SuiteSparse)")
mark_as_advanced(MELD_CHOLMOD_INCLUDE_DIR MELD_CHOLMOD_LIBRARY)
if(NOT MELD_CHOLMOD_INCLUDE_DIR OR NOT MELD_CHOLMOD_LIBRARY)
  return()
endif()

# CHOLMOD's orderings and SuiteSparse's common library. A shared libcholmod records them itself,
# a static one does not, so link whichever of them exist; suitesparseconfig is required.
set(_meld_cholmod_libs ${MELD_CHOLMOD_LIBRARY})
foreach(_lib amd colamd camd ccolamd suitesparseconfig)
  string(TOUPPER ${_lib} _LIB)
  find_library(MELD_${_LIB}_LIBRARY ${_lib}
               HINTS ${MELD_CHOLMOD_ROOT} ENV MELD_CHOLMOD_ROOT PATH_SUFFIXES lib lib64)
  mark_as_advanced(MELD_${_LIB}_LIBRARY)
  if(MELD_${_LIB}_LIBRARY)
    list(APPEND _meld_cholmod_libs ${MELD_${_LIB}_LIBRARY})
  elseif(_lib STREQUAL "suitesparseconfig")
    return()
  endif()
endforeach()
# A static CHOLMOD also needs LAPACK and BLAS (supernodal factorisation).
if(MELD_CHOLMOD_LIBRARY MATCHES "\\${CMAKE_STATIC_LIBRARY_SUFFIX}$")
  find_package(LAPACK QUIET)
  if(NOT LAPACK_FOUND)
    return()
  endif()
  list(APPEND _meld_cholmod_libs ${LAPACK_LIBRARIES})
endif()

add_library(meld::cholmod INTERFACE IMPORTED)
set_target_properties(meld::cholmod PROPERTIES
  INTERFACE_INCLUDE_DIRECTORIES "${MELD_CHOLMOD_INCLUDE_DIR}"
  INTERFACE_LINK_LIBRARIES "${_meld_cholmod_libs}")
set(MELD_CHOLMOD_FOUND TRUE)
unset(_meld_cholmod_libs)
unset(_lib)
unset(_LIB)
