#pragma once
/// @file
/// Voronoi cells of a node set, clipped to a box: cell volume, natural neighbours and nodal
/// spacing `h_I` (DESIGN.md section 4). Written in-house on plain arrays; no Voronoi library.
/// The narrative, with measured figures, is docs/voronoi.md.
///
/// **Algorithm.** Each cell is built on its own. It starts as the node's box, in coordinates
/// relative to the node `X_I`, and is clipped by the bisector half-space of one node `X_J` at a
/// time, nearest first:
/// @f[ H_J = \{ v : p_J \cdot v \le |p_J|^2 / 2 \}, \qquad p_J = X_J - X_I . @f]
///
/// **Security radius.** Let `R` be the largest distance from `X_I` to a vertex of the current cell;
/// the cell lies in the ball `B(X_I, R)`. A node at distance `|p_J| >= 2R` has its bisector at
/// distance `|p_J|/2 >= R` from `X_I`, so `p_J . v <= |p_J| R <= |p_J|^2/2` for every vertex `v`: it
/// cannot cut. Clipping only shrinks the cell, so `R` never grows and every farther node is
/// excluded too: the loop stops at the first node with `|p_J|^2 > 4 R^2` (squared, no roots).
/// Next to a much finer region the ball `B(X_I, 2R)` may hold thousands of nodes that cannot cut;
/// after a fixed number of tries each vertex `v` is then checked on its own: a node cuts `v`
/// exactly when it is closer to `v` than `X_I` is, so one nearest-node query per vertex either
/// finds a cutting node or proves that none exists.
///
/// **Neighbour fetching, determinism.** The full diagram visits nodes along a Morton curve, in
/// groups that are leaves of the implied octree; each group makes one kd-tree radius query and each
/// member takes from it the ball it is sure to be complete in. Whatever the source (that list, the
/// `batch` nearest for a single cell, later radius queries of growing size), the bisectors are
/// clipped in the global order of (distance, node id), so each cell is bitwise a function of its
/// node alone: independent of thread count, grouping and batch size.
///
/// **Robustness.** A vertex is *outside* a bisector when its signed distance exceeds
/// `eps = coincidence_tolerance * diag(box) / 4`, *on* it within `eps`, *inside* otherwise; each
/// vertex is classified once per plane and the new topology follows from those labels alone. A
/// plane cuts only when some vertex is outside, so a bisector that merely touches the cell at a
/// vertex or an edge (lattices, cospherical nodes) changes nothing and makes no face. In 3D a new
/// vertex next to a kept vertex that is on the plane takes its position bitwise, so a vertex where
/// k > 3 faces meet is stored as coincident copies that always classify alike; a face counts as a
/// natural neighbour when it is wider than the band, `area > eps * longest edge`, a property of the
/// face alone, so both cells sharing it agree. Inconsistent labels (impossible for an exactly
/// convex cell) make the cell rebuild with a wider band.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/geometry/box.hpp>
#include <meld/geometry/kdtree.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <numeric>
#include <span>
#include <type_traits>
#include <utility>
#include <vector>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace meld {

/// Options of the Voronoi construction.
struct VoronoiOptions {
  /// Keep the vertices of every cell in VoronoiDiagram::vertices (costs memory).
  bool keep_vertices = false;
  /// Collect natural neighbours (the CSR arrays of VoronoiDiagram).
  bool neighbours = true;
  /// k-nearest batch that starts a single cell (voronoi_cell; the full diagram shares queries
  /// between neighbouring nodes instead). Only speed depends on it, never the result.
  int batch = 32;
  /// Two nodes closer than this times the box diagonal are coincident (a meld::Error); a quarter
  /// of it is the thickness of the "on the plane" band used to classify cell vertices.
  double coincidence_tolerance = 1e-10;
};

/// One Voronoi cell.
/// @tparam Dim 2 or 3
template <int Dim>
struct VoronoiCell {
  std::vector<Vec<Dim>> vertices;  ///< cell vertices, global coordinates, no particular order
  std::vector<Index> neighbours;   ///< natural neighbours, ascending
  double volume = 0.0;             ///< cell volume (area in 2D)
  double h = 0.0;                  ///< largest distance from the node to a cell vertex
};

/// Voronoi cells of every node of a kd-tree, clipped to a box.
/// @tparam Dim 2 or 3
template <int Dim>
struct VoronoiDiagram {
  Eigen::VectorXd h;       ///< `h_I`, largest distance from `X_I` to a vertex of its cell (n)
  Eigen::VectorXd volume;  ///< cell volumes (areas in 2D) (n)
  /// Natural neighbours in CSR form: those of node I are `neighbour_ids[neighbour_offsets[I] ..
  /// neighbour_offsets[I+1])`, ascending. Empty unless VoronoiOptions::neighbours.
  std::vector<Index> neighbour_offsets, neighbour_ids;
  /// Vertices of each cell (global coordinates); empty unless VoronoiOptions::keep_vertices.
  std::vector<std::vector<Vec<Dim>>> vertices;
  /// Pairs (I, J) where only one of the two cells had a face on their common bisector before the
  /// relation was made symmetric (by union). Zero for one common box in all but near-degenerate
  /// input; with per-node boxes a box may cut a shared face away from one side only.
  Index one_sided_pairs = 0;

  Index size() const { return h.size(); }
  /// Natural neighbours of node `I`, ascending.
  std::span<const Index> neighbours(Index I) const {
    MELD_ASSERT(!neighbour_offsets.empty(), "VoronoiDiagram::neighbours: neighbours were not collected");
    MELD_ASSERT(I >= 0 && I + 1 < static_cast<Index>(neighbour_offsets.size()),
                "VoronoiDiagram::neighbours: node index out of range");
    const auto b = static_cast<std::size_t>(neighbour_offsets[static_cast<std::size_t>(I)]);
    const auto e = static_cast<std::size_t>(neighbour_offsets[static_cast<std::size_t>(I) + 1]);
    return {neighbour_ids.data() + b, e - b};
  }
};

