#include <meld/geometry/box.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/geometry/voronoi.hpp>

#include <doctest/doctest.h>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace {

using meld::Box;
using meld::Index;
using meld::KdTree;
using meld::PointMatrix;
using meld::Vec;

template <int Dim>
PointMatrix<Dim> random_cloud(int n, unsigned seed, const Box<Dim>& box = {}) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  PointMatrix<Dim> P(Dim, n);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < Dim; ++k) P(k, i) = box.lo[k] + u(rng) * (box.hi[k] - box.lo[k]);
  return P;
}

/// m^Dim nodes at (i + offset) * a, i = 0..m-1, in lexicographic order (axis 0 fastest).
template <int Dim>
PointMatrix<Dim> grid(int m, double a, double offset) {
  Index n = 1;
  for (int d = 0; d < Dim; ++d) n *= m;
  PointMatrix<Dim> P(Dim, n);
  for (Index i = 0; i < n; ++i) {
    Index r = i;
    for (int d = 0; d < Dim; ++d) {
      P(d, i) = (static_cast<double>(r % m) + offset) * a;
      r /= m;
    }
  }
  return P;
}

template <int Dim>
Index grid_id(const Eigen::Array<int, Dim, 1>& ijk, int m) {
  Index id = 0;
  for (int d = Dim - 1; d >= 0; --d) id = id * m + ijk[d];
  return id;
}

template <int Dim>
Eigen::Array<int, Dim, 1> grid_ijk(Index id, int m) {
  Eigen::Array<int, Dim, 1> ijk;
  for (int d = 0; d < Dim; ++d) {
    ijk[d] = static_cast<int>(id % m);
    id /= m;
  }
  return ijk;
}

/// The face neighbours of a grid node that exist.
template <int Dim>
std::vector<Index> grid_face_neighbours(Index id, int m) {
  const auto ijk = grid_ijk<Dim>(id, m);
  std::vector<Index> out;
  for (int d = 0; d < Dim; ++d)
    for (int s : {-1, 1}) {
      auto q = ijk;
      q[d] += s;
      if (q[d] >= 0 && q[d] < m) out.push_back(grid_id<Dim>(q, m));
    }
  std::sort(out.begin(), out.end());
  return out;
}

template <int Dim>
std::vector<Index> as_vector(std::span<const Index> s) {
  return {s.begin(), s.end()};
}

/// True when every listed neighbour lists the node back (checked on the raw per-cell output).
template <int Dim>
Index count_one_sided_raw(const KdTree<Dim>& tree, const Box<Dim>& box) {
  std::vector<std::vector<Index>> nb(static_cast<std::size_t>(tree.size()));
  for (Index I = 0; I < tree.size(); ++I)
    nb[static_cast<std::size_t>(I)] = meld::voronoi_cell(tree, I, box).neighbours;
  Index bad = 0;
  for (Index I = 0; I < tree.size(); ++I)
    for (const Index J : nb[static_cast<std::size_t>(I)]) {
      const auto& nj = nb[static_cast<std::size_t>(J)];
      bad += !std::binary_search(nj.begin(), nj.end(), I);
    }
  return bad;
}

// ---- independent brute-force oracles (no meld clipping code) ------------------------------------

struct BruteCell {
  double volume = 0.0, h = 0.0;
  std::vector<Index> neighbours;
};

/// 2D: Sutherland-Hodgman clipping of the box by every other node's bisector, in index order.
BruteCell brute_cell_2d(const PointMatrix<2>& P, Index I, const Box<2>& box) {
  struct V {
    Vec<2> x;
    Index label;  // label of the edge starting here
  };
  std::vector<V> poly = {{{box.lo[0], box.lo[1]}, -1},
                         {{box.hi[0], box.lo[1]}, -1},
                         {{box.hi[0], box.hi[1]}, -1},
                         {{box.lo[0], box.hi[1]}, -1}};
  const Vec<2> X = P.col(I);
  for (Index J = 0; J < P.cols(); ++J) {
    if (J == I) continue;
    const Vec<2> n = P.col(J) - X;
    const double c = 0.5 * n.squaredNorm();
    std::vector<V> out;
    for (std::size_t i = 0; i < poly.size(); ++i) {
      const V& a = poly[i];
      const V& b = poly[(i + 1) % poly.size()];
      const double sa = n.dot(a.x - X) - c, sb = n.dot(b.x - X) - c;
      if (sa <= 0) out.push_back(a);
      if ((sa < 0) != (sb < 0) && sa != 0 && sb != 0) {
        const Vec<2> q = a.x + sa / (sa - sb) * (b.x - a.x);
        out.push_back({q, sa < 0 ? J : a.label});
      } else if (sa <= 0 && sb > 0) {
        out.back().label = J;
      }
    }
    poly = out;
  }
  BruteCell c;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Vec<2>& a = poly[i].x;
    const Vec<2>& b = poly[(i + 1) % poly.size()].x;
    c.volume += 0.5 * ((a[0] - X[0]) * (b[1] - X[1]) - (b[0] - X[0]) * (a[1] - X[1]));
    c.h = std::max(c.h, (a - X).norm());
    if (poly[i].label >= 0 && (b - a).norm() > 1e-9) c.neighbours.push_back(poly[i].label);
  }
  std::sort(c.neighbours.begin(), c.neighbours.end());
  c.neighbours.erase(std::unique(c.neighbours.begin(), c.neighbours.end()), c.neighbours.end());
  return c;
}

