// Zienkiewicz-Zhu patch recovery of the FE zone (meld/adapt/zz_spr.hpp): fields linear in X are
// recovered exactly on distorted meshes and on non-convex FE zones, an affine elastic solution has
// zero estimated error, the effectivity index against a closed-form solution of homogeneous linear
// elasticity tends to 1, and patches too small or too flat for a fit give finite values.

#include <meld/adapt/zz_spr.hpp>
#include <meld/approx/maxent.hpp>
#include <meld/hybrid_solver.hpp>
#include <meld/material/elastic.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/topology.hpp>

#include <doctest/doctest.h>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

namespace {

using meld::Index;
template <int Dim>
using Vec = meld::Vec<Dim>;
template <int Dim>
using Mat = meld::Mat<Dim>;
using Six = Eigen::Matrix<double, 6, 1>;

// ---------------------------------------------------------------------------------------------
// Meshes, masks, point tables

template <int Dim>
std::vector<Index> outer_boundary_nodes(const meld::Mesh<Dim>& m) {
  std::vector<Index> ids;
  for (const auto& cf : meld::boundary_faces(m))
    for (int a : meld::face_corners<Dim>(cf.face))
      ids.push_back(m.cells[static_cast<std::size_t>(cf.cell)][static_cast<std::size_t>(a)]);
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  return ids;
}

// Box [0, size]^Dim with `div` cells; nodes off the outer boundary moved at random by up to
// `amplitude` cell sizes per direction. Node set "boundary": the outer boundary.
template <int Dim>
meld::Mesh<Dim> make_mesh(const std::array<int, Dim>& div, double amplitude, unsigned seed,
                          double size = 1.0) {
  auto m = meld::box_mesh<Dim>(Vec<Dim>::Zero(), Vec<Dim>::Constant(size), div);
  const auto b = outer_boundary_nodes(m);
  std::vector<char> fixed(static_cast<std::size_t>(m.num_nodes()), 0);
  for (Index i : b) fixed[static_cast<std::size_t>(i)] = 1;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> shift(-1.0, 1.0);
  for (Index i = 0; i < m.num_nodes(); ++i)
    if (!fixed[static_cast<std::size_t>(i)])
      for (int k = 0; k < Dim; ++k)
        m.nodes(k, i) += amplitude * size / div[static_cast<std::size_t>(k)] * shift(rng);
  m.node_sets["boundary"] = b;
  m.validate();
  return m;
}

template <int Dim>
std::vector<char> all_fe(const meld::Mesh<Dim>& m) {
  return std::vector<char>(static_cast<std::size_t>(m.num_cells()), 1);
}

// Cells whose centroid satisfies `keep` are FE.
template <int Dim>
std::vector<char> fe_where(const meld::Mesh<Dim>& m, const std::function<bool(const Vec<Dim>&)>& keep) {
  std::vector<char> f(static_cast<std::size_t>(m.num_cells()));
  for (Index c = 0; c < m.num_cells(); ++c) f[static_cast<std::size_t>(c)] = keep(m.centroid(c)) ? 1 : 0;
  return f;
}

// Cells of a box mesh with `div` cells whose grid position (i, j (, k)) satisfies `keep` are FE
// (box_mesh numbers cell (i, j, k) as i + n_x (j + n_y k)).
template <int Dim>
std::vector<char> fe_cells_where(const std::array<int, Dim>& div,
                                 const std::function<bool(const std::array<int, Dim>&)>& keep) {
  Index total = 1;
  for (int n : div) total *= n;
  std::vector<char> f(static_cast<std::size_t>(total));
  for (Index c = 0; c < total; ++c) {
    std::array<int, Dim> ijk;
    Index r = c;
    for (int k = 0; k < Dim; ++k) {
      ijk[static_cast<std::size_t>(k)] = static_cast<int>(r % div[static_cast<std::size_t>(k)]);
      r /= div[static_cast<std::size_t>(k)];
    }
    f[static_cast<std::size_t>(c)] = keep(ijk) ? 1 : 0;
  }
  return f;
}

// Gauss points of every cell (FE or not: the recovery must skip the others itself).
template <int Dim>
meld::PointTable<Dim> gauss_points(const meld::Mesh<Dim>& m, int order) {
  std::vector<Index> cells(static_cast<std::size_t>(m.num_cells()));
  std::iota(cells.begin(), cells.end(), Index{0});
  meld::PointTable<Dim> t;
  meld::add_fe_points<Dim>(m, cells, order, t);
  t.shrink();
  return t;
}

// Nodes that are corners of an FE cell.
template <int Dim>
std::vector<char> fe_nodes(const meld::Mesh<Dim>& m, const std::vector<char>& is_fe) {
  std::vector<char> f(static_cast<std::size_t>(m.num_nodes()), 0);
  for (Index c = 0; c < m.num_cells(); ++c)
    if (is_fe[static_cast<std::size_t>(c)])
      for (Index n : m.cells[static_cast<std::size_t>(c)]) f[static_cast<std::size_t>(n)] = 1;
  return f;
}

// ---------------------------------------------------------------------------------------------
// Fields linear in X

// Six different affine functions v_j(X) = c_j + g_j . X.
template <int Dim>
struct AffineFields {
  Eigen::Matrix<double, 6, Dim> G;
  Six c;
  AffineFields() {
    for (int j = 0; j < 6; ++j) {
      c[j] = 0.5 + std::cos(1.0 + 2.0 * j);
      for (int i = 0; i < Dim; ++i) G(j, i) = (1.0 + 0.3 * j) * std::sin(0.7 + 1.9 * j + 3.1 * i);
    }
  }
  Six at(const Vec<Dim>& X) const { return c + G * X; }
  // Values at the points of FE cells; NaN at the others (they must be ignored).
  Eigen::MatrixXd sample(const meld::PointTable<Dim>& T, const std::vector<char>& is_fe) const {
    Eigen::MatrixXd v(T.size(), 6);
    for (Index q = 0; q < T.size(); ++q) {
      const bool fe = is_fe[static_cast<std::size_t>(T.cell[static_cast<std::size_t>(q)])];
      const Six x =
          fe ? at(T.X[static_cast<std::size_t>(q)]) : Six::Constant(std::numeric_limits<double>::quiet_NaN());
      v.row(q) = x.transpose();
    }
    return v;
  }
};

// Recover an affine field and check every node of the FE zone (valid, exact), every other node
// (invalid, zero) and the projection at every point. Returns the recovery for further checks.
template <int Dim>
meld::ZzRecovery check_affine_exact(const meld::Mesh<Dim>& mesh, const std::vector<char>& is_fe, int order,
                                    meld::ZzParams params, const std::string& what) {
  const auto T = gauss_points(mesh, order);
  const AffineFields<Dim> f;
  const auto r = meld::zz_recover<Dim>(mesh, is_fe, T, f.sample(T, is_fe), params);
  const auto in_zone = fe_nodes(mesh, is_fe);
  REQUIRE(r.nodal.rows() == mesh.num_nodes());
  REQUIRE(r.nodal.cols() == 6);
  CHECK(r.nodal.allFinite());
  double scale = 0.0, err = 0.0;
  int wrong_flags = 0;
  for (Index n = 0; n < mesh.num_nodes(); ++n) {
    const auto i = static_cast<std::size_t>(n);
    if (r.valid[i] != in_zone[i]) ++wrong_flags;
    if (!in_zone[i]) {
      CHECK(r.nodal.row(n).isZero(0.0));
      CHECK(r.source[i] == meld::ZzSource::none);
      continue;
    }
    const Six exact = f.at(mesh.nodes.col(n));
    scale = std::max(scale, exact.cwiseAbs().maxCoeff());
    err = std::max(err, (r.nodal.row(n).transpose() - exact).cwiseAbs().maxCoeff());
  }
  CHECK(wrong_flags == 0);
  const Eigen::MatrixXd p = meld::zz_project<Dim>(T, is_fe, r);
  REQUIRE(p.rows() == T.size());
  double perr = 0.0;
  for (Index q = 0; q < T.size(); ++q) {
    if (!is_fe[static_cast<std::size_t>(T.cell[static_cast<std::size_t>(q)])]) {
      CHECK(p.row(q).isZero(0.0));
      continue;
    }
    perr =
        std::max(perr, (p.row(q).transpose() - f.at(T.X[static_cast<std::size_t>(q)])).cwiseAbs().maxCoeff());
  }
  CHECK(err <= 1e-12 * scale);
  CHECK(perr <= 1e-12 * scale);
  MESSAGE(what << ": max nodal error / max value " << err / scale << ", at points " << perr / scale
               << " (interior " << r.count(meld::ZzSource::patch) << ", from neighbours "
               << r.count(meld::ZzSource::neighbours) << ", own patch " << r.count(meld::ZzSource::own_patch)
               << ", averaged " << r.count(meld::ZzSource::average) << ")");
  return r;
}

const meld::ZzParams linear_basis{.basis = meld::ZzBasis::linear};
const meld::ZzParams multilinear_basis{.basis = meld::ZzBasis::multilinear};

// ---------------------------------------------------------------------------------------------
// Linear elasticity through HybridSolver

// Symmetric tensor as (xx, yy, zz, xy, yz, xz); `A : B` in those components.
Six sym6(const Mat<3>& S) {
  Six v;
  v << S(0, 0), S(1, 1), S(2, 2), 0.5 * (S(0, 1) + S(1, 0)), 0.5 * (S(1, 2) + S(2, 1)),
      0.5 * (S(0, 2) + S(2, 0));
  return v;
}
template <class A, class B>
double contract6(const A& a, const B& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + 2.0 * (a[3] * b[3] + a[4] * b[4] + a[5] * b[5]);
}

// Small strain of a displacement gradient, embedded in 3D (plane strain: zero out of plane).
template <int Dim>
Mat<3> small_strain(const Mat<Dim>& H) {
  Mat<3> e = Mat<3>::Zero();
  e.template topLeftCorner<Dim, Dim>() = 0.5 * (H + H.transpose());
  return e;
}

// A symmetric solver: the plain discretisation (F-bar off), whose tangent is symmetric.
template <int Dim>
using ElasticSolver =
    meld::HybridSolver<Dim, meld::CubicSpline, meld::MaxEnt, meld::LinearElastic, meld::SimplicialLDLT>;

// Computed fields at every point: stress (6 columns) then strain (6 columns).
template <int Dim>
Eigen::MatrixXd computed_fields(ElasticSolver<Dim>& s) {
  const auto& T = s.points();
  const auto pf = s.point_fields();
  const Eigen::VectorXd& u = s.displacement();
  Eigen::MatrixXd h(T.size(), 12);
  for (Index q = 0; q < T.size(); ++q) {
    const Mat<Dim> F = s.engine().assembler().material_deformation_gradient(q, u);
    h.row(q).head<6>() = sym6(pf.tau[static_cast<std::size_t>(q)]).transpose();
    h.row(q).tail<6>() = sym6(small_strain<Dim>(F - Mat<Dim>::Identity())).transpose();
  }
  return h;
}

template <int Dim>
std::vector<char> fe_flags(const ElasticSolver<Dim>& s) {
  std::vector<char> f(s.zones().size());
  for (std::size_t c = 0; c < f.size(); ++c) f[c] = s.zones()[c] == meld::Zone::fe;
  return f;
}

// `sum_q w_q (a - b)_sigma : (a - b)_eps` over the points, for two 12-column fields.
template <int Dim>
double energy_of_difference(const meld::PointTable<Dim>& T, const Eigen::MatrixXd& a,
                            const Eigen::MatrixXd& b) {
  double e = 0.0;
  for (Index q = 0; q < T.size(); ++q) {
    const Eigen::Matrix<double, 12, 1> d = (a.row(q) - b.row(q)).transpose();
    e += T.weight[static_cast<std::size_t>(q)] * contract6(d.head<6>(), d.tail<6>());
  }
  return e;
}

template <int Dim>
double strain_energy(const meld::PointTable<Dim>& T, const Eigen::MatrixXd& h) {
  double e = 0.0;
  for (Index q = 0; q < T.size(); ++q)
    e += T.weight[static_cast<std::size_t>(q)] * contract6(h.row(q).head<6>(), h.row(q).tail<6>());
  return e;
}

// A closed-form solution of homogeneous linear elasticity (Papkovich-Neuber):
//   u = scale [4 (1 - nu) B - grad(X . B + beta)],  B (vector) and beta harmonic,
// so that mu lap u + (lambda + mu) grad div u = 0 (plane strain in 2D: B_z = 0, nothing depends on z).
// Harmonic functions f = A exp(k1 . X) cos(k2 . X + phi) with k1 orthogonal to k2 and |k1| = |k2|.
template <int Dim>
struct ExpCos {
  Vec<Dim> k1, k2;
  double A = 1.0, phi = 0.0;

