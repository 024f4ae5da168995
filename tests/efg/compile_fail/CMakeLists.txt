# A policy bundle that violates a concept must fail to compile with HybridSolver's static_assert
# message. The two targets are excluded from ALL; the CTest test builds them.
foreach(variant bad good)
  set(target meld_compile_fail_${variant}_policy)
  add_executable(${target} EXCLUDE_FROM_ALL bad_policy.cpp)
  target_link_libraries(${target} PRIVATE meld::meld)
  if(variant STREQUAL "good")
    target_compile_definitions(${target} PRIVATE MELD_GOOD_POLICY=1)
  endif()
endforeach()

add_test(NAME "efg: a policy bundle whose material lacks update() does not compile"
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DCONFIG=$<CONFIG>
                 -DTARGET=meld_compile_fail_bad_policy -DCONTROL=meld_compile_fail_good_policy
                 "-DEXPECT=must model meld::ConstitutiveModel"
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_build_failure.cmake)
set_tests_properties("efg: a policy bundle whose material lacks update() does not compile"
                     PROPERTIES LABELS efg TIMEOUT 600)