namespace detail {

/// Vertex labels with respect to one clipping plane.
enum : std::int8_t { kVoroIn = 0, kVoroOn = 1, kVoroOut = 2 };

/// Thrown by a clip whose vertex labels are inconsistent (cannot happen for a convex cell in
/// exact arithmetic); the cell is then rebuilt with a wider tolerance band.
struct VoronoiTopologyFailure {};

/// Ids of the box faces as cell-face labels: `-1 - (2 * axis + side)`, side 0 = lo, 1 = hi.
constexpr Index box_face_label(int axis, int side) { return -1 - (2 * axis + side); }

/// A convex polygon (cell in 2D), vertices counter-clockwise in coordinates relative to the node.
/// Edge `i` runs from vertex `i` to vertex `i+1` and carries the label of the plane it lies on
/// (a node id, or a negative box-face label). A clip keeps the vertices on the line and creates
/// new ones only on edges that cross it from inside to outside, so no two vertices are closer
/// than the band and every edge, hence every natural neighbour, has positive length.
class ConvexPolygon {
 public:
  /// The box `[lo, hi]` (relative coordinates).
  void reset(const Vec<2>& lo, const Vec<2>& hi) {
    reserve(8);
    n_ = 4;
    std::fill_n(ok_.begin(), 4, std::int8_t{0});
    x_[0] = lo[0], y_[0] = lo[1], lab_[0] = box_face_label(1, 0);
    x_[1] = hi[0], y_[1] = lo[1], lab_[1] = box_face_label(0, 1);
    x_[2] = hi[0], y_[2] = hi[1], lab_[2] = box_face_label(1, 1);
    x_[3] = lo[0], y_[3] = hi[1], lab_[3] = box_face_label(0, 0);
  }

  /// Clip by `{v : p.v <= d2/2}`, `d2 = |p|^2`, labelling the new edge `J`; `eps` is the on-band
  /// half-width (a length). Returns true when the polygon changed.
  bool clip(const Vec<2>& p, double d2, Index J, double eps) {
    const double hd = 0.5 * d2, tp = eps * std::sqrt(d2), px = p[0], py = p[1];
    const int n = n_;
    reserve(n + 2);  // a cut removes at least one vertex and adds at most two
    double* __restrict s = s_.data();
    const double* __restrict x = x_.data();
    const double* __restrict y = y_.data();
    int any = 0;
    for (int i = 0; i < n; ++i) {
      s[i] = px * x[i] + py * y[i] - hd;
      any |= (s[i] > tp);
    }
    if (!any) return false;
    std::int8_t* c = cls_.data();
    int n_in = 0, runs = 0;
    for (int i = 0; i < n; ++i) {
      c[i] = s[i] > tp ? kVoroOut : (s[i] >= -tp ? kVoroOn : kVoroIn);
      n_in += c[i] == kVoroIn;
    }
    for (int i = 0; i < n; ++i) runs += (c[i] != kVoroOut && c[i + 1 == n ? 0 : i + 1] == kVoroOut);
    if (runs != 1 || n_in == 0) throw VoronoiTopologyFailure{};
    int m = 0;
    auto emit = [&](double vx, double vy, Index lab, std::int8_t ok) {
      nx_[m] = vx, ny_[m] = vy, nlab_[m] = lab, nok_[m] = ok;
      ++m;
    };
    auto cross = [&](int a, int b) {  // the point with s = 0 on edge (a in, b out)
      const double t = s[a] / (s[a] - s[b]);
      return Vec<2>(x[a] + t * (x[b] - x[a]), y[a] + t * (y[b] - y[a]));
    };
    for (int a = 0; a < n; ++a) {
      const int b = a + 1 == n ? 0 : a + 1;
      const auto la = c[a], lb = c[b];
      if (la != kVoroOut) {
        emit(x[a], y[a], (la == kVoroOn && lb == kVoroOut) ? J : lab_[a], ok_[a]);
        if (la == kVoroIn && lb == kVoroOut) {
          const Vec<2> q = cross(a, b);
          emit(q[0], q[1], J, 0);
        }
      } else if (lb == kVoroIn) {
        const Vec<2> q = cross(b, a);
        emit(q[0], q[1], lab_[a], 0);
      }
    }
    n_ = m;
    std::swap(x_, nx_), std::swap(y_, ny_), std::swap(lab_, nlab_), std::swap(ok_, nok_);
    return true;
  }

  double max_r2() const {
    double r2 = 0.0;
    for (int i = 0; i < n_; ++i) r2 = std::max(r2, x_[i] * x_[i] + y_[i] * y_[i]);
    return r2;
  }
  /// Nothing to do in 2D: every edge has positive length by construction.
  void finish(double) {}
  double volume() const {
    double a = 0.0;
    for (int i = 0, j = n_ - 1; i < n_; j = i++) a += x_[j] * y_[i] - x_[i] * y_[j];
    return 0.5 * a;
  }
  /// Appends the node labels of the edges (unsorted).
  void neighbours(std::vector<Index>& out) const {
    for (int i = 0; i < n_; ++i)
      if (lab_[i] >= 0) out.push_back(lab_[i]);
  }
  void vertices(std::vector<Vec<2>>& out, const Vec<2>& origin) const {
    for (int i = 0; i < n_; ++i) out.push_back(origin + Vec<2>(x_[i], y_[i]));
  }
  int n_vertices() const { return n_; }

  /// Vertex slots for the verification pass: a vertex is marked once no node is closer to it.
  int next_unverified() const {
    for (int i = 0; i < n_; ++i)
      if (!ok_[i]) return i;
    return -1;
  }
  Vec<2> vertex(int i) const { return {x_[i], y_[i]}; }
  void set_verified(int i) { ok_[i] = 1; }

