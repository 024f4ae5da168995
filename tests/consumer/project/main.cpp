#include <meld/core/types.hpp>
int main() { meld::Vec<3> x = meld::Vec<3>::Zero(); return static_cast<int>(x.sum()); }
