// The tangent-symmetry trait (meld::has_symmetric_tangent): what each ConstitutiveModel declares
// about the major symmetry A_iJkL = A_kLiJ of its consistent tangent A = dP/dF agrees with the
// tangent it computes, in elastic and plastic states; a model declared unsymmetric (a
// non-potential coupling, the kind of tangent a non-associated flow rule gives) really is. Also the
// compile-time side of the optional history-transfer hook (meld::SpatialHistoryTransfer).
#include <meld/core/concepts.hpp>
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/material/kinematics.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string_view>
#include <vector>

#include "material_test_support.hpp"

using meld::Mat;
using meld::MaterialResponse;
using meld::MaterialStatus;
using meld::Tangent9;
using meld::Vec;
using meld::test::rotation;
using meld::test::with_stretches;

namespace {

// Small-strain elasticity with a non-potential coupling: a volume change produces an extra
// uniaxial stress along `a` but a stress along `a` produces no volume change,
//   P = lambda tr(eps) 1 + 2G eps + beta tr(eps) a (x) a,   eps = sym(F - I),
//   A_iJkL = lambda d_iJ d_kL + G (d_ik d_JL + d_iL d_Jk) + beta a_i a_J d_kL,
// so A_iJkL != A_kLiJ: no stored energy has this tangent, as with a non-associated flow rule.
class CoupledElastic {
 public:
  struct Params {
    double lambda = 5.0e4, G = 4.0e4, beta = 2.0e4;
    Vec<3> a = Vec<3>(1.0, 2.0, 2.0) / 3.0;  ///< unit vector
  };
  struct State {};
  static constexpr std::string_view name = "coupled_elastic";
  static constexpr int history_size = 0;
  /// beta a (x) a tr(eps) is not the derivative of an energy: A is not major-symmetric.
  static constexpr bool symmetric_tangent = false;

  CoupledElastic() = default;
  explicit CoupledElastic(const Params& p) : p_(p) {}

  State initial_state() const noexcept { return {}; }
  MaterialStatus update(const Mat<3>& F, const State&, State&, MaterialResponse& out,
                        meld::Tangent tangent = meld::Tangent::compute) const noexcept {
    const Mat<3> eps = 0.5 * (F + F.transpose()) - Mat<3>::Identity();
    const Mat<3> aa = p_.a * p_.a.transpose();
    out.P = p_.lambda * eps.trace() * Mat<3>::Identity() + 2.0 * p_.G * eps + p_.beta * eps.trace() * aa;
    out.tau = 0.5 * (out.P + out.P.transpose());
    out.plastic = false;
    if (tangent == meld::Tangent::compute) {
      out.A.setZero();
      for (int J = 0; J < 3; ++J)
        for (int i = 0; i < 3; ++i)
          for (int L = 0; L < 3; ++L)
            for (int k = 0; k < 3; ++k) {
              const double d_iJ = i == J, d_kL = k == L, d_ik = i == k, d_JL = J == L, d_iL = i == L,
                           d_Jk = J == k;
              out.A(meld::vec_index(i, J), meld::vec_index(k, L)) =
                  p_.lambda * d_iJ * d_kL + p_.G * (d_ik * d_JL + d_iL * d_Jk) + p_.beta * aa(i, J) * d_kL;
            }
    }
    return MaterialStatus::ok;
  }
  MaterialStatus project_to_yield_surface(const Mat<3>&, State&) const noexcept { return MaterialStatus::ok; }
  static double effective_plastic_strain(const State&) noexcept { return 0.0; }
  static std::array<double, history_size> pack(const State&) noexcept { return {}; }
  static State unpack(const std::array<double, history_size>&) noexcept { return {}; }

 private:
  Params p_;
};

// max |A - A^T| / max |A|: round-off for a major-symmetric tangent.
double asymmetry(const Tangent9& A) {
  return (A - A.transpose()).cwiseAbs().maxCoeff() / std::max(A.cwiseAbs().maxCoeff(), 1e-300);
}

constexpr double round_off = 1e-12;

// The tangents of `m` at the deformations `F` from `state`; checks each update succeeded.
template <class Model>
std::vector<MaterialResponse> responses(const Model& m, const std::vector<Mat<3>>& Fs,
                                        const typename Model::State& state) {
  std::vector<MaterialResponse> out(Fs.size());
  for (std::size_t i = 0; i < Fs.size(); ++i) {
    typename Model::State next;
    REQUIRE(m.update(Fs[i], state, next, out[i]) == MaterialStatus::ok);
  }
  return out;
}

// Deformations with distinct, two and three equal principal stretches, and a large rotation.
std::vector<Mat<3>> elastic_deformations(double strain) {
  const Mat<3> Q1 = rotation(37.0, Vec<3>(1, 2, 3)), Q2 = rotation(-21.0, Vec<3>(3, -1, 2));
  return {
      Mat<3>::Identity(),
      with_stretches(Q1, Vec<3>(1.0 + strain, 1.0 - 0.5 * strain, 1.0 + 0.25 * strain), Q2),
      with_stretches(Q1, Vec<3>(1.0 + strain, 1.0 - 0.5 * strain, 1.0 - 0.5 * strain), Q2),
      (1.0 + 0.5 * strain) * Q1,
      rotation(80.0, Vec<3>(0.3, 1, -0.5)) * Vec<3>(1.0 + strain, 1.0, 1.0 - strain).asDiagonal(),
  };
}

Vec<3> isochoric_uniaxial(double lambda) {
  return Vec<3>(lambda, 1.0 / std::sqrt(lambda), 1.0 / std::sqrt(lambda));
}

}  // namespace

