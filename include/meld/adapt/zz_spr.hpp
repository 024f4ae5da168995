#pragma once
/// @file
/// Zienkiewicz-Zhu superconvergent patch recovery (SPR) in the FE zone (Zienkiewicz & Zhu 1992;
/// DESIGN.md section 7): nodal values of fields known at the FE integration points, and their
/// interpolation with each element's own shape functions.

#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/error.hpp>
#include <meld/core/parallel_errors.hpp>
#include <meld/core/types.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/mesh/mesh.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <vector>

namespace meld {

/// Polynomial basis of the patch fits, in coordinates shifted to the patch's node.
enum class ZzBasis : int {
  linear,       ///< complete linear: `1, x, y (, z)`, Dim + 1 terms (the default)
  multilinear,  ///< the terms of quad4 / hex8: `1, x, y, xy` (2D), `1, x, y, z, xy, yz, zx, xyz` (3D);
                ///< for tensor-product cells only (meld::TensorProductCell)
};

/// Options of meld::zz_recover.
struct ZzParams {
  /// Fit basis. The complete linear basis is the default: with 2 x 2 (x 2) Gauss points its
  /// effectivity index on smooth solutions is as close to 1 as the multilinear one on fine meshes
  /// and closer on coarse ones (tests/adapt/test_zz_spr.cpp, linear / multilinear: 0.97 / 0.93 on
  /// 4 x 4 quads, 1.09 / 0.86 on 3^3 hexes, 0.99 / 0.99 on 32^2 quads, 0.97 / 0.96 on 12^3 hexes);
  /// a patch needs 4 points instead of 8 in 3D (fewer boundary patches fall back to an average);
  /// and the fit costs about a quarter of the multilinear one in 3D.
  ZzBasis basis = ZzBasis::linear;
  /// A patch's normal matrix is accepted when every pivot of its Cholesky factorisation with
  /// diagonal pivoting exceeds this fraction of its largest diagonal entry (about its reciprocal
  /// condition number); otherwise the fit falls back to fewer terms. Coordinates are scaled to [-1, 1] per
  /// axis first.
  double rank_tolerance = 1e-10;
};

/// How a node's recovered value was obtained.
enum class ZzSource : char {
  none,        ///< not a corner of an FE element: no value
  patch,       ///< interior node of the FE zone: the fit over its own patch, evaluated at the node
  neighbours,  ///< boundary node: the mean of the fits of the interior nodes whose patches contain it
  own_patch,   ///< boundary node in no interior node's patch: the fit over its own patch
  average,     ///< a patch too small or degenerate for more than a constant: the mean of its point values
};

/// Result of meld::zz_recover.
struct ZzRecovery {
  Eigen::MatrixXd nodal;         ///< `num_nodes x k`; rows of nodes that are not valid are zero
  std::vector<char> valid;       ///< per node: 1 if the row of `nodal` holds a recovered value
  std::vector<ZzSource> source;  ///< per node: how the value was obtained
  Index reduced_fits = 0;        ///< patch fits that used fewer terms than the requested basis

  /// Number of nodes whose value came from `s`.
  Index count(ZzSource s) const { return static_cast<Index>(std::count(source.begin(), source.end(), s)); }
};

namespace detail {

/// Node / cell / point adjacency of the FE zone, in compressed rows, and its boundary.
struct ZzTopology {
  std::vector<Index> node_cell_offset, node_cell;    ///< node -> incident FE cells (ascending)
  std::vector<Index> cell_point_offset, cell_point;  ///< cell -> its points (empty for non-FE cells)
  std::vector<char> boundary;  ///< per node: on a face of the FE zone that is not shared by two FE cells