 private:
  void reserve(int n) {
    if (static_cast<int>(x_.size()) >= n) return;
    const auto cap = static_cast<std::size_t>(std::max(2 * n, 16));
    for (auto* v : {&x_, &y_, &nx_, &ny_, &s_}) v->resize(cap);
    lab_.resize(cap), nlab_.resize(cap), cls_.resize(cap), ok_.resize(cap), nok_.resize(cap);
  }
  int n_ = 0;
  std::vector<double> x_, y_, nx_, ny_, s_;
  std::vector<Index> lab_, nlab_;
  std::vector<std::int8_t> cls_, ok_, nok_;
};

/// A convex polyhedron (cell in 3D) in coordinates relative to the node, stored by its dual:
/// every vertex is a triangle of three face planes (counter-clockwise seen from outside), and a
/// table over plane pairs gives the triangle holding each directed pair, so a neighbour across an
/// edge is one look-up. A vertex where k > 3 faces meet is k - 2 triangles at bitwise the same
/// position. Vertices are structure-of-arrays slots (one vectorised pass tests a plane); a freed
/// slot is parked at the origin, strictly inside every bisector, and reused.
///
/// A clip removes the triangles strictly outside (the conflict zone), checks that its border is a
/// single cycle of plane pairs, and fans that cycle to the new plane, so the work is proportional
/// to the part cut away. After warm-up a cell allocates nothing.
class ConvexPolyhedron {
 public:
  /// The box `[lo, hi]` (relative coordinates).
  void reset(const Vec<3>& lo, const Vec<3>& hi) {
    nt_ = 0, np_ = 0, R2_ = 0.0;
    tfree_.clear(), pfree_.clear();
    reserve_planes(32);
    reserve_triangles(64);
    for (int axis = 0; axis < 3; ++axis)
      for (int side = 0; side < 2; ++side) {
        new_plane(box_face_label(axis, side), side ? hi[axis] : -lo[axis]);  // plane 2 * axis + side
      }
    // Corner (i,j,k) is planes (i, 2+j, 4+k); the order is counter-clockwise seen from outside
    // when an even number of the corner's coordinates are `lo`.
    for (int v = 0; v < 8; ++v) {
      const int i = v & 1, j = (v >> 1) & 1, k = (v >> 2) & 1;
      const bool even = ((i + j + k) & 1) == 1;  // the lo coordinates are 3 - (i + j + k)
      const int a = i, b = even ? 2 + j : 4 + k, c = even ? 4 + k : 2 + j;
      new_triangle(a, b, c, i ? hi[0] : lo[0], j ? hi[1] : lo[1], k ? hi[2] : lo[2]);
    }
  }

  /// Clip by `{v : p.v <= d2/2}`, `d2 = |p|^2`, labelling the new face `J`; `eps` is the on-band
  /// half-width (a length). Returns true when the polyhedron changed.
  bool clip(const Vec<3>& p, double d2, Index J, double eps) {
    const double hd = 0.5 * d2, tp = eps * std::sqrt(d2);
    const int nt = nt_;
    // s_t = p.v_t - |p|^2/2 is the vertex's signed distance to the plane times |p|. One
    // vectorised pass; free slots sit at the origin, strictly inside.
    using Col = Eigen::Map<Eigen::ArrayXd>;
    using CCol = Eigen::Map<const Eigen::ArrayXd>;
    Col s(s_.data(), nt);
    s = p[0] * CCol(x_.data(), nt) + p[1] * CCol(y_.data(), nt) + p[2] * CCol(z_.data(), nt) - hd;
    if (!(s.maxCoeff() > tp)) return false;

    // Conflict zone: vertices strictly outside. Its border is the cycle of directed plane pairs
    // (a -> b) of conflict triangles whose neighbour across (a, b) stays.
    if (static_cast<int>(conflict_.size()) < nt) conflict_.resize(static_cast<std::size_t>(2 * nt));
    if (static_cast<int>(border_.size()) < 3 * nt) border_.resize(static_cast<std::size_t>(6 * nt));
    const double* sv = s_.data();
    int* conf = conflict_.data();
    int nc = 0;
    bool farthest_left = false;
    for (int t = 0; t < nt; ++t)
      if (sv[t] > tp) {
        conf[nc++] = t;
        farthest_left |= r2_[t] >= R2_;
      }
    Border* bd = border_.data();
    const int* adj = adj_.data();
    const std::size_t st = stride_;
    int nb = 0;
    for (int i = 0; i < nc; ++i) {
      const int t = conf[i];
      const int v[4] = {ta_[t], tb_[t], tc_[t], ta_[t]};
      for (int k = 0; k < 3; ++k) {
        const int a = v[k], b = v[k + 1];
        const int u = adj[static_cast<std::size_t>(b) * st + static_cast<std::size_t>(a)];
        if (sv[u] > tp) continue;
        Border& e = bd[nb++];
        e.a = a, e.b = b;
        if (sv[u] >= -tp) {  // the kept vertex lies on the plane: the new one is bitwise the same
          e.x = x_[u], e.y = y_[u], e.z = z_[u];
        } else {
          const double l = sv[u] / (sv[u] - sv[t]);
          e.x = x_[u] + l * (x_[t] - x_[u]), e.y = y_[u] + l * (y_[t] - y_[u]),
          e.z = z_[u] + l * (z_[t] - z_[u]);
        }
      }
    }
    if (nb < 3) throw VoronoiTopologyFailure{};
    // The border must be one simple cycle: each plane starts at most one border edge.
    int* next = bnext_.data();
    bool ok = true;
    for (int e = 0; e < nb; ++e) {
      ok &= next[bd[e].a] == -1;
      next[bd[e].a] = e;
    }
    if (ok) {
      int e = 0, count = 0;
      do {
        e = next[bd[e].b];
        ++count;
      } while (e > 0 && count <= nb);
      ok = (e == 0 && count == nb);
    }
    for (int e = 0; e < nb; ++e) next[bd[e].a] = -1;
    if (!ok) throw VoronoiTopologyFailure{};

    // Replace the conflict zone by the fan of the border around the new plane.
    for (int i = 0; i < nc; ++i) kill_triangle(conf[i]);
    const int P = new_plane(J, 0.5 * std::sqrt(d2));
    reserve_triangles(nt_ + nb);
    for (int e = 0; e < nb; ++e) new_triangle(bd[e].a, bd[e].b, P, bd[e].x, bd[e].y, bd[e].z);
    if (farthest_left) {
      double r2 = 0.0;
      for (int t = 0; t < nt_; ++t) r2 = std::max(r2, r2_[t]);
      R2_ = r2;
    }
    return true;
  }

