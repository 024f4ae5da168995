#pragma once
/// @file
/// Incremental energy-norm error of a converged step and the marking of DESIGN.md section 7:
/// per FE element (Zienkiewicz-Zhu recovery) or EFG cell (Chung-Belytschko projection)
/// @f[ \|e_e\|^2 = \int_{\Omega_e} (\tau^p - \tau^h) : (\Delta\varepsilon^p - \Delta\varepsilon^h)\, dV,
/// \qquad
///     \|U_e\|^2 = \int_{\Omega_e} \tau^h : \Delta\varepsilon^h\, dV, @f]
/// `eta = 100 ||e|| / ||U||`, permissible error `e_bar = (eta_bar / 100) (||U||^2 / m)^{1/2}`, and
/// a cell is marked when `||e_e|| > e_bar` while `eta > eta_bar`.

#include <meld/adapt/chung_belytschko.hpp>
#include <meld/adapt/zz_spr.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <cmath>
#include <span>
#include <vector>

namespace meld {

/// Error-estimation and marking constants.
struct ErrorParams {
  double eta_bar = 25.0;  ///< permissible global relative error, percent
  double dmax_p = 1.1;    ///< support factor of the Chung-Belytschko projection
  ZzParams zz{};          ///< patch-recovery options
  PointFitParams fit{};   ///< MLS fits of nodal values in the EFG zone
};

/// The estimate of one step.
struct ErrorEstimate {
  Eigen::VectorXd error2;   ///< `||e_e||^2` per cell
  Eigen::VectorXd energy2;  ///< `||U_e||^2` per cell
  double error = 0.0;       ///< `||e||`
  double energy = 0.0;      ///< `||U||`
  double eta = 0.0;         ///< `100 ||e|| / ||U||`, percent
  double e_bar = 0.0;       ///< permissible error per cell
  /// cells with `||e_e|| > e_bar` (empty unless `eta > eta_bar`), the largest `||e_e||` first (ties
  /// by index): the order in which a node budget (RefinementLimits::max_nodes) is spent
  std::vector<Index> marked;
  ProjectionReport projection;
  /// `||e_e|| / e_bar` of cell e.
  double ratio(Index e) const { return e_bar > 0.0 ? std::sqrt(std::max(error2[e], 0.0)) / e_bar : 0.0; }
};

/// Symmetric tensors as 6 components `(xx, yy, zz, xy, yz, xz)`.
inline Eigen::Matrix<double, 6, 1> symmetric_components(const Mat<3>& S) {
  Eigen::Matrix<double, 6, 1> v;
  v << S(0, 0), S(1, 1), S(2, 2), 0.5 * (S(0, 1) + S(1, 0)), 0.5 * (S(1, 2) + S(2, 1)),
      0.5 * (S(0, 2) + S(2, 0));
  return v;
}

/// `A : B` of two symmetric tensors in the components of symmetric_components.
template <class A, class B>
double double_contraction6(const A& a, const B& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + 2.0 * (a[3] * b[3] + a[4] * b[4] + a[5] * b[5]);
}

/// Estimate the incremental error of a step from the Kirchhoff stress `tau` and the incremental
/// logarithmic strain `deps` at every integration point (`points.size() x 6` each, components of
/// meld::symmetric_components), and mark.
/// @param is_efg one flag per cell (1: EFG background cell, 0: FE element)
/// @param zone the EFG zone (its spacing and supports; may be empty)
/// @param comm a distributed discretisation (`points`, `tau`, `deps`: this process's cells', the
///        other processes of `comm` calling with theirs): collective; the recovery and the
///        projection use every process's points, and every process gets the one-process estimate
template <int Dim, ShapeFunctionFamily Family>
ErrorEstimate estimate_error(const Mesh<Dim>& mesh, std::span<const char> is_efg, const EfgZone<Dim>& zone,
                             const Family& family, const PointTable<Dim>& points, const Eigen::MatrixXd& tau,
                             const Eigen::MatrixXd& deps, const ErrorParams& params = {},
                             const AnyCollective* comm = nullptr) {
  MELD_ASSERT(
      tau.rows() == points.size() && deps.rows() == points.size() && tau.cols() == 6 && deps.cols() == 6,
      "estimate_error: tau and deps are points x 6");
  if (!(params.eta_bar > 0.0)) raise("error estimation: eta_bar must be positive, got ", params.eta_bar);
  const Index nc = mesh.num_cells();
  // Both fields in one fit: 12 columns.
  Eigen::MatrixXd h(points.size(), 12);
  h << tau, deps;
  std::vector<char> is_fe(is_efg.begin(), is_efg.end());
  bool any_fe = false, any_efg = false;
  for (auto& f : is_fe) {
    f = !f;
    any_fe = any_fe || f;
    any_efg = any_efg || !f;
  }
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(points.size(), 12);
  // (any_fe and any_efg are of the whole layout: the same on every process.)
  if (any_fe) p += zz_project<Dim>(points, is_fe, zz_recover<Dim>(mesh, is_fe, points, h, params.zz, comm));
  ErrorEstimate est;
  if (any_efg)
    p += cb_project<Dim>(zone, family, points, is_efg, h, params.dmax_p, &est.projection, params.fit, comm);
  est.error2 = Eigen::VectorXd::Zero(nc);
  est.energy2 = Eigen::VectorXd::Zero(nc);
  for (Index q = 0; q < points.size(); ++q) {
    const double w = points.weight[static_cast<std::size_t>(q)];
    const Index c = points.cell[static_cast<std::size_t>(q)];
    const Eigen::Matrix<double, 12, 1> d = (p.row(q) - h.row(q)).transpose();
    est.error2[c] += w * double_contraction6(d.head<6>(), d.tail<6>());
    est.energy2[c] += w * double_contraction6(tau.row(q), deps.row(q));
  }
  if (comm) {  // each cell's points are one process's: the sums are that process's, exactly
    comm->sum(std::span<double>(est.error2.data(), static_cast<std::size_t>(nc)));
    comm->sum(std::span<double>(est.energy2.data(), static_cast<std::size_t>(nc)));
  }
  // Each contribution is a product of two differences, not a square: round-off (or a projection
  // that crosses over) can make it slightly negative, and a negative energy of a step (unloading) has
  // its magnitude as size.
  const double e2 = est.error2.cwiseMax(0.0).sum(), u2 = std::abs(est.energy2.sum());
  est.error = std::sqrt(e2);
  est.energy = std::sqrt(u2);
  est.eta = u2 > 0.0 ? 100.0 * est.error / est.energy : 0.0;
  est.e_bar = params.eta_bar / 100.0 * std::sqrt(u2 / static_cast<double>(std::max<Index>(nc, 1)));
  if (est.eta > params.eta_bar)
    for (Index c = 0; c < nc; ++c)
      if (est.ratio(c) > 1.0) est.marked.push_back(c);
  std::stable_sort(est.marked.begin(), est.marked.end(),
                   [&](Index a, Index b) { return est.error2[a] > est.error2[b]; });
  return est;
}

}  // namespace meld
