// Instantiates meld::HybridSolver with a shape-function family that does not model
// meld::ShapeFunctionFamily: it has evaluate() but no evaluate_values(), which the VCI boundary
// terms, the Chung-Belytschko projection and the field evaluation call. It must be rejected by
// HybridSolver's static_assert when the class is completed, not deep inside efg/efg_zone.hpp
// when a member is instantiated. Built only by the CTest test of CMakeLists.txt next to this file;
// with MELD_FAILTEST_GOOD defined the family has evaluate_values() and must compile (the control).

#include <meld/approx/mls.hpp>
#include <meld/approx/support.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>

#include <concepts>
#include <string_view>
#include <utility>

namespace {

// MLS under another name, with or without its values-only evaluation.
template <int Dim, class W>
class Wrapped {
 public:
  static constexpr int dim = Dim;
  using Weight = W;
  using Params = typename meld::MLS<Dim, W>::Params;
  static constexpr std::string_view name = "wrapped_mls";

  Wrapped() = default;
  explicit Wrapped(const Params& p) : mls_(p) {}

  meld::ShapeStatus evaluate(const meld::Vec<Dim>& x, Eigen::Ref<const meld::PointMatrix<Dim>> nodes,
                             Eigen::Ref<const Eigen::VectorXd> radii, meld::ShapeValues<Dim>& out) const {
    return mls_.evaluate(x, nodes, radii, out);
  }
#if defined(MELD_FAILTEST_GOOD)
  meld::ShapeStatus evaluate_values(const meld::Vec<Dim>& x, Eigen::Ref<const meld::PointMatrix<Dim>> nodes,
                                    Eigen::Ref<const Eigen::VectorXd> radii,
                                    meld::ShapeValues<Dim>& out) const {
    return mls_.evaluate_values(x, nodes, radii, out);
  }
#endif

 private:
  meld::MLS<Dim, W> mls_;
};

// The concept checks calls with the argument types the library passes: a Support's blocks.
static_assert(
    std::same_as<decltype(std::declval<const meld::Support<3>&>().X()), meld::detail::SupportNodes<3>>);
static_assert(
    std::same_as<decltype(std::declval<const meld::Support<3>&>().d()), meld::detail::SupportRadii>);

using Bundle = meld::HybridSolver<3, meld::CubicSpline, Wrapped, meld::Hencky, meld::SparseLU>;

}  // namespace

// Completing the class type evaluates its static_asserts.
int main() { return sizeof(Bundle) > 0 ? 0 : 1; }