  /// Largest squared distance from the node (the origin) to a vertex.
  double max_r2() const { return R2_; }

  /// Walks every face once: areas, the volume, and which faces count. A face counts when it is
  /// wider than the on-band, `area > eps * longest edge`: a property of the face alone, so the two
  /// cells sharing it agree. Faces that degenerated to a point or a segment (planes through one
  /// vertex, coincident triangles) have zero area and drop out.
  void finish(double eps) {
    p2t_.assign(static_cast<std::size_t>(np_), -1);
    for (int t = 0; t < nt_; ++t)
      if (live_[t]) p2t_[ta_[t]] = p2t_[tb_[t]] = p2t_[tc_[t]] = t;
    volume_ = 0.0;
    faces_.clear();
    for (int q = 0; q < np_; ++q) {
      const int t0 = p2t_[static_cast<std::size_t>(q)];
      if (t0 < 0) continue;
      // Around face q: from triangle (q, a, b) the next one holds the directed pair (q, b).
      double ax = 0.0, ay = 0.0, az = 0.0, l2 = 0.0;  // twice the vector area, longest edge^2
      int t = t0, steps = 0;
      do {
        const int b = ta_[t] == q ? tc_[t] : (tb_[t] == q ? ta_[t] : tb_[t]);
        const int n = adj(q, b);
        ax += y_[t] * z_[n] - z_[t] * y_[n];
        ay += z_[t] * x_[n] - x_[t] * z_[n];
        az += x_[t] * y_[n] - y_[t] * x_[n];
        const double ex = x_[n] - x_[t], ey = y_[n] - y_[t], ez = z_[n] - z_[t];
        l2 = std::max(l2, ex * ex + ey * ey + ez * ez);
        t = n;
      } while (t != t0 && ++steps <= pcount_[q]);
      const double area = 0.5 * std::sqrt(ax * ax + ay * ay + az * az);
      volume_ += c_[q] * area / 3.0;
      if (area > eps * std::sqrt(l2)) faces_.push_back(label_[q]);
    }
  }

  /// Volume (after finish()).
  double volume() const { return volume_; }
  /// Appends the node labels of the faces of positive area (after finish()), unsorted.
  void neighbours(std::vector<Index>& out) const {
    for (const Index l : faces_)
      if (l >= 0) out.push_back(l);
  }
  /// Appends the distinct vertices (a vertex where more than three faces meet is stored once per
  /// extra face, at bitwise the same position).
  void vertices(std::vector<Vec<3>>& out, const Vec<3>& origin) const {
    const auto b = out.size();
    for (int t = 0; t < nt_; ++t)
      if (live_[t]) out.push_back(Vec<3>(x_[t], y_[t], z_[t]));
    auto less = [](const Vec<3>& u, const Vec<3>& v) {
      return std::lexicographical_compare(u.data(), u.data() + 3, v.data(), v.data() + 3);
    };
    std::sort(out.begin() + static_cast<std::ptrdiff_t>(b), out.end(), less);
    out.erase(std::unique(out.begin() + static_cast<std::ptrdiff_t>(b), out.end()), out.end());
    for (auto it = out.begin() + static_cast<std::ptrdiff_t>(b); it != out.end(); ++it) *it += origin;
  }
  /// Faces of positive area (after finish()).
  int n_faces() const { return static_cast<int>(faces_.size()); }

  /// Vertex slots for the verification pass: a vertex is marked once no node is closer to it.
  int next_unverified() const {
    for (int t = 0; t < nt_; ++t)
      if (live_[t] && !ok_[t]) return t;
    return -1;
  }
  Vec<3> vertex(int t) const { return {x_[t], y_[t], z_[t]}; }
  void set_verified(int t) { ok_[t] = 1; }

 private:
  struct Border {
    int a, b;        // directed plane pair of a conflict triangle
    double x, y, z;  // the new vertex on that edge
  };

  int& adj(int i, int j) { return adj_[static_cast<std::size_t>(i) * stride_ + static_cast<std::size_t>(j)]; }
  int adj(int i, int j) const {
    return adj_[static_cast<std::size_t>(i) * stride_ + static_cast<std::size_t>(j)];
  }

  int new_plane(Index label, double c) {
    int q;
    if (!pfree_.empty()) {
      q = pfree_.back();
      pfree_.pop_back();
    } else {
      reserve_planes(np_ + 1);
      q = np_++;
    }
    label_[q] = label, c_[q] = c, pcount_[q] = 0;
    return q;
  }
  void new_triangle(int a, int b, int c, double x, double y, double z) {
    int t;
    if (!tfree_.empty()) {
      t = tfree_.back();
      tfree_.pop_back();
    } else {
      t = nt_++;
    }
    ta_[t] = a, tb_[t] = b, tc_[t] = c;
    adj(a, b) = adj(b, c) = adj(c, a) = t;
    ++pcount_[a], ++pcount_[b], ++pcount_[c];
    x_[t] = x, y_[t] = y, z_[t] = z;
    r2_[t] = x * x + y * y + z * z;
    R2_ = std::max(R2_, r2_[t]);
    live_[t] = 1;
    ok_[t] = 0;
  }
  void kill_triangle(int t) {
    for (const int q : {ta_[t], tb_[t], tc_[t]})
      if (--pcount_[q] == 0) pfree_.push_back(q);
    x_[t] = y_[t] = z_[t] = r2_[t] = 0.0;
    live_[t] = 0;
    tfree_.push_back(t);
  }
  void reserve_triangles(int n) {
    if (static_cast<int>(x_.size()) >= n) return;
    const auto cap = static_cast<std::size_t>(std::max(2 * n, 64));
    for (auto* v : {&x_, &y_, &z_, &s_, &r2_}) v->resize(cap, 0.0);
    ta_.resize(cap), tb_.resize(cap), tc_.resize(cap), live_.resize(cap, 0), ok_.resize(cap, 0);
  }
  void reserve_planes(int n) {
    if (static_cast<int>(label_.size()) >= n) return;
    const auto cap = static_cast<std::size_t>(std::max(2 * n, 32));
    label_.resize(cap), c_.resize(cap), pcount_.resize(cap, 0), bnext_.resize(cap, -1);
    std::vector<int> adj(cap * cap, 0);
    for (std::size_t i = 0; i < stride_; ++i)
      std::copy_n(adj_.data() + i * stride_, stride_, adj.data() + i * cap);
    adj_.swap(adj);
    stride_ = cap;
  }