  std::span<const Index> cells_of(Index n) const {
    const auto b = static_cast<std::size_t>(node_cell_offset[static_cast<std::size_t>(n)]);
    const auto e = static_cast<std::size_t>(node_cell_offset[static_cast<std::size_t>(n) + 1]);
    return {node_cell.data() + b, e - b};
  }
  std::span<const Index> points_of(Index c) const {
    const auto b = static_cast<std::size_t>(cell_point_offset[static_cast<std::size_t>(c)]);
    const auto e = static_cast<std::size_t>(cell_point_offset[static_cast<std::size_t>(c) + 1]);
    return {cell_point.data() + b, e - b};
  }
};

/// Counting sort of `key[i]` (in [0, n)) into compressed rows: `offset` (n + 1) and the ids `i` in
/// ascending order within each row.
template <class KeyOf>
void zz_compress(Index n, Index count, KeyOf key_of, std::vector<Index>& offset, std::vector<Index>& ids) {
  offset.assign(static_cast<std::size_t>(n) + 1, 0);
  for (Index i = 0; i < count; ++i)
    if (const Index k = key_of(i); k >= 0) ++offset[static_cast<std::size_t>(k) + 1];
  for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) offset[k + 1] += offset[k];
  ids.resize(static_cast<std::size_t>(offset.back()));
  std::vector<Index> next(offset.begin(), offset.end() - 1);
  for (Index i = 0; i < count; ++i)
    if (const Index k = key_of(i); k >= 0)
      ids[static_cast<std::size_t>(next[static_cast<std::size_t>(k)]++)] = i;
}

template <int Dim, ReferenceCell Cell>
ZzTopology zz_topology(const Mesh<Dim, Cell>& mesh, std::span<const char> is_fe,
                       const PointTable<Dim>& points) {
  constexpr int nv = Cell::num_corners, nf = Cell::num_faces, nfv = Cell::Face::num_corners;
  const Index nn = mesh.num_nodes(), nc = mesh.num_cells();
  const auto fe = [&](Index c) { return is_fe[static_cast<std::size_t>(c)] != 0; };
  ZzTopology t;
  // node -> cells: one entry per (FE cell, corner), keyed by the corner's node.
  zz_compress(
      nn, nc * nv,
      [&](Index i) {
        const Index c = i / nv;
        return fe(c) ? mesh.cells[static_cast<std::size_t>(c)][static_cast<std::size_t>(i % nv)] : Index(-1);
      },
      t.node_cell_offset, t.node_cell);
  for (auto& i : t.node_cell) i /= nv;
  zz_compress(
      nc, points.size(),
      [&](Index q) {
        const Index c = points.cell[static_cast<std::size_t>(q)];
        MELD_ASSERT(c >= 0 && c < nc, "zz_recover: a point's cell is not a cell of the mesh");
        return fe(c) ? c : Index(-1);
      },
      t.cell_point_offset, t.cell_point);

  // A face of an FE cell is interior when another FE cell has all its corners: look only among the
  // cells of its first corner.
  std::vector<char> shared(static_cast<std::size_t>(nc * nf), 0);
  const auto nc64 = static_cast<std::int64_t>(nc);
  ParallelErrors errors;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(static)
#endif
  for (std::int64_t c = 0; c < nc64; ++c) {
    errors.run(c, [&] {
      if (!fe(c)) return;
      const auto& cn = mesh.cells[static_cast<std::size_t>(c)];
      for (int f = 0; f < nf; ++f) {
        const auto fc = Cell::face_corners(f);
        for (Index d : t.cells_of(cn[static_cast<std::size_t>(fc[0])])) {
          if (d == c) continue;
          const auto& dn = mesh.cells[static_cast<std::size_t>(d)];
          bool all = true;
          for (int a = 1; a < nfv && all; ++a)
            all = std::find(dn.begin(), dn.end(),
                            cn[static_cast<std::size_t>(fc[static_cast<std::size_t>(a)])]) != dn.end();
          if (all) {
            shared[static_cast<std::size_t>(c * nf + f)] = 1;
            break;
          }
        }
      }
    });
  }
  errors.rethrow();
  t.boundary.assign(static_cast<std::size_t>(nn), 0);
  for (Index c = 0; c < nc; ++c) {
    if (!fe(c)) continue;
    for (int f = 0; f < nf; ++f)
      if (!shared[static_cast<std::size_t>(c * nf + f)])
        for (int a : Cell::face_corners(f))
          t.boundary[static_cast<std::size_t>(
              mesh.cells[static_cast<std::size_t>(c)][static_cast<std::size_t>(a)])] = 1;
  }
  return t;
}

/// The basis terms as sets of axes (bit k: a factor x_k): `1, x, y (, z)`, then the cross terms
/// `xy (, yz, zx, xyz)`. The linear basis is the first Dim + 1 terms, so fits with fewer terms use
/// leading blocks.
template <int Dim>
constexpr std::array<int, 1 << Dim> zz_term_axes() {
  if constexpr (Dim == 2)
    return {0, 1, 2, 3};
  else
    return {0, 1, 2, 4, 3, 6, 5, 7};
}

/// Basis terms at `x`: `p_i = prod_{k in axes_i} x_k`.
template <int Dim, int Terms>
Eigen::Matrix<double, Terms, 1> zz_basis(const Vec<Dim>& x) {
  static_assert(Terms == Dim + 1 || Terms == 1 << Dim);
  constexpr auto axes = zz_term_axes<Dim>();
  Eigen::Matrix<double, Terms, 1> p;
  for (int i = 0; i < Terms; ++i) {
    double v = 1.0;
    for (int k = 0; k < Dim; ++k)
      if (axes[static_cast<std::size_t>(i)] >> k & 1) v *= x[k];
    p[i] = v;
  }
  return p;
}

/// The change of variables between a cell's frame and a patch's: with `x = s .* (d + e)`,
/// `p(x) = T p(d)`, where `T_ij = (prod_{k in S_i} s_k) prod_{k in S_i \ S_j} e_k` if `S_j` is a
/// subset of `S_i` (else 0) and `S_i` are the axes of term i. Lower triangular.
template <int Dim, int Terms>
Eigen::Matrix<double, Terms, Terms> zz_shift(const Vec<Dim>& s, const Vec<Dim>& e) {
  constexpr auto axes = zz_term_axes<Dim>();
  Eigen::Matrix<double, Terms, Terms> T;
  for (int i = 0; i < Terms; ++i) {
    const int S = axes[static_cast<std::size_t>(i)];
    double scale = 1.0;
    for (int k = 0; k < Dim; ++k)
      if (S >> k & 1) scale *= s[k];
    for (int j = 0; j < Terms; ++j) {
      const int R = axes[static_cast<std::size_t>(j)];
      if (R & ~S) {
        T(i, j) = 0.0;
        continue;
      }
      double v = scale;
      for (int k = 0; k < Dim; ++k)
        if ((S & ~R) >> k & 1) v *= e[k];
      T(i, j) = v;
    }
  }
  return T;
}

/// Moments of the points of every FE cell in the cell's own frame (`d = X - origin`), computed once
/// per call: each point is read once, whatever the number of patches it belongs to.
template <int Dim, int Terms>
struct ZzCellMoments {
  std::vector<Vec<Dim>> origin, lo, hi;                ///< frame origin and bounding box of the cell's points
  std::vector<Index> count;                            ///< points of the cell
  std::vector<Eigen::Matrix<double, Terms, Terms>> M;  ///< `sum_q p(d_q) p(d_q)^T`
  Eigen::Matrix<double, Terms, Eigen::Dynamic> B;  ///< `sum_q p(d_q) v_q^T`, Terms x k per cell, side by side