  // |k| = a, k1 along `dir`, k2 along the part of `other` orthogonal to it.
  ExpCos(double a, Vec<Dim> dir, Vec<Dim> other, double amplitude, double phase) : A(amplitude), phi(phase) {
    dir.normalize();
    other -= other.dot(dir) * dir;
    other.normalize();
    k1 = a * dir;
    k2 = a * other;
  }
  double value(const Vec<Dim>& X) const { return A * std::exp(k1.dot(X)) * std::cos(k2.dot(X) + phi); }
  Vec<Dim> grad(const Vec<Dim>& X) const {
    const double e = A * std::exp(k1.dot(X)), t = k2.dot(X) + phi;
    return e * (std::cos(t) * k1 - std::sin(t) * k2);
  }
  Mat<Dim> hessian(const Vec<Dim>& X) const {
    const double e = A * std::exp(k1.dot(X)), t = k2.dot(X) + phi, c = std::cos(t), s = std::sin(t);
    return e * (c * (k1 * k1.transpose() - k2 * k2.transpose()) -
                s * (k1 * k2.transpose() + k2 * k1.transpose()));
  }
};

template <int Dim>
struct PapkovichNeuber {
  double E = 1000.0, nu = 0.3, scale = 1e-3;
  std::vector<ExpCos<Dim>> B;  // Dim components
  ExpCos<Dim> beta;