  // triangles = vertices of the cell (structure of arrays)
  int nt_ = 0;
  std::vector<double> x_, y_, z_, s_, r2_;
  std::vector<int> ta_, tb_, tc_;
  std::vector<std::int8_t> live_, ok_;  // ok_: verified, no node is closer to the vertex
  std::vector<int> tfree_;
  double R2_ = 0.0;
  // planes = faces of the cell
  int np_ = 0;
  std::vector<Index> label_;
  std::vector<double> c_;  // distance from the node to the plane
  std::vector<int> pcount_, pfree_, bnext_;
  std::size_t stride_ = 0;
  std::vector<int> adj_;  // adj_[i * stride_ + j]: the triangle holding the directed pair (i, j)
  // scratch
  std::vector<int> conflict_, p2t_;
  std::vector<Border> border_;  // sized ahead, used as raw arrays
  std::vector<Index> faces_;
  double volume_ = 0.0;
};

template <int Dim>
using ConvexCell = std::conditional_t<Dim == 2, ConvexPolygon, ConvexPolyhedron>;

/// Per-thread workspace: builds one cell at a time, reusing all storage.
///
/// The bisectors are clipped in the global order of (distance, node id), whatever the source of
/// the neighbours: a candidate list known to be complete up to some radius is sorted and used
/// first, then the kd-tree is asked for growing radii, each shell sorted. The sequence of clips,
/// and so the cell to the last bit, is therefore a function of the node alone.
template <int Dim>
class VoronoiWorker {
 public:
  VoronoiWorker(const KdTree<Dim>& tree, const VoronoiOptions& opt) : tree_(tree), opt_(opt) {}

  /// Builds the cell of node `I` in `box` (the caller checked that the node lies in it) from
  /// `candidates`, which must hold every node closer than `sqrt(rho2)` to `X_I` (more is fine, their
  /// `dist2` is not used). Throws meld::Error for a coincident pair of nodes.
  void build(Index I, const Box<Dim>& box, std::span<const Neighbour> candidates, double rho2) {
    const Vec<Dim> x = tree_.point(I);
    const double tc = opt_.coincidence_tolerance * box.diagonal();
    double eps = 0.25 * tc;
    for (int attempt = 0; attempt < 4; ++attempt, eps *= 16.0) {
      try {
        run(I, x, box, tc, eps, candidates, rho2);
        cell_.finish(eps);
        return;
      } catch (const VoronoiTopologyFailure&) {
      }
    }
    raise("voronoi: the cell of node ", I, " could not be built consistently; the nodes around it are",
          " degenerate at the scale of coincidence_tolerance = ", opt_.coincidence_tolerance);
  }

  /// Builds the cell of node `I`, starting from its `batch` nearest nodes.
  void build(Index I, const Box<Dim>& box) {
    const int k = std::max(opt_.batch, 1) + 1;
    tree_.nearest(tree_.point(I), k, own_);
    const double rho2 = static_cast<int>(own_.size()) < k ? std::numeric_limits<double>::infinity()
                                                          : own_.back().dist2 * (1.0 - 1e-12);
    build(I, box, own_, rho2);
  }

  const ConvexCell<Dim>& cell() const { return cell_; }
  double h() const { return std::sqrt(cell_.max_r2()); }

 private:
  void run(Index I, const Vec<Dim>& x, const Box<Dim>& box, double tc, double eps,
           std::span<const Neighbour> candidates, double rho2) {
    const auto& P = tree_.points();
    cell_.reset(box.lo - x, box.hi - x);
    double R2 = cell_.max_r2();
    auto by_distance = [](const Neighbour& a, const Neighbour& b) {
      return a.dist2 < b.dist2 || (a.dist2 == b.dist2 && a.index < b.index);
    };
    // Gathers the nodes with lo2 <= d2 < hi2 (d2 computed here, the same way for every source).
    auto gather = [&](std::span<const Neighbour> from, double lo2, double hi2) {
      fresh_.clear();
      for (const Neighbour& nb : from) {
        const double d2 = (P.col(nb.index) - x).squaredNorm();
        if (d2 >= lo2 && d2 < hi2 && nb.index != I) fresh_.push_back({nb.index, d2});
      }
    };
    // Clips the gathered nodes nearest first. Sorting goes in chunks: the nearest few first, then
    // only what is still inside the security ball.
    enum Status { kStopped, kExhausted, kTooMany };
    int tested = 0;
    auto clip_all = [&]() {
      auto first = fresh_.begin(), end = fresh_.end();
      while (first != end) {
        auto last = end;
        if (last - first > kChunk) {
          last = first + kChunk;
          std::nth_element(first, last - 1, end, by_distance);
        }
        std::sort(first, last, by_distance);
        for (auto it = first; it != last; ++it) {
          if (it->dist2 > 4.0 * R2) return kStopped;
          if (tested++ == kMaxTested) return kTooMany;
          if (cell_.clip(P.col(it->index) - x, it->dist2, it->index, eps)) R2 = cell_.max_r2();
        }
        // What lies beyond the security radius now can never cut: drop it.
        end = std::partition(last, end, [&](const Neighbour& nb) { return nb.dist2 <= 4.0 * R2; });
        first = last;
      }
      return end == fresh_.end() ? kExhausted : kStopped;
    };
    gather(candidates, 0.0, rho2);
    if (!fresh_.empty()) {
      const auto nearest = std::min_element(fresh_.begin(), fresh_.end(), by_distance);
      if (nearest->dist2 < tc * tc)
        raise("voronoi: nodes ", std::min(I, nearest->index), " and ", std::max(I, nearest->index),
              " coincide (distance ", std::sqrt(nearest->dist2), " < ", tc, ")");
    }
    Status status = clip_all();
    // Everything closer than sqrt(covered2) is done; grow until the security ball is inside.
    double covered2 = rho2;
    while (status == kExhausted && 4.0 * R2 >= covered2) {
      const double r2 =
          std::max(std::min(4.0 * R2 * (1.0 + 1e-9), kRadiusGrowth2 * covered2), covered2 * 1.0625);
      tree_.radius_query(x, std::sqrt(r2), hits_);
      const double next2 = r2 * (1.0 - 1e-12);  // the query is strict and rounds its own way
      gather(hits_, covered2, next2);
      status = clip_all();
      covered2 = next2;
    }
    if (status == kTooMany) verify_vertices(I, x, eps);
  }

