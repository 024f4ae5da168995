find_package(doctest 2.4 REQUIRED CONFIG)
include(doctest)

# The doctest main is compiled once and shared by every test executable.
add_library(meld_test_main OBJECT main.cpp)
target_link_libraries(meld_test_main PUBLIC doctest::doctest)

# One executable per library folder (tests/<folder>/ mirrors include/meld/<folder>/).
function(meld_add_test_folder folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  if(NOT sources)
    return()
  endif()
  set(target meld_test_${folder})
  add_executable(${target} ${sources} $<TARGET_OBJECTS:meld_test_main>)
  # The optional backends found (meld::cholmod, meld::umfpack), as a user links them.
  target_link_libraries(${target} PRIVATE meld_dev doctest::doctest ${MELD_BACKEND_TARGETS})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${target} PRIVATE MELD_ENABLE_ASSERTS=1)
  doctest_discover_tests(${target} TEST_PREFIX "${folder}: " PROPERTIES LABELS ${folder})
endfunction()

foreach(folder core geometry approx mesh fe material assemble solve efg adapt hybrid io)
  meld_add_test_folder(${folder})
endforeach()

add_subdirectory(failtest)
add_subdirectory(headers)
# The optional headers (solve/cholmod.hpp, solve/umfpack.hpp) compile on their own with their backends.
if(TARGET meld_header_check)
  target_link_libraries(meld_header_check PRIVATE ${MELD_BACKEND_TARGETS})
endif()
add_subdirectory(consumer)
