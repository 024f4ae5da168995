# cmake -DBUILD_DIR=... -DTARGET=... -DCONTROL=... -DEXPECT=... [-DCONFIG=...] -P expect_build_failure.cmake
# Builds CONTROL, which must succeed (the translation unit and its include paths are fine), then
# TARGET, which must fail with a compiler output that contains EXPECT.
foreach(var BUILD_DIR TARGET CONTROL EXPECT)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "expect_build_failure.cmake: ${var} is not set")
  endif()
endforeach()

set(config_args)
if(CONFIG)
  set(config_args --config ${CONFIG})
endif()

execute_process(COMMAND ${CMAKE_COMMAND} --build ${BUILD_DIR} --target ${CONTROL} ${config_args}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the control target ${CONTROL} (the variant that models the concept) does not build:\n${out}")
endif()

execute_process(COMMAND ${CMAKE_COMMAND} --build ${BUILD_DIR} --target ${TARGET} ${config_args}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(rc EQUAL 0)
  message(FATAL_ERROR "${TARGET} built, but it violates a concept and must not compile")
endif()
string(FIND "${out}" "${EXPECT}" at)
if(at LESS 0)
  message(FATAL_ERROR "${TARGET} failed to build, but without the message '${EXPECT}':\n${out}")
endif()
message(STATUS "${TARGET} fails to build with '${EXPECT}', as it should")
