add_executable(shape_functions main.cpp)
target_link_libraries(shape_functions PRIVATE meld_dev)
