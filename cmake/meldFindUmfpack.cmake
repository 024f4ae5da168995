# Optional SuiteSparse UMFPACK for the meld::Umfpack linear-solver policy (through Eigen's
# UmfPackSupport): a multifrontal sparse LU for the unsymmetric tangents of F-bar elements and of
# the variationally consistent EFG zone. Looks for umfpack.h (also under include/suitesparse) and
# libumfpack with the SuiteSparse libraries it is built on. Quiet when nothing is found. Defines
# MELD_UMFPACK_FOUND and, when found, the target meld::umfpack.
#
# Hints: MELD_UMFPACK_ROOT (or the cache variables MELD_UMFPACK_INCLUDE_DIR and
# MELD_UMFPACK_LIBRARY). Also used by meldConfig.cmake, so installed consumers re-find the same.
set(MELD_UMFPACK_FOUND FALSE)
if(TARGET meld::umfpack)
  set(MELD_UMFPACK_FOUND TRUE)
  return()
endif()

find_package(UMFPACK CONFIG QUIET)
if(TARGET SuiteSparse::UMFPACK)
  add_library(meld::umfpack INTERFACE IMPORTED)
  set_target_properties(meld::umfpack PROPERTIES INTERFACE_LINK_LIBRARIES SuiteSparse::UMFPACK)
  set(MELD_UMFPACK_FOUND TRUE)
  return()
endif()

find_path(MELD_UMFPACK_INCLUDE_DIR umfpack.h
          HINTS ${MELD_UMFPACK_ROOT} ENV MELD_UMFPACK_ROOT
          PATH_SUFFIXES include/suitesparse include suitesparse
          DOC "Directory that holds umfpack.h (SuiteSparse)")
find_library(MELD_UMFPACK_LIBRARY umfpack
             HINTS ${MELD_UMFPACK_ROOT} ENV MELD_UMFPACK_ROOT PATH_SUFFIXES lib lib64
             DOC "The UMFPACK library (SuiteSparse)")
mark_as_advanced(MELD_UMFPACK_INCLUDE_DIR MELD_UMFPACK_LIBRARY)
if(NOT MELD_UMFPACK_INCLUDE_DIR OR NOT MELD_UMFPACK_LIBRARY)
  return()
endif()

# A shared libumfpack records its dependencies; a static one needs them listed, with BLAS.
set(_meld_umfpack_libs ${MELD_UMFPACK_LIBRARY})
foreach(_lib amd cholmod colamd suitesparseconfig)
  string(TOUPPER ${_lib} _LIB)
  find_library(MELD_UMFPACK_${_LIB}_LIBRARY ${_lib}
               HINTS ${MELD_UMFPACK_ROOT} ENV MELD_UMFPACK_ROOT PATH_SUFFIXES lib lib64)
  mark_as_advanced(MELD_UMFPACK_${_LIB}_LIBRARY)
  if(MELD_UMFPACK_${_LIB}_LIBRARY)
    list(APPEND _meld_umfpack_libs ${MELD_UMFPACK_${_LIB}_LIBRARY})
  elseif(_lib STREQUAL "suitesparseconfig" OR _lib STREQUAL "amd")
    return()
  endif()
endforeach()
if(MELD_UMFPACK_LIBRARY MATCHES "\\${CMAKE_STATIC_LIBRARY_SUFFIX}$")
  find_package(BLAS QUIET)
  if(NOT BLAS_FOUND)
    return()
  endif()
  list(APPEND _meld_umfpack_libs ${BLAS_LIBRARIES})
endif()

add_library(meld::umfpack INTERFACE IMPORTED)
set_target_properties(meld::umfpack PROPERTIES
  INTERFACE_INCLUDE_DIRECTORIES "${MELD_UMFPACK_INCLUDE_DIR}"
  INTERFACE_LINK_LIBRARIES "${_meld_umfpack_libs}")
set(MELD_UMFPACK_FOUND TRUE)
unset(_meld_umfpack_libs)
unset(_lib)
unset(_LIB)