  ZzCellMoments(Index nc, Eigen::Index k)
      : origin(static_cast<std::size_t>(nc)),
        lo(static_cast<std::size_t>(nc)),
        hi(static_cast<std::size_t>(nc)),
        count(static_cast<std::size_t>(nc), 0),
        M(static_cast<std::size_t>(nc)),
        B(Terms, nc * k) {}

  void accumulate(Index c, const Vec<Dim>& o, std::span<const Index> pts, const PointTable<Dim>& points,
                  const Eigen::MatrixXd& values) {
    const auto i = static_cast<std::size_t>(c);
    const Eigen::Index k = values.cols();
    auto b = B.middleCols(c * k, k);
    origin[i] = o;
    lo[i] = Vec<Dim>::Constant(std::numeric_limits<double>::infinity());
    hi[i] = -lo[i];
    count[i] = static_cast<Index>(pts.size());
    M[i].setZero();
    b.setZero();
    for (Index q : pts) {
      const Vec<Dim>& X = points.X[static_cast<std::size_t>(q)];
      lo[i] = lo[i].cwiseMin(X);
      hi[i] = hi[i].cwiseMax(X);
      const auto p = zz_basis<Dim, Terms>((X - o).eval());
      M[i].noalias() += p * p.transpose();
      b.noalias() += p.lazyProduct(values.row(static_cast<Eigen::Index>(q)));
    }
  }