  double lambda() const { return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)); }
  double mu() const { return E / (2.0 * (1.0 + nu)); }

  // u_i = scale [(3 - 4 nu) B_i - X_j d_i B_j - d_i beta]
  Vec<Dim> u(const Vec<Dim>& X) const {
    Vec<Dim> XdB = Vec<Dim>::Zero(), Bv;  // XdB_i = X_j d_i B_j
    for (int j = 0; j < Dim; ++j) {
      Bv[j] = B[static_cast<std::size_t>(j)].value(X);
      XdB += X[j] * B[static_cast<std::size_t>(j)].grad(X);
    }
    return scale * ((3.0 - 4.0 * nu) * Bv - XdB - beta.grad(X));
  }
  // H_ik = du_i / dX_k = scale [(3 - 4 nu) d_k B_i - d_i B_k - X_j d_i d_k B_j - d_i d_k beta]
  Mat<Dim> grad(const Vec<Dim>& X) const {
    Mat<Dim> dB, XddB = Mat<Dim>::Zero();  // dB_ik = d_k B_i
    for (int j = 0; j < Dim; ++j) {
      dB.row(j) = B[static_cast<std::size_t>(j)].grad(X).transpose();
      XddB += X[j] * B[static_cast<std::size_t>(j)].hessian(X);
    }
    return scale * ((3.0 - 4.0 * nu) * dB - dB.transpose() - XddB - beta.hessian(X));
  }
  Mat<3> stress(const Mat<Dim>& H) const {
    const Mat<3> e = small_strain<Dim>(H);
    return lambda() * e.trace() * Mat<3>::Identity() + 2.0 * mu() * e;
  }
};

