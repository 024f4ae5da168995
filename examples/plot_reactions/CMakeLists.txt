add_executable(plot_reactions main.cpp)
target_link_libraries(plot_reactions PRIVATE meld_dev)
