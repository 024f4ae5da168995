# A host project uses meld two ways: find_package against an installed tree, and add_subdirectory.
set(work ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME "consumer: installed package"
  COMMAND ${CMAKE_COMMAND}
    -DMELD_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DMELD_BINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${work}/installed -DMODE=installed -DGENERATOR=${CMAKE_GENERATOR}
    -DCXX=${CMAKE_CXX_COMPILER}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
add_test(NAME "consumer: add_subdirectory"
  COMMAND ${CMAKE_COMMAND}
    -DMELD_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DMELD_BINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${work}/subdir -DMODE=subdir -DGENERATOR=${CMAKE_GENERATOR}
    -DCXX=${CMAKE_CXX_COMPILER}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
set_tests_properties("consumer: installed package" "consumer: add_subdirectory"
  PROPERTIES LABELS consumer TIMEOUT 600)
