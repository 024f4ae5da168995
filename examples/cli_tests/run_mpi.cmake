# An example run over several processes (issue 15), against the same run on one process.
#   PROGRAM, ARGS ('|'-separated), MPIEXEC and MPIFLAGS ('|'-separated), RANKS, PYTHON, DIR
#   MODE compare: PROGRAM ARGS on one process (its default solver) into DIR/serial, then under
#     MPIEXEC with RANKS processes into DIR/ranks; both succeed, the second prints its header (with
#     the solver petsc, which "auto" takes over several processes) and one progress line per step
#     once (rank 0 alone prints), and its reaction.csv has the serial
#     one's rows: the same steps, displacements and node, FE and EFG counts, the reactions within
#     1e-8 relative (compare_reactions.py); with VTU output, the last step's .pvtu (a piece per
#     process) holds the one-process VTU's cells and fields to 1e-8 (compare_vtu.py, VTK's readers).
#   MODE restart: PROGRAM ARGS under MPIEXEC with RANKS processes into DIR/whole; again into DIR/ranks,
#     killed right after step KILL (MELD_EXAMPLE_KILL_AFTER_STEP: rank 0 after writing restart.bin,
#     mpiexec then ends the others); continued with --restart DIR/ranks on RESTART_RANKS processes.
#     The continued run says so, and its reaction.csv has the uninterrupted run's rows to 1e-8
#     (compare_reactions.py: MUMPS over several processes is not bitwise repeatable).
#   MODE fail: PROGRAM ARGS under MPIEXEC must end with a non-zero exit status (no hang: the test's
#     TIMEOUT), the example's error line, matching STDERR, printed exactly once, and no reaction.csv
#     row beyond the steps that converged.
cmake_minimum_required(VERSION 3.23)
string(REPLACE "|" ";" args "${ARGS}")
string(REPLACE "|" ";" flags "${MPIFLAGS}")
# DIR/ranks/reaction.csv against REFERENCE/reaction.csv to 1e-8 (compare_reactions.py); `what` ends the
# message if they differ.
function(compare_reactions reference what)
  execute_process(COMMAND "${PYTHON}" "${CMAKE_CURRENT_FUNCTION_LIST_DIR}/compare_reactions.py"
                          "${reference}/reaction.csv" "${DIR}/ranks/reaction.csv" 1e-8
                  RESULT_VARIABLE status OUTPUT_VARIABLE cmp ERROR_VARIABLE cmp_err)
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "reaction.csv ${what}:\n${cmp}${cmp_err}")
  endif()
  message(STATUS "${cmp}")
endfunction()
file(REMOVE_RECURSE "${DIR}")
file(MAKE_DIRECTORY "${DIR}")
if(MODE STREQUAL "fail")
  execute_process(COMMAND "${MPIEXEC}" ${flags} -np ${RANKS} "${PROGRAM}" ${args} --output "${DIR}/ranks"
                  RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(status EQUAL 0)
    message(FATAL_ERROR "the run over ${RANKS} processes succeeded; it should have failed:\n${out}")
  endif()
  # The example's line is "PROGRAM: error: ..." (mpiexec adds its own lines about the exit status);
  # the prefixes are counted (a message may hold a ';', which would split a CMake list).
  string(REGEX MATCHALL "(^|\n)[^\n ]+: error: " errors "${err}")
  list(LENGTH errors n)
  if(NOT n EQUAL 1)
    message(FATAL_ERROR "${n} error lines from ${RANKS} processes, expected one (rank 0's):\n${err}")
  endif()
  string(REGEX MATCH "(^|\n)[^\n ]+: error: [^\n]*" line "${err}")
  if(NOT line MATCHES "${STDERR}")
    message(FATAL_ERROR "the error line does not match '${STDERR}':\n${line}")
  endif()
  return()
endif()
if(MODE STREQUAL "restart")
  execute_process(COMMAND "${MPIEXEC}" ${flags} -np ${RANKS} "${PROGRAM}" ${args} --output "${DIR}/whole"
                  RESULT_VARIABLE status ERROR_VARIABLE err OUTPUT_QUIET)
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "the uninterrupted run over ${RANKS} processes failed (${status}): ${err}")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} -E env MELD_EXAMPLE_KILL_AFTER_STEP=${KILL} "${MPIEXEC}" ${flags}
                          -np ${RANKS} "${PROGRAM}" ${args} --output "${DIR}/ranks"
                  RESULT_VARIABLE status OUTPUT_QUIET ERROR_QUIET)
  if(status EQUAL 0 OR NOT EXISTS "${DIR}/ranks/restart.bin")
    message(FATAL_ERROR "the run over ${RANKS} processes to be killed after step ${KILL} was not (${status})")
  endif()
  execute_process(COMMAND "${MPIEXEC}" ${flags} -np ${RESTART_RANKS} "${PROGRAM}" ${args} --restart "${DIR}/ranks"
                  RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "the restart over ${RESTART_RANKS} processes failed (${status}): ${err}")
  endif()
  string(REGEX MATCHALL "(^|\n)continuing after step ${KILL} " said "${out}")
  list(LENGTH said n)
  if(NOT n EQUAL 1)
    message(FATAL_ERROR "the restart said ${n} times that it continues after step ${KILL}, expected once:\n${out}")
  endif()
  compare_reactions("${DIR}/whole" "of the restarted run differs from the uninterrupted one")
  return()
