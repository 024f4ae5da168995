#pragma once
/// @file
/// Finite-strain J2 (von Mises) elastoplasticity: Hencky elasticity, multiplicative split
/// `F = F_e F_p`, associated flow, linear isotropic hardening (perfect plasticity for `H = 0`),
/// return map by the exponential map in principal logarithmic strains (Simo 1992; Simo & Hughes
/// 1998, ch. 9; de Souza Neto, Peric & Owen 2008, ch. 14), consistent algorithmic tangent.

#include <meld/core/error.hpp>
#include <meld/core/material_response.hpp>
#include <meld/core/types.hpp>
#include <meld/material/detail/common.hpp>
#include <meld/material/kinematics.hpp>
#include <meld/material/tangent.hpp>

#include <Eigen/Core>
#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string_view>

namespace meld {

/// Hencky + von Mises elastoplasticity at finite strain (DESIGN section 6).
///
/// Trial state `b_e^tr = F C_p,n^{-1} F^T = sum_A exp(2 eps_A^tr) n_A (x) n_A`; Kirchhoff stress
/// `tau = K tr(eps_e) 1 + 2G dev(eps_e)`; yield function
/// @f[ \phi = \|\mathrm{dev}\,\tau\| - \sqrt{2/3}\,(\sigma_y + H\,\bar\varepsilon_p). @f]
/// Plastic step (closed form for linear hardening):
/// @f[ \Delta\gamma = \frac{\phi^{tr}}{2G + \tfrac23 H},\quad
///     \varepsilon_e = \varepsilon_e^{tr} - \Delta\gamma\, \nu,\quad
///     \nu = \frac{\mathrm{dev}\,\varepsilon_e^{tr}}{\|\mathrm{dev}\,\varepsilon_e^{tr}\|},\quad
///     \bar\varepsilon_p \mathrel{+}= \sqrt{2/3}\,\Delta\gamma,\quad b_e = \exp(2\varepsilon_e). @f]
/// Algorithmic modulus in principal log strains (`theta = |dev tau| / |dev tau^tr|`):
/// @f[ D = K\,1\otimes1 + 2G\theta\,(I_{dev} - \nu\otimes\nu) + \frac{2GH}{3G + H}\,\nu\otimes\nu, @f]
/// pushed to `A = dP/dF` by meld::assemble_principal_response. `A` is major-symmetric.
class J2FiniteStrain {
 public:
  /// Material constants; defaults are the plate of DESIGN section 10.1 (perfect plasticity).
  struct Params {
    double E = 1.0e5;        ///< Young's modulus, `E > 0`
    double nu = 0.3;         ///< Poisson's ratio, `-1 < nu < 0.5`
    double sigma_y = 1.0e3;  ///< initial uniaxial yield stress (Kirchhoff), `sigma_y > 0`
    double H = 0.0;          ///< linear isotropic hardening modulus `d sigma_y / d eps_p`, `H >= 0`
  };

  /// History of one integration point (trivially copyable, 7 doubles).
  ///
  /// Stored: the inverse plastic right Cauchy-Green tensor `C_p^{-1} = F_p^{-1} F_p^{-T}` and the
  /// effective plastic strain, rather than `b_e,n` and `F_n` (DESIGN 6 wording; the two are
  /// equivalent, `b_e^tr = f b_e,n f^T = F C_p,n^{-1} F^T`). Why:
  ///  - the trial state depends on the current `F` alone, so the update is a pure function of
  ///    `(F, state)`: every Newton iteration of a total-Lagrangian loop starts from the converged
  ///    state without carrying `F_n`;
  ///  - `C_p^{-1}` is referential (unchanged by a superposed rotation), so MLS can interpolate it
  ///    between integration points whose rotations differ (history transfer, DESIGN 8), and the
  ///    transferred state is automatically consistent with the `F` the new displacement field gives
  ///    at the new point; a transferred `F_n` would disagree with it;
  ///  - 7 numbers instead of 16, and `det C_p^{-1} = (det F_p)^{-2} = 1` states plastic
  ///    incompressibility directly (the update re-normalises it every plastic step).
  struct State {
    /// `C_p^{-1}` components in the order xx, yy, zz, xy, yz, xz (symmetric, SPD, det 1).
    std::array<double, 6> Cp_inv = {1.0, 1.0, 1.0, 0.0, 0.0, 0.0};
    /// Effective (accumulated) plastic strain `eps_p = sum sqrt(2/3) dgamma`.
    double eps_p = 0.0;
  };

