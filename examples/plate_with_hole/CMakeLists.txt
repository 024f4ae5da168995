add_executable(plate_with_hole main.cpp)
target_link_libraries(plate_with_hole PRIVATE meld_example_driver ${MELD_BACKEND_TARGETS})
