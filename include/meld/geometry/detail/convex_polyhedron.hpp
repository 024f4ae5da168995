#pragma once
/// @file
/// The Voronoi cell in 3D: a convex polyhedron clipped by one half-space at a time, stored by its
/// dual (one triangle of face planes per vertex) so that a cut costs what it removes.

#include <meld/core/types.hpp>
#include <meld/geometry/detail/convex_clip.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace meld::detail {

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
  /// half-width (a length). The border of the part cut away must be one simple cycle of plane pairs;
  /// labels that say otherwise give Clip::kInconsistent with the polyhedron untouched.
  Clip clip(const Vec<3>& p, double d2, Index J, double eps) {
    const double hd = 0.5 * d2, tp = eps * std::sqrt(d2);
    const int nt = nt_;
    // s_t = p.v_t - |p|^2/2 is the vertex's signed distance to the plane times |p|. One
    // vectorised pass; free slots sit at the origin, strictly inside.
    using Col = Eigen::Map<Eigen::ArrayXd>;
    using CCol = Eigen::Map<const Eigen::ArrayXd>;
    Col s(s_.data(), nt);
    s = p[0] * CCol(x_.data(), nt) + p[1] * CCol(y_.data(), nt) + p[2] * CCol(z_.data(), nt) - hd;
    if (!(s.maxCoeff() > tp)) return Clip::kUnchanged;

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
    if (nb < 3) return Clip::kInconsistent;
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
    if (!ok) return Clip::kInconsistent;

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
    return Clip::kCut;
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

}  // namespace meld::detail