/// 3D: vertex enumeration. Every triple of planes (box faces and all bisectors) is intersected;
/// points inside all half-spaces are vertices; a plane with a polygon of positive area is a face.
BruteCell brute_cell_3d(const PointMatrix<3>& P, Index I, const Box<3>& box) {
  struct Plane {
    Vec<3> n;
    double c;
    Index label;
  };
  const Vec<3> X = P.col(I);
  std::vector<Plane> planes;
  for (int d = 0; d < 3; ++d) {
    Vec<3> e = Vec<3>::Zero();
    e[d] = 1.0;
    planes.push_back({-e, -(box.lo[d] - X[d]), -1});
    planes.push_back({e, box.hi[d] - X[d], -1});
  }
  for (Index J = 0; J < P.cols(); ++J)
    if (J != I) {
      const Vec<3> n = P.col(J) - X;
      planes.push_back({n / n.norm(), 0.5 * n.norm(), J});
    }
  const double tol = 1e-10;
  std::vector<Vec<3>> verts;
  const std::size_t np = planes.size();
  for (std::size_t i = 0; i < np; ++i)
    for (std::size_t j = i + 1; j < np; ++j)
      for (std::size_t k = j + 1; k < np; ++k) {
        Eigen::Matrix3d A;
        A.row(0) = planes[i].n.transpose(), A.row(1) = planes[j].n.transpose(),
        A.row(2) = planes[k].n.transpose();
        const double det = A.determinant();
        if (std::abs(det) < 1e-12) continue;
        const Vec<3> x = A.inverse() * Vec<3>(planes[i].c, planes[j].c, planes[k].c);
        bool inside = true;
        for (const Plane& q : planes)
          if (q.n.dot(x) > q.c + tol) {
            inside = false;
            break;
          }
        if (!inside) continue;
        bool dup = false;
        for (const auto& v : verts) dup |= (v - x).norm() < 1e-9;
        if (!dup) verts.push_back(x);
      }
  BruteCell c;
  for (const auto& v : verts) c.h = std::max(c.h, v.norm());
  for (const Plane& q : planes) {
    std::vector<Vec<3>> f;
    for (const auto& v : verts)
      if (std::abs(q.n.dot(v) - q.c) < 1e-9) f.push_back(v);
    if (f.size() < 3) continue;
    Vec<3> g = Vec<3>::Zero();
    for (const auto& v : f) g += v;
    g /= static_cast<double>(f.size());
    const Vec<3> u = (f[0] - g).normalized(), w = q.n.cross(u);
    std::sort(f.begin(), f.end(), [&](const Vec<3>& a, const Vec<3>& b) {
      return std::atan2((a - g).dot(w), (a - g).dot(u)) < std::atan2((b - g).dot(w), (b - g).dot(u));
    });
    double area = 0.0;
    for (std::size_t i = 0; i < f.size(); ++i)
      area += 0.5 * (f[i] - g).cross(f[(i + 1) % f.size()] - g).dot(q.n);
    if (area < 1e-12) continue;
    c.volume += q.c * area / 3.0;
    if (q.label >= 0) c.neighbours.push_back(q.label);
  }
  std::sort(c.neighbours.begin(), c.neighbours.end());
  return c;
}

/// Clip with ALL other nodes (meld's clipper, index order, no security stop, no kd-tree).
template <int Dim>
BruteCell clip_all(const PointMatrix<Dim>& P, Index I, const Box<Dim>& box) {
  meld::detail::ConvexCell<Dim> cell;
  const Vec<Dim> X = P.col(I);
  cell.reset(box.lo - X, box.hi - X);
  const double eps = 0.25e-10 * box.diagonal();
  for (Index J = 0; J < P.cols(); ++J)
    if (J != I) {
      const Vec<Dim> p = P.col(J) - X;
      cell.clip(p, p.squaredNorm(), J, eps);
    }
  cell.finish(eps);
  BruteCell c;
  c.volume = cell.volume();
  c.h = std::sqrt(cell.max_r2());
  cell.neighbours(c.neighbours);
  std::sort(c.neighbours.begin(), c.neighbours.end());
  return c;
}

template <int Dim>
BruteCell brute_cell(const PointMatrix<Dim>& P, Index I, const Box<Dim>& box) {
  if constexpr (Dim == 2)
    return brute_cell_2d(P, I, box);
  else
    return brute_cell_3d(P, I, box);
}

/// A graded cloud: a coarse grid of spacing H over the unit box with a patch of spacing H/4
/// replacing it in [lo, hi]^Dim; both jittered by `jitter` times their spacing.
template <int Dim>
PointMatrix<Dim> graded_cloud(double H, double lo, double hi, double jitter, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Vec<Dim>> pts;
  auto in_patch = [&](const Vec<Dim>& x) { return (x.array() > lo).all() && (x.array() < hi).all(); };
  for (const double h : {H, H / 4}) {
    const int m = static_cast<int>(std::lround(1.0 / h));
    const PointMatrix<Dim> G = grid<Dim>(m, h, 0.5);
    for (Index i = 0; i < G.cols(); ++i) {
      Vec<Dim> x = G.col(i);
      if (in_patch(x) != (h < H)) continue;
      for (int d = 0; d < Dim; ++d) x[d] += jitter * h * u(rng);
      pts.push_back(x);
    }
  }
  PointMatrix<Dim> P(Dim, static_cast<Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) P.col(static_cast<Index>(i)) = pts[i];
  return P;
}

}  // namespace

// ---- Box --------------------------------------------------------------------------------------

