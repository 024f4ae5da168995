#pragma once
/// @file
/// The Voronoi cell in 2D: a convex polygon clipped by one half-space at a time.

#include <meld/core/types.hpp>
#include <meld/geometry/detail/convex_clip.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

namespace meld::detail {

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
  /// half-width (a length). The outside vertices must form one run and some vertex must be inside;
  /// labels that say otherwise give Clip::kInconsistent with the polygon untouched.
  Clip clip(const Vec<2>& p, double d2, Index J, double eps) {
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
    if (!any) return Clip::kUnchanged;
    std::int8_t* c = cls_.data();
    int n_in = 0, runs = 0;
    for (int i = 0; i < n; ++i) {
      c[i] = s[i] > tp ? kVoroOut : (s[i] >= -tp ? kVoroOn : kVoroIn);
      n_in += c[i] == kVoroIn;
    }
    for (int i = 0; i < n; ++i) runs += (c[i] != kVoroOut && c[i + 1 == n ? 0 : i + 1] == kVoroOut);
    if (runs != 1 || n_in == 0) return Clip::kInconsistent;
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
    return Clip::kCut;
  }

  /// Largest squared distance from the node (the origin) to a vertex.
  double max_r2() const {
    double r2 = 0.0;
    for (int i = 0; i < n_; ++i) r2 = std::max(r2, x_[i] * x_[i] + y_[i] * y_[i]);
    return r2;
  }
  /// Nothing to do in 2D: every edge has positive length by construction.
  void finish(double) {}
  /// Area (shoelace formula).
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
  /// Appends the vertices in global coordinates (`origin` is the node).
  void vertices(std::vector<Vec<2>>& out, const Vec<2>& origin) const {
    for (int i = 0; i < n_; ++i) out.push_back(origin + Vec<2>(x_[i], y_[i]));
  }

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

}  // namespace meld::detail