  /// The security ball is blind to direction: next to a much finer region it holds thousands of
  /// nodes that cannot cut. Then each vertex v is checked instead: a node cuts v exactly when it is
  /// closer to v than X_I is, so the nearest node to v either cuts (clip by it) or proves that no
  /// node ever will (v is final). Ends when every vertex is final: the cell is exact.
  void verify_vertices(Index I, const Vec<Dim>& x, double eps) {
    const auto& P = tree_.points();
    for (int v = cell_.next_unverified(); v >= 0; v = cell_.next_unverified()) {
      const Vec<Dim> q = cell_.vertex(v);
      tree_.nearest(x + q, 2, nn_);
      const Neighbour* nb = nullptr;
      for (const Neighbour& h : nn_)
        if (h.index != I) {
          nb = &h;
          break;
        }
      if (nb != nullptr) {
        const Vec<Dim> p = P.col(nb->index) - x;
        const double d2 = p.squaredNorm();
        if (p.dot(q) - 0.5 * d2 > eps * std::sqrt(d2)) {
          cell_.clip(p, d2, nb->index, eps);
          continue;
        }
      }
      cell_.set_verified(v);
    }
  }

  // Nodes sorted at a time before the security radius is re-applied.
  static constexpr std::ptrdiff_t kChunk = Dim == 2 ? 12 : 24;
  // Nodes tried inside the security ball before switching to vertex verification (a typical
  // cell tries ~18 in 2D, ~41 in 3D).
  static constexpr int kMaxTested = Dim == 2 ? 64 : 160;
  // Each radius round reaches at most this factor (squared) beyond the last.
  static constexpr double kRadiusGrowth2 = Dim == 2 ? 4.0 : 2.5;

  const KdTree<Dim>& tree_;
  VoronoiOptions opt_;
  ConvexCell<Dim> cell_;
  std::vector<Neighbour> own_, hits_, fresh_, nn_;
};

inline void check_voronoi_options(const VoronoiOptions& opt) {
  if (opt.batch < 1) raise("voronoi: batch is ", opt.batch, ", expected >= 1");
  if (!(opt.coincidence_tolerance > 0.0) || !(opt.coincidence_tolerance < 1e-2))
    raise("voronoi: coincidence_tolerance is ", opt.coincidence_tolerance, ", expected in (0, 1e-2)");
}

template <int Dim>
void check_voronoi_box(const KdTree<Dim>& tree, Index I, const Box<Dim>& box) {
  if (!box.valid()) raise("voronoi: the box of node ", I, " is empty or not finite (lo must be < hi)");
  const double tol = 1e-12 * box.diagonal();
  if (!box.contains(tree.point(I), tol))
    raise("voronoi: node ", I, " at (", tree.point(I).transpose(), ") lies outside its box [(",
          box.lo.transpose(), "), (", box.hi.transpose(), ")]");
}

/// Processing order and groups: nodes sorted along a Morton curve over their bounding box, cut
/// into groups that are leaves of the implied linear octree (a key range is split at its highest
/// differing bit until it holds at most `max_group` nodes), so a group is a compact box of nodes.
/// Neighbouring cells then share kd-tree queries and cache lines. Results do not depend on it.
struct VoronoiGroups {
  std::vector<Index> order;  ///< node ids in processing order
  std::vector<Index> begin;  ///< group g is order[begin[g] .. begin[g+1])
};

template <int Dim>
VoronoiGroups voronoi_groups(const PointMatrix<Dim>& P, Index max_group) {
  const Index n = P.cols();
  VoronoiGroups g;
  g.begin.push_back(0);
  if (n == 0) return g;
  const Vec<Dim> lo = P.rowwise().minCoeff(), hi = P.rowwise().maxCoeff();
  constexpr int bits = Dim == 2 ? 31 : 21;
  const Vec<Dim> scale = (std::ldexp(1.0, bits) - 1.0) * (hi - lo).cwiseMax(1e-300).cwiseInverse();
  std::vector<std::pair<std::uint64_t, Index>> keys(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i) {
    std::uint64_t c[Dim], key = 0;
    for (int d = 0; d < Dim; ++d) c[d] = static_cast<std::uint64_t>((P(d, i) - lo[d]) * scale[d]);
    for (int b = bits - 1; b >= 0; --b)
      for (int d = 0; d < Dim; ++d) key = (key << 1) | ((c[d] >> b) & 1u);
    keys[static_cast<std::size_t>(i)] = {key, i};
  }
  std::sort(keys.begin(), keys.end());
  g.order.resize(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i)
    g.order[static_cast<std::size_t>(i)] = keys[static_cast<std::size_t>(i)].second;
  // Octree leaves, left to right (an explicit stack of key ranges).
  std::vector<std::pair<Index, Index>> stack = {{0, n}};
  while (!stack.empty()) {
    const auto [b, e] = stack.back();
    stack.pop_back();
    const std::uint64_t diff =
        keys[static_cast<std::size_t>(b)].first ^ keys[static_cast<std::size_t>(e - 1)].first;
    if (e - b <= max_group || diff == 0) {
      g.begin.push_back(e);
      continue;
    }
    int bit = 63;
    while (!((diff >> bit) & 1u)) --bit;
    const auto mid = std::partition_point(keys.begin() + b, keys.begin() + e,
                                          [bit](const auto& k) { return !((k.first >> bit) & 1u); });
    const Index m = static_cast<Index>(mid - keys.begin());
    stack.push_back({m, e});
    stack.push_back({b, m});
  }
  return g;
}

/// Largest group of nodes sharing one kd-tree query.
template <int Dim>
inline constexpr Index kGroupSize = 16;
/// Local spacing probe of a group: distance to its k-th nearest node from the group centre.
template <int Dim>
inline constexpr int kGroupScaleK = Dim == 2 ? 12 : 16;
/// Query reach past the group's farthest member, in units of that probe distance. Tuned on random
/// clouds for the fewest instructions per cell (the few cells it does not cover run own rounds).
template <int Dim>
inline constexpr double kGroupReach = Dim == 2 ? 1.1 : 1.2;

/// The whole diagram; `box_of(I)` gives node I's box.
template <int Dim, class BoxOf>
VoronoiDiagram<Dim> voronoi_impl(const KdTree<Dim>& tree, BoxOf box_of, const VoronoiOptions& opt) {
  check_voronoi_options(opt);
  const Index n = tree.size();
  for (Index I = 0; I < n; ++I) check_voronoi_box(tree, I, box_of(I));
  VoronoiDiagram<Dim> out;
  out.h.resize(n);
  out.volume.resize(n);
  if (opt.keep_vertices) out.vertices.resize(static_cast<std::size_t>(n));
  const VoronoiGroups groups = n > 0 ? voronoi_groups(tree.points(), kGroupSize<Dim>) : VoronoiGroups{};
  const std::vector<Index>& order = groups.order;

  int n_threads = 1;
#if defined(MELD_HAVE_OPENMP)
  n_threads = std::max(1, omp_get_max_threads());
#endif
  // Neighbour lists land in per-thread buffers; node I's list is at (owner, start, count).
  std::vector<std::vector<Index>> buffers(static_cast<std::size_t>(n_threads));
  std::vector<int> owner(opt.neighbours ? static_cast<std::size_t>(n) : 0);
  std::vector<Index> start(owner.size()), count(owner.size());
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(n_threads));
  std::vector<Index> error_node(static_cast<std::size_t>(n_threads), n);

