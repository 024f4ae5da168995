# Configure, build and run the consumer project against meld (script mode).
#   MODE=installed: install meld from MELD_BINARY_DIR into WORK_DIR/prefix, then find_package(meld).
#   MODE=subdir:    the consumer calls add_subdirectory(MELD_SOURCE_DIR).
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})

function(run)
  execute_process(COMMAND ${ARGV} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (${rc}): ${ARGV}\n${out}\n${err}")
  endif()
endfunction()

set(args -G ${GENERATOR} -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_BUILD_TYPE=Release)
if(MODE STREQUAL "installed")
  run(${CMAKE_COMMAND} --install ${MELD_BINARY_DIR} --prefix ${WORK_DIR}/prefix)
  list(APPEND args -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DMELD_CONSUMER_MODE=installed)
else()
  list(APPEND args -DMELD_CONSUMER_MODE=subdir -DMELD_SOURCE_DIR=${MELD_SOURCE_DIR})
endif()
run(${CMAKE_COMMAND} -S ${CMAKE_CURRENT_LIST_DIR}/project -B ${WORK_DIR}/build ${args})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/meld_consumer)
message(STATUS "consumer (${MODE}) built and ran")