PapkovichNeuber<2> field_2d() {
  using V = Vec<2>;
  return {.B = {ExpCos<2>(1.3, V(1.0, 0.4), V(0.0, 1.0), 1.0, 0.3),
                ExpCos<2>(1.7, V(-0.5, 1.0), V(1.0, 0.0), 0.7, -0.5)},
          .beta = ExpCos<2>(2.0, V(0.6, -0.8), V(1.0, 0.0), 0.5, 1.1)};
}
PapkovichNeuber<3> field_3d() {
  using V = Vec<3>;
  return {.B = {ExpCos<3>(1.3, V(1.0, 0.4, -0.2), V(0.0, 1.0, 0.5), 1.0, 0.3),
                ExpCos<3>(1.5, V(-0.5, 1.0, 0.3), V(0.2, 0.1, 1.0), 0.7, -0.5),
                ExpCos<3>(1.1, V(0.3, -0.2, 1.0), V(1.0, 0.0, 0.0), 0.8, 0.9)},
          .beta = ExpCos<3>(1.8, V(0.6, -0.8, 0.3), V(1.0, 0.5, 0.0), 0.5, 1.1)};
}

// The gradient is that of u, and div sigma = 0, by central differences at a few points.
template <int Dim>
void check_equilibrium(const PapkovichNeuber<Dim>& f) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> at(0.0, 1.0);
  const double h = 1e-4;
  for (int sample = 0; sample < 5; ++sample) {
    Vec<Dim> X;
    for (int k = 0; k < Dim; ++k) X[k] = at(rng);
    const Mat<Dim> H = f.grad(X);
    Mat<Dim> H_fd;
    Vec<3> div = Vec<3>::Zero();
    for (int j = 0; j < Dim; ++j) {
      Vec<Dim> e = Vec<Dim>::Zero();
      e[j] = h;
      H_fd.col(j) = (f.u(X + e) - f.u(X - e)) / (2.0 * h);
      div += (f.stress(f.grad(X + e)).col(j) - f.stress(f.grad(X - e)).col(j)) / (2.0 * h);
    }
    CHECK((H_fd - H).norm() <= 1e-7 * H.norm());
    // |div sigma| against |grad sigma| ~ |sigma| * |k|: round-off and O(h^2) only.
    CHECK(div.norm() <= 1e-6 * f.stress(H).norm());
  }
}