TEST_CASE("Box: volume, containment, around") {
  Box<3> b{Vec<3>(0, -1, 2), Vec<3>(1, 1, 5)};
  CHECK(b.volume() == doctest::Approx(6.0));
  CHECK(b.valid());
  CHECK(b.contains(Vec<3>(0, 0, 2)));  // on a face: closed box
  CHECK_FALSE(b.contains(Vec<3>(-1e-9, 0, 3)));
  CHECK(b.contains(Vec<3>(-1e-9, 0, 3), 1e-8));
  PointMatrix<2> P(2, 3);
  P << 0, 2, 1, 1, 3, 0;
  const auto a = Box<2>::around(P);
  CHECK(a.lo == Vec<2>(0, 0));
  CHECK(a.hi == Vec<2>(2, 3));
  const auto p = Box<2>::around(P, 0.1);
  const double pad = 0.1 * std::sqrt(13.0);
  CHECK(p.lo[0] == doctest::Approx(-pad));
  CHECK(p.hi[1] == doctest::Approx(3 + pad));
  CHECK_FALSE(Box<2>{Vec<2>(0, 0), Vec<2>(1, 0)}.valid());
  CHECK_THROWS_AS(Box<2>::around(PointMatrix<2>(2, 0)), meld::Error);
}

// ---- regular grids ----------------------------------------------------------------------------

TEST_CASE_TEMPLATE(
    "grid, nodes on the box faces: h = a sqrt(Dim)/2, volumes a^Dim / 2^(boundary axes), "
    "natural neighbours = the face neighbours",
    T, std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const int m = Dim == 2 ? 11 : 6;
  const double a = 0.1 * 10.0 / (m - 1);  // box [0, 1]: nodes on every face, edge and corner
  const auto P = grid<Dim>(m, a, 0.0);
  KdTree<Dim> tree(P);
  const Box<Dim> box{Vec<Dim>::Zero(), Vec<Dim>::Ones()};
  const auto vd = meld::voronoi(tree, box);
  REQUIRE(vd.size() == P.cols());
  CHECK(vd.volume.sum() == doctest::Approx(1.0).epsilon(1e-12));
  CHECK(vd.one_sided_pairs == 0);
  for (Index I = 0; I < P.cols(); ++I) {
    const auto ijk = grid_ijk<Dim>(I, m);
    const int on_boundary = ((ijk == 0) || (ijk == m - 1)).count();
    CHECK(vd.h[I] == doctest::Approx(a * std::sqrt(double(Dim)) / 2).epsilon(1e-12));
    CHECK(vd.volume[I] == doctest::Approx(std::pow(a, Dim) / std::pow(2.0, on_boundary)).epsilon(1e-12));
    CHECK(as_vector<Dim>(vd.neighbours(I)) == grid_face_neighbours<Dim>(I, m));
  }
  CHECK(count_one_sided_raw(tree, box) == 0);
}

TEST_CASE_TEMPLATE("grid, cell-centred nodes: every cell is the lattice cube, boundary cells end on the box",
                   T, std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const int m = Dim == 2 ? 13 : 7;
  const double a = 0.1;  // not a power of two: the bisectors are not exact in binary
  const auto P = grid<Dim>(m, a, 0.5);
  KdTree<Dim> tree(P);
  const Box<Dim> box{Vec<Dim>::Zero(), Vec<Dim>::Constant(m * a)};
  meld::VoronoiOptions opt;
  opt.keep_vertices = true;
  const auto vd = meld::voronoi(tree, box, opt);
  CHECK(vd.volume.sum() == doctest::Approx(box.volume()).epsilon(1e-12));
  for (Index I = 0; I < P.cols(); ++I) {
    CHECK(vd.h[I] == doctest::Approx(a * std::sqrt(double(Dim)) / 2).epsilon(1e-12));
    CHECK(vd.volume[I] == doctest::Approx(std::pow(a, Dim)).epsilon(1e-12));
    CHECK(as_vector<Dim>(vd.neighbours(I)) == grid_face_neighbours<Dim>(I, m));
    // the vertices are the 2^Dim cube corners, each once
    const auto& V = vd.vertices[static_cast<std::size_t>(I)];
    REQUIRE(V.size() == (Dim == 2 ? 4u : 8u));
    for (const auto& v : V) CHECK(((v - P.col(I)).cwiseAbs().array() - a / 2).abs().maxCoeff() < 1e-12);
  }
}

TEST_CASE("FCC and BCC lattices: cells with degree-4 vertices and touching next-nearest bisectors") {
  // FCC, cube edge a: rhombic dodecahedron, 12 neighbours, volume a^3/4, h = a/2 (the degree-4
  // vertices, through which the 6 bisectors of the second shell pass without cutting).
  // BCC, cube edge a: truncated octahedron, 14 neighbours, volume a^3/2, h = a sqrt(5)/4.
  struct Lattice {
    std::vector<Vec<3>> basis;
    std::size_t neighbours;
    double volume, h;
  };
  const double a = 0.3;
  const Lattice lattices[] = {
      {{Vec<3>(0, 0, 0), Vec<3>(0.5, 0.5, 0), Vec<3>(0.5, 0, 0.5), Vec<3>(0, 0.5, 0.5)},
       12,
       a * a * a / 4,
       a / 2},
      {{Vec<3>(0, 0, 0), Vec<3>(0.5, 0.5, 0.5)}, 14, a * a * a / 2, a * std::sqrt(5.0) / 4}};
  for (const auto& L : lattices) {
    const int m = 6;
    std::vector<Vec<3>> pts;
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j)
        for (int k = 0; k < m; ++k)
          for (const auto& b : L.basis) pts.push_back(a * (Vec<3>(i, j, k) + b));
    PointMatrix<3> P(3, static_cast<Index>(pts.size()));
    for (std::size_t i = 0; i < pts.size(); ++i) P.col(static_cast<Index>(i)) = pts[i];
    KdTree<3> tree(P);
    const Box<3> box{Vec<3>::Constant(-0.25 * a), Vec<3>::Constant((m - 0.25) * a)};
    const auto vd = meld::voronoi(tree, box);
    CHECK(vd.volume.sum() == doctest::Approx(box.volume()).epsilon(1e-12));
    CHECK(vd.one_sided_pairs == 0);
    int interior = 0;
    for (Index I = 0; I < P.cols(); ++I) {
      const Vec<3> x = P.col(I);
      if ((x.array() < 1.5 * a).any() || (x.array() > (m - 2.5) * a).any()) continue;
      ++interior;
      CHECK(vd.neighbours(I).size() == L.neighbours);
      CHECK(vd.volume[I] == doctest::Approx(L.volume).epsilon(1e-12));
      CHECK(vd.h[I] == doctest::Approx(L.h).epsilon(1e-12));
      for (const Index J : vd.neighbours(I)) {  // FCC: the nearest shell; BCC: the two nearest
        const double r = (P.col(J) - x).norm();
        if (L.neighbours == 12)
          CHECK(r == doctest::Approx(a / std::sqrt(2.0)).epsilon(1e-12));
        else
          CHECK((std::abs(r - a * std::sqrt(3.0) / 2) < 1e-12 || std::abs(r - a) < 1e-12));
      }
    }
    CHECK(interior > 10);
  }
}

