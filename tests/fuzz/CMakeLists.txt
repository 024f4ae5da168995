# Fuzz targets (issue 17): one per reader (Gmsh, discretisation, CSV, restart state) and the CSV -> Voronoi ->
# support -> shape-function pipeline, each an LLVMFuzzerTestOneInput in fuzz_<target>.cpp.
#  - Always: meld_fuzz_replay_<target>, the same function behind a plain main() (replay.cpp) built
#    with the normal compiler (and the sanitizers of the sanitize preset), and the CTest
#    "fuzz: replay <target>" that feeds it every file of corpus/<target>/ (the seeds and the
#    reproducer of every finding).
#  - With MELD_BUILD_FUZZERS (clang only): meld_fuzz_<target>, linked with libFuzzer, ASan and UBSan,
#    run by hand: meld_fuzz_csv -runs=1000000 -rss_limit_mb=1024 -malloc_limit_mb=1024 CORPUS_DIR
#    (docs/design.md#testing).
set(meld_fuzz_targets gmsh discretisation csv shape_pipeline restart)
foreach(target IN LISTS meld_fuzz_targets)
  add_executable(meld_fuzz_replay_${target} fuzz_${target}.cpp replay.cpp)
  target_link_libraries(meld_fuzz_replay_${target} PRIVATE meld_dev)
  target_compile_definitions(meld_fuzz_replay_${target} PRIVATE MELD_ENABLE_ASSERTS=1)
  # The replay feeds a few dozen small files: in Release no optimisation (the optimiser would only
  # add compile time; the sanitize preset keeps its own flags).
  target_compile_options(meld_fuzz_replay_${target} PRIVATE $<$<CONFIG:Release>:-O0>)
  add_test(NAME "fuzz: replay ${target}"
           COMMAND meld_fuzz_replay_${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target})
  set_tests_properties("fuzz: replay ${target}" PROPERTIES LABELS fuzz)
  if(MELD_BUILD_FUZZERS)
    add_executable(meld_fuzz_${target} fuzz_${target}.cpp)
    target_link_libraries(meld_fuzz_${target} PRIVATE meld::meld)
    target_compile_definitions(meld_fuzz_${target} PRIVATE MELD_ENABLE_ASSERTS=1)
    target_compile_options(meld_fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined
                           -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
    target_link_options(meld_fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  endif()
endforeach()
