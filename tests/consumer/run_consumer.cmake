# Configure, build and run the consumer project against meld (script mode).
#   MODE=installed: install meld from MELD_BINARY_DIR into WORK_DIR/prefix, then find_package(meld).
#   MODE=subdir:    the consumer calls add_subdirectory(MELD_SOURCE_DIR).
#   FIND:   what follows `find_package(meld 0.1 REQUIRED`, space-separated ("COMPONENTS umfpack")
#   EXPECT: the optional components whose targets must exist, space-separated (the others must not)
#   HIDE:   directories, space-separated, that the consumer's find calls ignore (SuiteSparse absent;
#           pkg-config is disabled too, so PETSc is absent)
#   FAIL:   a regular expression: configuring must fail with a message that matches it
#   CONFIGURE_ONLY: stop after configuring (the components found are checked there)
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})

function(run)
  execute_process(COMMAND ${ARGV} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (${rc}): ${ARGV}\n${out}\n${err}")
  endif()
endfunction()

# No build type (no optimisation flags): what is tested is the package and its components, and the
# programs solve 2 x 2 systems, so the optimiser would only add to the build time of these tests.
set(args -G ${GENERATOR} -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_BUILD_TYPE=
    "-DMELD_CONSUMER_FIND=${FIND}" "-DMELD_CONSUMER_EXPECT=${EXPECT}")
if(HIDE)
  string(REPLACE " " "\\;" hide "${HIDE}")
  # PETSc is found through pkg-config: without it, no PETSc either.
  list(APPEND args "-DCMAKE_IGNORE_PATH=${hide}" -DCMAKE_DISABLE_FIND_PACKAGE_CHOLMOD=ON
       -DCMAKE_DISABLE_FIND_PACKAGE_UMFPACK=ON -DCMAKE_DISABLE_FIND_PACKAGE_PkgConfig=ON)
endif()
if(MODE STREQUAL "installed")
  run(${CMAKE_COMMAND} --install ${MELD_BINARY_DIR} --prefix ${WORK_DIR}/prefix)
  list(APPEND args -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DMELD_CONSUMER_MODE=installed)
else()
  list(APPEND args -DMELD_CONSUMER_MODE=subdir -DMELD_SOURCE_DIR=${MELD_SOURCE_DIR})
endif()

set(configure ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_LIST_DIR}/project -B ${WORK_DIR}/build ${args})
if(FAIL)
  execute_process(COMMAND ${configure} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc EQUAL 0)
    message(FATAL_ERROR "configuring the consumer should have failed (find_package(meld 0.1 REQUIRED ${FIND}))")
  endif()
  string(REGEX REPLACE "[ \t\r\n]+" " " flat "${out} ${err}")
  if(NOT flat MATCHES "${FAIL}")
    message(FATAL_ERROR "configuring the consumer failed, but without the message '${FAIL}':\n${out}\n${err}")
  endif()
  message(STATUS "consumer (${MODE}, ${FIND}) refused as expected")
  return()
endif()
run(${configure})
if(CONFIGURE_ONLY)
  message(STATUS "consumer (${MODE}, ${FIND}) configured with the components '${EXPECT}'")
  return()
endif()
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/meld_consumer)
if(EXPECT)
  run(${WORK_DIR}/build/meld_consumer_backends)
endif()
message(STATUS "consumer (${MODE}, ${FIND}) built and ran with the components '${EXPECT}'")
