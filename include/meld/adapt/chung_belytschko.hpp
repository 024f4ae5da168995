#pragma once
/// @file
/// The Chung-Belytschko projection of the EFG zone (Chung & Belytschko 1998; DESIGN.md section 7):
/// the projected field is the meshfree approximation, with the smaller support `d_max^p`, of
/// nodal values of the computed field. The computed stress and strain increments live at
/// integration points (they are path dependent), so the nodal values are linear MLS fits of the
/// integration-point values around each node (meld::PointCloudFit, the machinery of the history
/// transfer).

#include <meld/adapt/transfer.hpp>
#include <meld/approx/support.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/parallel_errors.hpp>
#include <meld/efg/efg_zone.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace meld {

/// What a projection did (diagnostics).
struct ProjectionReport {
  Index points = 0;          ///< EFG integration points projected
  Index wider_support = 0;   ///< points where the `d_max^p` support failed and the analysis one was used
  Index nearest_values = 0;  ///< nodes whose MLS fit was singular (nearest point's value used)
};

namespace detail {

/// The EFG points of every process of `comm` (`Xs`, `vs`: this process's, the points `efg` of
/// `points`, on entry; every process's on return), in the order of a one-process table: by cell,
/// each cell's points in their order (a cell's points are one process's). Collective.
template <int Dim>
void gather_efg_points(const AnyCollective& comm, const PointTable<Dim>& points,
                       const std::vector<Index>& efg, PointMatrix<Dim>& Xs, Eigen::MatrixXd& vs) {
  const Eigen::Index m = vs.cols(), per = 1 + Dim + m;
  std::vector<double> mine(efg.size() * static_cast<std::size_t>(per));
  for (std::size_t i = 0; i < efg.size(); ++i) {
    double* r = mine.data() + i * static_cast<std::size_t>(per);
    r[0] = static_cast<double>(points.cell[static_cast<std::size_t>(efg[i])]);
    for (int k = 0; k < Dim; ++k) r[1 + k] = Xs(k, static_cast<Index>(i));
    for (Eigen::Index j = 0; j < m; ++j) r[1 + Dim + j] = vs(static_cast<Index>(i), j);
  }
  const std::vector<double> all = comm.all_gather(std::move(mine));
  const auto n = static_cast<Index>(all.size() / static_cast<std::size_t>(per));
  std::vector<Index> order(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
  std::stable_sort(order.begin(), order.end(), [&](Index a, Index b) {
    return all[static_cast<std::size_t>(a * per)] < all[static_cast<std::size_t>(b * per)];
  });
  Xs.resize(Dim, n);
  vs.resize(n, m);
  for (Index i = 0; i < n; ++i) {
    const double* r = all.data() + static_cast<std::size_t>(order[static_cast<std::size_t>(i)] * per);
    for (int k = 0; k < Dim; ++k) Xs(k, i) = r[1 + k];
    for (Eigen::Index j = 0; j < m; ++j) vs(i, j) = r[1 + Dim + j];
  }
}

}  // namespace detail

/// Chung-Belytschko projection of the fields `values` (`points.size() x m`, row q the m components
/// at point q) over the EFG points of `points` (those whose cell has `is_efg[cell]` set).
///
/// @f[ v^p(x) = \sum_I N^p_I(x)\, v_I, \qquad v_I = \text{MLS fit at } X_I \text{ of } v^h(x_q) @f]
///
/// with `N^p` the family's shape functions over the EFG nodes with radii `dmax_p h_I` (h the
/// zone's Voronoi spacing). Where the smaller support does not give a valid evaluation (a point
/// outside the convex hull of its `d_max^p` support, next to a boundary), the zone's analysis
/// support is used instead and counted in the report.
///
/// With `comm` (a distributed discretisation: `points` holds this process's cells' points, and the
/// other processes of `comm` call with theirs): collective; the nodal values are fitted to the EFG
/// points of every process, gathered in the order of a one-process table (by cell), so they are a
/// one-process run's, and the report counts every process's points.
/// @return `points.size() x m`, the projected values at the EFG points (other rows zero).
template <int Dim, ShapeFunctionFamily Family>
Eigen::MatrixXd cb_project(const EfgZone<Dim>& zone, const Family& family, const PointTable<Dim>& points,
                           std::span<const char> is_efg, const Eigen::MatrixXd& values, double dmax_p = 1.1,
                           ProjectionReport* report = nullptr, PointFitParams fit_params = {},
                           const AnyCollective* comm = nullptr) {
  MELD_ASSERT(values.rows() == points.size(), "cb_project: one row of values per integration point");
  if (!(dmax_p > 0.0)) raise("Chung-Belytschko projection: d_max^p must be positive, got ", dmax_p);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(points.size(), values.cols());
  ProjectionReport rep;
  if (zone.empty()) {
    if (report) *report = rep;
    return out;
  }
  std::vector<Index> efg_points;
  for (Index q = 0; q < points.size(); ++q)
    if (is_efg[static_cast<std::size_t>(points.cell[static_cast<std::size_t>(q)])]) efg_points.push_back(q);
  rep.points = static_cast<Index>(efg_points.size());
  PointMatrix<Dim> Xs(Dim, static_cast<Index>(efg_points.size()));
  Eigen::MatrixXd vs(static_cast<Index>(efg_points.size()), values.cols());
  for (std::size_t i = 0; i < efg_points.size(); ++i) {
    Xs.col(static_cast<Index>(i)) = points.X[static_cast<std::size_t>(efg_points[i])];
    vs.row(static_cast<Index>(i)) = values.row(efg_points[i]);
  }
  if (comm) detail::gather_efg_points(*comm, points, efg_points, Xs, vs);
  if (Xs.cols() == 0) {
    if (report) *report = rep;
    return out;
  }
  // Nodal values (zone-local numbering) by MLS from the integration points.
  const PointCloudFit<Dim> fit(std::move(Xs), fit_params);
  std::vector<FitKind> kinds;
  const Eigen::MatrixXd nodal = fit.fit_all(zone.tree().points(), vs, &kinds);
  for (const FitKind k : kinds) rep.nearest_values += k == FitKind::nearest;
  const SupportSearch<Dim> projection(zone.tree(), dmax_p * zone.spacing());
  const auto n = static_cast<std::int64_t>(efg_points.size());
  Index wider = 0;
  ParallelErrors errors;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel reduction(+ : wider)
#endif
  {
    std::optional<Support<Dim>> s;
    std::optional<ShapeValues<Dim>> v;
    errors.run(ParallelErrors::setup, [&] {
      s.emplace();
      v.emplace();
    });
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 64)
#endif
    for (std::int64_t i = 0; i < n; ++i) {
      errors.run(i, [&] {
        const Index q = efg_points[static_cast<std::size_t>(i)];
        const Vec<Dim>& x = points.X[static_cast<std::size_t>(q)];
        projection.query(x, *s);
        if (family.evaluate_values(x, s->X(), s->d(), *v) != ShapeStatus::converged) {
          ++wider;
          zone.supports().query(x, *s);
          // The analysis support is valid here: the point's own table was built with it.
          if (family.evaluate_values(x, s->X(), s->d(), *v) != ShapeStatus::converged) {
            out.row(q) = values.row(q);  // no projection possible: contributes no error
            return;
          }
        }
        // s.nodes are zone-local indices (SupportSearch numbering), as the nodal values are.
        for (int a = 0; a < s->n; ++a)
          out.row(q) += v->N()[a] * nodal.row(s->nodes[static_cast<std::size_t>(a)]);
      });
    }
  }
  errors.rethrow();
  rep.wider_support = wider;
  if (comm) {
    std::array<double, 2> counts{static_cast<double>(rep.points), static_cast<double>(rep.wider_support)};
    comm->sum(counts);
    rep.points = static_cast<Index>(std::llround(counts[0]));
    rep.wider_support = static_cast<Index>(std::llround(counts[1]));
  }
  if (report) *report = rep;
  return out;
}

}  // namespace meld
