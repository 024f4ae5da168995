# The load-stepping driver of the reference examples: every HybridSolver bundle the command line
# can choose is instantiated here once, not in each example.
add_library(meld_example_driver STATIC driver.cpp)
# The optional SuiteSparse backends found (meld::cholmod, meld::umfpack): --solver cholmod | umfpack.
target_link_libraries(meld_example_driver PUBLIC meld_dev ${MELD_BACKEND_TARGETS})
