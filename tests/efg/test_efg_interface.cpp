// Interface conformity of the FE-EFG coupling (DESIGN.md section 5). On a face shared by an FE
// element and an EFG cell the FE side interpolates the face's corner values (linearly in 2D,
// bilinearly in 3D) while the EFG side is sum_a N_a u_a over the EFG nodes whose supports reach the
// face. With random nodal values the two traces differ unless only the face's own corners reach
// it; with an affine field they agree (both reproduce affine fields).

#include "efg/efg_support.hpp"

#include <meld/approx/maxent.hpp>
#include <meld/efg/efg_zone.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <random>
#include <string>

namespace {

template <int Dim>
constexpr int kCorners = meld::corners_per_face<Dim>;

// A face shared by an EFG cell and an FE element: corner ids and positions in the EFG cell's
// counter-clockwise order (meld::face_corners) and the normal pointing out of the EFG cell.
template <int Dim>
struct InterfaceFace {
  std::array<meld::Index, kCorners<Dim>> ids{};
  Eigen::Matrix<double, Dim, kCorners<Dim>> X;
  meld::Vec<Dim> normal;
};

template <int Dim>
std::vector<InterfaceFace<Dim>> interface_faces(const meld::Mesh<Dim>& m, const std::vector<char>& is_efg) {
  using Key = std::array<meld::Index, kCorners<Dim>>;
  std::map<Key, std::vector<meld::CellFace>> by_corners;
  for (meld::Index c = 0; c < m.num_cells(); ++c)
    for (int f = 0; f < meld::faces_per_cell<Dim>; ++f) {
      Key k;
      const auto fc = meld::face_corners<Dim>(f);
      for (int a = 0; a < kCorners<Dim>; ++a) k[a] = m.cells[static_cast<std::size_t>(c)][fc[a]];
      std::sort(k.begin(), k.end());
      by_corners[k].push_back({c, f});
    }
  std::vector<InterfaceFace<Dim>> out;
  for (const auto& [key, owners] : by_corners) {
    if (owners.size() != 2) continue;
    const bool e0 = is_efg[static_cast<std::size_t>(owners[0].cell)];
    const bool e1 = is_efg[static_cast<std::size_t>(owners[1].cell)];
    if (e0 == e1) continue;
    const meld::CellFace own = e0 ? owners[0] : owners[1];
    InterfaceFace<Dim> f;
    const auto fc = meld::face_corners<Dim>(own.face);
    for (int a = 0; a < kCorners<Dim>; ++a) {
      f.ids[a] = m.cells[static_cast<std::size_t>(own.cell)][fc[a]];
      f.X.col(a) = m.nodes.col(f.ids[a]);
    }
    const meld::Vec<Dim> centre = f.X.rowwise().mean();
    meld::Vec<Dim> n;
    if constexpr (Dim == 2) {
      const meld::Vec<2> t = f.X.col(1) - f.X.col(0);
      n = meld::Vec<2>(t[1], -t[0]);
    } else {
      n = (f.X.col(2) - f.X.col(0)).cross(f.X.col(3) - f.X.col(1));
    }
    n.normalize();
    if (n.dot(centre - m.centroid(own.cell)) < 0.0) n = -n;
    f.normal = n;
    out.push_back(f);
  }
  return out;
}

// Corner weights of the face at parametric point (s, t) in [-1, 1]^(Dim-1): the FE trace.
template <int Dim>
std::array<double, kCorners<Dim>> face_weights(double s, double t) {
  if constexpr (Dim == 2) {
    (void)t;
    return {0.5 * (1.0 - s), 0.5 * (1.0 + s)};
  } else {
    return {0.25 * (1 - s) * (1 - t), 0.25 * (1 + s) * (1 - t), 0.25 * (1 + s) * (1 + t),
            0.25 * (1 - s) * (1 + t)};
  }
}

struct Conformity {
  double random = 0.0;  // largest |EFG trace - FE trace| / value range, random nodal values
  double affine = 0.0;  // the same for an affine field, relative to its range
  int faces = 0, points = 0;
  int on_hull = 0;            // points where every support node lies on the EFG side of the face
  int off_face_nonzero = 0;   // points where a node off the face's plane has N != 0
  int foreign_face_node = 0;  // points where a coplanar node other than a corner has N > 1e-14
  int failures = 0;           // shape-function evaluations that did not converge
  int min_support = 1 << 30, max_support = 0;
  double h_min = 0.0, h_max = 0.0;  // nodal spacing over the EFG zone
};

// Compare both traces at samples^(Dim-1) points per interface face (face corners and edges
// included) for the EFG zone of the cells in `region` with support factor `dmax`.
template <int Dim>
Conformity conformity(const meld::Mesh<Dim>& mesh, const std::function<bool(const meld::Vec<Dim>&)>& region,
                      double dmax, int samples = 7) {
  // The zone and family exactly as meld::HybridSolver builds them (EFG nodes, Voronoi spacing clipped
  // to the incident cells, supports d_I = dmax h_I; max-ent with its default parameters).
  const auto efg_cells = efg_test::cells_where<Dim>(mesh, region);
  const meld::EfgZone<Dim> zone(mesh, efg_cells, dmax);
  const meld::MaxEnt<Dim, meld::CubicSpline> family{};
  std::vector<char> is_efg(static_cast<std::size_t>(mesh.num_cells()), 0);
  for (meld::Index c : efg_cells) is_efg[static_cast<std::size_t>(c)] = 1;

  std::mt19937 rng(20240611u);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  Eigen::VectorXd u_rand(mesh.num_nodes()), u_aff(mesh.num_nodes());
  meld::Vec<Dim> g;
  for (int k = 0; k < Dim; ++k) g[k] = 0.7 - 0.45 * k;
  for (meld::Index i = 0; i < mesh.num_nodes(); ++i) {
    u_rand[i] = uni(rng);
    u_aff[i] = 0.3 + g.dot(mesh.nodes.col(i));
  }
  const double range_rand = u_rand.maxCoeff() - u_rand.minCoeff();
  const double range_aff = u_aff.maxCoeff() - u_aff.minCoeff();

  Conformity r;
  r.h_min = zone.spacing().minCoeff();
  r.h_max = zone.spacing().maxCoeff();
  meld::Support<Dim> sup;
  meld::ShapeValues<Dim> v;
  const auto faces = interface_faces<Dim>(mesh, is_efg);
  r.faces = static_cast<int>(faces.size());
  const int nt = Dim == 2 ? 1 : samples;
  for (const auto& f : faces) {
    const double a = (f.X.col(1) - f.X.col(0)).norm();  // an edge length, for tolerances
    for (int i = 0; i < samples; ++i)
      for (int j = 0; j < nt; ++j) {
        const double s = -1.0 + 2.0 * i / (samples - 1);
        const double t = Dim == 2 ? 0.0 : -1.0 + 2.0 * j / (samples - 1);
        const auto Nc = face_weights<Dim>(s, t);
        meld::Vec<Dim> x = meld::Vec<Dim>::Zero();
        double fe_rand = 0.0, fe_aff = 0.0;
        for (int c = 0; c < kCorners<Dim>; ++c) {
          x += Nc[c] * f.X.col(c);
          fe_rand += Nc[c] * u_rand[f.ids[c]];
          fe_aff += Nc[c] * u_aff[f.ids[c]];
        }
        ++r.points;
        zone.query(x, sup);
        r.min_support = std::min(r.min_support, sup.n);
        r.max_support = std::max(r.max_support, sup.n);
        double height = -1.0;  // largest signed distance of a support node beyond the face's plane
        for (int b = 0; b < sup.n; ++b) height = std::max(height, f.normal.dot(sup.X().col(b) - x));
        if (height <= 1e-12 * a) ++r.on_hull;
        if (family.evaluate_values(x, sup.X(), sup.d(), v) != meld::ShapeStatus::converged) {
          ++r.failures;
          continue;
        }
        double efg_rand = 0.0, efg_aff = 0.0;
        bool off_face = false, foreign = false;
        for (int b = 0; b < sup.n; ++b) {
          const double Nb = v.N()[b];
          const meld::Index I = sup.nodes[static_cast<std::size_t>(b)];
          efg_rand += Nb * u_rand[I];
          efg_aff += Nb * u_aff[I];
          if (Nb == 0.0) continue;
          // Weak Kronecker delta: off the face's plane N must vanish exactly. In the plane, a node
          // whose support only just reaches the point (prior ~ (1 - r)^3 ~ 1e-27 in the 2D case
          // below) contributes below round-off and is not counted.
          if (std::abs(f.normal.dot(sup.X().col(b) - x)) > 1e-12 * a)
            off_face = true;
          else if (std::abs(Nb) > 1e-14 && std::find(f.ids.begin(), f.ids.end(), I) == f.ids.end())
            foreign = true;
        }
        r.off_face_nonzero += off_face;
        r.foreign_face_node += foreign;
        r.random = std::max(r.random, std::abs(efg_rand - fe_rand) / range_rand);
        r.affine = std::max(r.affine, std::abs(efg_aff - fe_aff) / range_aff);
      }
  }
  return r;
}

template <int Dim>
bool planar(const meld::Vec<Dim>& x) {
  return x[0] < 0.5;
}
template <int Dim>
bool staircase(const meld::Vec<Dim>& x) {
  return x.sum() < 0.5 * Dim;
}

std::string describe(const Conformity& c) {
  return meld::detail::cat("mismatch ", c.random, " (random values), ", c.affine, " (affine) over ", c.points,
                           " points on ", c.faces, " faces; ", c.on_hull, " points on the local hull, ",
                           c.off_face_nonzero, " with N != 0 off the face, ", c.foreign_face_node,
                           " with N > 1e-14 at coplanar non-corner nodes; support sizes ", c.min_support, "-",
                           c.max_support);
}

}  // namespace

