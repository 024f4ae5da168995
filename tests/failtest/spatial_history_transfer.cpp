// Calls meld::transfer_history with a material that declares only half of the optional
// meld::SpatialHistoryTransfer hook: pack_spatial() without unpack_spatial(), or (with
// MELD_FAILTEST_WRONG_SIGNATURE) an unpack_spatial() that returns bool instead of a MaterialStatus.
// Such a hook used to be ignored silently (the referential transfer ran instead); it must be
// rejected by transfer_history's static_assert. Built only by the CTest tests of CMakeLists.txt
// next to this file; with MELD_FAILTEST_GOOD defined the hook is complete and must compile (the
// control).

#include <meld/adapt/transfer.hpp>
#include <meld/material/elastic.hpp>

#include <array>
#include <span>
#include <string_view>
#include <vector>

namespace {

// Hencky (no history) with a spatial hook that carries nothing.
struct HookedHencky : meld::Hencky {
  using meld::Hencky::Hencky;
  static constexpr std::string_view name = "hooked_hencky";

  std::array<double, history_size> pack_spatial(const meld::Mat<3>&, const State&) const noexcept {
    return {};
  }
#if defined(MELD_FAILTEST_GOOD)
  meld::MaterialStatus unpack_spatial(const meld::Mat<3>&, const std::array<double, history_size>&,
                                      State&) const noexcept {
    return meld::MaterialStatus::ok;
  }
#elif defined(MELD_FAILTEST_WRONG_SIGNATURE)
  bool unpack_spatial(const meld::Mat<3>&, const std::array<double, history_size>&, State&) const noexcept {
    return true;
  }
#endif
};

}  // namespace

int main() {
  const HookedHencky material;
  const meld::PointMatrix<3> X = meld::PointMatrix<3>::Zero(3, 1);
  const std::vector<HookedHencky::State> states(1);
  const std::vector<meld::Mat<3>> F(1, meld::Mat<3>::Identity());
  const auto out =
      meld::transfer_history<3>(material, X, std::span<const HookedHencky::State>(states),
                                std::span<const meld::Mat<3>>(F), X, std::span<const meld::Mat<3>>(F), 0.0);
  return out.size() == 1 ? 0 : 1;
}