TEST_CASE("cospherical corners of a cube: only edge-adjacent corners are natural neighbours") {
  // Eight cospherical nodes: all cells meet at the centre; cells of face-diagonal and opposite
  // corners touch only along a segment or at a point.
  PointMatrix<3> P(3, 8);
  for (int v = 0; v < 8; ++v) P.col(v) = Vec<3>(v & 1, (v >> 1) & 1, (v >> 2) & 1);
  KdTree<3> tree(P);
  const Box<3> box{Vec<3>::Constant(-1), Vec<3>::Constant(2)};
  const auto vd = meld::voronoi(tree, box);
  for (Index I = 0; I < 8; ++I) {
    CHECK(vd.volume[I] == doctest::Approx(27.0 / 8).epsilon(1e-12));
    CHECK(vd.h[I] == doctest::Approx(std::sqrt(3.0)).epsilon(1e-12));  // to the far box corner
    std::vector<Index> expect = {I ^ 1, I ^ 2, I ^ 4};
    std::sort(expect.begin(), expect.end());
    CHECK(as_vector<3>(vd.neighbours(I)) == expect);
  }
  CHECK(vd.one_sided_pairs == 0);
}

// ---- random clouds ------------------------------------------------------------------------------

TEST_CASE_TEMPLATE("random cloud: volumes sum to the box volume, neighbours symmetric", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  Box<Dim> box;
  box.lo = Vec<Dim>::LinSpaced(-1.0, 3.0);
  box.hi = box.lo + Vec<Dim>::LinSpaced(0.5, 2.5);
  for (const int n : {1, 2, 10, 3000}) {
    CAPTURE(n);
    const auto P = random_cloud<Dim>(n, 17u + static_cast<unsigned>(n), box);
    KdTree<Dim> tree(P);
    const auto vd = meld::voronoi(tree, box);
    CHECK(std::abs(vd.volume.sum() - box.volume()) <= 1e-10 * box.volume());
    CHECK(vd.volume.minCoeff() > 0);
    CHECK(vd.one_sided_pairs == 0);
    for (Index I = 0; I < n; ++I)
      for (const Index J : vd.neighbours(I)) {
        CHECK(J != I);
        CHECK(vd.h[I] >= 0.5 * (P.col(J) - P.col(I)).norm() * (1 - 1e-12));
      }
    if (n == 1) CHECK(vd.h[0] == doctest::Approx((box.hi - P.col(0)).cwiseMax(P.col(0) - box.lo).norm()));
  }
  const auto P = random_cloud<Dim>(400, 5, box);
  KdTree<Dim> tree(P);
  CHECK(count_one_sided_raw(tree, box) == 0);
}

TEST_CASE_TEMPLATE("random cloud with nodes on the box faces and corners", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  for (const int n : {Dim == 2 ? 100 : 40, 1500}) {
    CAPTURE(n);
    auto P = random_cloud<Dim>(n, 3);
    std::mt19937 rng(9);
    for (Index i = 0; i < n / 3; ++i) {  // snap a third to the faces, 2^Dim to the corners
      P(static_cast<int>(rng() % Dim), i) = static_cast<double>(rng() % 2);
      if (i < 1 << Dim) P.col(i) = grid<Dim>(2, 1.0, 0.0).col(i);
    }
    KdTree<Dim> tree(P);
    const Box<Dim> box;
    const auto vd = meld::voronoi(tree, box);
    CHECK(std::abs(vd.volume.sum() - 1.0) <= 1e-10);
    CHECK(vd.volume.minCoeff() > 0);
    CHECK(vd.one_sided_pairs == 0);
    for (Index I = 0; I < std::min(n, 100); ++I) {
      const auto b = n < 1000 ? brute_cell<Dim>(P, I, box) : clip_all<Dim>(P, I, box);
      CHECK(vd.volume[I] == doctest::Approx(b.volume).epsilon(1e-9));
      CHECK(vd.h[I] == doctest::Approx(b.h).epsilon(1e-9));
      CHECK(as_vector<Dim>(vd.neighbours(I)) == b.neighbours);
    }
  }
}