TEST_CASE("interface conformity in 3D at d_max = 1.5: planar and staircase interfaces") {
  const auto mesh = efg_test::box_with_boundary<3>(meld::Vec<3>::Zero(), meld::Vec<3>::Ones(), {4, 4, 4});
  // Planar interface x = 0.5: the EFG zone [0, 0.5] x [0, 1]^2 is convex, so every interface point
  // lies on the convex hull of the EFG nodes and max-ent takes its boundary (face) treatment: only
  // the nodes in the plane x = 0.5 get N != 0 (weak Kronecker delta). Coplanar neighbours of the face
  // reach a little way onto it, hence a small mismatch.
  const auto pl = conformity<3>(mesh, planar<3>, 1.5);
  MESSAGE("3D planar interface, d_max = 1.5: " << describe(pl));
  CHECK(pl.failures == 0);
  CHECK(pl.faces == 16);
  CHECK(pl.on_hull == pl.points);
  CHECK(pl.off_face_nonzero == 0);
  CHECK(pl.foreign_face_node > 0);  // the coplanar neighbours that cause the mismatch
  CHECK(pl.affine < 1e-12);
  CHECK(pl.random > 1e-6);  // DESIGN 5: not conforming in 3D at the default support size
  CHECK(pl.random < 0.5);
  // Staircase interface x + y + z = 1.5 (by cell centroids): the EFG zone is not convex. Next to
  // most interface faces a step of the zone (an EFG cell across one of the face's edges) sticks out
  // beyond the face's plane, so the EFG nodes that reach a point of the face lie on both sides of
  // its plane: the point is inside their hull, there is no boundary treatment, max-ent is an
  // ordinary interior evaluation and nodes off the face get N != 0. Only where no such step is
  // within reach (parts of faces near the domain boundary) is the point on the local hull.
  const auto st = conformity<3>(mesh, staircase<3>, 1.5);
  MESSAGE("3D staircase interface, d_max = 1.5: " << describe(st));
  CHECK(st.failures == 0);
  CHECK(st.on_hull < st.points / 2);
  CHECK(st.off_face_nonzero > 0);
  CHECK(st.affine < 1e-12);
  CHECK(st.random > 1e-6);
  CHECK(st.random < 0.5);
}

