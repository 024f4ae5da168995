find_package(benchmark REQUIRED)
# One benchmark program per source file: benchmarks/bench_<topic>.cpp -> meld_bench_<topic>.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
# bench_distributed runs under mpirun with its own main (PETSc around the benchmarks): only with
# PETSc, and without benchmark_main.
foreach(src ${sources})
  get_filename_component(name ${src} NAME_WE)
  string(REPLACE "bench_" "meld_bench_" target ${name})
  if(name STREQUAL "bench_distributed")
    if(NOT TARGET meld::petsc)
      continue()
    endif()
    add_executable(${target} ${src})
    target_link_libraries(${target} PRIVATE meld_dev ${MELD_BACKEND_TARGETS} benchmark::benchmark)
    continue()
  endif()
  add_executable(${target} ${src})
  # With the optional SuiteSparse backends found (meld::cholmod, meld::umfpack).
  target_link_libraries(${target} PRIVATE meld_dev ${MELD_BACKEND_TARGETS} benchmark::benchmark
                                          benchmark::benchmark_main)
endforeach()
