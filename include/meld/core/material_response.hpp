#pragma once
/// @file
/// Result of one constitutive update, shared by every ConstitutiveModel (the material-side analogue
/// of shape_values.hpp). It lives in core/ so that core/concepts.hpp can name it without depending
/// on material/.

#include <meld/core/types.hpp>

#include <string_view>

namespace meld {

/// Outcome of a material-point update. Anything but `ok` means the response must not be used; the
/// caller finishes its quadrature loop and then reacts (cut the step back, or raise meld::Error
/// naming the element and point). Updates never throw.
enum class MaterialStatus {
  ok,                     ///< P, A, tau and the new state are valid.
  inverted,               ///< det F <= 0 (or b numerically not positive definite): inverted element.
  invalid_input,          ///< non-finite F, or a history state that is not finite / not admissible.
  return_mapping_failed,  ///< the return map produced a non-finite or inadmissible result.
};

/// Human-readable name of a status, as written to logs and error messages.
constexpr std::string_view to_string(MaterialStatus s) noexcept {
  switch (s) {
    case MaterialStatus::ok:
      return "ok";
    case MaterialStatus::inverted:
      return "inverted";
    case MaterialStatus::invalid_input:
      return "invalid_input";
    case MaterialStatus::return_mapping_failed:
      return "return_mapping_failed";
  }
  return "unknown";
}

/// Whether an update should form the tangent `A`. Residual-only evaluations (line searches, the
/// final residual check of a Newton loop, post-processing) skip it; it is most of the cost.
enum class Tangent : bool { skip = false, compute = true };

/// 9 x 9 matrix of a fourth-order two-point tensor in the flattening
/// `A(i + 3 J, k + 3 L) = dP_iJ / dF_kL`, i.e. the column-major vec of `P` and `F` (Eigen's default
/// storage order of `Mat<3>`): `vec(dP) = A vec(dF)`.
using Tangent9 = Eigen::Matrix<double, 9, 9>;

/// Response of a material point to a deformation gradient (always 3 x 3; plane strain is `F` with
/// `F_33 = 1` and zero out-of-plane shear, see meld::restrict_response).
struct MaterialResponse {
  Mat<3> P = Mat<3>::Zero();      ///< first Piola-Kirchhoff stress `P = tau F^{-T}`
  Tangent9 A = Tangent9::Zero();  ///< `dP/dF`; left untouched when the update ran with Tangent::skip
  Mat<3> tau = Mat<3>::Zero();    ///< Kirchhoff stress `tau = J sigma` (symmetric)
  bool plastic = false;           ///< the update took a plastic step (a return map was applied)
};

}  // namespace meld