TEST_CASE(
    "interface conformity in 2D: a planar interface is exact when only an edge's two end nodes reach it") {
  // Cells half as wide across the interface as along it: a_x = 1/8, a_y = 1/4. On this grid every
  // node has h = |(a_x, a_y)| / 2, and d = d_max h = a_y (plus 1e-9 relative, so that the end nodes
  // certainly cover the whole edge) means: the edge's own end nodes reach every point of it, the
  // next nodes along the interface line reach it nowhere (beyond 1e-9 a_y from a node, where their
  // prior is about 1e-27), and the nodes at x = 0.5 - a_x reach it (max-ent needs Dim + 1 nodes with
  // a non-zero prior to detect the face; they get N = 0 exactly there).
  const double ax = 1.0 / 8.0, ay = 1.0 / 4.0;
  const auto mesh = efg_test::box_with_boundary<2>(meld::Vec<2>::Zero(), meld::Vec<2>::Ones(), {8, 4});
  const double h = 0.5 * std::hypot(ax, ay);
  const double dmax = (1.0 + 1e-9) * ay / h;
  // The EFG zone [0, 0.5] x [0, 1] is convex: the interface is on its hull (boundary treatment).
  const auto small = conformity<2>(mesh, planar<2>, dmax, 41);
  MESSAGE("2D planar interface, d_max = " << dmax << " (d = a_y): " << describe(small));
  CHECK(small.h_min == doctest::Approx(h).epsilon(1e-12));
  CHECK(small.h_max == doctest::Approx(h).epsilon(1e-12));
  CHECK(small.failures == 0);
  CHECK(small.faces == 4);
  CHECK(small.on_hull == small.points);
  CHECK(small.off_face_nonzero == 0);
  CHECK(small.foreign_face_node == 0);
  CHECK(small.random < 1e-14);
  CHECK(small.affine < 1e-14);

  // Default support (d_max = 2 in 2D): the next nodes along the interface line reach the edge.
  const auto wide = conformity<2>(mesh, planar<2>, 2.0, 41);
  MESSAGE("2D planar interface, d_max = 2.0: " << describe(wide));
  CHECK(wide.failures == 0);
  CHECK(wide.off_face_nonzero == 0);
  CHECK(wide.foreign_face_node > 0);
  CHECK(wide.random > 1e-3);
  CHECK(wide.affine < 1e-12);

  // Square cells and a staircase interface at the default support, for the record.
  const auto sq = efg_test::box_with_boundary<2>(meld::Vec<2>::Zero(), meld::Vec<2>::Ones(), {8, 8});
  const auto st = conformity<2>(sq, staircase<2>, 2.0, 41);
  MESSAGE("2D staircase interface, d_max = 2.0: " << describe(st));
  CHECK(st.failures == 0);
  CHECK(st.off_face_nonzero > 0);
  CHECK(st.affine < 1e-12);
}