TEST_CASE_TEMPLATE("security stop drops no cutting neighbour: agreement with brute force", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  for (const unsigned seed : {1u, 2u, 3u, 4u}) {
    const int n = Dim == 2 ? 120 : 45;
    const auto P = random_cloud<Dim>(n, seed);
    KdTree<Dim> tree(P);
    const Box<Dim> box;
    meld::VoronoiOptions opt;
    opt.batch = 4;  // force the radius rounds
    const auto vd = meld::voronoi(tree, box, opt);
    for (Index I = 0; I < n; ++I) {
      const auto b = brute_cell<Dim>(P, I, box);  // independent oracle
      CHECK(vd.volume[I] == doctest::Approx(b.volume).epsilon(1e-9));
      CHECK(vd.h[I] == doctest::Approx(b.h).epsilon(1e-9));
      CHECK(as_vector<Dim>(vd.neighbours(I)) == b.neighbours);
      const auto c = clip_all<Dim>(P, I, box);  // every other node, no stop
      CHECK(vd.volume[I] == doctest::Approx(c.volume).epsilon(1e-12));
      CHECK(vd.h[I] == doctest::Approx(c.h).epsilon(1e-12));
      CHECK(as_vector<Dim>(vd.neighbours(I)) == c.neighbours);
    }
  }
}

TEST_CASE_TEMPLATE("results do not depend on the batch size", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const auto P = random_cloud<Dim>(2000, 77);
  KdTree<Dim> tree(P);
  meld::VoronoiOptions a, b;
  a.batch = 3, b.batch = 64;
  const auto va = meld::voronoi(tree, Box<Dim>{}, a), vb = meld::voronoi(tree, Box<Dim>{}, b);
  CHECK((va.volume - vb.volume).cwiseAbs().maxCoeff() < 1e-15);
  CHECK((va.h - vb.h).cwiseAbs().maxCoeff() < 1e-15);
  CHECK(va.neighbour_ids == vb.neighbour_ids);
}

// ---- graded clouds --------------------------------------------------------------------------------

TEST_CASE_TEMPLATE("graded cloud: a refined patch next to a coarse region", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const double H = Dim == 2 ? 0.05 : 0.125;
  for (const double jitter : {0.0, 0.2}) {
    CAPTURE(jitter);
    const auto P = graded_cloud<Dim>(H, 0.25, 0.625, jitter, 7);
    KdTree<Dim> tree(P);
    const Box<Dim> box;
    const auto vd = meld::voronoi(tree, box);
    CHECK(std::abs(vd.volume.sum() - 1.0) <= 1e-10);
    CHECK(vd.one_sided_pairs == 0);
    // h follows the local spacing s (H or H/4, times sqrt(Dim)/2): interface cells of the patch
    // reach into the coarse gap, so h/s stays within the refinement ratio 4 (plus the jitter),
    // and so does the ratio between natural neighbours.
    std::vector<meld::Neighbour> hits;
    for (Index I = 0; I < P.cols(); ++I) {
      const Vec<Dim> x = P.col(I);
      const bool fine = (x.array() > 0.25).all() && (x.array() < 0.625).all();
      const double s = (fine ? H / 4 : H) * std::sqrt(double(Dim)) / 2;
      CHECK(vd.h[I] >= 0.8 * s);
      CHECK(vd.h[I] <= 4.5 * s);
      tree.nearest(x, 2, hits);
      CHECK(vd.h[I] >= 0.5 * std::sqrt(hits[1].dist2));
      for (const Index J : vd.neighbours(I)) CHECK(vd.h[I] <= 4.5 * vd.h[J]);
      if (jitter == 0.0) {
        const bool deep_fine = (x.array() > 0.25 + H).all() && (x.array() < 0.625 - H).all();
        const bool deep_coarse = (x.array() < 0.25 - H).any() || (x.array() > 0.625 + H).any();
        if (deep_fine || deep_coarse) CHECK(vd.h[I] == doctest::Approx(s).epsilon(1e-12));
        const bool interior = (x.array() > H).all() && (x.array() < 1 - H).all();
        if (interior && (deep_fine || deep_coarse)) CHECK(vd.neighbours(I).size() == 2 * Dim);
      }
    }
    // the security stop near the coarse side: compare with clipping by every node
    for (Index I = 0; I < P.cols(); I += std::max<Index>(1, P.cols() / 150)) {
      const auto c = clip_all<Dim>(P, I, box);
      CHECK(vd.volume[I] == doctest::Approx(c.volume).epsilon(1e-12));
      CHECK(vd.h[I] == doctest::Approx(c.h).epsilon(1e-12));
      CHECK(as_vector<Dim>(vd.neighbours(I)) == c.neighbours);
    }
  }
}

TEST_CASE_TEMPLATE("extreme grading: a dense speck in a coarse cloud (vertex verification path)", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // Nodes at the speck's surface have cells reaching far out: their security ball holds the whole
  // speck. The cells must still be exact (compared with clipping by every node) and cheap.
  constexpr int Dim = T::value;
  const int coarse = Dim == 2 ? 200 : 300, fine = Dim == 2 ? 3000 : 3000;
  PointMatrix<Dim> P(Dim, coarse + fine);
  P.leftCols(coarse) = random_cloud<Dim>(coarse, 5);
  Box<Dim> speck;
  speck.lo = Vec<Dim>::Constant(0.41), speck.hi = Vec<Dim>::Constant(0.42);
  P.rightCols(fine) = random_cloud<Dim>(fine, 6, speck);
  KdTree<Dim> tree(P);
  const Box<Dim> box;
  const auto vd = meld::voronoi(tree, box);
  CHECK(std::abs(vd.volume.sum() - 1.0) <= 1e-10);
  CHECK(vd.one_sided_pairs == 0);
  for (Index I = 0; I < P.cols(); I += 9) {
    const auto c = clip_all<Dim>(P, I, box);
    CHECK(vd.volume[I] == doctest::Approx(c.volume).epsilon(1e-12));
    CHECK(vd.h[I] == doctest::Approx(c.h).epsilon(1e-12));
    CHECK(as_vector<Dim>(vd.neighbours(I)) == c.neighbours);
  }
}