  /// The moments of every process's points (a distributed discretisation, whose processes hold
  /// the points of their own cells and have accumulated every FE cell, their own or not): each
  /// cell's points are one process's, so summing the others' zeros gives that process's moments,
  /// exactly. Collective over `comm`.
  void sum_over(const AnyCollective& comm, std::span<const char> is_fe) {
    const auto nc = static_cast<Index>(count.size());
    const Eigen::Index k = B.cols() / std::max<Index>(nc, 1);
    const Eigen::Index per = 1 + 2 * Dim + Terms * Terms + Terms * k;
    Eigen::MatrixXd buf = Eigen::MatrixXd::Zero(per, nc);
    for (Index c = 0; c < nc; ++c) {
      const auto i = static_cast<std::size_t>(c);
      if (!is_fe[i] || count[i] == 0) continue;  // no points here: zeros (no bounding box either)
      auto col = buf.col(c);
      col[0] = static_cast<double>(count[i]);
      col.template segment<Dim>(1) = lo[i];
      col.template segment<Dim>(1 + Dim) = hi[i];
      col.segment(1 + 2 * Dim, Terms * Terms) = Eigen::Map<const Eigen::VectorXd>(M[i].data(), Terms * Terms);
      const Eigen::Matrix<double, Terms, Eigen::Dynamic> b = B.middleCols(c * k, k);
      col.tail(Terms * k) = Eigen::Map<const Eigen::VectorXd>(b.data(), Terms * k);
    }
    comm.sum(std::span<double>(buf.data(), static_cast<std::size_t>(buf.size())));
    for (Index c = 0; c < nc; ++c) {
      const auto i = static_cast<std::size_t>(c);
      if (!is_fe[i]) continue;
      const auto col = buf.col(c);
      count[i] = static_cast<Index>(std::llround(col[0]));
      if (count[i] == 0) continue;  // as accumulated: no points anywhere
      lo[i] = col.template segment<Dim>(1);
      hi[i] = col.template segment<Dim>(1 + Dim);
      M[i] = Eigen::Map<const Eigen::Matrix<double, Terms, Terms>>(
          col.segment(1 + 2 * Dim, Terms * Terms).data());
      B.middleCols(c * k, k) = Eigen::Map<const Eigen::Matrix<double, Terms, Eigen::Dynamic>>(
          col.tail(Terms * k).data(), Terms, k);
    }
  }
};

/// Cholesky factorisation with diagonal pivoting, `P^T M P = L L^T`, of the leading `t x t` block of
/// a small symmetric positive semi-definite matrix. It reveals the rank: the pivots (the largest
/// remaining diagonal of the Schur complement) decrease, and the factorisation stops when one falls
/// to `tolerance` times the largest diagonal of `M` (about its reciprocal condition number).
template <int N>
struct ZzPivotedCholesky {
  Eigen::Matrix<double, N, N> L;
  std::array<int, static_cast<std::size_t>(N)> perm{};
  int t = 0;

  bool factor(const Eigen::Matrix<double, N, N>& M, int size, double tolerance) {
    t = size;
    L = M;
    for (int i = 0; i < t; ++i) perm[static_cast<std::size_t>(i)] = i;
    double biggest = 0.0;
    for (int i = 0; i < t; ++i) biggest = std::max(biggest, L(i, i));
    if (!(biggest > 0.0)) return false;
    for (int j = 0; j < t; ++j) {
      int p = j;
      for (int i = j + 1; i < t; ++i)
        if (L(i, i) > L(p, p)) p = i;
      if (!(L(p, p) > tolerance * biggest)) return false;
      if (p != j) {
        L.row(j).swap(L.row(p));
        L.col(j).swap(L.col(p));
        std::swap(perm[static_cast<std::size_t>(j)], perm[static_cast<std::size_t>(p)]);
      }
      const double d = std::sqrt(L(j, j));
      L(j, j) = d;
      for (int i = j + 1; i < t; ++i) L(i, j) /= d;
      for (int c = j + 1; c < t; ++c)
        for (int i = c; i < t; ++i) {
          L(i, c) -= L(i, j) * L(c, j);
          L(c, i) = L(i, c);
        }
    }
    return true;
  }

