# The restart test of issue 17: run PROGRAM with ARGS ('|'-separated) whole into whole/; run it again
# into part/, killed (SIGKILL, by the test hook MELD_EXAMPLE_KILL_AFTER_STEP) right after the first
# step of KILL (comma-separated), continued with --restart part and killed after the next, and so
# on; then continued to the end. Every file the whole run wrote but restart.bin (whose
# rows carry wall-clock times) must be byte-identical in part/. Then the restart state is damaged
# (truncated; a flipped byte) and a restart with another --steps is tried: each is exit status 1
# with one line on stderr naming what is wrong. With OTHER_SOLVER, a restart with that --solver goes on
# (see below).
cmake_minimum_required(VERSION 3.23)
string(REPLACE "|" ";" args "${ARGS}")
file(REMOVE_RECURSE whole part damaged)
set(problems "")

execute_process(COMMAND "${PROGRAM}" ${args} --output whole RESULT_VARIABLE status ERROR_VARIABLE err)
if(NOT status EQUAL 0)
  message(FATAL_ERROR "the whole run failed (${status}): ${err}")
endif()
# Killed after each step of KILL in turn (the first run, then each restart), then restarted to the end.
string(REPLACE "," ";" kills "${KILL}")
set(how --output part)
foreach(k IN LISTS kills)
  execute_process(COMMAND ${CMAKE_COMMAND} -E env MELD_EXAMPLE_KILL_AFTER_STEP=${k} "${PROGRAM}" ${args} ${how}
                  RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(status EQUAL 0 OR NOT EXISTS part/restart.bin)
    message(FATAL_ERROR "the run to be killed after step ${k} was not killed (${status}): ${err}")
  endif()
  file(STRINGS part/reaction.csv rows)
  list(LENGTH rows n)
  math(EXPR expected "${k} + 1")
  if(NOT n EQUAL expected)
    message(FATAL_ERROR "the run killed after step ${k} left a reaction.csv of ${n} lines, expected ${expected}")
  endif()
  set(how --restart part)
  set(last ${k})
endforeach()
execute_process(COMMAND "${PROGRAM}" ${args} --restart part RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT status EQUAL 0)
  message(FATAL_ERROR "the restart failed (${status}): ${err}")
endif()
if(NOT out MATCHES "continuing after step ${last} ")
  string(APPEND problems "the restart does not say it continues after step ${last}\n")
endif()

file(GLOB written RELATIVE ${CMAKE_CURRENT_BINARY_DIR}/whole ${CMAKE_CURRENT_BINARY_DIR}/whole/*)
list(LENGTH written count)
if(count LESS 5)
  string(APPEND problems "the whole run wrote only ${count} files\n")
endif()
foreach(f IN LISTS written)
  if(f STREQUAL "restart.bin")
    continue()
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files whole/${f} part/${f} RESULT_VARIABLE differ)
  if(differ)
    string(APPEND problems "${f} differs from the uninterrupted run's\n")
  endif()
endforeach()

# A damaged state, and a restart that does not repeat the problem: one line, exit status 1.
function(expect_refusal what regex)
  execute_process(COMMAND "${PROGRAM}" ${ARGN} RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
  string(REGEX MATCHALL "\n" newlines "${err}")
  list(LENGTH newlines lines)
  if(NOT status EQUAL 1 OR NOT lines EQUAL 1 OR NOT err MATCHES "${regex}" OR NOT out STREQUAL "")
    set(problems "${problems}${what}: status ${status}, stderr '${err}', stdout '${out}'\n" PARENT_SCOPE)
  endif()
endfunction()
file(MAKE_DIRECTORY damaged)
file(SIZE part/restart.bin size)
math(EXPR half "${size} / 2")
execute_process(COMMAND head -c ${half} part/restart.bin OUTPUT_FILE damaged/restart.bin)
expect_refusal("a truncated restart.bin" "restart file 'damaged/restart.bin': the checksum does not match"
               ${args} --restart damaged)
# One byte in the middle changed, in place.
file(COPY_FILE part/restart.bin damaged/restart.bin)
file(READ damaged/restart.bin byte OFFSET ${half} LIMIT 1 HEX)
set(other Z)
if(byte STREQUAL "5a")
  set(other Y)
endif()
execute_process(COMMAND sh -c "printf ${other} | dd of=damaged/restart.bin bs=1 seek=${half} conv=notrunc status=none")
expect_refusal("a restart.bin with a byte changed" "restart file 'damaged/restart.bin': the checksum does not match"
               ${args} --restart damaged)
expect_refusal("a restart with another --steps" "the run there was made with --steps [0-9]+, this command line has --steps 99"
               ${args} --steps 99 --restart part)

# Another --solver (OTHER_SOLVER) is accepted at a restart and named; the reactions then agree with
# the uninterrupted run's within the solvers' tolerance (checked where PYTHON is given).
if(DEFINED OTHER_SOLVER)
  list(GET kills 0 first)
  file(REMOVE_RECURSE switched)
  execute_process(COMMAND ${CMAKE_COMMAND} -E env MELD_EXAMPLE_KILL_AFTER_STEP=${first} "${PROGRAM}" ${args}
                          --output switched RESULT_VARIABLE status OUTPUT_QUIET ERROR_QUIET)
  execute_process(COMMAND "${PROGRAM}" ${args} --solver ${OTHER_SOLVER} --restart switched
                  RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT status EQUAL 0)
    string(APPEND problems "the restart with --solver ${OTHER_SOLVER} failed (${status}): ${err}\n")
  elseif(NOT out MATCHES "continuing after step ${first} [^\n]*, with --solver ${OTHER_SOLVER} instead of ")
    string(APPEND problems "the restart with --solver ${OTHER_SOLVER} does not name the change\n")
  elseif(DEFINED PYTHON)
    execute_process(
      COMMAND "${PYTHON}" -c "import csv,sys
a=list(csv.DictReader(open('whole/reaction.csv')));b=list(csv.DictReader(open('switched/reaction.csv')))
bad=len(a)!=len(b) or any(abs(float(x['reaction'])-float(y['reaction']))>1e-8*abs(float(x['reaction'])) for x,y in zip(a,b))
sys.exit(1 if bad else 0)"
      RESULT_VARIABLE differ)
    if(differ)
      string(APPEND problems "the reactions with --solver ${OTHER_SOLVER} after the restart differ by more than 1e-8\n")
    endif()
  endif()
endif()

if(problems)
  message(FATAL_ERROR "${PROGRAM} ${ARGS}, killed after steps ${KILL} and restarted:\n${problems}")
endif()