// ---- per-node boxes, single cells, options --------------------------------------------------------

TEST_CASE_TEMPLATE("per-node boxes", T, std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const auto P = random_cloud<Dim>(500, 21);
  KdTree<Dim> tree(P);
  const Box<Dim> unit;
  const auto ref = meld::voronoi(tree, unit);
  // Boxes that contain the true cells (radius 3 h around the node, cut to the domain) change nothing.
  std::vector<Box<Dim>> boxes(static_cast<std::size_t>(P.cols()));
  for (Index I = 0; I < P.cols(); ++I) {
    const Vec<Dim> x = P.col(I);
    boxes[static_cast<std::size_t>(I)] = {(x.array() - 3 * ref.h[I]).max(0.0).matrix(),
                                          (x.array() + 3 * ref.h[I]).min(1.0).matrix()};
  }
  const auto vd = meld::voronoi(tree, std::span<const Box<Dim>>(boxes));
  CHECK((vd.volume - ref.volume).cwiseAbs().maxCoeff() < 1e-14);
  CHECK((vd.h - ref.h).cwiseAbs().maxCoeff() < 1e-14);
  CHECK(vd.neighbour_ids == ref.neighbour_ids);
  // Tight boxes clip the cells: each is then the cell of the node in its own box.
  for (Index I = 0; I < P.cols(); ++I) {
    const Vec<Dim> x = P.col(I);
    boxes[static_cast<std::size_t>(I)] = {(x.array() - 0.4 * ref.h[I]).matrix(),
                                          (x.array() + 0.3 * ref.h[I]).matrix()};
  }
  const auto tight = meld::voronoi(tree, std::span<const Box<Dim>>(boxes));
  for (Index I = 0; I < 50; ++I) {
    const auto c = clip_all<Dim>(P, I, boxes[static_cast<std::size_t>(I)]);
    CHECK(tight.volume[I] == doctest::Approx(c.volume).epsilon(1e-12));
    CHECK(tight.h[I] == doctest::Approx(c.h).epsilon(1e-12));
    CHECK(tight.volume[I] <= boxes[static_cast<std::size_t>(I)].volume() * (1 + 1e-12));
  }
  for (Index I = 0; I < P.cols(); ++I)  // made symmetric by union
    for (const Index J : tight.neighbours(I)) {
      const auto nj = tight.neighbours(J);
      CHECK(std::binary_search(nj.begin(), nj.end(), I));
    }
  CHECK_THROWS_AS(meld::voronoi(tree, std::span<const Box<Dim>>(boxes.data(), 3)), meld::Error);
}

TEST_CASE_TEMPLATE("voronoi_cell agrees with the full diagram", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const auto P = random_cloud<Dim>(1500, 31);
  KdTree<Dim> tree(P);
  const Box<Dim> box;
  meld::VoronoiOptions opt;
  opt.keep_vertices = true;
  const auto vd = meld::voronoi(tree, box, opt);
  for (Index I = 0; I < P.cols(); I += 7) {
    const auto c = meld::voronoi_cell(tree, I, box);
    CHECK(c.volume == vd.volume[I]);
    CHECK(c.h == vd.h[I]);
    CHECK(c.neighbours == as_vector<Dim>(vd.neighbours(I)));
    REQUIRE(c.vertices.size() == vd.vertices[static_cast<std::size_t>(I)].size());
    double hv = 0.0;
    for (std::size_t k = 0; k < c.vertices.size(); ++k) {
      CHECK(c.vertices[k] == vd.vertices[static_cast<std::size_t>(I)][k]);
      hv = std::max(hv, (c.vertices[k] - P.col(I)).norm());
      // a vertex is no closer to any other node than to its own
      std::vector<meld::Neighbour> nn;
      tree.nearest(c.vertices[k], 1, nn);
      CHECK(std::sqrt(nn[0].dist2) >= (c.vertices[k] - P.col(I)).norm() * (1 - 1e-9));
    }
    CHECK(hv == doctest::Approx(c.h).epsilon(1e-14));
  }
}

TEST_CASE_TEMPLATE("neighbours and vertices are optional", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const auto P = random_cloud<Dim>(300, 2);
  KdTree<Dim> tree(P);
  meld::VoronoiOptions opt;
  opt.neighbours = false;
  const auto vd = meld::voronoi(tree, Box<Dim>{}, opt);
  CHECK(vd.neighbour_offsets.empty());
  CHECK(vd.neighbour_ids.empty());
  CHECK(vd.vertices.empty());
  CHECK(std::abs(vd.volume.sum() - 1.0) < 1e-12);
  KdTree<Dim> empty;
  CHECK(meld::voronoi(empty, Box<Dim>{}).size() == 0);
}

TEST_CASE("results do not depend on the thread count") {
#if defined(MELD_HAVE_OPENMP)
  const auto P = random_cloud<3>(20000, 4);
  KdTree<3> tree(P);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto one = meld::voronoi(tree, Box<3>{});
  omp_set_num_threads(std::max(2, saved));
  const auto many = meld::voronoi(tree, Box<3>{});
  omp_set_num_threads(saved);
  CHECK(one.volume == many.volume);
  CHECK(one.h == many.h);
  CHECK(one.neighbour_ids == many.neighbour_ids);
  CHECK(one.neighbour_offsets == many.neighbour_offsets);
#else
  MESSAGE("built without OpenMP");
#endif
}

// ---- input errors ----------------------------------------------------------------------------------

