#pragma once
/// @file
/// Local maximum-entropy (max-ent) shape functions with a prior: Sukumar & Wright (2007), which for a
/// Gaussian prior are the local max-ent (LME) functions of Arroyo & Ortiz (2006). DESIGN.md 3.1;
/// docs/theory.md ("Local maximum-entropy shape functions") derives every formula used here.

#include <meld/approx/detail/consistency.hpp>
#include <meld/approx/detail/weight_packet.hpp>
#include <meld/approx/weight.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/shape_values.hpp>
#include <meld/core/types.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string_view>

// GCC 12 reports "may be used uninitialized" inside its own AVX-512 intrinsics when Eigen's packet
// reductions and exp are inlined here (the _mm256_undefined_pd() of _mm512_extractf64x4_pd; GCC
// PR 105593, fixed in GCC 13). Silenced for this header only.
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ < 13
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#define MELD_MAXENT_POP_DIAGNOSTICS
#endif

namespace meld {

namespace detail::maxent {

// The hot loops run over whole SIMD packets (Eigen's packet size for double: 8 with AVX-512, 4
// with AVX, 2 with SSE2); the work columns are padded with inert entries to a multiple of it.
inline constexpr int lanes = Eigen::internal::packet_traits<double>::size;
using Pack = Eigen::Array<double, lanes, 1>;

inline Pack load(const double* p) { return Eigen::Map<const Pack>(p); }
inline void store(double* p, const Pack& v) { Eigen::Map<Pack>{p} = v; }
constexpr int round_up(int n) { return (n + lanes - 1) / lanes * lanes; }

inline constexpr double inf = std::numeric_limits<double>::infinity();
// Distances below this (in units of the support spacing s) count as zero when deciding whether a
// point lies on a face of the convex hull: such points get the lower-dimensional solution.
inline constexpr double geom_tol = 1e-10;
// H is treated as singular when det H <= singular_ratio * prod(H_ii) (a scale-free test).
inline constexpr double singular_ratio = 1e-13;
inline constexpr double armijo_c = 1e-4;
// Below this predicted decrease (relative to a bound on |log Z|) log Z cannot resolve a line search.
inline constexpr double flat_decrease = 1e-10;
inline constexpr int max_backtracks = 40;
// From this Newton iteration on, a slow solve is checked for a point exactly on a hull face.
inline constexpr int face_check_from = 5;
inline constexpr double runaway = 1e8;
// While |lambda| max_a |y_a| <= this, no exponent can overflow (e^600 ~ 1e260) and the shift by the
// maximum exponent is skipped: one pass over the nodes instead of two.
inline constexpr double no_shift_bound = 600.0;

// Work columns of `stride` doubles carved from ShapeValues' scratch: columns 0-3 from scratch_v
// (n x 4), columns 4.. from scratch_m (Dim x 3n, i.e. 3 Dim columns).
struct Pool {
  double* v;
  double* m;
  int stride;
  double* col(int j) const { return j < 4 ? v + j * stride : m + (j - 4) * stride; }
};

// One max-ent problem in K coordinates (K = Dim, or lower on a hull face), stored column-wise.
template <int K>
struct Level {
  double* y[K];       // y_a = (X_a - x) / s, component by component
  double* w;          // prior w_a; 0 for zero-prior nodes and padding
  double* kappa;      // s grad_x w_a = kappa_a y_a (radial prior), kappa_a >= 0
  double* mask;       // 0 for nodes with w_a > 0, -1e300 for the rest, -inf on the padding
  double* e;          // exponents -lambda.y_a, then exp(-lambda.y_a - shift)
  int n = 0;          // nodes (with zero-prior ones)
  int n_pad = 0;      // n rounded up to whole packets
  double ymax = 0.0;  // max |y_a| over nodes with w_a > 0
  double yall = 0.0;  // max |y_a| over all nodes
};

template <int K>
using VecK = Eigen::Matrix<double, K, 1>;
template <int K>
using MatK = Eigen::Matrix<double, K, K>;

template <int K>
struct Moments {
  double m = 0.0;      // max_a -lambda.y_a over nodes with w_a > 0 (only when shifted, else NaN)
  double shift = 0.0;  // subtracted from the exponents before exp (m, or 0 when that is safe)
  double Z = 0.0;      // sum_a w_a exp(-lambda.y_a - shift)
  VecK<K> r;           // sum_a N_a y_a
  MatK<K> H;           // sum_a N_a y_a y_a^T - r r^T (Hessian of log Z)
  double logZ() const { return shift + std::log(Z); }
};

struct Control {
  double tol;
  int max_iterations;
  bool faces;
  bool* on_face;  // set when the solution is that of a hull face (grad N is then a surface gradient)
};

// Where a level writes its result: N (n entries; may be the level's own e column) and grad N,
// either into K columns G (lower-dimensional levels) or, at the top level, straight into the
// Dim x n block of ShapeValues (dN, column-major, times `scale` = 1/s).
struct Sink {
  double* N;
  double* const* G;
  double* dN = nullptr;
  double scale = 1.0;
  // The top level only: the sums of the consistency check (ConsistencySums) in scaled units, y_a
  // and s grad N_a, taken in the pass that writes N and grad N: sum N, sum N y (K), sum g (K),
  // sum y_i g_j (K x K, column-major).
  double* sums = nullptr;
};

// How accumulate() gets exp(-lambda.y_a - shift): at lambda = 0 it is 1 (no exp at all); direct:
// exponent and exp here, shift = 0; shifted: the exponents are in L.e, with their maximum known.
enum class Exps { zero, direct, shifted };

// Sums over the nodes for moments(): exponent, exp and moments in one pass.
template <int K, Exps Mode>
void accumulate(const Level<K>& L, const VecK<K>& lam, double shift, Moments<K>& mo) {
  constexpr int NS = K * (K + 1) / 2;
  const double* y[K];
  for (int d = 0; d < K; ++d) y[d] = L.y[d];
  const double* const w = L.w;
  double* const e = L.e;
  double ml[K];  // -lambda, as locals: the stores below could alias lam
  for (int d = 0; d < K; ++d) ml[d] = -lam[d];
  const int n_pad = L.n_pad;
  Pack z = Pack::Zero(), s1[K], s2[NS];
  for (auto& p : s1) p.setZero();
  for (auto& p : s2) p.setZero();
  for (int i = 0; i < n_pad; i += lanes) {
    Pack yi[K];
    for (int d = 0; d < K; ++d) yi[d] = load(y[d] + i);
    Pack ex;
    if constexpr (Mode == Exps::zero) {
      ex = Pack::Ones();
    } else if constexpr (Mode == Exps::shifted) {
      // min(., 0) keeps zero-prior and padding entries finite (they are multiplied by w = 0).
      ex = (load(e + i) - shift).min(0.0).exp();
    } else {
      Pack ea = ml[0] * yi[0];
      for (int d = 1; d < K; ++d) ea += ml[d] * yi[d];
      ex = ea.exp();
    }
    store(e + i, ex);
    const Pack q = load(w + i) * ex;
    z += q;
    int k = 0;
    for (int d = 0; d < K; ++d) {
      const Pack t = q * yi[d];
      s1[d] += t;
      for (int b = d; b < K; ++b) s2[k++] += t * yi[b];
    }
  }
  mo.m = Mode == Exps::shifted ? shift : std::numeric_limits<double>::quiet_NaN();
  mo.shift = shift;
  mo.Z = z.sum();
  const double iz = 1.0 / mo.Z;
  for (int d = 0; d < K; ++d) mo.r[d] = s1[d].sum() * iz;
  int k = 0;
  for (int d = 0; d < K; ++d)
    for (int b = d; b < K; ++b) mo.H(d, b) = mo.H(b, d) = s2[k++].sum() * iz - mo.r[d] * mo.r[b];
}

// N, r and H at lambda: n exponentials (none at lambda = 0) and one fused pass for the moments; a
// second pass first, to subtract the largest exponent, only when |lambda| is so large that exp
// could overflow. Leaves exp(-lambda.y_a - shift) in L.e.
template <int K>
void moments(const Level<K>& L, const VecK<K>& lam, Moments<K>& mo) {
  const double ln2 = lam.squaredNorm();
  if (ln2 == 0.0) return accumulate<K, Exps::zero>(L, lam, 0.0, mo);
  if (ln2 * L.yall * L.yall <= no_shift_bound * no_shift_bound)
    return accumulate<K, Exps::direct>(L, lam, 0.0, mo);
  Pack vmax = Pack::Constant(-inf);
  for (int i = 0; i < L.n_pad; i += lanes) {
    Pack ea = -lam[0] * load(L.y[0] + i);
    for (int d = 1; d < K; ++d) ea -= lam[d] * load(L.y[d] + i);
    store(L.e + i, ea);
    vmax = vmax.max(ea + load(L.mask + i));
  }
  accumulate<K, Exps::shifted>(L, lam, vmax.maxCoeff(), mo);
}

// Inverse of a small SPD matrix by its adjugate; false when H is singular to working precision.
template <int K>
bool inverse_spd(const MatK<K>& H, MatK<K>& Hi) {
  if constexpr (K == 1) {
    if (!(H(0, 0) > 0.0) || !std::isfinite(H(0, 0))) return false;
    Hi(0, 0) = 1.0 / H(0, 0);
    return std::isfinite(Hi(0, 0));  // a subnormal H has no representable inverse
  } else if constexpr (K == 2) {
    const double det = H(0, 0) * H(1, 1) - H(0, 1) * H(0, 1);
    if (!(H(0, 0) > 0.0 && H(1, 1) > 0.0 && det > singular_ratio * H(0, 0) * H(1, 1)) || !std::isfinite(det))
      return false;
    const double id = 1.0 / det;
    Hi(0, 0) = H(1, 1) * id;
    Hi(1, 1) = H(0, 0) * id;
    Hi(0, 1) = Hi(1, 0) = -H(0, 1) * id;
    return Hi.allFinite();  // a det in the subnormals passes the ratio test but has no inverse
  } else {
    const double c00 = H(1, 1) * H(2, 2) - H(1, 2) * H(1, 2);
    const double c01 = H(0, 2) * H(1, 2) - H(0, 1) * H(2, 2);
    const double c02 = H(0, 1) * H(1, 2) - H(0, 2) * H(1, 1);
    const double c11 = H(0, 0) * H(2, 2) - H(0, 2) * H(0, 2);
    const double c12 = H(0, 1) * H(0, 2) - H(0, 0) * H(1, 2);
    const double c22 = H(0, 0) * H(1, 1) - H(0, 1) * H(0, 1);
    const double det = H(0, 0) * c00 + H(0, 1) * c01 + H(0, 2) * c02;
    if (!(H(0, 0) > 0.0 && H(1, 1) > 0.0 && H(2, 2) > 0.0 &&
          det > singular_ratio * H(0, 0) * H(1, 1) * H(2, 2)) ||
        !std::isfinite(det))
      return false;
    const double id = 1.0 / det;
    Hi(0, 0) = c00 * id;
    Hi(1, 1) = c11 * id;
    Hi(2, 2) = c22 * id;
    Hi(0, 1) = Hi(1, 0) = c01 * id;
    Hi(0, 2) = Hi(2, 0) = c02 * id;
    Hi(1, 2) = Hi(2, 1) = c12 * id;
    return Hi.allFinite();  // a det in the subnormals passes the ratio test but has no inverse
  }
}

// Direction of the (near-)null space of a PSD matrix of rank K-1: a column of its adjugate.
template <int K>
bool null_direction(const MatK<K>& H, VecK<K>& v) {
  MatK<K> adj;
  if constexpr (K == 1) {
    adj(0, 0) = 1.0;
  } else if constexpr (K == 2) {
    adj << H(1, 1), -H(0, 1), -H(0, 1), H(0, 0);
  } else {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        const int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
        adj(j, i) = H(i1, j1) * H(i2, j2) - H(i1, j2) * H(i2, j1);
      }
  }
  Eigen::Index c;
  const double nc = adj.colwise().norm().maxCoeff(&c);
  if (!(nc > 0.0) || !std::isfinite(nc)) return false;
  v = adj.col(c) / nc;
  return true;
}

template <int K>
VecK<K> node(const Level<K>& L, int a) {
  VecK<K> ya;
  for (int d = 0; d < K; ++d) ya[d] = L.y[d][a];
  return ya;
}

// Result of the hull analysis: x is strictly outside, or on a hull face whose nodes (the face set
// F = {active a : v.y_a <= tau}) span the k columns of U (k = 0: x coincides with the node(s) of F).
enum class Verdict { none, outside, face };

template <int K>
struct Face {
  VecK<K> v;
  double tau = 0.0;
  int k = 0;
  MatK<K> U;
  bool contains(const Level<K>& L, int a) const { return L.w[a] > 0.0 && v.dot(node(L, a)) <= tau; }
};

// Decide from a candidate inward normal v (unit) whether x is outside the hull of the active nodes
// (all strictly on the positive side of the plane through x) or exactly on a face (nodes within tau
// of the plane span a subspace of dimension < K through x, all others strictly on one side).
// The verdicts are verified geometrically, so a poor v only costs a "none".
template <int K>
Verdict analyse(const Level<K>& L, const VecK<K>& v, double tau, bool faces, Face<K>& f) {
  f.v = v;
  f.tau = tau;
  double hmin = inf;
  int n_act = 0, n_face = 0;
  for (int a = 0; a < L.n; ++a) {
    if (!(L.w[a] > 0.0)) continue;
    const double h = v.dot(node(L, a));
    hmin = std::min(hmin, h);
    ++n_act;
    if (h <= tau) ++n_face;
  }
  if (hmin > geom_tol) return Verdict::outside;
  if (!faces || hmin < -tau || n_face == 0 || n_face == n_act) return Verdict::none;
  // Orthonormal basis of span{y_a : a in F} by Gram-Schmidt with largest-residual pivoting.
  int k = 0;
  f.U.setZero();
  for (;;) {
    double best = geom_tol;
    VecK<K> rb = VecK<K>::Zero();
    for (int a = 0; a < L.n; ++a) {
      if (!f.contains(L, a)) continue;
      VecK<K> res = node(L, a);
      for (int j = 0; j < k; ++j) res -= f.U.col(j).dot(res) * f.U.col(j);
      const double rn = res.norm();
      if (rn > best) {
        best = rn;
        rb = res;
      }
    }
    if (best <= geom_tol) break;
    if (k == K - 1) return Verdict::none;  // F spans all K directions: not a face
    f.U.col(k++) = rb / best;
  }
  VecK<K> vp = v;
  for (int j = 0; j < k; ++j) vp -= f.U.col(j).dot(vp) * f.U.col(j);
  if (vp.norm() < 0.5) return Verdict::none;
  vp.normalize();
  for (int a = 0; a < L.n; ++a)
    if (L.w[a] > 0.0 && !f.contains(L, a) && !(vp.dot(node(L, a)) > geom_tol)) return Verdict::none;
  f.k = k;
  return Verdict::face;
}

// Final pass at the converged lambda (|r| <= tol, not exactly 0). With Delta = H^{-1} r:
//   N_a = w_a E_a / Z (1 + Delta.r - Delta.y_a)   (first-order Newton update: sum N y = r - H Delta = 0)
//   s grad N_a = u_a y_a + n_a [ B (y_a - r) - gbar ],  n_a = w_a E_a / Z,  u_a = kappa_a E_a / Z,
//   gbar = sum_b u_b y_b,  A = sum_b u_b y_b y_b^T (symmetric),  B = (I - A + gbar r^T) H^{-1},
// the exact gradient of the functions with sum N (X - x) = r held fixed: sum grad N = 0 and
// sum X (x) grad N = I hold to round-off for any r, and at r = 0 this is DESIGN 3.1's formula.
template <int K, bool Grad>
bool finalize(const Level<K>& L, const Moments<K>& mo, const Sink& out) {
  const double iz = 1.0 / mo.Z;
  MatK<K> Hi;
  if (!inverse_spd<K>(mo.H, Hi)) return false;
  const VecK<K> delta = Hi * mo.r;
  const double c0 = 1.0 + delta.dot(mo.r);
  const auto linearised_step = [&](int i) {  // 1 + Delta.r - Delta.y_a
    Pack corr = Pack::Constant(c0);
    for (int d = 0; d < K; ++d) corr -= delta[d] * load(L.y[d] + i);
    return corr;
  };
  if constexpr (Grad) {
    constexpr int NS = K * (K + 1) / 2;
    Pack gb[K], acc[NS];
    for (auto& p : gb) p.setZero();
    for (auto& p : acc) p.setZero();
    for (int i = 0; i < L.n_pad; i += lanes) {
      const Pack u = load(L.kappa + i) * load(L.e + i);
      Pack y[K];
      for (int d = 0; d < K; ++d) y[d] = load(L.y[d] + i);
      int k = 0;
      for (int d = 0; d < K; ++d) {
        const Pack t = u * y[d];
        gb[d] += t;
        for (int b = d; b < K; ++b) acc[k++] += t * y[b];
      }
    }
    VecK<K> gbar;
    MatK<K> A;
    int k = 0;
    for (int d = 0; d < K; ++d) {
      gbar[d] = gb[d].sum() * iz;
      for (int b = d; b < K; ++b) A(d, b) = A(b, d) = acc[k++].sum() * iz;
    }
    // B H = C must hold to round-off for sum X (x) grad N = I; the adjugate inverse alone leaves an
    // error of eps cond(H), so one step of iterative refinement follows.
    const MatK<K> C = MatK<K>::Identity() - A + gbar * mo.r.transpose();
    MatK<K> B = C * Hi;
    B += (C - B * mo.H) * Hi;
    const VecK<K> c = -gbar - B * mo.r;  // n_a [B y_a + c]
    Pack cs = Pack::Zero(), cl[K], cg[K], cm[K * K];
    for (auto& p : cl) p.setZero();
    for (auto& p : cg) p.setZero();
    for (auto& p : cm) p.setZero();
    for (int i = 0; i < L.n_pad; i += lanes) {
      const Pack ex = load(L.e + i) * iz;
      const Pack N = load(L.w + i) * ex;
      const Pack u = load(L.kappa + i) * ex;
      Pack y[K];
      for (int d = 0; d < K; ++d) y[d] = load(L.y[d] + i);
      Eigen::Matrix<double, lanes, K> g;
      for (int d = 0; d < K; ++d) {
        Pack By = Pack::Constant(c[d]);
        for (int b = 0; b < K; ++b) By += B(d, b) * y[b];
        g.col(d) = (u * y[d] + N * By).matrix();
      }
      if (out.dN) {  // whole packets: ShapeValues' storage holds at least n_pad columns
        Eigen::Map<Eigen::Matrix<double, K, lanes>> block(out.dN + K * i);
        block = g.transpose() * out.scale;
      } else {
        for (int d = 0; d < K; ++d) store(out.G[d] + i, g.col(d).array());
      }
      const Pack Nf = N * linearised_step(i);
      store(out.N + i, Nf);  // after the loads: out.N may be L.e
      cs += Nf;
      for (int d = 0; d < K; ++d) {
        cl[d] += Nf * y[d];
        cg[d] += g.col(d).array();
        for (int b = 0; b < K; ++b) cm[b * K + d] += y[d] * g.col(b).array();
      }
    }
    if (out.sums) {
      out.sums[0] = cs.sum();
      for (int d = 0; d < K; ++d) {
        out.sums[1 + d] = cl[d].sum();
        out.sums[1 + K + d] = cg[d].sum();
      }
      for (int j = 0; j < K * K; ++j) out.sums[1 + 2 * K + j] = cm[j].sum();
    }
  } else {
    Pack cs = Pack::Zero(), cl[K];
    for (auto& p : cl) p.setZero();
    for (int i = 0; i < L.n_pad; i += lanes) {
      const Pack Nf = load(L.w + i) * load(L.e + i) * (iz * linearised_step(i));
      store(out.N + i, Nf);
      cs += Nf;
      for (int d = 0; d < K; ++d) cl[d] += Nf * load(L.y[d] + i);
    }
    if (out.sums) {
      out.sums[0] = cs.sum();
      for (int d = 0; d < K; ++d) out.sums[1 + d] = cl[d].sum();
    }
  }
  return true;
}

template <int K, bool Grad>
ShapeStatus solve(Level<K>& L, const Pool& pool, int idx_col, const Control& ctl, VecK<K>& lam, int& iters,
                  const Sink& out);

// x on a face of dimension k < K: solve the k-dimensional problem of the face nodes (compacted in
// place into the first columns), then spread N (others exactly 0) and the in-face gradient back.
template <int K, int k, bool Grad>
ShapeStatus on_face_k(Level<K>& L, const Face<K>& f, const Pool& pool, int idx_col, const Control& ctl,
                      VecK<K>& lam, int& iters, const Sink& out) {
  const auto U = f.U.template leftCols<k>();
  double* idx = pool.col(idx_col);
  int p = 0;
  double ymax = 0.0;
  // p <= a throughout, so every entry is read before it can be overwritten.
  for (int a = 0; a < L.n; ++a) {
    if (!f.contains(L, a)) continue;
    const VecK<k> z = U.transpose() * node(L, a);
    for (int j = 0; j < k; ++j) L.y[j][p] = z[j];
    L.w[p] = L.w[a];
    L.kappa[p] = L.kappa[a];
    L.mask[p] = 0.0;
    idx[p] = a;
    ymax = std::max(ymax, z.norm());
    ++p;
  }
  Level<k> C;
  for (int j = 0; j < k; ++j) C.y[j] = L.y[j];
  C.w = L.w;
  C.kappa = L.kappa;
  C.mask = L.mask;
  C.e = L.e;
  C.n = p;
  C.n_pad = round_up(p);
  C.ymax = C.yall = ymax;
  for (int a = p; a < C.n_pad; ++a) {
    for (int j = 0; j < k; ++j) C.y[j][a] = 0.0;
    C.w[a] = C.kappa[a] = C.e[a] = 0.0;
    C.mask[a] = -inf;
  }
  VecK<k> lc = U.transpose() * lam;
  const ShapeStatus st = solve<k, Grad>(C, pool, idx_col + 1, ctl, lc, iters, Sink{L.e, out.G});
  if (st != ShapeStatus::converged) return st;
  // Spread from compact position q to node idx[q], descending so that it works in place.
  const auto put = [&](int a, double Na, const VecK<K>& g) {
    out.N[a] = Na;
    if constexpr (Grad)
      for (int d = 0; d < K; ++d) {
        if (out.dN)
          out.dN[K * a + d] = g[d] * out.scale;
        else
          out.G[d][a] = g[d];
      }
  };
  int next = L.n;
  for (int q = p - 1; q >= 0; --q) {
    const int a = static_cast<int>(idx[q]);
    const double Nq = L.e[q];
    VecK<K> g = VecK<K>::Zero();
    if constexpr (Grad) {
      VecK<k> gc;
      for (int j = 0; j < k; ++j) gc[j] = out.G[j][q];
      g = U * gc;
    }
    for (int b = a + 1; b < next; ++b) put(b, 0.0, VecK<K>::Zero());
    put(a, Nq, g);
    next = a;
  }
  for (int b = 0; b < next; ++b) put(b, 0.0, VecK<K>::Zero());
  lam = U * lc;
  return ShapeStatus::converged;
}

template <int K, bool Grad>
ShapeStatus on_face(Level<K>& L, const Face<K>& f, const Pool& pool, int idx_col, const Control& ctl,
                    VecK<K>& lam, int& iters, const Sink& out) {
  if (ctl.on_face) *ctl.on_face = true;
  if (f.k == 0) {  // a hull vertex: N = 1 on the node at x (prior-weighted if several coincide)
    double sw = 0.0;
    for (int a = 0; a < L.n; ++a)
      if (f.contains(L, a)) sw += L.w[a];
    for (int a = 0; a < L.n; ++a) {
      out.N[a] = f.contains(L, a) ? L.w[a] / sw : 0.0;
      if constexpr (Grad)
        for (int d = 0; d < K; ++d) {
          if (out.dN)
            out.dN[K * a + d] = 0.0;
          else
            out.G[d][a] = 0.0;
        }
    }
    lam.setZero();
    return ShapeStatus::converged;
  }
  if constexpr (K >= 2) {
    if (f.k == 1) return on_face_k<K, 1, Grad>(L, f, pool, idx_col, ctl, lam, iters, out);
  }
  if constexpr (K >= 3) {
    if (f.k == 2) return on_face_k<K, 2, Grad>(L, f, pool, idx_col, ctl, lam, iters, out);
  }
  return ShapeStatus::singular;  // unreachable: analyse() returns k < K
}

// Newton on log Z(lambda) with Armijo backtracking while the decrease is resolvable, full steps
// after; writes N and grad N to `out` on success (on a face: the lower-dimensional solution).
template <int K, bool Grad>
ShapeStatus solve(Level<K>& L, const Pool& pool, int idx_col, const Control& ctl, VecK<K>& lam, int& iters,
                  const Sink& out) {
  Moments<K> mo;
  moments<K>(L, lam, mo);
  // Scalar square roots and divisions sit on the critical path of every iteration: norms are
  // compared squared and the step direction is normalised only when the face check needs it.
  VecK<K> step_prev = VecK<K>::Zero();
  bool have_prev = false;
  ShapeStatus fail = ShapeStatus::not_converged;
  Face<K> f;
  const double tol2 = ctl.tol * ctl.tol;
  for (;;) {
    if (!(mo.Z > 0.0) || !std::isfinite(mo.Z) || !(lam.squaredNorm() < runaway * runaway)) {
      fail = ShapeStatus::outside_hull;
      break;
    }
    if (mo.r.squaredNorm() <= tol2) {
      if (finalize<K, Grad>(L, mo, out)) return ShapeStatus::converged;
      fail = ShapeStatus::singular;
      break;
    }
    // Every active node has lambda.y_a > 0: the plane through x normal to lambda separates x from
    // the hull (for x in the hull some node always has lambda.y_a <= 0). m is known once |lambda|
    // is large enough for the shifted exponents, as it must become for a point outside.
    if (mo.m < 0.0 && mo.m < -geom_tol * lam.norm()) return ShapeStatus::outside_hull;
    if (iters >= ctl.max_iterations) {
      fail = ShapeStatus::not_converged;
      break;
    }
    MatK<K> Hi;
    if (!inverse_spd<K>(mo.H, Hi)) {
      fail = ShapeStatus::singular;
      break;
    }
    const VecK<K> delta = Hi * mo.r;
    const double slope = mo.r.dot(delta);
    // A point on a face converges only linearly (lambda runs off along the face normal, to which the
    // step direction converges): check for it once the solve is slow.
    if (ctl.faces && have_prev && iters >= face_check_from) {
      const VecK<K> dir = delta.normalized();
      const double tau = std::clamp(4.0 * (dir - step_prev.normalized()).norm(), 1e-6, 0.25) * L.ymax;
      const Verdict vd = analyse<K>(L, dir, tau, true, f);
      if (vd == Verdict::face) return on_face<K, Grad>(L, f, pool, idx_col, ctl, lam, iters, out);
      if (vd == Verdict::outside) return ShapeStatus::outside_hull;
    }
    step_prev = delta;
    have_prev = true;
    // |log Z| <~ |lambda| max|y| + log n: the decrease is resolvable when slope >> eps |log Z|.
    if (slope > flat_decrease * (1.0 + lam.norm() * L.yall)) {
      const double Z0 = mo.Z, shift0 = mo.shift;
      const VecK<K> lam0 = lam;
      double alpha = 1.0;
      bool accepted = false;
      for (int t = 0; t < max_backtracks; ++t) {
        lam = lam0 + alpha * delta;
        moments<K>(L, lam, mo);  // an accepted trial is the next iterate: no exp is wasted
        // Armijo on log Z through the ratio t = Z(trial) / Z(current): log t <= t - 1, so
        // Z <= Z0 (1 + target) is enough, and the log is needed only when that fails.
        const double target = -armijo_c * alpha * slope;
        if (mo.shift == shift0 && mo.Z <= Z0 * (1.0 + target)) {
          accepted = true;
          break;
        }
        const double log_ratio = std::log(mo.Z / Z0) + (mo.shift - shift0);
        if (log_ratio <= target) {
          accepted = true;
          break;
        }
        // Minimiser of the quadratic through f0, f0' = -slope and f(alpha), kept in [0.1, 0.5] alpha.
        const double curv = log_ratio + alpha * slope;
        double next = 0.5 * alpha;
        if (std::isfinite(curv) && curv > 0.0)
          next = std::clamp(0.5 * slope * alpha * alpha / curv, 0.1 * alpha, 0.5 * alpha);
        alpha = next;
      }
      if (!accepted) {
        lam = lam0;
        fail = ShapeStatus::not_converged;
        break;
      }
    } else {
      lam += delta;
      moments<K>(L, lam, mo);
    }
    ++iters;
  }
  // Failure: tell "outside the hull" and "exactly on a face" from a genuine failure, trying the
  // directions lambda may have run off along.
  VecK<K> cand[4];
  int nc = 0;
  if (fail == ShapeStatus::singular) {
    VecK<K> v;
    if (null_direction<K>(mo.H, v)) {
      cand[nc++] = v;
      cand[nc++] = -v;
    }
  }
  if (have_prev && step_prev.squaredNorm() > 0.0) cand[nc++] = step_prev.normalized();
  if (lam.norm() > 0.0 && std::isfinite(lam.norm())) cand[nc++] = lam.normalized();
  for (int c = 0; c < nc; ++c)
    for (double tau : {1e-6, 1e-3, 1e-1}) {
      const Verdict vd = analyse<K>(L, cand[c], tau * L.ymax, ctl.faces, f);
      if (vd == Verdict::outside) return ShapeStatus::outside_hull;
      if (vd == Verdict::face) return on_face<K, Grad>(L, f, pool, idx_col, ctl, lam, iters, out);
    }
  return fail;
}

}  // namespace detail::maxent

