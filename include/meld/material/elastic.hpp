#pragma once
/// @file
/// Elastic constitutive models: small-strain isotropic linear elasticity and the finite-strain
/// Hencky (logarithmic-strain) hyperelastic model. Both have no history (an empty State).

#include <meld/core/error.hpp>
#include <meld/core/material_response.hpp>
#include <meld/core/types.hpp>
#include <meld/material/detail/common.hpp>
#include <meld/material/tangent.hpp>

#include <Eigen/Core>
#include <Eigen/LU>

#include <array>
#include <string_view>

namespace meld {

/// Small-strain isotropic linear elasticity written for a total-Lagrangian code:
/// @f[ \varepsilon = \mathrm{sym}(F - I),\quad \sigma = \lambda\,\mathrm{tr}\,\varepsilon\,1
///     + 2\mu\,\varepsilon,\quad P = \tau = \sigma,\quad
///     \mathsf{A}_{iJkL} = \lambda\delta_{iJ}\delta_{kL} + \mu(\delta_{ik}\delta_{JL}
///     + \delta_{iL}\delta_{Jk}). @f]
/// `A` is the (minor- and major-symmetric) small-strain moduli, so a rigid rotation produces
/// stress: use it for small deformations only (the cantilever and thick-cylinder checks).
class LinearElastic {
 public:
  /// Young's modulus and Poisson's ratio; defaults are the plate of DESIGN section 10.1.
  struct Params {
    double E = 1.0e5;  ///< Young's modulus, `E > 0`
    double nu = 0.3;   ///< Poisson's ratio, `-1 < nu < 0.5`
  };
  /// No history.
  struct State {};
  static constexpr std::string_view name = "linear_elastic";
  static constexpr int history_size = 0;
  /// `A` is the constant isotropic moduli, major-symmetric (meld::has_symmetric_tangent).
  static constexpr bool symmetric_tangent = true;

  /// @throws meld::Error naming the parameter if `E` or `nu` is out of range or not finite.
  explicit LinearElastic(const Params& p) : p_(p), m_(detail::elastic_moduli("LinearElastic", p.E, p.nu)) {}
  LinearElastic() : LinearElastic(Params{}) {}

  const Params& params() const noexcept { return p_; }
  double bulk_modulus() const noexcept { return m_.K; }
  double shear_modulus() const noexcept { return m_.G; }

  State initial_state() const noexcept { return {}; }

  /// Stress and tangent at `F`. `inverted` for `det F <= 0` (reported for consistency with the
  /// finite-strain models, so step cut-back does not depend on the model).
  MaterialStatus update(const Mat<3>& F, const State& /*old_state*/, State& /*new_state*/,
                        MaterialResponse& out, Tangent tangent = Tangent::compute) const noexcept {
    double J = 0.0;
    if (const MaterialStatus s = detail::check_deformation(F, J); s != MaterialStatus::ok) return s;
    // eps = sym(F - I)
    const Mat<3> eps = 0.5 * (F + F.transpose()) - Mat<3>::Identity();
    out.P = m_.lambda * eps.trace() * Mat<3>::Identity() + 2.0 * m_.G * eps;
    out.tau = out.P;
    out.plastic = false;
    if (tangent == Tangent::compute) {
      out.A.setZero();
      for (int c = 0; c < 3; ++c)
        for (int i = 0; i < 3; ++i) {
          out.A(vec_index(i, c), vec_index(i, c)) += m_.G;
          out.A(vec_index(i, c), vec_index(c, i)) += m_.G;
          if (i == c)
            for (int k = 0; k < 3; ++k) out.A(vec_index(i, i), vec_index(k, k)) += m_.lambda;
        }
    }
    return MaterialStatus::ok;
  }

  /// Strain energy density `lambda/2 (tr eps)^2 + mu eps : eps` (its F-derivative is `P`).
  double strain_energy(const Mat<3>& F) const noexcept {
    const Mat<3> eps = 0.5 * (F + F.transpose()) - Mat<3>::Identity();
    return 0.5 * m_.lambda * eps.trace() * eps.trace() + m_.G * eps.squaredNorm();
  }

  /// Nothing to project: every state is admissible.
  MaterialStatus project_to_yield_surface(const Mat<3>& /*F*/, State& /*s*/) const noexcept {
    return MaterialStatus::ok;
  }
  static double effective_plastic_strain(const State& /*s*/) noexcept { return 0.0; }
  static std::array<double, history_size> pack(const State& /*s*/) noexcept { return {}; }
  static State unpack(const std::array<double, history_size>& /*v*/) noexcept { return {}; }

