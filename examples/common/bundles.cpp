// Every policy bundle the examples' command line can choose ({maxent, mls} x the linear solvers of
// this build), compiled once for both examples (example.hpp declares it extern).

#include "example.hpp"

template class meld::RuntimeHybridSolver<3, meld::J2FiniteStrain>;
