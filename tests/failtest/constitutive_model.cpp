// Instantiates meld::HybridSolver with a material that does not model meld::ConstitutiveModel (it
// has no update()). Built only by the CTest test of CMakeLists.txt next to this file, which expects
// the build to fail with HybridSolver's static_assert message. With MELD_FAILTEST_GOOD defined the
// same bundle uses meld::J2FiniteStrain and must compile (the control).

#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/j2_finite_strain.hpp>

#include <array>
#include <string_view>

namespace {

// Everything of a ConstitutiveModel except update().
struct NoUpdate {
  struct Params {};
  struct State {
    double eps_p = 0.0;
  };
  static constexpr std::string_view name = "no_update";
  static constexpr int history_size = 1;
  static constexpr bool symmetric_tangent = true;
  explicit NoUpdate(Params) {}
  State initial_state() const { return {}; }
  meld::MaterialStatus project_to_yield_surface(const meld::Mat<3>&, State&) const {
    return meld::MaterialStatus::ok;
  }
  static double effective_plastic_strain(const State& s) { return s.eps_p; }
  static std::array<double, 1> pack(const State& s) { return {s.eps_p}; }
  static State unpack(const std::array<double, 1>& v) { return {v[0]}; }
};

#if defined(MELD_FAILTEST_GOOD)
using Material = meld::J2FiniteStrain;
#else
using Material = NoUpdate;
#endif

using Bundle = meld::HybridSolver<3, meld::CubicSpline, meld::MaxEnt, Material, meld::SparseLU>;

}  // namespace

// Completing the class type evaluates its static_asserts.
int main() { return sizeof(Bundle) > 0 ? 0 : 1; }