  static constexpr std::string_view name = "j2_finite_strain";
  /// Number of doubles in a packed State (what the history transfer interpolates).
  static constexpr int history_size = 7;
  /// Associated flow with a hyperelastic (Hencky) law: the algorithmic tangent is major-symmetric
  /// (meld::has_symmetric_tangent).
  static constexpr bool symmetric_tangent = true;
  /// A trial state is plastic when `phi^tr > yield_tolerance * sqrt(2/3) sigma_y(eps_p)`; the
  /// tolerance keeps a state that lies on the yield surface from taking round-off plastic steps.
  static constexpr double yield_tolerance = 1e-12;

  /// @throws meld::Error naming the parameter if `E`, `nu`, `sigma_y` or `H` is out of range or
  /// not finite.
  explicit J2FiniteStrain(const Params& p) : p_(p), m_(detail::elastic_moduli("J2FiniteStrain", p.E, p.nu)) {
    detail::check_parameter("J2FiniteStrain", "sigma_y", p.sigma_y, p.sigma_y > 0.0, "sigma_y > 0");
    detail::check_parameter("J2FiniteStrain", "H", p.H, p.H >= 0.0, "H >= 0");
  }
  J2FiniteStrain() : J2FiniteStrain(Params{}) {}

  const Params& params() const noexcept { return p_; }
  double bulk_modulus() const noexcept { return m_.K; }
  double shear_modulus() const noexcept { return m_.G; }
  /// Current uniaxial yield stress `sigma_y + H eps_p`.
  double yield_stress(double eps_p) const noexcept { return p_.sigma_y + p_.H * eps_p; }

  /// The virgin state: `C_p^{-1} = I`, `eps_p = 0`.
  State initial_state() const noexcept { return {}; }

  /// Material-point update: trial state from `old_state` at `F`, return map if plastic, stress,
  /// tangent (unless `Tangent::skip`) and the new history. `new_state` may alias `old_state`; it is
  /// written only when the status is `ok`. Elastic steps copy `old_state` unchanged.
  /// @return `ok`; `invalid_input` (non-finite `F` or state); `inverted` (`det F <= 0`);
  ///         `return_mapping_failed` (non-finite result).
  MaterialStatus update(const Mat<3>& F, const State& old_state, State& new_state, MaterialResponse& out,
                        Tangent tangent = Tangent::compute) const noexcept {
    double J = 0.0;
    if (const MaterialStatus s = detail::check_deformation(F, J); s != MaterialStatus::ok) return s;
    const State old = old_state;
    if (!state_valid(old)) return MaterialStatus::invalid_input;

    PrincipalResponse pr;
    if (const MaterialStatus s = detail::principal_log_strain(F, plastic_metric(old), pr.n, pr.eps);
        s != MaterialStatus::ok)
      return s;
    const double K = m_.K, G = m_.G, H = p_.H;
    const double tr = pr.eps.sum();
    const Vec<3> e = pr.eps.array() - tr / 3.0;  // dev eps_e^tr
    const double norm_e = e.norm();
    const double radius = sqrt_2_3 * yield_stress(old.eps_p);
    // phi^tr = |dev tau^tr| - sqrt(2/3) sigma_y(eps_p,n)
    const double phi = 2.0 * G * norm_e - radius;
    const Mat<3> Finv = F.inverse();

    State next = old;
    out.plastic = phi > yield_tolerance * radius;
    if (!out.plastic) {
      for (int A = 0; A < 3; ++A) pr.beta[A] = K * tr + 2.0 * G * e[A];
      // D = K 1 (x) 1 + 2G I_dev
      pr.D.setConstant(K - 2.0 * G / 3.0);
      pr.D.diagonal().array() += 2.0 * G;
      pr.k.setConstant(2.0 * G);
    } else {
      const Vec<3> nu = e / norm_e;  // flow direction in principal space
      const double dgamma = phi / (2.0 * G + 2.0 * H / 3.0);
      // |dev tau| = |dev tau^tr| - 2G dgamma = sqrt(2/3) sigma_y(eps_p,n+1)
      const double norm_s = 2.0 * G * (norm_e - dgamma);
      // k = |dev tau| / |dev eps^tr| = 2G theta: secant of the principal deviatoric response
      const double k = norm_s / norm_e;
      for (int A = 0; A < 3; ++A) pr.beta[A] = K * tr + norm_s * nu[A];
      // D = K 1 (x) 1 + k I_dev + (2GH / (3G + H) - k) nu (x) nu
      const double c = 2.0 * G * H / (3.0 * G + H);
      pr.D.setConstant(K - k / 3.0);
      pr.D.diagonal().array() += k;
      pr.D.noalias() += (c - k) * nu * nu.transpose();
      pr.k.setConstant(k);
      // b_e = exp(2 eps_e), eps_e = eps_e^tr - dgamma nu; C_p^{-1} = F^{-1} b_e F^{-T}
      const Vec<3> eps_e = pr.eps - dgamma * nu;
      if (!store_metric(Finv * pr.n, eps_e, next)) return MaterialStatus::return_mapping_failed;
      next.eps_p = old.eps_p + sqrt_2_3 * dgamma;
    }
    assemble_principal_response(Finv, pr, out, tangent);
    if (!detail::response_finite(out, tangent)) return MaterialStatus::return_mapping_failed;
    new_state = next;
    return MaterialStatus::ok;
  }

