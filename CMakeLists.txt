cmake_minimum_required(VERSION 3.23)
# The version is written once, in include/meld/core/config.hpp; the package version is read from there.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/include/meld/core/config.hpp" meld_version_lines
     REGEX "^#define MELD_VERSION_(MAJOR|MINOR|PATCH) [0-9]+$")
foreach(part MAJOR MINOR PATCH)
  if(NOT meld_version_lines MATCHES "#define MELD_VERSION_${part} ([0-9]+)")
    message(FATAL_ERROR "include/meld/core/config.hpp has no line '#define MELD_VERSION_${part} <digits>'")
  endif()
  set(meld_version_${part} ${CMAKE_MATCH_1})
endforeach()
project(meld VERSION ${meld_version_MAJOR}.${meld_version_MINOR}.${meld_version_PATCH} LANGUAGES CXX
        DESCRIPTION "Adaptive coupled FE-EFG analysis of 3D solids at finite strain")
# tests/core/test_version.cpp checks the header against the version CMake ended up with; only that
# target gets the definition, so no other object is rebuilt for it.
add_compile_definitions(
  "$<$<STREQUAL:$<TARGET_PROPERTY:NAME>,meld_test_core>:MELD_CMAKE_PROJECT_VERSION=\"${PROJECT_VERSION}\">")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

option(MELD_BUILD_TESTS "Build the meld test suite" ${PROJECT_IS_TOP_LEVEL})
option(MELD_BUILD_EXAMPLES "Build the bundled examples" ${PROJECT_IS_TOP_LEVEL})
option(MELD_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${PROJECT_IS_TOP_LEVEL})
option(MELD_ENABLE_OPENMP "Use OpenMP where it is found" ON)
option(MELD_ENABLE_CHOLMOD "Offer the CHOLMOD linear solver (SuiteSparse) where it is found" ON)
option(MELD_ENABLE_UMFPACK "Offer the UMFPACK linear solver (SuiteSparse) where it is found" ON)
option(MELD_ENABLE_PETSC "Offer the PETSc linear solver (MUMPS, GAMG, BoomerAMG; needs MPI) where it is found" ON)
option(MELD_ENABLE_METIS "Partition the cells of distributed runs with METIS where it is found" ON)
option(MELD_SANITIZE "Build tests/examples with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(MELD_BUILD_FUZZERS "Build the libFuzzer targets of tests/fuzz (clang; -fsanitize=fuzzer,address,undefined)" OFF)
if(MELD_BUILD_FUZZERS AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "MELD_BUILD_FUZZERS needs clang (libFuzzer), e.g. -DCMAKE_CXX_COMPILER=clang++-14")
endif()

# --- dependencies -------------------------------------------------------------------------------
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(meldFindNanoflann)

# --- the library ----------------------------------------------------------------------------------
add_library(meld INTERFACE)
add_library(meld::meld ALIAS meld)
target_compile_features(meld INTERFACE cxx_std_20)
target_include_directories(meld INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(meld INTERFACE Eigen3::Eigen meld::nanoflann)

set(MELD_WITH_OPENMP OFF)
if(MELD_ENABLE_OPENMP)
  find_package(OpenMP COMPONENTS CXX)
  if(OpenMP_CXX_FOUND)
    set(MELD_WITH_OPENMP ON)
    target_link_libraries(meld INTERFACE OpenMP::OpenMP_CXX)
    target_compile_definitions(meld INTERFACE MELD_HAVE_OPENMP=1)
  endif()
endif()

# Optional backends of the linear-solver policies, one CMake component each (cmake/meldFindSuiteSparse.cmake,
# and for meld::petsc cmake/meldFindPetsc.cmake below):
# meld::cholmod and meld::umfpack carry SuiteSparse and MELD_HAVE_CHOLMOD / MELD_HAVE_UMFPACK; meld::meld
# does not. Silently off when not found. MELD_BACKEND_TARGETS lists those found, for meld's own tests,
# examples and benchmarks; MELD_OPTIONAL_COMPONENTS those the installed config offers (it finds them
# again on the consumer's machine).
include(meldFindSuiteSparse)
set(MELD_BACKEND_TARGETS)
set(MELD_OPTIONAL_COMPONENTS)
foreach(component IN LISTS MELD_SUITESPARSE_COMPONENTS)
  string(TOUPPER ${component} COMPONENT)
  set(MELD_WITH_${COMPONENT} OFF)
  if(MELD_ENABLE_${COMPONENT})
    list(APPEND MELD_OPTIONAL_COMPONENTS ${component})
    meld_add_suitesparse_component(${component})
    if(TARGET meld::${component})
      set(MELD_WITH_${COMPONENT} ON)
      list(APPEND MELD_BACKEND_TARGETS meld::${component})
    endif()
  endif()
endforeach()
# The PETSc backend (cmake/meldFindPetsc.cmake): meld::petsc carries PETSc, MPI and MELD_HAVE_PETSC.
include(meldFindPetsc)
set(MELD_WITH_PETSC OFF)
if(MELD_ENABLE_PETSC)
  list(APPEND MELD_OPTIONAL_COMPONENTS petsc)
  meld_find_petsc()
  meld_add_petsc_component()
  if(TARGET meld::petsc)
    set(MELD_WITH_PETSC ON)
    list(APPEND MELD_BACKEND_TARGETS meld::petsc)
  endif()
endif()
# The METIS partitioner of distributed runs (cmake/meldFindMetis.cmake): meld::metis carries libmetis and
# MELD_HAVE_METIS; without it meld::partition_cells bisects coordinates.
include(meldFindMetis)
set(MELD_WITH_METIS OFF)
if(MELD_ENABLE_METIS)
  list(APPEND MELD_OPTIONAL_COMPONENTS metis)
  meld_add_metis_component()
  if(TARGET meld::metis)
    set(MELD_WITH_METIS ON)
    list(APPEND MELD_BACKEND_TARGETS meld::metis)
  endif()
endif()
message(STATUS "meld: OpenMP ${MELD_WITH_OPENMP}, CHOLMOD ${MELD_WITH_CHOLMOD}, UMFPACK ${MELD_WITH_UMFPACK}, "
               "PETSc ${MELD_WITH_PETSC}, METIS ${MELD_WITH_METIS}")

# --- private development target: warnings and sanitizers for our own binaries ----------------------
add_library(meld_dev INTERFACE)
target_link_libraries(meld_dev INTERFACE meld::meld)
target_compile_options(meld_dev INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
if(MELD_SANITIZE)
  target_compile_options(meld_dev INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                                            -fno-sanitize-recover=undefined)
  target_link_options(meld_dev INTERFACE -fsanitize=address,undefined)
endif()
if(CMAKE_BUILD_TYPE MATCHES "Debug")
  target_compile_definitions(meld_dev INTERFACE MELD_ENABLE_ASSERTS=1)
endif()

# --- install + export -------------------------------------------------------------------------------
install(TARGETS meld EXPORT meldTargets)
install(DIRECTORY include/meld DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT meldTargets NAMESPACE meld:: DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/meld)
configure_package_config_file(cmake/meldConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/meldConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/meld)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/meldConfigVersion.cmake
  COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES
  ${CMAKE_CURRENT_BINARY_DIR}/meldConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/meldConfigVersion.cmake
  cmake/meldFindNanoflann.cmake
  cmake/meldFindSuiteSparse.cmake
  cmake/meldFindPetsc.cmake
  cmake/meldFindMetis.cmake
  DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/meld)

# --- tests, examples, benchmarks ------------------------------------------------------------------
if(MELD_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MELD_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(MELD_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
