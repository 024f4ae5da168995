# Command-line tests of the examples (issue 17, items 2 and 5): every abort the issue found is now
# exit status 1 with exactly one line on stderr, input echoed escaped, system errors with their
# reason. Each runs run_cli.cmake; `ctest -L cli` selects them.
if(NOT MELD_BUILD_TESTS)
  return()
endif()
set(cli_script ${CMAKE_CURRENT_SOURCE_DIR}/run_cli.cmake)
set(cli_inputs ${CMAKE_CURRENT_SOURCE_DIR}/inputs)
set(cli_work ${CMAKE_CURRENT_BINARY_DIR}/work)
file(MAKE_DIRECTORY ${cli_work})

# meld_cli_test(NAME <name> PROGRAM <target> ARGS <a|b|c> | SHELL <line>, STDERR <regex> [STDOUT_ANY]
#               [STATUS <exit status, default 1>])
function(meld_cli_test)
  cmake_parse_arguments(T "STDOUT_ANY" "NAME;PROGRAM;ARGS;SHELL;STDERR;BIG_CSV;STATUS" "" ${ARGN})
  set(defs -DSTDERR=${T_STDERR})
  if(DEFINED T_STATUS)
    list(APPEND defs -DSTATUS=${T_STATUS})
  endif()
  if(T_SHELL)
    list(APPEND defs "-DSHELL=${T_SHELL}")
  else()
    list(APPEND defs -DPROGRAM=$<TARGET_FILE:${T_PROGRAM}> "-DARGS=${T_ARGS}")
  endif()
  if(T_STDOUT_ANY)
    list(APPEND defs -DSTDOUT_ANY=ON)
  endif()
  if(T_BIG_CSV)
    list(APPEND defs -DBIG_CSV=${T_BIG_CSV})
  endif()
  # A directory of its own: tests that write (--output out) run side by side under ctest -j.
  string(MAKE_C_IDENTIFIER "${T_NAME}" dir)
  set(work ${cli_work}/${dir})
  file(MAKE_DIRECTORY ${work})
  file(TOUCH ${work}/a_file)
  add_test(NAME "cli: ${T_NAME}" COMMAND ${CMAKE_COMMAND} ${defs} -P ${cli_script} WORKING_DIRECTORY ${work})
  set_tests_properties("cli: ${T_NAME}" PROPERTIES LABELS cli ENVIRONMENT "OMP_NUM_THREADS=1")
endfunction()

set(plate $<TARGET_FILE:plate_with_hole>)
set(footing $<TARGET_FILE:footing_vertical_cut>)
set(shapes $<TARGET_FILE:shape_functions>)
set(quick "--steps|1|--no-vtu|--quiet")

# Item 2: --output that cannot be a directory.
meld_cli_test(NAME "plate --output an existing file" PROGRAM plate_with_hole ARGS "${quick}|--output|a_file"
              STDERR "output directory 'a_file' cannot be created: Not a directory")
meld_cli_test(NAME "plate --output ''" SHELL "${plate} --steps 1 --no-vtu --quiet --output ''"
              STDERR "output directory '' cannot be created")
meld_cli_test(NAME "plate --output under /proc" PROGRAM plate_with_hole ARGS "${quick}|--output|/proc/meld/out"
              STDERR "output directory '/proc/meld/out' cannot be created")
meld_cli_test(NAME "plate --output /dev/null" PROGRAM plate_with_hole ARGS "${quick}|--output|/dev/null"
              STDERR "output directory '/dev/null' cannot be created: Not a directory")
meld_cli_test(NAME "shape_functions --output an existing file" PROGRAM shape_functions
              ARGS "--quiet|--output|a_file" STDERR "a_file.*Not a directory")
# Item 2: header counts of a discretisation file, endless input, a directory as input.
meld_cli_test(NAME "plate --discretisation claiming 1e12 nodes" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--discretisation|${cli_inputs}/many_nodes.txt"
              STDERR "many_nodes.txt:3: 1000000000000 nodes announced, but the 6 bytes left")