  /// Yield function `phi = |dev tau| - sqrt(2/3) sigma_y(eps_p)` of the state `s` evaluated
  /// elastically at `F` (Kirchhoff stress units); NaN for invalid input. A state returned by a
  /// plastic update gives `phi = 0` to round-off at the same `F`.
  double yield_function(const Mat<3>& F, const State& s) const noexcept {
    double J = 0.0;
    Mat<3> n;
    Vec<3> eps;
    if (detail::check_deformation(F, J) != MaterialStatus::ok || !state_valid(s) ||
        detail::principal_log_strain(F, plastic_metric(s), n, eps) != MaterialStatus::ok)
      return std::nan("");
    const Vec<3> e = eps.array() - eps.sum() / 3.0;
    return 2.0 * m_.G * e.norm() - sqrt_2_3 * yield_stress(s.eps_p);
  }

  /// Re-validate a transferred (interpolated) state at the deformation `F` it now belongs to:
  /// meld::J2FiniteStrain::regularize (SPD, `det C_p^{-1} = 1`, `eps_p >= 0`), then, if the state
  /// lies outside the yield surface at `F`, scale `dev eps_e` radially onto it. `eps_p` is kept:
  /// an interpolation overshoot is not plastic flow, so it should not add plastic strain. (With
  /// `H = 0` this is identical to a return map.) `F` is needed because with a referential history
  /// the stress, and so the yield condition, depend on the current deformation.
  MaterialStatus project_to_yield_surface(const Mat<3>& F, State& s) const noexcept {
    double J = 0.0;
    if (const MaterialStatus st = detail::check_deformation(F, J); st != MaterialStatus::ok) return st;
    State t = s;
    if (const MaterialStatus st = regularize(t); st != MaterialStatus::ok) return st;
    Mat<3> n;
    Vec<3> eps;
    if (const MaterialStatus st = detail::principal_log_strain(F, plastic_metric(t), n, eps);
        st != MaterialStatus::ok)
      return st;
    const double tr = eps.sum();
    const Vec<3> e = eps.array() - tr / 3.0;
    const double radius = sqrt_2_3 * yield_stress(t.eps_p);
    const double phi = 2.0 * m_.G * e.norm() - radius;
    if (phi > yield_tolerance * radius) {
      const Vec<3> eps_e = (tr / 3.0) + (radius / (2.0 * m_.G * e.norm())) * e.array();
      if (!store_metric(F.inverse() * n, eps_e, t)) return MaterialStatus::return_mapping_failed;
    }
    s = t;
    return MaterialStatus::ok;
  }

  /// Make a state admissible without reference to a deformation: `C_p^{-1}` symmetric positive
  /// definite (eigenvalues clamped to at least 1e-8 of the largest) and scaled to determinant 1,
  /// `eps_p >= 0`. For states produced by interpolation. `invalid_input` if non-finite or if
  /// `C_p^{-1}` has no positive eigenvalue.
  static MaterialStatus regularize(State& s) noexcept {
    if (!state_finite(s)) return MaterialStatus::invalid_input;
    const SymEig3 e = sym_eig3(plastic_metric(s));
    if (!(e.values[2] > 0.0)) return MaterialStatus::invalid_input;
    Vec<3> x = e.values.cwiseMax(1e-8 * e.values[2]);
    x /= std::cbrt(x.prod());
    set_plastic_metric(s, e.vectors * x.asDiagonal() * e.vectors.transpose());
    s.eps_p = std::max(s.eps_p, 0.0);
    return MaterialStatus::ok;
  }

  /// Effective plastic strain (VTU output).
  static double effective_plastic_strain(const State& s) noexcept { return s.eps_p; }

  /// `C_p^{-1}` of a state as a symmetric 3 x 3 matrix.
  static Mat<3> plastic_metric(const State& s) noexcept {
    const auto& c = s.Cp_inv;
    Mat<3> M;
    M << c[0], c[3], c[5], c[3], c[1], c[4], c[5], c[4], c[2];
    return M;
  }
  /// Store the symmetric part of `M` as `C_p^{-1}`.
  static void set_plastic_metric(State& s, const Mat<3>& M) noexcept {
    s.Cp_inv = {M(0, 0),
                M(1, 1),
                M(2, 2),
                0.5 * (M(0, 1) + M(1, 0)),
                0.5 * (M(1, 2) + M(2, 1)),
                0.5 * (M(0, 2) + M(2, 0))};
  }
  /// `det F_p = (det C_p^{-1})^{-1/2}`: 1 to round-off for every state this model produces.
  static double plastic_jacobian(const State& s) noexcept {
    return 1.0 / std::sqrt(plastic_metric(s).determinant());
  }
  /// Elastic left Cauchy-Green tensor `b_e = F C_p^{-1} F^T` of a state at `F`.
  static Mat<3> elastic_left_cauchy_green(const Mat<3>& F, const State& s) noexcept {
    return F * plastic_metric(s) * F.transpose();
  }