TEST_CASE_TEMPLATE("coincident nodes are an error naming both", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  auto P = random_cloud<Dim>(200, 8);
  P.col(117) = P.col(42);
  P(0, 117) += 1e-13;  // below the tolerance 1e-10 * diagonal
  KdTree<Dim> tree(P);
  std::string msg;
  try {
    meld::voronoi(tree, Box<Dim>{});
  } catch (const meld::Error& e) {
    msg = e.what();
  }
  CHECK(msg.find("nodes 42 and 117 coincide") != std::string::npos);
  CHECK_THROWS_WITH_AS(meld::voronoi_cell(tree, 117, Box<Dim>{}), doctest::Contains("nodes 42 and 117"),
                       meld::Error);
  P(0, 117) += 1e-7;  // well above: fine
  KdTree<Dim> ok(P);
  CHECK(std::abs(meld::voronoi(ok, Box<Dim>{}).volume.sum() - 1.0) < 1e-10);
}

TEST_CASE_TEMPLATE("a node outside its box is an error naming it", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  auto P = random_cloud<Dim>(50, 8);
  P(Dim - 1, 13) = 1.001;
  KdTree<Dim> tree(P);
  CHECK_THROWS_WITH_AS(meld::voronoi(tree, Box<Dim>{}), doctest::Contains("node 13"), meld::Error);
  CHECK_THROWS_WITH_AS(meld::voronoi_cell(tree, 13, Box<Dim>{}), doctest::Contains("node 13"), meld::Error);
  CHECK_NOTHROW(meld::voronoi_cell(tree, 12, Box<Dim>{}));
  CHECK_THROWS_AS(meld::voronoi_cell(tree, 50, Box<Dim>{}), meld::Error);
  Box<Dim> flat;
  flat.hi[0] = 0.0;
  CHECK_THROWS_AS(meld::voronoi(tree, flat), meld::Error);
  meld::VoronoiOptions bad;
  bad.batch = 0;
  CHECK_THROWS_AS(meld::voronoi(tree, Box<Dim>{}, bad), meld::Error);
}

// ---- failures are values inside, meld::Error outside ----------------------------------------------

TEST_CASE_TEMPLATE("a clip reports its outcome; one that would remove the whole cell changes nothing", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  using meld::detail::Clip;
  // The box [0.5, 1] x [-1, 1]^(Dim-1) relative to a node outside it: the bisector of a node at
  // p = 0.8 e_0 (the plane x = 0.4) has every vertex strictly outside, which a real cell never sees.
  Vec<Dim> lo = Vec<Dim>::Constant(-1.0), hi = Vec<Dim>::Ones();
  lo[0] = 0.5;
  const double eps = 1e-12, v0 = Dim == 2 ? 1.0 : 2.0;
  meld::detail::ConvexCell<Dim> cell;
  cell.reset(lo, hi);
  cell.finish(eps);
  REQUIRE(cell.volume() == doctest::Approx(v0).epsilon(1e-14));
  const double v_start = cell.volume(), r2 = cell.max_r2();
  Vec<Dim> p = Vec<Dim>::Zero();
  p[0] = 0.8;
  CHECK(cell.clip(p, 0.64, 7, eps) == Clip::kInconsistent);
  cell.finish(eps);
  CHECK(cell.volume() == v_start);  // bitwise: nothing moved
  CHECK(cell.max_r2() == r2);
  std::vector<Index> nb;
  cell.neighbours(nb);
  CHECK(nb.empty());
  // The cell is still usable: a plane beyond it changes nothing, one through x = 0.75 halves it.
  p[0] = 3.0;
  CHECK(cell.clip(p, 9.0, 8, eps) == Clip::kUnchanged);
  p[0] = 1.5;
  CHECK(cell.clip(p, 2.25, 9, eps) == Clip::kCut);
  cell.finish(eps);
  CHECK(cell.volume() == doctest::Approx(v0 / 2).epsilon(1e-14));
  cell.neighbours(nb);
  CHECK(nb == std::vector<Index>{9});
}

TEST_CASE_TEMPLATE("a cell whose labels stay inconsistent at every band is a failure naming its node", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  // Node 0 is given a box it does not lie in (the public functions refuse that before building), so
  // the bisector with node 1 puts the whole box outside on every attempt.
  PointMatrix<Dim> P = PointMatrix<Dim>::Constant(Dim, 2, 0.5);
  P(0, 0) = 0.1;
  P(0, 1) = 0.3;
  KdTree<Dim> tree(P);
  Box<Dim> box;
  box.lo[0] = 0.6;
  meld::detail::VoronoiCellBuilder<Dim> builder(tree, {32, 1e-10});
  const auto failure = builder.build(0, box);
  REQUIRE(failure.has_value());
  CHECK(failure->kind == meld::detail::CellFailure::kInconsistent);
  CHECK(failure->node == 0);
  CHECK_THROWS_WITH_AS(failure->raise(),
                       doctest::Contains("the cell of node 0 could not be built consistently"), meld::Error);
  // With its own box the same node builds, and the builder is reusable after the failure.
  CHECK_FALSE(builder.build(0, Box<Dim>{}).has_value());
  CHECK(builder.cell().volume() == doctest::Approx(0.2).epsilon(1e-14));
  CHECK(builder.h() == doctest::Approx(std::sqrt(0.01 + (Dim - 1) * 0.25)).epsilon(1e-14));
}

