# The optional METIS graph partitioner of meld's distributed runs, one CMake component:
#
#   component  target       used by                                    macro
#   metis      meld::metis  meld::partition_cells (parallel/partition) MELD_HAVE_METIS
#
# The target carries meld::meld, metis.h's directory, libmetis and MELD_HAVE_METIS=1; meld::meld
# carries none of them. Without it meld::partition_cells falls back to recursive coordinate
# bisection. Debian 12: libmetis-dev (METIS 5.1, 32-bit idx_t). Used by meld's own CMakeLists.txt
# and by the installed meldConfig.cmake; quiet when METIS is not found.
#
# Hints: MELD_METIS_ROOT (CMake or environment variable), or the cache variables
# MELD_METIS_INCLUDE_DIR and MELD_METIS_LIBRARY.

include_guard(GLOBAL)

# meld_add_metis_component([IMPORTED])
# Find metis.h and libmetis; define meld::metis when both are there: an INTERFACE library with the
# alias meld::metis in meld's own build, an INTERFACE IMPORTED one (IMPORTED) in the installed
# config. Nothing when METIS is not found or the target exists already.
function(meld_add_metis_component)
  cmake_parse_arguments(PARSE_ARGV 0 arg "IMPORTED" "" "")
  if(TARGET meld::metis)
    return()
  endif()
  set(hints ${MELD_METIS_ROOT} $ENV{MELD_METIS_ROOT})
  find_path(MELD_METIS_INCLUDE_DIR metis.h HINTS ${hints} PATH_SUFFIXES include
            DOC "Directory that holds metis.h (METIS 5)")
  find_library(MELD_METIS_LIBRARY metis HINTS ${hints} PATH_SUFFIXES lib lib64 DOC "The METIS 5 library")
  mark_as_advanced(MELD_METIS_INCLUDE_DIR MELD_METIS_LIBRARY)
  if(NOT MELD_METIS_INCLUDE_DIR OR NOT MELD_METIS_LIBRARY)
    return()
  endif()
  if(arg_IMPORTED)
    set(target meld::metis)
    add_library(${target} INTERFACE IMPORTED)
  else()
    set(target meld_metis)
    add_library(${target} INTERFACE)
    add_library(meld::metis ALIAS ${target})
  endif()
  target_include_directories(${target} SYSTEM INTERFACE ${MELD_METIS_INCLUDE_DIR})
  target_link_libraries(${target} INTERFACE meld::meld ${MELD_METIS_LIBRARY})
  target_compile_definitions(${target} INTERFACE MELD_HAVE_METIS=1)
endfunction()