 private:
  Params p_;
  detail::ElasticModuli m_;
};

/// Hencky hyperelasticity (isotropic, quadratic in the logarithmic strain):
/// @f[ \varepsilon = \tfrac12 \ln b,\ b = F F^T,\qquad
///     \tau = K\,\mathrm{tr}\,\varepsilon\,1 + 2G\,\mathrm{dev}\,\varepsilon,\qquad
///     W = \tfrac{K}{2}(\mathrm{tr}\,\varepsilon)^2 + G\,\mathrm{dev}\,\varepsilon:\mathrm{dev}\,\varepsilon,
/// @f]
/// `P = tau F^{-T} = dW/dF` and `A = d^2 W / dF dF` (major-symmetric), formed in principal
/// directions by meld::assemble_principal_response. The elastic law of J2FiniteStrain.
class Hencky {
 public:
  /// Young's modulus and Poisson's ratio (small-strain meaning); defaults are the plate's.
  struct Params {
    double E = 1.0e5;  ///< Young's modulus, `E > 0`
    double nu = 0.3;   ///< Poisson's ratio, `-1 < nu < 0.5`
  };
  /// No history.
  struct State {};
  static constexpr std::string_view name = "hencky";
  static constexpr int history_size = 0;
  /// Hyperelastic: `A = d^2 W / dF dF` is major-symmetric (meld::has_symmetric_tangent).
  static constexpr bool symmetric_tangent = true;

  /// @throws meld::Error naming the parameter if `E` or `nu` is out of range or not finite.
  explicit Hencky(const Params& p) : p_(p), m_(detail::elastic_moduli("Hencky", p.E, p.nu)) {}
  Hencky() : Hencky(Params{}) {}

  const Params& params() const noexcept { return p_; }
  double bulk_modulus() const noexcept { return m_.K; }
  double shear_modulus() const noexcept { return m_.G; }

  State initial_state() const noexcept { return {}; }

  /// Stress and tangent at `F`; `inverted` for `det F <= 0`, `invalid_input` for non-finite `F`.
  MaterialStatus update(const Mat<3>& F, const State& /*old_state*/, State& /*new_state*/,
                        MaterialResponse& out, Tangent tangent = Tangent::compute) const noexcept {
    double J = 0.0;
    if (const MaterialStatus s = detail::check_deformation(F, J); s != MaterialStatus::ok) return s;
    PrincipalResponse pr;
    if (const MaterialStatus s = detail::principal_log_strain(F, Mat<3>::Identity(), pr.n, pr.eps);
        s != MaterialStatus::ok)
      return s;
    const double tr = pr.eps.sum();
    for (int A = 0; A < 3; ++A) pr.beta[A] = m_.K * tr + 2.0 * m_.G * (pr.eps[A] - tr / 3.0);
    // D = K 1 (x) 1 + 2G I_dev, in principal components.
    pr.D.setConstant(m_.K - 2.0 * m_.G / 3.0);
    pr.D.diagonal().array() += 2.0 * m_.G;
    pr.k.setConstant(2.0 * m_.G);
    assemble_principal_response(F.inverse(), pr, out, tangent);
    out.plastic = false;
    return detail::response_finite(out, tangent) ? MaterialStatus::ok : MaterialStatus::return_mapping_failed;
  }

  /// Strain energy density `W(F)` (its F-derivative is `P`); NaN if `det F <= 0`.
  double strain_energy(const Mat<3>& F) const noexcept {
    Mat<3> n;
    Vec<3> eps;
    if (!(F.determinant() > 0.0) ||
        detail::principal_log_strain(F, Mat<3>::Identity(), n, eps) != MaterialStatus::ok)
      return std::nan("");
    const double tr = eps.sum();
    const Vec<3> e = eps.array() - tr / 3.0;
    return 0.5 * m_.K * tr * tr + m_.G * e.squaredNorm();
  }

  /// Nothing to project: every state is admissible.
  MaterialStatus project_to_yield_surface(const Mat<3>& /*F*/, State& /*s*/) const noexcept {
    return MaterialStatus::ok;
  }
  static double effective_plastic_strain(const State& /*s*/) noexcept { return 0.0; }
  static std::array<double, history_size> pack(const State& /*s*/) noexcept { return {}; }
  static State unpack(const std::array<double, history_size>& /*v*/) noexcept { return {}; }

 private:
  Params p_;
  detail::ElasticModuli m_;
};

}  // namespace meld