  /// The inverse of the leading `t x t` block, padded with zeros to `N x N` (so that `X = Minv B`
  /// needs no dynamic sizes).
  Eigen::Matrix<double, N, N> inverse() const {
    Eigen::Matrix<double, N, N> Z = Eigen::Matrix<double, N, N>::Zero(), X = Z;
    for (int c = 0; c < t; ++c) {  // column c of (L L^T)^{-1}: L y = e_c, L^T z = y
      for (int i = c; i < t; ++i) {
        double v = i == c ? 1.0 : 0.0;
        for (int l = c; l < i; ++l) v -= L(i, l) * Z(l, c);
        Z(i, c) = v / L(i, i);
      }
      for (int i = t - 1; i >= 0; --i) {
        double v = Z(i, c);
        for (int l = i + 1; l < t; ++l) v -= L(l, i) * Z(l, c);
        Z(i, c) = v / L(i, i);
      }
    }
    // M^{-1} = P (L L^T)^{-1} P^T
    for (int i = 0; i < t; ++i)
      for (int j = 0; j < t; ++j)
        X(perm[static_cast<std::size_t>(i)], perm[static_cast<std::size_t>(j)]) = Z(i, j);
    return X;
  }
};

/// Least-squares fit over one patch (one per thread, reused from node to node).
template <int Dim, int Terms>
struct ZzPatchFit {
  Eigen::Matrix<double, Terms, Terms> M;           ///< normal matrix `sum_q p p^T`
  Eigen::Matrix<double, Terms, Eigen::Dynamic> B;  ///< right-hand sides `sum_q p v_q^T`, Terms x k
  Eigen::Matrix<double, Terms, Eigen::Dynamic> a;  ///< coefficients of the fit, Terms x k (unused rows 0)
  Vec<Dim> inv_scale;                              ///< `x = (X - X_node) .* inv_scale`
  ZzPivotedCholesky<Terms> chol;
  double tolerance;

  ZzPatchFit(Eigen::Index k, double tol) : B(Terms, k), a(Terms, k), tolerance(tol) {}