  /// The state as `history_size` doubles (C_p^{-1} components, then eps_p), for interpolation.
  static std::array<double, history_size> pack(const State& s) noexcept {
    const auto& c = s.Cp_inv;
    return {c[0], c[1], c[2], c[3], c[4], c[5], s.eps_p};
  }
  /// The state as seen at the deformation `F`, for a transfer between discretisations whose
  /// displacement fields differ (DESIGN 8; with unpack_spatial the meld::SpatialHistoryTransfer
  /// hook): the spatial elastic log strain
  /// `eps_e = 1/2 ln b_e`, `b_e = F C_p^{-1} F^T` (components xx, yy, zz, xy, yz, xz), which fixes
  /// the Kirchhoff stress, then `eps_p`. NaNs if `F` or the state is not admissible.
  std::array<double, history_size> pack_spatial(const Mat<3>& F, const State& s) const noexcept {
    Mat<3> n;
    Vec<3> eps;
    if (detail::principal_log_strain(F, plastic_metric(s), n, eps) != MaterialStatus::ok) {
      std::array<double, history_size> bad;
      bad.fill(std::nan(""));
      return bad;
    }
    const Mat<3> E = n * eps.asDiagonal() * n.transpose();
    return {E(0, 0), E(1, 1), E(2, 2), E(0, 1), E(1, 2), E(0, 2), s.eps_p};
  }
  /// Inverse of pack_spatial at the deformation `F` of the new point: the deviatoric elastic
  /// strain (so the deviatoric stress) is kept, the volumetric part becomes `ln det F`
  /// (plastic flow is isochoric, `det C_p^{-1} = 1`). Follow it by project_to_yield_surface after an
  /// interpolation, which may have overshot the yield surface.
  MaterialStatus unpack_spatial(const Mat<3>& F, const std::array<double, history_size>& v,
                                State& s) const noexcept {
    double J = 0.0;
    if (const MaterialStatus st = detail::check_deformation(F, J); st != MaterialStatus::ok) return st;
    for (const double x : v)
      if (!std::isfinite(x)) return MaterialStatus::invalid_input;
    Mat<3> E;
    E << v[0], v[3], v[5], v[3], v[1], v[4], v[5], v[4], v[2];
    E.diagonal().array() += (std::log(J) - E.trace()) / 3.0;
    const SymEig3 e = sym_eig3(E);
    State t;
    t.eps_p = std::max(v[6], 0.0);
    if (!store_metric(F.inverse() * e.vectors, e.values, t)) return MaterialStatus::return_mapping_failed;
    s = t;
    return MaterialStatus::ok;
  }
  /// Inverse of pack; follow it by project_to_yield_surface after an interpolation.
  static State unpack(const std::array<double, history_size>& v) noexcept {
    State s;
    for (int i = 0; i < 6; ++i) s.Cp_inv[static_cast<std::size_t>(i)] = v[static_cast<std::size_t>(i)];
    s.eps_p = v[6];
    return s;
  }

 private:
  static constexpr double sqrt_2_3 = 0.81649658092772603273;  // sqrt(2/3)

  static bool state_finite(const State& s) noexcept {
    for (const double c : s.Cp_inv)
      if (!std::isfinite(c)) return false;
    return std::isfinite(s.eps_p);
  }
  static bool state_valid(const State& s) noexcept { return state_finite(s) && s.eps_p >= 0.0; }

  // C_p^{-1} = g diag(exp(2 eps_e)) g^T with g_A = F^{-1} n_A, re-normalised to det 1 (the return
  // is deviatoric, so the determinant is 1 up to round-off; normalising keeps it from drifting).
  static bool store_metric(const Mat<3>& g, const Vec<3>& eps_e, State& s) noexcept {
    const Vec<3> be = (2.0 * eps_e).array().exp();
    Mat<3> M = g * be.asDiagonal() * g.transpose();
    const double det = M.determinant();
    if (!(det > 0.0) || !std::isfinite(det)) return false;
    M /= std::cbrt(det);
    set_plastic_metric(s, M);
    return true;
  }

  Params p_;
  detail::ElasticModuli m_;
};

}  // namespace meld