meld_cli_test(NAME "footing --discretisation of 57 bytes claiming 4e7 cells" PROGRAM footing_vertical_cut
              ARGS "${quick}|--output|out|--discretisation|${cli_inputs}/many_cells.txt"
              STDERR "many_cells.txt:5: 40000000 cells announced")
meld_cli_test(NAME "plate --discretisation with a negative count" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--discretisation|${cli_inputs}/negative_count.txt"
              STDERR "negative_count.txt:5: expected a non-negative number of cells")
meld_cli_test(NAME "plate --discretisation /dev/zero" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--discretisation|/dev/zero" STDERR "/dev/zero:1: line longer than")
meld_cli_test(NAME "plate --discretisation a directory" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--discretisation|/" STDERR "cannot open discretisation file '/': Is a directory")
meld_cli_test(NAME "shape_functions --nodes /dev/zero" PROGRAM shape_functions
              ARGS "--quiet|--output|out|--nodes|/dev/zero|--points|/dev/zero" STDERR "/dev/zero:1: line longer than")
meld_cli_test(NAME "plot_reactions of /dev/zero" PROGRAM plot_reactions ARGS "out/p.svg|t|x|y|run=/dev/zero"
              STDERR "/dev/zero:1: line longer than")
# Item 5: input echoed escaped; a mesh whose det J overflows says so.
meld_cli_test(NAME "plate --solver with a terminal escape sequence" PROGRAM plate_with_hole
              ARGS "${quick}|--solver|<ESC>cred" STDERR "unknown linear solver '\\\\x1bcred'")
meld_cli_test(NAME "shape_functions: a CSV field with an escape sequence" PROGRAM shape_functions
              ARGS "--quiet|--output|out|--nodes|${cli_inputs}/escape.csv|--points|${cli_inputs}/escape.csv"
              STDERR "escape.csv:2: field 2 \\('\\\\x1b.0.pwned\\\\x07'\\) is not a number")
meld_cli_test(NAME "plate --discretisation of a cube scaled by 1e110" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--discretisation|${cli_inputs}/cube_1e110.txt"
              STDERR "cube_1e110.txt: element 1: det J = inf at its centre overflows double precision")
# Item 5: points that fail are reported under --quiet, exit status 1.
meld_cli_test(NAME "shape_functions --quiet with points outside the hull" PROGRAM shape_functions
              ARGS "--quiet|--output|out|--nodes|${cli_inputs}/square.csv|--points|${cli_inputs}/outside.csv"
              STDERR "shape_functions: error: 1 of 2 points failed \\(.*\\)")

# Items 2 and 5 under resource limits (ulimit: not with the sanitizers, whose shadow memory
# needs the address space).
if(NOT MELD_SANITIZE)
  # Sizes the option parser accepts but memory cannot hold, refused up front (4 GB of address space).
  meld_cli_test(NAME "plate --refine 4" SHELL "ulimit -v 4000000 && exec ${plate} --refine 4 --steps 1 --quiet --output out"
                STDERR "--refine 4: a mesh of 686433 nodes needs an estimated .* GB or more")
  meld_cli_test(NAME "footing --divisions 128" SHELL "ulimit -v 4000000 && exec ${footing} --divisions 128 --steps 1 --quiet --output out"
                STDERR "--divisions 128: a mesh of 2146689 nodes needs an estimated .* GB or more")
  # Running out of memory is one line naming what the program was doing.
  meld_cli_test(NAME "shape_functions out of memory" BIG_CSV ${cli_work}/shape_functions_out_of_memory/big.csv
                SHELL "ulimit -v 24000 && exec ${shapes} --quiet --output out --nodes big.csv --points big.csv"
                STDERR "shape_functions: error: out of memory while reading the nodes")
  # A write that fails (a file-size limit, as a full disk) carries the system's reason.
  meld_cli_test(NAME "shape_functions: a failed write says why" SHELL "trap '' XFSZ && ulimit -f 0 && exec ${shapes} --quiet --output out_full"
                STDERR "writing '.*nodes.csv.tmp' failed: File too large")
endif()

# Options with a fixed set of values name the one given.
meld_cli_test(NAME "footing --after with an unknown mode" PROGRAM footing_vertical_cut
              ARGS "${quick}|--output|out|--after|again" STDERR "--after expects equilibrate or resolve, got 'again'")
meld_cli_test(NAME "plate --stabilisation-fit with an unknown fit" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--stabilisation-fit|quadratic"
              STDERR "--stabilisation-fit expects mean or linear, got 'quadratic'")
meld_cli_test(NAME "plate --stabilisation with a negative modulus" PROGRAM plate_with_hole
              ARGS "${quick}|--output|out|--stabilisation|-1"
              STDERR "--stabilisation expects a number from 0 to 100 \\(a fraction of the yield stress\\), got '-1'")
meld_cli_test(NAME "plate --reference without the fields files" PROGRAM plate_with_hole
              ARGS "${quick}|--no-adapt|--output|out|--reference|/" STDERR "--reference: cannot open '/fields_step_001.bin'")
meld_cli_test(NAME "plate --reference with a file that is not a fields file" PROGRAM plate_with_hole
              ARGS "${quick}|--no-adapt|--output|out|--reference|${cli_inputs}/fields_not" STDERR "fields_step_001.bin' is not a fields file")
# A run measured against its own fields has no true error (the fit copies coincident points), and
# effectivity.csv has a row per zone and one for the whole body.
meld_cli_test(NAME "plate --reference of its own fields: zero true error"
              SHELL "${plate} --steps 1 --no-vtu --quiet --no-adapt --efg-region 0,0,-1,0.8,0.8,1 --write-fields --output self_ref && ${plate} --steps 1 --no-vtu --quiet --no-adapt --efg-region 0,0,-1,0.8,0.8,1 --reference self_ref --output self_cmp && awk -F, 'NR > 1 { z = z $2 \" \" ($4 == 0 ? \"0\" : \"nonzero\") \" \" ($3 > 0 ? \"estimated\" : \"none\") \" / \" } END { print z > \"/dev/stderr\" } END { exit 1 }' self_cmp/effectivity.csv"
              STDERR "^fe 0 estimated / efg 0 estimated / all 0 estimated / $")

# The restart (issue 17): a run killed (SIGKILL) right after a step and continued with --restart
# writes the same files, byte for byte, as the uninterrupted run; a damaged restart state and a
# restart with other options are refused (run_restart.cmake). The plate converts in step 1 and
# refines in step 2 (303 -> 595 nodes; a cut-back in steps 2 and 3): killed after step 1 (the
# restart restores the converted discretisation, and its step 2 extrapolates from step 1's
# increment) and, restarted, after step 3 (the refined stage is restored); the footing runs on a
# fixed mesh. (The earlier --steps 6 --eta-bar 12 took 50 s a run, 42 s of it in a rejected
# adaptation of step 4; this one takes 9 s.)
find_package(Python3 QUIET COMPONENTS Interpreter)
function(meld_restart_test name program kill args)
  set(extra ${ARGN})  # -DOTHER_SOLVER=...: a restart with that --solver
  if(extra AND Python3_Interpreter_FOUND)
    list(APPEND extra -DPYTHON=${Python3_EXECUTABLE})
  endif()
  add_test(NAME "cli: ${name}"
           COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:${program}> "-DARGS=${args}" -DKILL=${kill} ${extra}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_restart.cmake
           WORKING_DIRECTORY ${cli_work}/${program}_restart)
  file(MAKE_DIRECTORY ${cli_work}/${program}_restart)
  set_tests_properties("cli: ${name}" PROPERTIES LABELS cli ENVIRONMENT "OMP_NUM_THREADS=1")
endfunction()
meld_restart_test("plate killed after steps 1 and 3 of an adaptive run, restarted: same files" plate_with_hole 1,3
                  "--steps|5|--eta-bar|10|--max-nodes|600")
meld_restart_test("footing killed after step 2, restarted: same files; restarted with --solver lu" footing_vertical_cut 2
                  "--steps|4|--no-adapt" -DOTHER_SOLVER=lu)
# Restarts that cannot start: one line, exit status 1.
meld_cli_test(NAME "plate --restart of a directory that does not exist" PROGRAM plate_with_hole
              ARGS "${quick}|--restart|no_such_run" STDERR "--restart 'no_such_run': no restart state 'no_such_run/restart.bin'")
meld_cli_test(NAME "plate --restart of an empty directory" SHELL "mkdir -p empty_run && exec ${plate} --steps 1 --quiet --restart empty_run"
              STDERR "--restart 'empty_run': no restart state 'empty_run/restart.bin'")
meld_cli_test(NAME "footing --restart of a file that is not a restart state"
              SHELL "mkdir -p not_a_run && echo 'step,displacement' > not_a_run/restart.bin && exec ${footing} --steps 1 --quiet --restart not_a_run"
              STDERR "restart file 'not_a_run/restart.bin': not a meld restart state")
meld_cli_test(NAME "plate --restart of a footing run" SHELL "${footing} --steps 1 --no-adapt --no-vtu --quiet --output footing_run && exec ${plate} --steps 1 --no-adapt --no-vtu --quiet --restart footing_run"
              STDERR "--restart 'footing_run': the state there is of a footing_vertical_cut run, not of plate_with_hole")
meld_cli_test(NAME "plate --restart with --output elsewhere" PROGRAM plate_with_hole
              ARGS "${quick}|--restart|a_run|--output|b_run" STDERR "--restart writes to the run's own directory 'a_run', not --output 'b_run'")

# shape_functions (issue 17 item 1): a NaN point is refused with one line, exit status 1; a run
# in which no point converges says so instead of printing a row of zero consistency errors.
meld_cli_test(NAME "shape_functions: a NaN point" PROGRAM shape_functions
              ARGS "--quiet|--output|out|--nodes|${cli_inputs}/square.csv|--points|${cli_inputs}/nan_point.csv"
              STDERR "nan_point.csv:2: non-finite value")
meld_cli_test(NAME "shape_functions: no point converges, no perfect partition of unity printed"
              SHELL "${shapes} --output out --nodes ${cli_inputs}/square.csv --points ${cli_inputs}/outside_only.csv > sf_summary.txt || grep -q 'no converged point to check' sf_summary.txt && ! grep -q 'sum N - 1' sf_summary.txt && exit 3"
              STATUS 3 STDERR "shape_functions: error: 1 of 1 points failed \\(too_few_nodes 1\\)")

# Runs over several processes (issue 15): the fixed all-FE plate, the coupled plate (an EFG corner
# region across the partition) and the fixed footing under mpiexec with 1, 2 and 3 processes give
# the one-process run's reaction.csv (reactions within 1e-8 relative); rank 0 alone prints. A run
# that cannot go on over several processes (adaptive, a linear solver that fails every step) ends
# with one error line and a non-zero exit status, never a hang. Only where PETSc, an mpiexec and
# python3 (the comparison) are found.
if(TARGET meld::petsc AND MPIEXEC_EXECUTABLE AND Python3_Interpreter_FOUND)
  execute_process(COMMAND ${MPIEXEC_EXECUTABLE} --version OUTPUT_VARIABLE mpiexec_version ERROR_QUIET)
  set(mpi_flags "")
  if(mpiexec_version MATCHES "Open MPI|OpenRTE")
    set(mpi_flags "--allow-run-as-root|--oversubscribe|--bind-to|none")
  endif()
  # A Python whose VTK reads the pieces back (Debian's python3-vtk9 lives in /usr/bin/python3, which
  # a pyenv or venv python3 earlier on PATH may hide).
  set(vtk_python "")
  foreach(py ${Python3_EXECUTABLE} /usr/bin/python3)
    execute_process(COMMAND ${py} -c "import vtk" RESULT_VARIABLE no_vtk OUTPUT_QUIET ERROR_QUIET)
    if(no_vtk EQUAL 0)
      set(vtk_python ${py})
      break()
    endif()
  endforeach()
  function(meld_mpi_test name program mode ranks args)
    cmake_parse_arguments(T "" "STDERR;KILL;RESTART_RANKS" "" ${ARGN})
    string(MAKE_C_IDENTIFIER "${name}" dir)
    add_test(NAME "cli mpi: ${name}"
             COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:${program}> "-DARGS=${args}" -DMODE=${mode}
                     -DRANKS=${ranks} -DMPIEXEC=${MPIEXEC_EXECUTABLE} "-DMPIFLAGS=${mpi_flags}"
                     -DPYTHON=${Python3_EXECUTABLE} -DVTK_PYTHON=${vtk_python} -DDIR=${cli_work}/mpi_${dir}
                     "-DSTDERR=${T_STDERR}" -DKILL=${T_KILL} -DRESTART_RANKS=${T_RESTART_RANKS}
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/run_mpi.cmake)
    set_tests_properties("cli mpi: ${name}" PROPERTIES LABELS "cli;mpi" PROCESSORS ${ranks} TIMEOUT 600
                         FIXTURES_REQUIRED meld_mpiexec
                         ENVIRONMENT "OMP_NUM_THREADS=1;OMPI_MCA_mpi_yield_when_idle=1")
  endfunction()
  foreach(ranks 1 2 3)
    meld_mpi_test("plate --no-adapt on ${ranks} processes: the one-process reactions" plate_with_hole compare
                  ${ranks} "--steps|4|--no-adapt|--no-vtu")
    meld_mpi_test("coupled plate --efg-region on ${ranks} processes: the one-process reactions" plate_with_hole
                  compare ${ranks} "--steps|3|--no-adapt|--no-vtu|--efg-region|0,0,-1,0.8,0.8,1")
  endforeach()
  meld_mpi_test("footing --no-adapt on 2 processes: the one-process reactions" footing_vertical_cut compare 2
                "--steps|3|--no-adapt|--no-vtu")
  if(vtk_python)
    meld_mpi_test("coupled plate on 3 processes: the VTU pieces and their .pvtu hold the one-process solution"
                  plate_with_hole compare 3 "--steps|2|--no-adapt|--efg-region|0,0,-1,0.8,0.8,1")
  endif()
  # The adaptive loop over the processes: conversions, refinement, the history transfer and the
  # equilibrium after it as on one process (the node, FE and EFG counts of every row too). The
  # plate past its peak is tests/mpi's (a CLI run past it takes minutes: the example has no
  # shorter load path than its 15 steps).
  foreach(ranks 2 3)
    meld_mpi_test("adaptive footing on ${ranks} processes: the one-process adaptation and reactions"
                  footing_vertical_cut compare ${ranks} "--steps|3|--max-level|1|--no-vtu")
  endforeach()
  # A shared run's restart state is whole (gathered in one-process order), so it continues on any
  # number of processes: an adaptive footing killed after its second step (an adapted stage) on 2
  # processes, continued on 3.
  meld_mpi_test("adaptive footing killed after step 2 on 2 processes, restarted on 3: the same reactions"
                footing_vertical_cut restart 2 "--steps|4|--max-level|1|--no-vtu" KILL 2 RESTART_RANKS 3)
  meld_mpi_test("plate --study on 2 processes: refused with one line" plate_with_hole fail 2 "--study|--no-vtu"
                STDERR "plate_with_hole: error: --study runs on one process only \\(a run over 2 processes, mpirun\\)")
  meld_mpi_test("plate on 3 processes whose linear solves all fail: one line, no hang" plate_with_hole fail 3
                "--steps|2|--no-adapt|--no-vtu|-meld_method|gamg|-meld_ksp_max_it|1"
                STDERR "plate_with_hole: error: step 1 .*no convergence after")
endif()
