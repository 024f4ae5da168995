find_package(doctest 2.4 REQUIRED CONFIG)
include(doctest)

# The tests build at -O2 in Release (CMake's default there is -O3, which the examples keep): on the
# two cores of CI it compiles the largest test file in 150 s instead of 191 s (user time, GCC 12),
# and the suite's run time is dominated by the examples and the MPI runs. Later options win.
add_compile_options($<$<CONFIG:Release>:-O2>)

# The doctest main is compiled once and shared by every test executable.
add_library(meld_test_main OBJECT main.cpp)
target_link_libraries(meld_test_main PUBLIC doctest::doctest)

# One executable per library folder (tests/<folder>/ mirrors include/meld/<folder>/).
function(meld_add_test_folder folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  if(NOT sources)
    return()
  endif()
  set(target meld_test_${folder})
  add_executable(${target} ${sources} $<TARGET_OBJECTS:meld_test_main>)
  # The optional backends found (meld::cholmod, meld::umfpack, meld::petsc), as a user links them.
  # PETSc only where it is used: solve/ (test_solver_choice solves with every solver of the build)
  # and tests/petsc; elsewhere its global typedefs (::Vec, ::Mat) would make the meld::Vec of a
  # test that says `using namespace meld` ambiguous.
  set(backends ${MELD_BACKEND_TARGETS})
  if(NOT folder STREQUAL "solve")
    list(REMOVE_ITEM backends meld::petsc)
  endif()
  target_link_libraries(${target} PRIVATE meld_dev doctest::doctest ${backends})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${target} PRIVATE MELD_ENABLE_ASSERTS=1)
  doctest_discover_tests(${target} TEST_PREFIX "${folder}: " PROPERTIES LABELS ${folder})
  # A folder whose test files share no file-scope names compiles as one translation unit, so each
  # HybridSolver bundle its files share is instantiated once: hybrid/ takes 196 s instead of
  # 177 + 164 s (GCC 12, -O2). The other folders' files reuse helper names (rng, s, u, ...).
  if(folder IN_LIST meld_unity_test_folders)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON)
  endif()
endfunction()

set(meld_unity_test_folders hybrid)

foreach(folder core geometry approx mesh fe material assemble solve efg adapt parallel hybrid io)
  meld_add_test_folder(${folder})
endforeach()

# The PETSc policy (meld::petsc): one executable with its own main, which initialises PETSc around
# doctest as an application does. Open MPI busy-waits on a loaded machine unless told to yield.
if(TARGET meld::petsc)
  add_executable(meld_test_petsc petsc/main.cpp petsc/test_petsc.cpp)
  target_link_libraries(meld_test_petsc PRIVATE meld_dev doctest::doctest ${MELD_BACKEND_TARGETS})
  target_include_directories(meld_test_petsc PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(meld_test_petsc PRIVATE MELD_ENABLE_ASSERTS=1)
  doctest_discover_tests(meld_test_petsc TEST_PREFIX "petsc: "
                         PROPERTIES LABELS petsc ENVIRONMENT OMPI_MCA_mpi_yield_when_idle=1)
endif()

# Distributed runs (tests/mpi, parallel/): one executable with a PETSc main like tests/petsc, run
# under mpirun with 2 and 3 ranks. Only where PETSc and an mpiexec are found; a fixture checks first
# that mpirun starts the processes at all, so a broken MPI runtime shows as such. Open MPI refuses
# root without --allow-run-as-root (CI runs as root), more ranks than cores without --oversubscribe,
# and busy-waits on a loaded machine unless told to yield.
if(TARGET meld::petsc AND MPIEXEC_EXECUTABLE)
  add_executable(meld_test_mpi mpi/main.cpp mpi/test_distributed.cpp)
  target_link_libraries(meld_test_mpi PRIVATE meld_dev doctest::doctest ${MELD_BACKEND_TARGETS})
  target_include_directories(meld_test_mpi PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(meld_test_mpi PRIVATE MELD_ENABLE_ASSERTS=1)
  execute_process(COMMAND ${MPIEXEC_EXECUTABLE} --version OUTPUT_VARIABLE mpiexec_version ERROR_QUIET)
  set(mpiexec_flags ${MPIEXEC_PREFLAGS})
  if(mpiexec_version MATCHES "Open MPI|OpenRTE")
    list(APPEND mpiexec_flags --allow-run-as-root --oversubscribe --bind-to none)
  endif()
  set(mpi_environment "OMPI_MCA_mpi_yield_when_idle=1;OMP_NUM_THREADS=1")
  add_test(NAME "mpi: mpiexec starts 3 processes"
           COMMAND ${MPIEXEC_EXECUTABLE} ${mpiexec_flags} ${MPIEXEC_NUMPROC_FLAG} 3 ${CMAKE_COMMAND} -E true)
  set_tests_properties("mpi: mpiexec starts 3 processes" PROPERTIES
                       FIXTURES_SETUP meld_mpiexec LABELS mpi TIMEOUT 120 ENVIRONMENT "${mpi_environment}")
  # 1 rank: the distributed code paths (collectives, COO insertion, replicated right-hand side) on a
  # communicator of one, against the same one-process runs.
  foreach(ranks 1 2 3)
    set(name "mpi: distributed assembly, MUMPS solve and Newton run on ${ranks} ranks")
    add_test(NAME ${name} COMMAND ${MPIEXEC_EXECUTABLE} ${mpiexec_flags} ${MPIEXEC_NUMPROC_FLAG} ${ranks}
                                  $<TARGET_FILE:meld_test_mpi>)
    set_tests_properties(${name} PROPERTIES FIXTURES_REQUIRED meld_mpiexec LABELS mpi PROCESSORS ${ranks}
                                            TIMEOUT 600 ENVIRONMENT "${mpi_environment}")
  endforeach()
endif()

add_subdirectory(fuzz)
add_subdirectory(failtest)
add_subdirectory(headers)
# The optional headers (solve/cholmod.hpp, solve/umfpack.hpp, solve/petsc.hpp) compile on their own with their backends.
if(TARGET meld_header_check)
  target_link_libraries(meld_header_check PRIVATE ${MELD_BACKEND_TARGETS})
endif()
add_subdirectory(consumer)