  // One kd-tree query per group: a ball around the group reaching kGroupReach probe distances
  // past its farthest member, from which each member takes the ball it is sure to be complete in.
  const Index n_groups = static_cast<Index>(groups.begin.size()) - 1;
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel num_threads(n_threads)
#endif
  {
    int t = 0;
#if defined(MELD_HAVE_OPENMP)
    t = omp_get_thread_num();
#endif
    VoronoiWorker<Dim> worker(tree, opt);
    std::vector<Neighbour> near, shared;
    auto& buf = buffers[static_cast<std::size_t>(t)];
#if defined(MELD_HAVE_OPENMP)
#pragma omp for schedule(dynamic, 8)
#endif
    for (Index g = 0; g < n_groups; ++g) {
      const Index b = groups.begin[static_cast<std::size_t>(g)],
                  e = groups.begin[static_cast<std::size_t>(g) + 1];
      Vec<Dim> c = Vec<Dim>::Zero();
      for (Index q = b; q < e; ++q) c += tree.point(order[static_cast<std::size_t>(q)]);
      c /= static_cast<double>(e - b);
      double spread = 0.0;
      for (Index q = b; q < e; ++q)
        spread = std::max(spread, (tree.point(order[static_cast<std::size_t>(q)]) - c).norm());
      tree.nearest(c, kGroupScaleK<Dim>, near);
      const bool all = static_cast<int>(near.size()) < kGroupScaleK<Dim>;
      const double reach = all ? std::numeric_limits<double>::infinity()
                               : spread + kGroupReach<Dim> * std::sqrt(near.back().dist2);
      if (all)
        shared = near;
      else
        tree.radius_query(c, reach, shared);
      for (Index q = b; q < e; ++q) {
        const Index I = order[static_cast<std::size_t>(q)];
        try {
          const double rho = (reach - (tree.point(I) - c).norm()) * (1.0 - 1e-9);
          worker.build(I, box_of(I), shared, all ? reach : rho * rho);
          const auto& cell = worker.cell();
          out.h[I] = worker.h();
          out.volume[I] = cell.volume();
          if (opt.neighbours) {
            const auto bb = buf.size();
            cell.neighbours(buf);
            std::sort(buf.begin() + static_cast<std::ptrdiff_t>(bb), buf.end());
            owner[static_cast<std::size_t>(I)] = t;
            start[static_cast<std::size_t>(I)] = static_cast<Index>(bb);
            count[static_cast<std::size_t>(I)] = static_cast<Index>(buf.size() - bb);
          }
          if (opt.keep_vertices) cell.vertices(out.vertices[static_cast<std::size_t>(I)], tree.point(I));
        } catch (...) {  // keep the lowest failing node of this thread
          if (I < error_node[static_cast<std::size_t>(t)]) {
            errors[static_cast<std::size_t>(t)] = std::current_exception();
            error_node[static_cast<std::size_t>(t)] = I;
          }
        }
      }
    }
  }
  // Report the error of the lowest node, whatever the thread count.
  std::size_t first = 0;
  for (std::size_t t = 1; t < errors.size(); ++t)
    if (error_node[t] < error_node[first]) first = t;
  if (errors[first]) std::rethrow_exception(errors[first]);