/// Local maximum-entropy shape functions with a prior (Sukumar & Wright 2007; with the unshifted
/// Gaussian prior they are the LME functions of Arroyo & Ortiz 2006). For an evaluation point `x`
/// with support nodes `X_a` and priors @f$ w_a = w(|x - X_a| / d_a) @f$, with
/// @f$ \tilde X_a = X_a - x @f$,
/// @f[ N_a = \frac{w_a e^{-\lambda\cdot\tilde X_a}}{Z}, \quad Z = \sum_b w_b e^{-\lambda\cdot\tilde X_b}, @f]
/// where @f$\lambda@f$ minimises the convex @f$\log Z@f$, i.e. solves
/// @f$ r(\lambda) = \sum_a N_a \tilde X_a = 0 @f$ (linear reproduction). Newton:
/// @f$ \lambda \leftarrow \lambda + H^{-1} r @f$, @f$ H = \sum_a N_a \tilde X_a \tilde X_a^T - r r^T @f$,
/// with Armijo backtracking on @f$\log Z@f$ while the decrease is above round-off. Gradients,
/// from differentiating the constraint (docs/theory.md), with
/// @f$ g_a = \nabla w_a / w_a @f$, @f$ \bar g = \sum_b N_b g_b @f$,
/// @f$ A = \sum_b N_b \tilde X_b \otimes g_b @f$:
/// @f[ \nabla N_a = N_a \left[ g_a - \bar g + (I - A)^T H^{-1} \tilde X_a \right]. @f]
/// @f$ N_a g_a @f$ is formed as @f$ \nabla w_a e^{-\lambda\cdot\tilde X_a}/Z @f$ (no division by w).
///
/// Numerics: coordinates are shifted to `x` and scaled by the support spacing
/// `s` = mean distance from `x` to the nodes with non-zero prior; the largest exponent is subtracted
/// before `exp` whenever an exponent could overflow (never while |lambda s| max|X_a - x| / s <= 600);
/// convergence is `|r| <= tolerance * s`. The values then get one linearised Newton step
/// (no exp) and the gradient is that of the functions with the final small `r` held fixed (it is
/// the formula above at r = 0), so all four consistency conditions hold to round-off. Nodes with
/// zero prior stay in the output with `N_a = 0` and `grad N_a = 0`.
///
/// Points exactly on a face, edge or vertex of the convex hull of the nonzero-prior nodes (within
/// 1e-10 s; `Params::boundary_detection`) get the lower-dimensional max-ent functions of the nodes on
/// that face, all other nodes exactly 0 (weak Kronecker delta; `N = 1` at a hull vertex). There
/// `grad N` holds the surface gradient only: the projection of the one-sided gradient onto the
/// face (its normal part is not computed and is left 0; 0 at a vertex), so
/// `sum X_a (x) grad N_a` is the projector onto the face rather than I; `lambda` is the in-face
/// multiplier (the normal part is infinite in theory). Integration points are interior and never
/// take this path.
///
/// @tparam Dim 2 or 3.
/// @tparam Prior the prior weight (a WeightFunction), CubicSpline by default.
template <int Dim, WeightFunction Prior = CubicSpline>
class MaxEnt {
  static_assert(is_supported_dim<Dim>, "MaxEnt: Dim must be 2 or 3");