  /// Fit the points of `cells` around `centre`. Tries all terms, then the linear basis, then a
  /// constant (the mean); returns the number of terms used (0: the cells have no points).
  int fit(const ZzCellMoments<Dim, Terms>& mom, std::span<const Index> cells, const Vec<Dim>& centre) {
    Vec<Dim> extent = Vec<Dim>::Zero();
    Index np = 0;
    for (Index c : cells) {
      const auto i = static_cast<std::size_t>(c);
      if (mom.count[i] == 0) continue;
      extent = extent.cwiseMax((mom.lo[i] - centre).cwiseAbs()).cwiseMax((mom.hi[i] - centre).cwiseAbs());
      np += mom.count[i];
    }
    a.setZero();
    if (np == 0) return 0;
    // Per-axis scaling keeps every column O(1) (the fitted space does not change); a direction with
    // no spread gives a zero column, which the rank check then rejects.
    const double big = extent.maxCoeff();
    for (int k = 0; k < Dim; ++k) inv_scale[k] = extent[k] > 1e-12 * big ? 1.0 / extent[k] : 1.0;
    M.setZero();
    B.setZero();
    const Eigen::Index k = B.cols();
    for (Index c : cells) {
      const auto i = static_cast<std::size_t>(c);
      if (mom.count[i] == 0) continue;
      const auto T = zz_shift<Dim, Terms>(inv_scale, (mom.origin[i] - centre).eval());
      // Coefficient-wise products: Eigen would send the 8 x 8 ones to its blocked GEMM.
      const Eigen::Matrix<double, Terms, Terms> TM = T.lazyProduct(mom.M[i]);
      M.noalias() += TM.lazyProduct(T.transpose());
      B.noalias() += T.lazyProduct(mom.B.middleCols(c * k, k));
    }
    int tried = Terms + 1;
    for (int terms : {Terms, Dim + 1, 1}) {
      if (terms >= tried || np < terms) continue;
      tried = terms;
      if (!chol.factor(M, terms, tolerance)) continue;
      a.noalias() = chol.inverse().lazyProduct(B);  // rows past `terms` come out 0
      return terms;
    }
    return 0;  // not reached: a constant fits any non-empty patch
  }
};

template <int Dim, int Terms, ReferenceCell Cell>
ZzRecovery zz_recover_with(const Mesh<Dim, Cell>& mesh, std::span<const char> is_fe,
                           const PointTable<Dim>& points, const Eigen::MatrixXd& values, double tolerance,
                           const AnyCollective* comm) {
  constexpr int nv = Cell::num_corners;
  const Index nn = mesh.num_nodes(), nc = mesh.num_cells();
  const Eigen::Index k = values.cols();
  const ZzTopology t = zz_topology(mesh, is_fe, points);
  ZzCellMoments<Dim, Terms> mom(nc, k);

  // Interior nodes keep their fit (coefficients and scaling) for the boundary nodes around them.
  std::vector<Index> slot(static_cast<std::size_t>(nn), -1);
  Index n_interior = 0;
  for (Index n = 0; n < nn; ++n)
    if (!t.cells_of(n).empty() && !t.boundary[static_cast<std::size_t>(n)])
      slot[static_cast<std::size_t>(n)] = n_interior++;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> coef(n_interior * Terms, k);
  std::vector<Vec<Dim>> inv_scale(static_cast<std::size_t>(n_interior));
  std::vector<int> terms(static_cast<std::size_t>(n_interior), 0);

  ZzRecovery r;
  r.nodal = Eigen::MatrixXd::Zero(nn, k);
  r.valid.assign(static_cast<std::size_t>(nn), 0);
  r.source.assign(static_cast<std::size_t>(nn), ZzSource::none);
  std::vector<char> reduced(static_cast<std::size_t>(nn), 0);
  const auto nn64 = static_cast<std::int64_t>(nn), nc64 = static_cast<std::int64_t>(nc);

  // One record of failures for the three loops, their iterations numbered one after the other
  // (the moments, the interior nodes, the boundary nodes) as a serial run would do them.
  ParallelErrors errors;
  const std::int64_t interior_at = nc64, boundary_at = nc64 + nn64;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(static)
#endif
  for (std::int64_t c = 0; c < nc64; ++c)
    errors.run(c, [&] {
      if (is_fe[static_cast<std::size_t>(c)])
        mom.accumulate(c, mesh.centroid(c), t.points_of(c), points, values);
    });
  // Distributed: the patches need the moments of the cells of every process (collective, so every
  // process takes part, whatever its own loop met).
  if (comm) mom.sum_over(*comm, is_fe);
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel
#endif
  {
    // The thread's workspace (its allocation failing is caught too: the loops then skip).
    std::optional<ZzPatchFit<Dim, Terms>> fit;
    std::vector<Index> near;
    Eigen::Matrix<double, 1, Eigen::Dynamic> sum;
    errors.run(ParallelErrors::setup, [&] {
      fit.emplace(k, tolerance);
      near.reserve(64);
      sum.resize(k);
    });

    // Interior nodes: their own patch.
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 64)
#endif
    for (std::int64_t n = 0; n < nn64; ++n) {
      errors.run(interior_at + n, [&] {
        const Index s = slot[static_cast<std::size_t>(n)];
        if (s < 0) return;
        const int used = fit->fit(mom, t.cells_of(n), mesh.nodes.col(n));
        terms[static_cast<std::size_t>(s)] = used;
        if (used == 0) return;  // FE cells without points
        coef.middleRows(s * Terms, Terms) = fit->a;
        inv_scale[static_cast<std::size_t>(s)] = fit->inv_scale;
        r.nodal.row(n) = fit->a.row(0);  // the fit at its own node: the constant term
        r.valid[static_cast<std::size_t>(n)] = 1;
        r.source[static_cast<std::size_t>(n)] = used > 1 ? ZzSource::patch : ZzSource::average;
        reduced[static_cast<std::size_t>(n)] = used < Terms;
      });
    }

    // Boundary nodes: the fits of the interior patches that contain them, else their own patch.
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 64)
#endif
    for (std::int64_t n = 0; n < nn64; ++n) {
      errors.run(boundary_at + n, [&] {
        if (slot[static_cast<std::size_t>(n)] >= 0 || t.cells_of(n).empty()) return;
        near.clear();
        for (Index c : t.cells_of(n))
          for (int a = 0; a < nv; ++a) {
            const Index m = mesh.cells[static_cast<std::size_t>(c)][static_cast<std::size_t>(a)];
            const Index s = slot[static_cast<std::size_t>(m)];
            if (s >= 0 && terms[static_cast<std::size_t>(s)] > 0) near.push_back(m);
          }
        // Sorted, so the sum runs in the same order whatever the thread count.
        std::sort(near.begin(), near.end());
        near.erase(std::unique(near.begin(), near.end()), near.end());
        const Vec<Dim> X = mesh.nodes.col(n);
        if (!near.empty()) {
          sum.setZero();
          for (Index m : near) {
            const auto s = static_cast<std::size_t>(slot[static_cast<std::size_t>(m)]);
            const auto p = zz_basis<Dim, Terms>(((X - mesh.nodes.col(m)).cwiseProduct(inv_scale[s])).eval());
            sum.noalias() +=
                p.transpose().lazyProduct(coef.middleRows(static_cast<Eigen::Index>(s) * Terms, Terms));
          }
          r.nodal.row(n) = sum / static_cast<double>(near.size());
          r.valid[static_cast<std::size_t>(n)] = 1;
          r.source[static_cast<std::size_t>(n)] = ZzSource::neighbours;
          return;
        }
        const int used = fit->fit(mom, t.cells_of(n), X);
        if (used == 0) return;
        r.nodal.row(n) = fit->a.row(0);
        r.valid[static_cast<std::size_t>(n)] = 1;
        r.source[static_cast<std::size_t>(n)] = used > 1 ? ZzSource::own_patch : ZzSource::average;
        reduced[static_cast<std::size_t>(n)] = used < Terms;
      });
    }
  }
  errors.rethrow();
  r.reduced_fits = static_cast<Index>(std::count(reduced.begin(), reduced.end(), char(1)));
  return r;
}

}  // namespace detail