  if (opt.neighbours) {
    // Node I's raw list, where its thread left it.
    auto raw = [&](Index I) {
      const auto i = static_cast<std::size_t>(I);
      return std::span<const Index>(buffers[static_cast<std::size_t>(owner[i])].data() + start[i],
                                    static_cast<std::size_t>(count[i]));
    };
    // Symmetry check in processing order: a neighbour's list then sits close by in memory.
    std::vector<std::vector<std::pair<Index, Index>>> missing_of(static_cast<std::size_t>(n_threads));
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(static) num_threads(n_threads)
#endif
    for (Index q = 0; q < n; ++q) {
      int t = 0;
#if defined(MELD_HAVE_OPENMP)
      t = omp_get_thread_num();
#endif
      const Index I = order[static_cast<std::size_t>(q)];
      for (const Index J : raw(I)) {
        const auto nj = raw(J);
        if (!std::binary_search(nj.begin(), nj.end(), I))
          missing_of[static_cast<std::size_t>(t)].push_back({J, I});
      }
    }
    out.neighbour_offsets.assign(static_cast<std::size_t>(n) + 1, 0);
    for (Index I = 0; I < n; ++I)
      out.neighbour_offsets[static_cast<std::size_t>(I) + 1] =
          out.neighbour_offsets[static_cast<std::size_t>(I)] + count[static_cast<std::size_t>(I)];
    out.neighbour_ids.resize(static_cast<std::size_t>(out.neighbour_offsets.back()));
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(static) num_threads(n_threads)
#endif
    for (Index I = 0; I < n; ++I) {
      const auto r = raw(I);
      std::copy(r.begin(), r.end(),
                out.neighbour_ids.begin() + out.neighbour_offsets[static_cast<std::size_t>(I)]);
    }
    // Make the relation symmetric (union); count the pairs only one side saw.
    std::vector<std::pair<Index, Index>> missing;
    for (const auto& m : missing_of) missing.insert(missing.end(), m.begin(), m.end());
    out.one_sided_pairs = static_cast<Index>(missing.size());
    if (!missing.empty()) {
      std::vector<std::vector<Index>> lists(static_cast<std::size_t>(n));
      for (Index I = 0; I < n; ++I) {
        const auto ni = out.neighbours(I);
        lists[static_cast<std::size_t>(I)].assign(ni.begin(), ni.end());
      }
      for (const auto& [I, J] : missing) lists[static_cast<std::size_t>(I)].push_back(J);
      out.neighbour_ids.clear();
      for (Index I = 0; I < n; ++I) {
        auto& l = lists[static_cast<std::size_t>(I)];
        std::sort(l.begin(), l.end());
        out.neighbour_ids.insert(out.neighbour_ids.end(), l.begin(), l.end());
        out.neighbour_offsets[static_cast<std::size_t>(I) + 1] = static_cast<Index>(out.neighbour_ids.size());
      }
    }
  }
  return out;
}

}  // namespace detail

/// Voronoi diagram of the nodes of `tree`, every cell clipped to `box`: per node the volume, the
/// spacing `h_I = max_v |v - X_I|` over the cell's vertices, the natural neighbours (nodes whose
/// bisector carries a face of positive measure: an edge in 2D) and optionally the vertices.
/// The volumes sum to `box.volume()`. On a regular grid of spacing `a`, an interior
/// @f$ h_I = a \sqrt{\mathrm{Dim}} / 2 @f$. Runs in parallel over the nodes under OpenMP; the
/// result does not depend on the thread count.
/// @tparam Dim 2 or 3
/// @param tree kd-tree over the `Dim x n` node positions
/// @param box bounding box; every node must lie in it
/// @throws meld::Error if a node lies outside the box or two nodes coincide (naming them)
template <int Dim>
VoronoiDiagram<Dim> voronoi(const KdTree<Dim>& tree, const Box<Dim>& box, const VoronoiOptions& opt = {}) {
  return detail::voronoi_impl<Dim>(
      tree, [&box](Index) -> const Box<Dim>& { return box; }, opt);
}

/// As above, but node I's cell starts from (and is clipped to) its own box `per_node_boxes[I]`,
/// e.g. the box of the elements around it. Neighbours are made symmetric by union (see
/// VoronoiDiagram::one_sided_pairs).
/// @param per_node_boxes one box per node, each containing its node
template <int Dim>
VoronoiDiagram<Dim> voronoi(const KdTree<Dim>& tree, std::span<const Box<Dim>> per_node_boxes,
                            const VoronoiOptions& opt = {}) {
  if (static_cast<Index>(per_node_boxes.size()) != tree.size())
    raise("voronoi: ", per_node_boxes.size(), " per-node boxes for ", tree.size(), " nodes");
  return detail::voronoi_impl<Dim>(
      tree,
      [per_node_boxes](Index I) -> const Box<Dim>& { return per_node_boxes[static_cast<std::size_t>(I)]; },
      opt);
}

/// The Voronoi cell of one node, clipped to `box`, with its vertices (whatever
/// `opt.keep_vertices`): used to update the spacing only where a refinement reached.
/// @throws meld::Error if the node lies outside the box or coincides with another node
template <int Dim>
VoronoiCell<Dim> voronoi_cell(const KdTree<Dim>& tree, Index node, const Box<Dim>& box,
                              const VoronoiOptions& opt = {}) {
  if (node < 0 || node >= tree.size())
    raise("voronoi_cell: node ", node, " is not in the tree of ", tree.size());
  detail::check_voronoi_options(opt);
  detail::check_voronoi_box(tree, node, box);
  detail::VoronoiWorker<Dim> worker(tree, opt);
  worker.build(node, box);
  VoronoiCell<Dim> c;
  c.volume = worker.cell().volume();
  c.h = worker.h();
  if (opt.neighbours) {
    worker.cell().neighbours(c.neighbours);
    std::sort(c.neighbours.begin(), c.neighbours.end());
  }
  worker.cell().vertices(c.vertices, tree.point(node));
  return c;
}

}  // namespace meld