struct Effectivity {
  double exact = 0.0, estimated = 0.0, eta = 0.0;  // ||e||, its estimate, ||e|| / ||u_h||
  double index() const { return estimated / exact; }
};

// Solve on the regular unit box with n cells per direction and the exact displacement on the whole
// boundary; exact and estimated energy-norm errors with the 2^Dim Gauss points of every element,
// the estimate with each basis (linear, multilinear).
template <int Dim>
std::array<Effectivity, 2> effectivity(const PapkovichNeuber<Dim>& f, int n) {
  std::array<int, Dim> div;
  div.fill(n);
  ElasticSolver<Dim> s(make_mesh<Dim>(div, 0.0, 1),
                       {.material = {.E = f.E, .nu = f.nu}, .fe = {.fbar = false}, .efg = {.fbar = false}});
  for (int k = 0; k < Dim; ++k)
    s.prescribe("boundary", k, [&f, k](double l, const Vec<Dim>& X) { return l * f.u(X)[k]; });
  REQUIRE(s.solve_to(1.0, 1).last.converged);
  const auto& T = s.points();
  const Eigen::MatrixXd h = computed_fields(s);
  Eigen::MatrixXd ex(T.size(), 12);
  for (Index q = 0; q < T.size(); ++q) {
    const Mat<Dim> H = f.grad(T.X[static_cast<std::size_t>(q)]);
    ex.row(q).head<6>() = sym6(f.stress(H)).transpose();
    ex.row(q).tail<6>() = sym6(small_strain<Dim>(H)).transpose();
  }
  const auto is_fe = fe_flags(s);
  std::array<Effectivity, 2> out;
  for (std::size_t b = 0; b < 2; ++b) {
    const auto r = meld::zz_recover<Dim>(s.mesh(), is_fe, T, h, b == 0 ? linear_basis : multilinear_basis);
    const Eigen::MatrixXd p = meld::zz_project<Dim>(T, is_fe, r);
    out[b].exact = std::sqrt(energy_of_difference(T, ex, h));
    out[b].estimated = std::sqrt(energy_of_difference(T, p, h));
    out[b].eta = out[b].exact / std::sqrt(strain_energy(T, h));
  }
  return out;
}