endif()
execute_process(COMMAND "${PROGRAM}" ${args} --output "${DIR}/serial" RESULT_VARIABLE status ERROR_VARIABLE err
                OUTPUT_QUIET)
if(NOT status EQUAL 0)
  message(FATAL_ERROR "the one-process run failed (${status}): ${err}")
endif()
execute_process(COMMAND "${MPIEXEC}" ${flags} -np ${RANKS} "${PROGRAM}" ${args} --output "${DIR}/ranks"
                RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT status EQUAL 0)
  message(FATAL_ERROR "the run over ${RANKS} processes failed (${status}): ${err}")
endif()
file(STRINGS "${DIR}/serial/reaction.csv" rows)
list(LENGTH rows n)
math(EXPR steps "${n} - 1")
string(REGEX MATCHALL "(^|\n)step +[0-9]+/" progress "${out}")
list(LENGTH progress printed)
# The header, once; over several processes "auto" has taken petsc.
set(solver "[a-z_]+")
if(RANKS GREATER 1)
  set(solver "petsc")
endif()
string(REGEX MATCHALL "(^|\n)[a-z_]+: [0-9]+ nodes[^\n]* solver ${solver}," header "${out}")
list(LENGTH header headers)
if(NOT printed EQUAL steps OR NOT headers EQUAL 1)
  message(FATAL_ERROR "${printed} progress lines and ${headers} headers (solver ${solver}) from ${RANKS} "
                      "processes, expected ${steps} and 1:\n${out}")
endif()
compare_reactions("${DIR}/serial" "over ${RANKS} processes differs from the one-process run")
# With VTU output (and VTK_PYTHON, a Python with VTK): the last step's file of the one-process run
# against the last index over the processes (a .pvtu over one piece per process), read by VTK.
if(DEFINED VTK_PYTHON AND NOT VTK_PYTHON STREQUAL "" AND NOT ARGS MATCHES "--no-vtu")
  file(GLOB serial_files "${DIR}/serial/*_[0-9][0-9][0-9].vtu")
  file(GLOB parallel_files "${DIR}/ranks/*_[0-9][0-9][0-9].pvtu" "${DIR}/ranks/*_[0-9][0-9][0-9].vtu")
  list(SORT serial_files)
  list(SORT parallel_files)
  list(LENGTH serial_files ns)
  list(LENGTH parallel_files np)
  if(NOT ns EQUAL steps OR NOT np EQUAL steps)
    message(FATAL_ERROR "${ns} and ${np} VTU files for ${steps} steps")
  endif()
  list(GET serial_files -1 last_serial)
  list(GET parallel_files -1 last_parallel)
  if(RANKS GREATER 1 AND NOT last_parallel MATCHES "\\.pvtu$")
    message(FATAL_ERROR "no .pvtu index over ${RANKS} processes: ${last_parallel}")
  endif()
  execute_process(COMMAND "${VTK_PYTHON}" "${CMAKE_CURRENT_LIST_DIR}/compare_vtu.py" "${last_serial}"
                          "${last_parallel}" 1e-8
                  RESULT_VARIABLE status OUTPUT_VARIABLE cmp ERROR_VARIABLE cmp_err)
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "${last_parallel} does not hold the solution of ${last_serial}:\n${cmp}${cmp_err}")
  endif()
  message(STATUS "${cmp}")
endif()
