# Must-not-compile tests, one source per policy concept (as Eigen's failtest/ folder does). Each
# source is built in two variants by its CTest test, never by ALL: the control, with
# MELD_FAILTEST_GOOD defined, which models the concept and must build; and the violation (the
# source without that define, or with the given DEFINE), which must fail to build with a compiler
# message that contains EXPECT, the sentence of the static_assert that rejects it. The tests run
# the build tool in this build tree, so they take turns (RESOURCE_LOCK).
#
#   meld_add_failtest(<test name> SOURCE <file.cpp> EXPECT <message> [DEFINE <macro>])
function(meld_add_failtest name)
  cmake_parse_arguments(arg "" "SOURCE;EXPECT;DEFINE" "" ${ARGN})
  get_filename_component(stem ${arg_SOURCE} NAME_WE)
  set(control meld_failtest_${stem}_good)
  if(NOT TARGET ${control})
    add_executable(${control} EXCLUDE_FROM_ALL ${arg_SOURCE})
    target_link_libraries(${control} PRIVATE meld::meld)
    target_compile_definitions(${control} PRIVATE MELD_FAILTEST_GOOD=1)
    # Only whether it compiles matters: no optimisation (later options win over the build type's).
    target_compile_options(${control} PRIVATE -O0)
  endif()
  if(arg_DEFINE)
    string(TOLOWER ${arg_DEFINE} variant)
    string(REPLACE "meld_failtest_" "" variant ${variant})
  else()
    set(variant bad)
  endif()
  set(target meld_failtest_${stem}_${variant})
  add_executable(${target} EXCLUDE_FROM_ALL ${arg_SOURCE})
  target_link_libraries(${target} PRIVATE meld::meld)
  target_compile_options(${target} PRIVATE -O0)
  if(arg_DEFINE)
    target_compile_definitions(${target} PRIVATE ${arg_DEFINE}=1)
  endif()
  add_test(NAME "failtest: ${name}"
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DCONFIG=$<CONFIG> -DTARGET=${target}
                   -DCONTROL=${control} "-DEXPECT=${arg_EXPECT}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_build_failure.cmake)
  set_tests_properties("failtest: ${name}" PROPERTIES LABELS failtest TIMEOUT 900
                                                         RESOURCE_LOCK meld_build_dir)
endfunction()

meld_add_failtest("a weight without slope() is not a WeightFunction"
                  SOURCE weight_function.cpp EXPECT "must model meld::WeightFunction")
meld_add_failtest("a family without evaluate_values() is not a ShapeFunctionFamily"
                  SOURCE shape_function_family.cpp EXPECT "must model meld::ShapeFunctionFamily")
meld_add_failtest("a policy bundle whose material lacks update() does not compile"
                  SOURCE constitutive_model.cpp EXPECT "must model meld::ConstitutiveModel")
meld_add_failtest("a solver without factorize() is not a LinearSolver"
                  SOURCE linear_solver.cpp EXPECT "must model meld::LinearSolver")
meld_add_failtest("a material with pack_spatial() but no unpack_spatial() is rejected by transfer_history"
                  SOURCE spatial_history_transfer.cpp EXPECT "does not model meld::SpatialHistoryTransfer")
meld_add_failtest("a material whose unpack_spatial() has the wrong signature is rejected by transfer_history"
                  SOURCE spatial_history_transfer.cpp EXPECT "does not model meld::SpatialHistoryTransfer"
                  DEFINE MELD_FAILTEST_WRONG_SIGNATURE)