// Effectivity on each mesh, for the linear (first) and the multilinear basis.
template <int Dim>
std::array<std::vector<Effectivity>, 2> effectivity_study(const PapkovichNeuber<Dim>& f,
                                                          const std::vector<int>& ns) {
  std::array<std::vector<Effectivity>, 2> out;
  std::ostringstream os;
  os << Dim << "D: h, relative energy error ||e|| / ||u_h||, effectivity (linear basis, multilinear basis)";
  for (int n : ns) {
    const auto e = effectivity<Dim>(f, n);
    for (std::size_t b = 0; b < 2; ++b) out[b].push_back(e[b]);
    os << "\n  h = 1/" << n << "  " << e[0].eta << "  " << e[0].index() << "  " << e[1].index();
  }
  MESSAGE(os.str());
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

TEST_CASE("zz_recover: fields linear in X are recovered exactly on distorted quad and hex meshes") {
  const auto m2 = make_mesh<2>({6, 5}, 0.3, 11);
  const auto m3 = make_mesh<3>({4, 3, 5}, 0.3, 12);
  for (const auto& params : {linear_basis, multilinear_basis}) {
    const std::string basis = params.basis == meld::ZzBasis::linear ? "linear" : "multilinear";
    const auto r2 = check_affine_exact<2>(m2, all_fe(m2), 2, params, "2D distorted, " + basis);
    const auto r3 = check_affine_exact<3>(m3, all_fe(m3), 2, params, "3D distorted, " + basis);
    // Every outer node lies in the patch of an interior node of these meshes.
    CHECK(r2.count(meld::ZzSource::patch) == 5 * 4);
    CHECK(r2.count(meld::ZzSource::neighbours) == m2.num_nodes() - 5 * 4);
    CHECK(r3.count(meld::ZzSource::patch) == 3 * 2 * 4);
    CHECK(r3.count(meld::ZzSource::neighbours) == m3.num_nodes() - 3 * 2 * 4);
    CHECK(r2.reduced_fits == 0);
    CHECK(r3.reduced_fits == 0);
  }
}

TEST_CASE("zz_recover: linear fields stay exact on non-convex FE zones with an FE/EFG interface") {
  const auto m2 = make_mesh<2>({8, 6}, 0.3, 21);
  const auto m3 = make_mesh<3>({5, 4, 4}, 0.3, 22);
  using I2 = std::array<int, 2>;
  using I3 = std::array<int, 3>;
  // L-shaped zones: the cells with i >= 4, j >= 3 (2D, 8 x 6 cells) or i >= 3, j >= 2 (3D, 5 x 4 x 4)
  // are EFG.
  const auto l2 = fe_cells_where<2>({8, 6}, [](const I2& c) { return !(c[0] >= 4 && c[1] >= 3); });
  const auto l3 = fe_cells_where<3>({5, 4, 4}, [](const I3& c) { return !(c[0] >= 3 && c[1] >= 2); });
  // Zones with an EFG inclusion: 3 x 2 cells (2D), the central 2 x 2 x 2 cells of a 6^3 mesh (3D).
  const auto m3i = make_mesh<3>({6, 6, 6}, 0.2, 23);
  const auto c2 = fe_cells_where<2>(
      {8, 6}, [](const I2& c) { return !(c[0] >= 2 && c[0] <= 4 && c[1] >= 2 && c[1] <= 3); });
  const auto c3 = fe_cells_where<3>({6, 6, 6}, [](const I3& c) {
    return !(c[0] >= 2 && c[0] <= 3 && c[1] >= 2 && c[1] <= 3 && c[2] >= 2 && c[2] <= 3);
  });
  for (const auto& params : {linear_basis, multilinear_basis}) {
    const std::string basis = params.basis == meld::ZzBasis::linear ? "linear" : "multilinear";
    const auto rl2 = check_affine_exact<2>(m2, l2, 2, params, "2D L-shaped zone, " + basis);
    const auto rl3 = check_affine_exact<3>(m3, l3, 2, params, "3D L-shaped zone, " + basis);
    const auto rc2 = check_affine_exact<2>(m2, c2, 2, params, "2D zone with an EFG inclusion, " + basis);
    const auto rc3 = check_affine_exact<3>(m3i, c3, 2, params, "3D zone with an EFG inclusion, " + basis);
    // Interface nodes are boundary nodes of the zone: of the 7 x 5 (4 x 3 x 3) interior nodes of the
    // 2D (3D) mesh, those on the interface or in the EFG part lose their patch.
    CHECK(rl2.count(meld::ZzSource::patch) == 7 * 5 - 4 * 3);
    CHECK(rl3.count(meld::ZzSource::patch) == (4 * 3 - 2 * 2) * 3);
    // The inclusions: 4 x 3 (3 x 3 x 3) nodes, of which 2 (1) inside, in no FE element.
    CHECK(rc2.count(meld::ZzSource::patch) == 7 * 5 - 4 * 3);
    CHECK(rc2.count(meld::ZzSource::none) == 2);
    CHECK(rc3.count(meld::ZzSource::patch) == 5 * 5 * 5 - 3 * 3 * 3);
    CHECK(rc3.count(meld::ZzSource::none) == 1);
  }
}

TEST_CASE("zz_recover: zero estimated error for an affine linear-elastic solution on a distorted mesh") {
  const auto run = []<int Dim>(std::integral_constant<int, Dim>) {
    std::array<int, Dim> div;
    div.fill(4);
    ElasticSolver<Dim> s(
        make_mesh<Dim>(div, 0.25, 31 + Dim),
        {.material = {.E = 200.0, .nu = 0.3}, .fe = {.fbar = false}, .efg = {.fbar = false}});
    Mat<Dim> G;
    Vec<Dim> c;
    for (int i = 0; i < Dim; ++i) {
      c[i] = 1e-3 * (i + 1);
      for (int j = 0; j < Dim; ++j) G(i, j) = 1e-3 * std::cos(1.0 + i + 2.0 * j);
    }
    for (int k = 0; k < Dim; ++k)
      s.prescribe("boundary", k,
                  [G, c, k](double l, const Vec<Dim>& X) { return l * (G.row(k).dot(X) + c[k]); });
    REQUIRE(s.solve_to(1.0, 1).last.converged);
    const auto& T = s.points();
    const Eigen::MatrixXd h = computed_fields(s);
    const auto is_fe = fe_flags(s);
    for (const auto& params : {linear_basis, multilinear_basis}) {
      const Eigen::MatrixXd p =
          meld::zz_project<Dim>(T, is_fe, meld::zz_recover<Dim>(s.mesh(), is_fe, T, h, params));
      const double err = energy_of_difference(T, p, h), energy = strain_energy(T, h);
      REQUIRE(energy > 0.0);
      CHECK(std::abs(err) <= 1e-20 * energy);
      MESSAGE(Dim << "D affine solution: estimated error^2 / energy^2 = " << err / energy);
    }
  };
  run(std::integral_constant<int, 2>{});
  run(std::integral_constant<int, 3>{});
}

TEST_CASE("zz_recover: effectivity index for a smooth linear-elastic solution tends to 1") {
  const auto f2 = field_2d();
  const auto f3 = field_3d();
  check_equilibrium(f2);
  check_equilibrium(f3);
  // The FE error falls like h; the effectivity ends within [0.8, 1.25] and closer to 1 than it
  // started, and its distance to 1 shrinks over the last refinement (the meshes are in the
  // asymptotic range there: ~ h in 2D, slower in 3D, where it crosses 1 on the coarse meshes).
  const auto check_study = [](const std::vector<Effectivity>& s, const std::vector<int>& ns) {
    for (std::size_t i = 1; i < s.size(); ++i)
      CHECK(std::log(s[i - 1].exact / s[i].exact) / std::log(double(ns[i]) / ns[i - 1]) >= 0.9);
    const auto gap = [&](std::size_t i) { return std::abs(s[i].index() - 1.0); };
    const std::size_t last = s.size() - 1;
    CHECK(s[last].index() >= 0.8);
    CHECK(s[last].index() <= 1.25);
    CHECK(gap(last) < gap(0));
    CHECK(gap(last) < gap(last - 1));
  };
  const std::vector<int> n2{4, 8, 16, 32}, n3{3, 6, 12};
  const auto s2 = effectivity_study<2>(f2, n2);
  const auto s3 = effectivity_study<3>(f3, n3);
  for (std::size_t b = 0; b < 2; ++b) {
    check_study(s2[b], n2);
    check_study(s3[b], n3);
  }
}

TEST_CASE(
    "zz_recover: single element, one-element-thick slabs, one-element patches: finite, linear fields exact") {
  for (const auto& params : {linear_basis, multilinear_basis}) {
    const std::string basis = params.basis == meld::ZzBasis::linear ? "linear" : "multilinear";
    // One distorted element: every node's only patch is that element.
    auto q = make_mesh<2>({1, 1}, 0.0, 1);
    q.nodes.col(2) += Vec<2>(0.2, 0.1);
    q.validate();
    auto h = make_mesh<3>({1, 1, 1}, 0.0, 1);
    h.nodes.col(6) += Vec<3>(0.2, 0.1, 0.15);
    h.nodes.col(1) += Vec<3>(0.1, -0.05, 0.0);
    h.validate();
    const auto rq = check_affine_exact<2>(q, all_fe(q), 2, params, "single quad, " + basis);
    const auto rh = check_affine_exact<3>(h, all_fe(h), 2, params, "single hex, " + basis);
    CHECK(rq.count(meld::ZzSource::own_patch) == 4);
    CHECK(rh.count(meld::ZzSource::own_patch) == 8);

    // Slabs one element thick: every node is on the boundary, so no interior patch exists.
    const auto s2 = make_mesh<2>({5, 1}, 0.0, 1);
    auto s3 = make_mesh<3>({4, 3, 1}, 0.0, 1);
    for (Index n = 0; n < s3.num_nodes(); ++n) s3.nodes(2, n) *= 0.3;  // thin as well
    const auto rs2 = check_affine_exact<2>(s2, all_fe(s2), 2, params, "2D strip, " + basis);
    const auto rs3 = check_affine_exact<3>(s3, all_fe(s3), 2, params, "3D slab, " + basis);
    CHECK(rs2.count(meld::ZzSource::own_patch) == s2.num_nodes());
    CHECK(rs3.count(meld::ZzSource::own_patch) == s3.num_nodes());

    // Checkerboards of FE cells touching at corners and edges only, and a lone FE element among EFG cells.
    const auto g2 = make_mesh<2>({4, 4}, 0.25, 41);
    const auto g3 = make_mesh<3>({3, 3, 3}, 0.25, 42);
    const auto board2 =
        fe_cells_where<2>({4, 4}, [](const std::array<int, 2>& c) { return (c[0] + c[1]) % 2 == 0; });
    const auto board3 = fe_cells_where<3>(
        {3, 3, 3}, [](const std::array<int, 3>& c) { return (c[0] + c[1] + c[2]) % 2 == 0; });
    const auto rb2 = check_affine_exact<2>(g2, board2, 2, params, "2D checkerboard, " + basis);
    const auto rb3 = check_affine_exact<3>(g3, board3, 2, params, "3D checkerboard, " + basis);
    CHECK(rb2.count(meld::ZzSource::patch) == 0);
    CHECK(rb3.count(meld::ZzSource::patch) == 0);
    const auto lone = fe_cells_where<3>({3, 3, 3}, [](const std::array<int, 3>& c) {
      return c == std::array{1, 1, 1};
    });
    const auto rl = check_affine_exact<3>(g3, lone, 2, params, "3D lone FE element, " + basis);
    CHECK(rl.count(meld::ZzSource::own_patch) == 8);

    // One Gauss point per element: interior patches of 4 (8) points still fit a linear field exactly
    // (and the boundary nodes take the interior fits).
    check_affine_exact<2>(g2, all_fe(g2), 1, params, "2D, one point per element, " + basis);
    check_affine_exact<3>(g3, all_fe(g3), 1, params, "3D, one point per element, " + basis);

    // Too few points for a fit: the patch mean. A single element with one point, and a slab with one
    // point per element (its points are coplanar, parallel to the slab: the normal matrix is singular).
    for (const auto* m : std::array<const meld::Mesh<2>*, 2>{&q, &s2}) {
      const auto T = gauss_points(*m, 1);
      const auto is_fe = all_fe(*m);
      const AffineFields<2> f;
      const auto r = meld::zz_recover<2>(*m, is_fe, T, f.sample(T, is_fe), params);
      CHECK(r.nodal.allFinite());
      CHECK(r.count(meld::ZzSource::none) == 0);
      if (m == &q) {
        CHECK(r.count(meld::ZzSource::average) == 4);
        for (Index n = 0; n < 4; ++n) CHECK((r.nodal.row(n) - f.at(T.X[0]).transpose()).norm() <= 1e-13);
      }
    }
    {
      const auto T = gauss_points(s3, 1);
      const auto is_fe = all_fe(s3);
      const auto r = meld::zz_recover<3>(s3, is_fe, T, AffineFields<3>().sample(T, is_fe), params);
      CHECK(r.nodal.allFinite());
      CHECK(r.count(meld::ZzSource::average) == s3.num_nodes());
      CHECK(r.reduced_fits == s3.num_nodes());
      const Eigen::MatrixXd p = meld::zz_project<3>(T, is_fe, r);
      CHECK(p.allFinite());
    }
  }
  // An FE cell set without points (a table of other cells) gives no values rather than NaN.
  {
    const auto m = make_mesh<2>({3, 3}, 0.2, 7);
    meld::PointTable<2> T;
    const std::vector<Index> first{0};
    meld::add_fe_points<2>(m, first, 2, T);
    const auto is_fe = all_fe(m);
    const auto r = meld::zz_recover<2>(m, is_fe, T, Eigen::MatrixXd::Ones(T.size(), 2));
    CHECK(r.nodal.allFinite());
    CHECK(r.valid[static_cast<std::size_t>(m.cells[0][0])] == 1);
    CHECK(r.count(meld::ZzSource::none) > 0);
  }
  {
    const auto m = make_mesh<2>({2, 2}, 0.0, 1);
    const auto T = gauss_points(m, 2);
    CHECK_THROWS_AS(
        meld::zz_recover<2>(m, all_fe(m), T, Eigen::MatrixXd::Zero(T.size(), 1), {.rank_tolerance = 0.0}),
        meld::Error);
  }
}

TEST_CASE("zz_recover: the recovered values do not depend on the number of threads") {
  const auto m = make_mesh<3>({6, 5, 4}, 0.2, 51);
  const auto T = gauss_points(m, 2);
  const auto is_fe = fe_where<3>(m, [](const Vec<3>& x) { return x[0] + 0.5 * x[1] < 0.9; });
  Eigen::MatrixXd v(T.size(), 3);
  for (Index q = 0; q < T.size(); ++q) {
    const Vec<3>& X = T.X[static_cast<std::size_t>(q)];
    v.row(q) << std::sin(3.0 * X[0]) * X[1], std::exp(X[2] - X[0]), X.squaredNorm();
  }
#if defined(MELD_HAVE_OPENMP)
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto r1 = meld::zz_recover<3>(m, is_fe, T, v);
  const Eigen::MatrixXd p1 = meld::zz_project<3>(T, is_fe, r1);
  omp_set_num_threads(3);
  const auto r3 = meld::zz_recover<3>(m, is_fe, T, v);
  const Eigen::MatrixXd p3 = meld::zz_project<3>(T, is_fe, r3);
  omp_set_num_threads(threads);
  CHECK(r1.nodal == r3.nodal);
  CHECK(p1 == p3);
  CHECK(r1.source == r3.source);
#else
  MESSAGE("built without OpenMP: one thread only");
  const auto r = meld::zz_recover<3>(m, is_fe, T, v);
  CHECK(r.nodal.allFinite());
#endif
}