 public:
  static constexpr int dim = Dim;
  using Weight = Prior;
  static constexpr std::string_view name = "maxent";

  struct Params {
    typename Prior::Params prior{};  ///< parameters of the prior weight
    double tolerance = 1e-12;        ///< converged when |r| <= tolerance * s (s: spacing, see above)
    int max_iterations = 100;        ///< Newton iterations before not_converged
    bool boundary_detection = true;  ///< points exactly on a hull face/edge/vertex (DESIGN 3.1)
  };

  MaxEnt() : MaxEnt(Params{}) {}
  /// @throws meld::Error for a non-positive tolerance or iteration limit (and whatever the prior's
  /// constructor rejects).
  explicit MaxEnt(Params p) : params_(p), prior_(p.prior) {
    if (!(p.tolerance > 0.0) || !std::isfinite(p.tolerance))
      raise("MaxEnt: tolerance must be positive and finite, got ", p.tolerance);
    if (p.max_iterations < 1) raise("MaxEnt: max_iterations must be at least 1, got ", p.max_iterations);
  }

  const Params& params() const { return params_; }

  /// `N` and `grad N` at `x`, Newton started from `lambda = 0`.
  /// @param x evaluation point.
  /// @param nodes support node positions, `Dim x n` (column a = `X_a`).
  /// @param radii support radii `d_a`, `n`, > 0; prior `w_a = Prior(|x - X_a| / d_a)`.
  /// @param out receives `N()` (n), `dN()` (`Dim x n`, column a = `grad N_a`), `status`,
  ///   `iterations` (Newton steps) and `lambda` (in units of 1/length). Unless converged, `N` and
  ///   `dN` are set to 0.
  /// @return converged, too_few_nodes (fewer than Dim + 1 nodes with non-zero prior), outside_hull
  ///   (x outside the convex hull of those nodes: lambda runs away), singular (coplanar / collinear
  ///   nodes: H singular), not_converged, invalid_input (a non-finite coordinate or radius, a
  ///   radius <= 0: checked before any arithmetic), non_finite or inaccurate (the computed N and
  ///   grad N miss the check of docs/concepts.md#shapefunctionfamily: they are checked, not
  ///   trusted). Never throws (beyond `out` growing its storage, and MELD_ASSERT on misuse: one
  ///   radius per node).
  ShapeStatus evaluate(const Vec<Dim>& x, Eigen::Ref<const PointMatrix<Dim>> nodes,
                       Eigen::Ref<const Eigen::VectorXd> radii, ShapeValues<Dim>& out) const {
    return run<true>(x, nodes, radii, out, nullptr);
  }

