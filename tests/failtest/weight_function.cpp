// Instantiates meld::HybridSolver with a weight that does not model meld::WeightFunction: it has
// value() but no slope(), which every shape-function gradient needs. Built only by the CTest test
// of CMakeLists.txt next to this file, which expects the build to fail with HybridSolver's
// static_assert message. With MELD_FAILTEST_GOOD defined the weight has its slope() and the
// bundle must compile (the control).

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>

#include <string_view>

namespace {

// The quartic spline w(r) = (1 - r)^3 (1 + 3r) on r < 1.
struct Quartic {
  struct Params {};
  static constexpr std::string_view name = "quartic_test";
  Quartic() = default;
  explicit Quartic(Params) {}
  double value(double r) const noexcept {
    return r < 1.0 ? (1.0 - r) * (1.0 - r) * (1.0 - r) * (1.0 + 3.0 * r) : 0.0;
  }
#if defined(MELD_FAILTEST_GOOD)
  double slope(double r) const noexcept { return r < 1.0 ? -12.0 * r * (1.0 - r) * (1.0 - r) : 0.0; }
#endif
};

using Bundle = meld::HybridSolver<3, Quartic, meld::MaxEnt, meld::Hencky, meld::SparseLU>;

}  // namespace

// Completing the class type evaluates its static_asserts.
int main() { return sizeof(Bundle) > 0 ? 0 : 1; }
