# What the reference examples share (command line, progress lines, the study), and every
# HybridSolver bundle their command line can choose, compiled here once (bundles.cpp).
add_library(meld_example_driver STATIC example.cpp bundles.cpp)
# The optional SuiteSparse backends found (meld::cholmod, meld::umfpack): --solver cholmod | umfpack.
target_link_libraries(meld_example_driver PUBLIC meld_dev ${MELD_BACKEND_TARGETS})