  /// As above, Newton started from `lambda0` (warm start, e.g. the `out.lambda` of a neighbouring
  /// integration point; a non-finite `lambda0` means a cold start).
  ShapeStatus evaluate(const Vec<Dim>& x, Eigen::Ref<const PointMatrix<Dim>> nodes,
                       Eigen::Ref<const Eigen::VectorXd> radii, ShapeValues<Dim>& out,
                       const Vec<Dim>& lambda0) const {
    return run<true>(x, nodes, radii, out, &lambda0);
  }

  /// Values only, for postprocessing and displacements at arbitrary points. `out.dN()` is not
  /// written (its contents are lost only when `out` has to grow its storage).
  ShapeStatus evaluate_values(const Vec<Dim>& x, Eigen::Ref<const PointMatrix<Dim>> nodes,
                              Eigen::Ref<const Eigen::VectorXd> radii, ShapeValues<Dim>& out) const {
    return run<false>(x, nodes, radii, out, nullptr);
  }

 private:
  template <bool Grad>
  ShapeStatus run(const Vec<Dim>& x, const Eigen::Ref<const PointMatrix<Dim>>& nodes,
                  const Eigen::Ref<const Eigen::VectorXd>& radii, ShapeValues<Dim>& out,
                  const Vec<Dim>* lambda0) const {
    namespace mx = detail::maxent;
    MELD_ASSERT(radii.size() == nodes.cols(), "MaxEnt::evaluate: one radius per node expected");
    const int n = static_cast<int>(nodes.cols());
    const int n_pad = mx::round_up(n);
    if (out.capacity() < n_pad) out.resize(n_pad);
    out.resize(n);
    out.iterations = 0;
    if (!detail::valid_shape_input<Dim>(x, nodes, radii)) {
      // Before any arithmetic: a NaN must not reach the counting cast below.
      out.N().setZero();
      if constexpr (Grad) out.dN().setZero();
      return out.status = ShapeStatus::invalid_input;
    }
    const mx::Pool pool{out.scratch_v.data(), out.scratch_m.data(), n_pad};
    mx::Level<Dim> L;
    for (int d = 0; d < Dim; ++d) L.y[d] = pool.col(d);
    L.w = pool.col(Dim);
    L.kappa = pool.col(Dim + 1);
    L.mask = pool.col(Dim + 2);
    L.e = pool.col(Dim + 3);
    L.n = n;
    L.n_pad = n_pad;
    double* G[Dim];
    for (int d = 0; d < Dim; ++d) G[d] = pool.col(Dim + 4 + d);

    for (int a = 0; a < n; ++a)
      for (int d = 0; d < Dim; ++d) L.y[d][a] = nodes(d, a) - x[d];
    for (int a = n; a < n_pad; ++a) {
      for (int d = 0; d < Dim; ++d) L.y[d][a] = 0.0;
      L.e[a] = 1.0;
    }
    std::copy(radii.data(), radii.data() + n, L.e);  // d_a, for the packet loops
    double* const dist = G[0];                       // free until the end
    mx::Pack dall = mx::Pack::Zero(), cnt = dall, dsum = dall, dmax = dall;
    const mx::Pack iota = mx::Pack::LinSpaced(mx::lanes, 0.0, mx::lanes - 1.0);
    for (int i = 0; i < n_pad; i += mx::lanes) {
      mx::Pack d2 = mx::Pack::Zero();
      for (int d = 0; d < Dim; ++d) d2 += mx::load(L.y[d] + i).square();
      const mx::Pack di = d2.sqrt();
      mx::store(dist + i, di);
      dall = dall.max(di);
      // The prior and its slope w'(r_a), r_a = |X_a - x| / d_a (the slope parked in kappa).
      mx::Pack wa, dwa;
      detail::WeightPacket<Prior>::eval(prior_, mx::Pack(di / mx::load(L.e + i)), wa, dwa);
      // Branch-free indicators (Eigen 3.4's select() is not vectorised): min(v 1e300 1e300, 1) is
      // exactly 1 for every positive double v, denormals included, and 0 for v = 0.
      const mx::Pack real = (double(n - i) - iota).max(0.0).min(1.0);  // 0 on the padding
      const mx::Pack on = (wa * 1e300 * 1e300).min(1.0) * real, off_node = (di * 1e300 * 1e300).min(1.0);
      cnt += on;
      dsum += on * di;
      dmax = dmax.max(on * di);
      mx::store(L.w + i, wa);
      mx::store(L.kappa + i, dwa * off_node);     // grad w = 0 at r = 0 (the limit)
      mx::store(L.mask + i, (on - 1.0) * 1e300);  // 0, or "-infinity" for a zero prior
    }
    const int n_act = static_cast<int>(cnt.sum());
    for (int a = n; a < n_pad; ++a) {
      L.w[a] = L.kappa[a] = 0.0;
      L.mask[a] = -mx::inf;
    }
    ShapeStatus st = ShapeStatus::too_few_nodes;
    Vec<Dim> lam = Vec<Dim>::Zero();
    const double s = n_act > 0 ? dsum.sum() / n_act : 0.0;
    if (n_act < Dim + 1) {
      st = ShapeStatus::too_few_nodes;
    } else if (!(s > 0.0) || !std::isfinite(s)) {
      st = ShapeStatus::singular;  // coincident nodes at x
    } else {
      const double inv_s = 1.0 / s;
      // y_a /= s; kappa_a = -w'(r_a) s^2 / (|X_a - x| d_a), so that s grad w_a = kappa_a y_a.
      constexpr double tiny = std::numeric_limits<double>::min();
      for (int i = 0; i < n_pad; i += mx::lanes) {
        for (int d = 0; d < Dim; ++d) mx::store(L.y[d] + i, mx::load(L.y[d] + i) * inv_s);
        if constexpr (Grad)
          mx::store(L.kappa + i,
                    (-s * s) * mx::load(L.kappa + i) / (mx::load(dist + i) * mx::load(L.e + i)).max(tiny));
        else
          mx::store(L.kappa + i, mx::Pack::Zero());
      }
      L.yall = dall.maxCoeff() * inv_s;
      L.ymax = dmax.maxCoeff() * inv_s;
      if (lambda0 && lambda0->allFinite()) lam = *lambda0 * s;
      bool on_face = false;
      const mx::Control ctl{params_.tolerance, params_.max_iterations, params_.boundary_detection, &on_face};
      // N and dN are written for whole packets: out's storage was grown to n_pad above.
      double sums[1 + 2 * Dim + Dim * Dim] = {};
      const mx::Sink sink{out.N().data(), G, Grad ? out.dN().data() : nullptr, inv_s, sums};
      st = mx::solve<Dim, Grad>(L, pool, 2 * Dim + 4, ctl, lam, out.iterations, sink);
      // The status is a promise: N and grad N are checked, not trusted. R = s max |y_a| over the
      // nodes of non-zero prior. The sums come from the last pass, except on a hull face, where
      // the lower-dimensional solution is spread back and checked afresh.
      if (st == ShapeStatus::converged && on_face) {
        st = detail::check_shape_functions<Dim, Grad>(x, nodes, out, s * L.ymax, true);
      } else if (st == ShapeStatus::converged) {
        detail::ConsistencySums<Dim> chk;
        chk.sum = sums[0];
        for (int d = 0; d < Dim; ++d) {
          chk.lin[d] = sums[1 + d];
          chk.gsum[d] = sums[1 + Dim + d];
        }
        for (int j = 0; j < Dim * Dim; ++j) chk.M(j % Dim, j / Dim) = sums[1 + 2 * Dim + j];
        st = detail::judge_consistency<Dim, Grad>(chk, L.ymax);
      }
      if (st == ShapeStatus::converged) out.lambda = lam * inv_s;
    }
    if (st != ShapeStatus::converged) {
      out.N().setZero();
      if constexpr (Grad) out.dN().setZero();
    }
    out.status = st;
    return st;
  }

  Params params_;
  Prior prior_;
};

}  // namespace meld

#if defined(MELD_MAXENT_POP_DIAGNOSTICS)
#pragma GCC diagnostic pop
#undef MELD_MAXENT_POP_DIAGNOSTICS
#endif