TEST_CASE_TEMPLATE("several coincident pairs: the error names the lowest failing node, whatever the threads",
                   T, std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  auto P = random_cloud<Dim>(3000, 9);
  for (const auto& [a, b] : {std::pair<Index, Index>{2900, 2990}, {7, 1500}, {40, 41}}) {
    P.col(b) = P.col(a);
    P(0, b) += 1e-13;
  }
  KdTree<Dim> tree(P);
  auto message = [&] {
    std::string msg;
    try {
      meld::voronoi(tree, Box<Dim>{});
    } catch (const meld::Error& e) {
      msg = e.what();
    }
    return msg;
  };
#if defined(MELD_HAVE_OPENMP)
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const std::string one = message();
  omp_set_num_threads(std::max(2, saved));
  const std::string many = message();
  omp_set_num_threads(saved);
  CHECK(one == many);
#else
  const std::string one = message();
#endif
  CHECK(one.find("voronoi: nodes 7 and 1500 coincide (distance ") == 0);
  // Its own cell alone reports the same pair.
  CHECK_THROWS_WITH_AS(meld::voronoi_cell(tree, 1500, Box<Dim>{}),
                       doctest::Contains("nodes 7 and 1500 coincide"), meld::Error);
}

TEST_CASE_TEMPLATE("any finite scale terminates with the cells of scale 1: clouds at 1e-200 and 1e300", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // Squared distances underflow below about 1e-170 and overflow at 1e300: the neighbour search
  // stopped growing its radius and looped forever. Now the cloud is scaled by a power of two.
  constexpr int Dim = T::value;
  const auto P = random_cloud<Dim>(300, 41);
  const KdTree<Dim> tree(P);
  const Box<Dim> unit;
  meld::VoronoiOptions opt;
  opt.keep_vertices = true;
  const auto ref = meld::voronoi(tree, unit, opt);
  std::vector<Box<Dim>> boxes(static_cast<std::size_t>(P.cols()));
  for (Index I = 0; I < P.cols(); ++I)
    boxes[static_cast<std::size_t>(I)] = {(P.col(I).array() - 3 * ref.h[I]).max(0.0).matrix(),
                                          (P.col(I).array() + 3 * ref.h[I]).min(1.0).matrix()};
  for (const double scale : {1e-200, 1e-170, 1e150, 1e300}) {
    CAPTURE(scale);
    const PointMatrix<Dim> Ps = P * scale;
    const KdTree<Dim> ts(Ps);
    const Box<Dim> box{unit.lo * scale, unit.hi * scale};
    const auto vd = meld::voronoi(ts, box, opt);
    CHECK(vd.neighbour_offsets == ref.neighbour_offsets);
    CHECK(vd.neighbour_ids == ref.neighbour_ids);
    CHECK((vd.h / scale - ref.h).cwiseAbs().maxCoeff() <= 1e-12 * ref.h.maxCoeff());
    // A volume is compared where it is a representable number (1e-600 in 3D at 1e-200 is not).
    const double vscale = std::pow(scale, Dim);
    if (std::isnormal(vscale))
      CHECK((vd.volume / vscale - ref.volume).cwiseAbs().maxCoeff() <= 1e-12 * ref.volume.maxCoeff());
    for (Index I = 0; I < P.cols(); I += 37) {
      REQUIRE(vd.vertices[static_cast<std::size_t>(I)].size() ==
              ref.vertices[static_cast<std::size_t>(I)].size());
      for (std::size_t k = 0; k < vd.vertices[static_cast<std::size_t>(I)].size(); ++k)
        CHECK((vd.vertices[static_cast<std::size_t>(I)][k] / scale -
               ref.vertices[static_cast<std::size_t>(I)][k])
                  .norm() <= 1e-12);
      const auto c = meld::voronoi_cell(ts, I, box);
      CHECK(c.neighbours == as_vector<Dim>(ref.neighbours(I)));
      CHECK(c.h / scale == doctest::Approx(ref.h[I]).epsilon(1e-12));
    }
    std::vector<Box<Dim>> sboxes = boxes;
    for (auto& b : sboxes) b = {b.lo * scale, b.hi * scale};
    const auto pn = meld::voronoi(ts, std::span<const Box<Dim>>(sboxes));
    CHECK(pn.neighbour_ids == ref.neighbour_ids);
    CHECK((pn.h / scale - ref.h).cwiseAbs().maxCoeff() <= 1e-12 * ref.h.maxCoeff());
    // Coincident nodes are still named, with the distance at the input's scale.
    PointMatrix<Dim> Pc = Ps;
    Pc.col(5) = Pc.col(9);
    const KdTree<Dim> tc(Pc);
    CHECK_THROWS_WITH_AS(meld::voronoi(tc, box), doctest::Contains("nodes 5 and 9 coincide"), meld::Error);
  }
}

TEST_CASE("nodes 1e-200 apart in a cloud 1e-20 wide are coincident, and the search ends") {
  // Found by fuzzing (tests/fuzz/corpus/shape_pipeline/finding1_voronoi_hang_underflow.csv): scaled
  // to the cloud, the squared distances between the fine nodes still underflow to 0, the search
  // radius started at 0 and never grew. A 4 x 4 lattice of spacing 1e-200 with one node moved to
  // x = 2e-20.
  PointMatrix<2> P(2, 16);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) P.col(4 * i + j) = meld::Vec<2>(i * 1e-200, j * 1e-200);
  P.col(11) = meld::Vec<2>(2e-20, 0.0);
  const KdTree<2> tree(P);
  CHECK_THROWS_WITH_AS(meld::voronoi(tree, Box<2>::around(P)), doctest::Contains("coincide"), meld::Error);
}

TEST_CASE("a power-of-two scale gives the cells of scale 1 to the last bit") {
  const auto P = random_cloud<3>(200, 43);
  const auto ref = meld::voronoi(KdTree<3>(P), Box<3>{});
  const PointMatrix<3> Ps = P * 0x1p-700;
  const auto vd = meld::voronoi(KdTree<3>(Ps), Box<3>{Vec<3>::Zero(), Vec<3>::Constant(0x1p-700)});
  CHECK(vd.neighbour_ids == ref.neighbour_ids);
  CHECK((vd.h * 0x1p700 - ref.h).cwiseAbs().maxCoeff() == 0.0);
}