/// Zienkiewicz-Zhu superconvergent patch recovery (Zienkiewicz & Zhu 1992): nodal values of fields
/// sampled at the FE integration points.
///
/// The FE zone is the union of the cells with `is_fe[c] != 0`; its boundary is made of the faces of
/// FE cells not shared with another FE cell (the outer boundary and any FE/EFG interface). For each
/// node `I` interior to the zone, with patch `P_I` the FE cells sharing it, every component is fitted
/// by least squares over the points of the patch,
/// @f[ v^*_I(x) = p(\bar x)^T a_I, \qquad \bar x_k = (x_k - X_{Ik}) / s_k, \qquad
///     a_I = \arg\min_a \sum_{q \in P_I} \big(p(\bar x_q)^T a - v_q\big)^2, @f]
/// with `s_k` the patch's extent in direction k, and the node gets `v^*_I(X_I)` (ZzSource::patch).
/// A boundary node gets the mean of `v^*_J` at its position over the interior nodes `J` whose
/// patches contain it (ZzSource::neighbours); a boundary node in no interior patch is fitted over its
/// own patch (ZzSource::own_patch). Every fit checks the rank of its normal matrix by a Cholesky
/// factorisation with diagonal pivoting (ZzParams::rank_tolerance) and falls back to the linear basis,
/// then to the mean of the patch's point values (ZzSource::average), so no mesh gives NaN. Fields
/// linear in X are recovered exactly at every node. Parallel over nodes with OpenMP; the result does
/// not depend on the number of threads.
///
/// @tparam Dim 2 or 3
/// @tparam Cell any meld::ReferenceCell; ZzBasis::multilinear needs a meld::TensorProductCell
/// @param mesh the mesh
/// @param is_fe one flag per cell: nonzero for FE elements; only these cells and their points take part
/// @param points the integration-point table; only points whose cell is FE are used
/// @param values `points.size() x k`: row q holds the k components sampled at point q (rows of
///        non-FE points are ignored and may hold anything)
/// @param params basis and rank tolerance (ZzParams; linear basis by default)
/// @param comm a distributed discretisation (`points` holds this process's cells' points, and the
///        other processes of `comm` call with theirs): collective; the patches are fitted to the
///        points of every process, so every process recovers what a one-process run recovers
/// @return `nodal` (`num_nodes x k`, the recovered value at every corner node of an FE element, zero
///         elsewhere), `valid` and `source` per node
template <int Dim, ReferenceCell Cell>
ZzRecovery zz_recover(const Mesh<Dim, Cell>& mesh, std::span<const char> is_fe, const PointTable<Dim>& points,
                      const Eigen::MatrixXd& values, ZzParams params = {},
                      const AnyCollective* comm = nullptr) {
  MELD_ASSERT(static_cast<Index>(is_fe.size()) == mesh.num_cells(),
              "zz_recover: is_fe needs one flag per cell");
  MELD_ASSERT(values.rows() == points.size(), "zz_recover: values needs one row per integration point");
  if (!(params.rank_tolerance > 0.0 && params.rank_tolerance < 1.0))
    raise("zz_recover: rank_tolerance must lie in (0, 1), got ", params.rank_tolerance);
  if (params.basis == ZzBasis::multilinear) {
    if constexpr (TensorProductCell<Cell>)
      return detail::zz_recover_with<Dim, 1 << Dim>(mesh, is_fe, points, values, params.rank_tolerance, comm);
    else
      raise("zz_recover: the multilinear basis is the basis of tensor-product cells, not of ", Cell::name,
            " (use ZzBasis::linear)");
  }
  return detail::zz_recover_with<Dim, Dim + 1>(mesh, is_fe, points, values, params.rank_tolerance, comm);
}