static_assert(meld::ConstitutiveModel<CoupledElastic>);
static_assert(meld::has_symmetric_tangent<meld::LinearElastic>);
static_assert(meld::has_symmetric_tangent<meld::Hencky>);
static_assert(meld::has_symmetric_tangent<meld::J2FiniteStrain>);
static_assert(!meld::has_symmetric_tangent<CoupledElastic>);

TEST_CASE("declared symmetric tangents are major-symmetric to round-off: LinearElastic, Hencky") {
  for (const double strain : {1e-3, 0.2}) {
    CAPTURE(strain);
    for (const MaterialResponse& r :
         responses(meld::Hencky({.E = 1.0e5, .nu = 0.3}), elastic_deformations(strain), {}))
      CHECK(asymmetry(r.A) <= round_off);
    for (const MaterialResponse& r :
         responses(meld::LinearElastic({.E = 1.0e5, .nu = 0.3}), elastic_deformations(strain), {}))
      CHECK(asymmetry(r.A) <= round_off);
  }
}

TEST_CASE("J2FiniteStrain declares a symmetric tangent: symmetric in elastic and plastic states") {
  for (const double H : {0.0, 1.0e4}) {
    CAPTURE(H);
    const meld::J2FiniteStrain m({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3, .H = H});
    // A plastic history: 5 % isochoric stretch along x (yield strain 1 %), then shear on top.
    meld::J2FiniteStrain::State h = m.initial_state();
    MaterialResponse r0;
    Mat<3> S = Mat<3>::Identity();
    S(0, 1) = 0.04;
    const Mat<3> F1 = Mat<3>(isochoric_uniaxial(1.05).asDiagonal());
    REQUIRE(m.update(F1, h, h, r0) == MaterialStatus::ok);
    REQUIRE(m.update(S * F1, h, h, r0) == MaterialStatus::ok);
    REQUIRE(h.eps_p > 0.01);
    Mat<3> S_back = Mat<3>::Identity();
    S_back(0, 1) = 0.035;
    struct Case {
      std::vector<Mat<3>> F;
      meld::J2FiniteStrain::State state;
    };
    const std::vector<Case> cases = {
        {elastic_deformations(2e-3), m.initial_state()},  // below yield
        {elastic_deformations(0.05), m.initial_state()},  // beyond yield but for I and the dilation
        // From the history: continued shear, elastic unloading (unrotated and rotated), reversal.
        {{S * S * F1, S_back * F1, rotation(60.0, Vec<3>(1, 1, 0)) * S_back * F1, Mat<3>::Identity()}, h},
    };
    int elastic = 0, plastic = 0;
    for (const Case& c : cases)
      for (const MaterialResponse& r : responses(m, c.F, c.state)) {
        CHECK(asymmetry(r.A) <= round_off);
        ++(r.plastic ? plastic : elastic);
      }
    // Both branches of the return map were checked: plastic are the three deviatoric 5 % strains
    // from the virgin state, the continued shear and the full reversal to F = I.
    CHECK(elastic == 9);
    CHECK(plastic == 5);
  }
}

TEST_CASE("a model that declares an unsymmetric tangent has one, and it is its true derivative") {
  const CoupledElastic m;
  for (const Mat<3>& F : elastic_deformations(0.01)) {
    MaterialResponse r;
    CoupledElastic::State next;
    REQUIRE(m.update(F, {}, next, r) == MaterialStatus::ok);
    Tangent9 A_fd;
    REQUIRE(meld::test::fd_tangent(m, F, {}, 1e-6, A_fd));
    CHECK(meld::test::rel_max_error(r.A, A_fd) < 1e-8);
    CHECK(asymmetry(r.A) > 0.05);
  }
}

// The optional history-transfer hook: J2FiniteStrain offers it, the elastic models do not, and a
// hook with one member missing or mistyped is recognised as partial (transfer_history rejects it).
namespace {
struct PackOnly : meld::Hencky {
  using meld::Hencky::Hencky;
  std::array<double, 0> pack_spatial(const Mat<3>&, const State&) const noexcept { return {}; }
};
struct UnpackOnly : meld::Hencky {
  using meld::Hencky::Hencky;
  MaterialStatus unpack_spatial(const Mat<3>&, const std::array<double, 0>&, State&) const noexcept {
    return MaterialStatus::ok;
  }
};
struct WrongUnpack : PackOnly {
  using PackOnly::PackOnly;
  void unpack_spatial(const Mat<3>&, const std::array<double, 0>&, State&) const noexcept {}
};
struct FullHook : UnpackOnly {
  using UnpackOnly::UnpackOnly;
  std::array<double, 0> pack_spatial(const Mat<3>&, const State&) const noexcept { return {}; }
};
}  // namespace

static_assert(meld::SpatialHistoryTransfer<meld::J2FiniteStrain>);
static_assert(!meld::SpatialHistoryTransfer<meld::Hencky> &&
              !meld::SpatialHistoryTransfer<meld::LinearElastic>);
static_assert(meld::SpatialHistoryTransfer<FullHook>);
static_assert(!meld::partial_spatial_history_transfer<meld::J2FiniteStrain>);
static_assert(!meld::partial_spatial_history_transfer<meld::Hencky>);
static_assert(!meld::partial_spatial_history_transfer<FullHook>);
static_assert(meld::partial_spatial_history_transfer<PackOnly>);
static_assert(meld::partial_spatial_history_transfer<UnpackOnly>);
static_assert(meld::partial_spatial_history_transfer<WrongUnpack>);
