# A host project uses meld two ways: find_package against an installed tree, and add_subdirectory;
# with the optional backend components (meld::cholmod, meld::umfpack, meld::petsc) where SuiteSparse
# and PETSc are found, and without them (hidden from the consumer's find calls).
set(work ${CMAKE_CURRENT_BINARY_DIR})
set(expect_all)
foreach(component IN LISTS MELD_SUITESPARSE_COMPONENTS ITEMS petsc)
  if(TARGET meld::${component})
    list(APPEND expect_all ${component})
  endif()
endforeach()
list(JOIN expect_all " " expect_all)

# meld_consumer_test(<name> MODE installed|subdir [FIND <args>] [EXPECT <components>] [HIDE]
#                    [CONFIGURE_ONLY] [FAIL <regex>])
# See run_consumer.cmake for the arguments.
function(meld_consumer_test name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "HIDE;CONFIGURE_ONLY" "MODE;FIND;EXPECT;FAIL" "")
  string(MAKE_C_IDENTIFIER "${name}" dir)
  set(hide)
  if(arg_HIDE)
    set(hide ${MELD_CHOLMOD_INCLUDE_DIR} ${MELD_UMFPACK_INCLUDE_DIR})
    list(REMOVE_DUPLICATES hide)
    list(JOIN hide " " hide)
  endif()
  add_test(NAME "consumer: ${name}"
    COMMAND ${CMAKE_COMMAND}
      -DMELD_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DMELD_BINARY_DIR=${PROJECT_BINARY_DIR}
      -DWORK_DIR=${work}/${dir} -DMODE=${arg_MODE} -DGENERATOR=${CMAKE_GENERATOR}
      -DCXX=${CMAKE_CXX_COMPILER} "-DFIND=${arg_FIND}" "-DEXPECT=${arg_EXPECT}" "-DHIDE=${hide}"
      "-DFAIL=${arg_FAIL}" -DCONFIGURE_ONLY=${arg_CONFIGURE_ONLY}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
  set_tests_properties("consumer: ${name}" PROPERTIES LABELS consumer TIMEOUT 1500)
endfunction()

# A plain find_package(meld) defines every component whose backend is found here.
meld_consumer_test("installed package" MODE installed EXPECT "${expect_all}")
meld_consumer_test("add_subdirectory" MODE subdir EXPECT "${expect_all}")
if(MELD_WITH_UMFPACK)
  # Only the components asked for.
  meld_consumer_test("installed package, COMPONENTS umfpack" MODE installed FIND "COMPONENTS umfpack"
                     EXPECT umfpack)
endif()
if(MELD_WITH_PETSC)
  meld_consumer_test("installed package, COMPONENTS petsc" MODE installed FIND "COMPONENTS petsc" EXPECT petsc)
endif()
# Without SuiteSparse (and PETSc): only testable where it was found by path (not by SuiteSparse's own CMake
# package), so that hiding its include directory hides it.
if(MELD_UMFPACK_INCLUDE_DIR AND (MELD_CHOLMOD_INCLUDE_DIR OR NOT MELD_WITH_CHOLMOD))
  meld_consumer_test("installed package without SuiteSparse" MODE installed HIDE)
  meld_consumer_test("installed package without SuiteSparse, OPTIONAL_COMPONENTS umfpack" MODE installed
                     HIDE FIND "OPTIONAL_COMPONENTS umfpack" CONFIGURE_ONLY)
  meld_consumer_test("installed package without SuiteSparse, COMPONENTS umfpack fails cleanly" MODE installed
                     HIDE FIND "COMPONENTS umfpack"
                     FAIL "meld component not found: umfpack needs SuiteSparse UMFPACK, which is not found here")
endif()