/// The recovered field interpolated with each FE element's own shape functions at its integration
/// points: @f[ v^p(x_q) = \sum_a N_a(x_q)\, v^*_a @f] over the corners `a` of the point's element.
/// @param points the integration-point table given to meld::zz_recover
/// @param is_fe the flags given to meld::zz_recover
/// @param r the recovery
/// @return `points.size() x k`; rows of points whose cell is not FE are zero
template <int Dim>
Eigen::MatrixXd zz_project(const PointTable<Dim>& points, std::span<const char> is_fe, const ZzRecovery& r) {
  const Index n = points.size();
  const Eigen::Index k = r.nodal.cols();
#if defined(MELD_ENABLE_ASSERTS)
  for (Index q = 0; q < n; ++q) {
    const Index c = points.cell[static_cast<std::size_t>(q)];
    MELD_ASSERT(c >= 0 && c < static_cast<Index>(is_fe.size()),
                "zz_project: a point's cell has no is_fe flag");
    if (is_fe[static_cast<std::size_t>(c)])
      for (Index a : points.nodes(q))
        MELD_ASSERT(
            a >= 0 && a < r.nodal.rows() && r.valid[static_cast<std::size_t>(a)],
            "zz_project: an FE point's node has no recovered value (not the recovery of these points?)");
  }
#endif
  // Nodal values one contiguous column per node; each point's row is summed in a small buffer.
  const Eigen::MatrixXd nodal_t = r.nodal.transpose();
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, k);
  const auto n64 = static_cast<std::int64_t>(n);
  ParallelErrors errors;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel
#endif
  {
    Eigen::VectorXd row;
    errors.run(ParallelErrors::setup, [&] { row.resize(k); });
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(static)
#endif
    for (std::int64_t q = 0; q < n64; ++q) {
      errors.run(q, [&] {
        if (!is_fe[static_cast<std::size_t>(points.cell[static_cast<std::size_t>(q)])]) return;
        const auto ids = points.nodes(q);
        const auto N = points.values(q);
        row.setZero();
        for (std::size_t a = 0; a < ids.size(); ++a) {
          const double w = N[static_cast<Eigen::Index>(a)];
          const double* v = nodal_t.data() + ids[a] * k;
          for (Eigen::Index j = 0; j < k; ++j) row[j] += w * v[j];
        }
        out.row(q) = row.transpose();
      });
    }
  }
  errors.rethrow();
  return out;
}

}  // namespace meld
