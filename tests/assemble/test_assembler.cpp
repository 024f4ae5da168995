#include <meld/assemble/assembler.hpp>
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>
#include <meld/mesh/generators.hpp>

#include <doctest/doctest.h>

#include <random>

namespace {

// A small distorted box mesh: interior nodes moved randomly.
template <int Dim>
meld::Mesh<Dim> distorted_box(unsigned seed) {
  std::array<int, Dim> n;
  n.fill(2);
  n[0] = 3;
  auto m = meld::box_mesh<Dim>(meld::Vec<Dim>::Zero(), meld::Vec<Dim>::Ones(), n);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.12, 0.12);
  for (meld::Index i = 0; i < m.num_nodes(); ++i)
    for (int k = 0; k < Dim; ++k) m.nodes(k, i) += u(rng) * (1.0 / n[k]);
  m.validate();
  return m;
}

// Check K against central differences of f_int for a given material and state.
template <int Dim, class Material>
double tangent_fd_error(const Material& mat, bool fbar, double amplitude, unsigned seed,
                        std::vector<typename Material::State>* history = nullptr, bool cell_mean = false,
                        double stabilisation = 0.0, bool petrov_galerkin = false,
                        meld::StabilisationFit fit = meld::StabilisationFit::mean) {
  const auto mesh = distorted_box<Dim>(seed);
  std::vector<meld::Index> cells(static_cast<std::size_t>(mesh.num_cells()));
  for (std::size_t e = 0; e < cells.size(); ++e) cells[e] = static_cast<meld::Index>(e);
  meld::PointTable<Dim> table, centres;
  meld::add_fe_points<Dim>(mesh, cells, 2, table, fbar ? &centres : nullptr);
  if (cell_mean) meld::use_cell_mean_fbar(table);  // J0 = the mean of det F over the cell's points
  if (petrov_galerkin) {  // test gradients that differ from the trial ones (as after VCI)
    table.shrink();
    std::mt19937 g(seed + 7);
    std::uniform_real_distribution<double> e(-0.1, 0.1);
    table.dNt = table.dN;
    for (meld::Index k = 0; k < table.dNt.size(); ++k) table.dNt.data()[k] += e(g);
  }
  meld::DofMap<Dim> dofs(mesh.num_nodes());
  dofs.constrain(0, 0);  // a few constrained DOFs exercise the reduced pattern
  dofs.constrain(1, Dim - 1);
  dofs.finalize();
  meld::Assembler<Dim> asmb(table, fbar ? &centres : nullptr, dofs);
  asmb.set_volume_stabilisation(stabilisation, stabilisation);
  asmb.set_volume_stabilisation_fit(fit);
  std::mt19937 rng(seed + 1);
  std::uniform_real_distribution<double> r(-1.0, 1.0);
  Eigen::VectorXd u(dofs.num_dofs());
  for (auto& v : u) v = amplitude * r(rng);
  std::vector<typename Material::State> old_s(static_cast<std::size_t>(table.size()), mat.initial_state());
  if (history) old_s = *history;
  auto new_s = old_s;
  Eigen::VectorXd f;
  const auto rep = asmb.assemble(mat, u, old_s, new_s, f);
  REQUIRE(rep.ok());
  const Eigen::MatrixXd K = Eigen::MatrixXd(asmb.matrix());
  const double h = 1e-6;
  double err = 0.0, scale = K.cwiseAbs().maxCoeff();
  for (meld::Index d = 0; d < dofs.num_dofs(); ++d) {
    if (dofs.eq(d) < 0) continue;
    Eigen::VectorXd up = u, um = u, fp, fm;
    up[d] += h;
    um[d] -= h;
    asmb.assemble(mat, up, old_s, new_s, fp, meld::Tangent::skip);
    asmb.assemble(mat, um, old_s, new_s, fm, meld::Tangent::skip);
    const Eigen::VectorXd col = (fp - fm) / (2 * h);
    for (meld::Index e = 0; e < dofs.num_dofs(); ++e)
      if (dofs.eq(e) >= 0) err = std::max(err, std::abs(col[e] - K(dofs.eq(e), dofs.eq(d))));
  }
  return err / scale;
}

}  // namespace

TEST_CASE("assembled tangent equals the derivative of the internal force (Hencky, finite strain)") {
  const meld::Hencky mat({.E = 1000.0, .nu = 0.3});
  CHECK(tangent_fd_error<3>(mat, false, 0.05, 1) < 1e-7);
  CHECK(tangent_fd_error<2>(mat, false, 0.05, 2) < 1e-7);
}

TEST_CASE("F-bar: assembled (unsymmetric) tangent equals the derivative of the F-bar internal force") {
  const meld::Hencky mat({.E = 1000.0, .nu = 0.45});
  CHECK(tangent_fd_error<3>(mat, true, 0.05, 3) < 1e-7);
  CHECK(tangent_fd_error<2>(mat, true, 0.05, 4) < 1e-7);
}

TEST_CASE("linear elastic small-strain tangent is symmetric and exact") {
  const meld::LinearElastic mat({.E = 1000.0, .nu = 0.3});
  CHECK(tangent_fd_error<3>(mat, false, 0.01, 5) < 1e-8);
}

TEST_CASE("assembled tangent of J2 plasticity with the F-bar method, from a plastic state") {
  const meld::J2FiniteStrain mat({.E = 1000.0, .nu = 0.3, .sigma_y = 5.0});
  CHECK(tangent_fd_error<3>(mat, true, 0.05, 6) < 1e-6);
  CHECK(tangent_fd_error<3>(mat, false, 0.05, 7) < 1e-6);
}

TEST_CASE("cell-mean F-bar (the EFG zone's): assembled tangent equals the derivative of the internal force") {
  // The same assembly path as EFG cells, on FE points: J0 is the volume average of det F over each
  // cell's Gauss points, so every point's F-bar depends on the whole cell.
  const meld::Hencky elastic({.E = 1000.0, .nu = 0.45});
  CHECK(tangent_fd_error<3>(elastic, false, 0.05, 11, nullptr, true) < 1e-7);
  CHECK(tangent_fd_error<2>(elastic, false, 0.05, 12, nullptr, true) < 1e-7);
  const meld::J2FiniteStrain plastic({.E = 1000.0, .nu = 0.3, .sigma_y = 5.0});
  CHECK(tangent_fd_error<3>(plastic, false, 0.05, 13, nullptr, true) < 1e-6);
}

TEST_CASE("F-bar volume stabilisation: assembled tangent equals the derivative of the internal force") {
  // The energy (k / 2) sum_q w_q ln(J_q / J_0)^2 per cell, for centre-linked (FE) and cell-mean
  // (EFG) cells, with equal and with different (Petrov-Galerkin) test gradients; and for cell-mean
  // cells the energy of the spread about the cell's linear fit of ln J (StabilisationFit::linear).
  const meld::Hencky elastic({.E = 1000.0, .nu = 0.45});
  const meld::J2FiniteStrain plastic({.E = 1000.0, .nu = 0.3, .sigma_y = 5.0});
  using Fit = meld::StabilisationFit;
  for (const auto& [mean, fit] :
       {std::pair{false, Fit::mean}, std::pair{true, Fit::mean}, std::pair{true, Fit::linear}}) {
    CAPTURE(mean);
    CAPTURE(fit == Fit::linear);
    CHECK(tangent_fd_error<3>(elastic, !mean, 0.05, 31, nullptr, mean, 400.0, false, fit) < 1e-7);
    CHECK(tangent_fd_error<2>(elastic, !mean, 0.05, 32, nullptr, mean, 400.0, false, fit) < 1e-7);
    CHECK(tangent_fd_error<3>(plastic, !mean, 0.05, 33, nullptr, mean, 400.0, false, fit) < 1e-6);
    CHECK(tangent_fd_error<3>(elastic, !mean, 0.05, 34, nullptr, mean, 400.0, true, fit) < 1e-7);
  }
}

TEST_CASE("cell-mean F-bar: a homogeneous deformation is untouched, and a cell's points share J0") {
  const auto mesh = distorted_box<3>(21);
  std::vector<meld::Index> cells(static_cast<std::size_t>(mesh.num_cells()));
  for (std::size_t e = 0; e < cells.size(); ++e) cells[e] = static_cast<meld::Index>(e);
  meld::PointTable<3> table;
  meld::add_fe_points<3>(mesh, cells, 2, table);
  meld::use_cell_mean_fbar(table);
  CHECK(table.has_fbar());
  meld::Mat<3> H;
  H << 0.1, 0.02, -0.03, 0.01, -0.05, 0.04, 0.0, 0.03, 0.07;
  Eigen::VectorXd u(3 * mesh.num_nodes());
  for (meld::Index I = 0; I < mesh.num_nodes(); ++I) u.segment<3>(3 * I) = H * mesh.nodes.col(I);
  const auto F = meld::material_deformation_gradients<3>(table, nullptr, u);
  for (meld::Index q = 0; q < table.size(); ++q)
    CHECK((F[static_cast<std::size_t>(q)] - (meld::Mat<3>::Identity() + H)).norm() < 1e-13);
  // An inhomogeneous field: det Fbar is the cell's weighted mean of det F at each of its points.
  for (meld::Index I = 0; I < mesh.num_nodes(); ++I) u[3 * I] += 0.05 * std::pow(mesh.nodes(0, I), 2);
  const auto Fb = meld::material_deformation_gradients<3>(table, nullptr, u);
  for (meld::Index c = 0; c < mesh.num_cells(); ++c) {
    double V = 0.0, JV = 0.0;
    for (meld::Index q = 8 * c; q < 8 * c + 8; ++q) {
      V += table.weight[static_cast<std::size_t>(q)];
      JV += table.weight[static_cast<std::size_t>(q)] * meld::deformation_gradient(table, q, u).determinant();
    }
    for (meld::Index q = 8 * c; q < 8 * c + 8; ++q) {
      CHECK(Fb[static_cast<std::size_t>(q)].determinant() == doctest::Approx(JV / V).epsilon(1e-12));
      CHECK((meld::material_deformation_gradient<3>(table, nullptr, q, u) - Fb[static_cast<std::size_t>(q)])
                .norm() < 1e-14);
    }
  }
}

TEST_CASE("F-bar volume stabilisation: its force is the gradient of (k / 2) sum_q w_q (ln J_q - fit_q)^2") {
  // fit_q: ln J_0 of the centre or of the cell mean, or the weighted linear least-squares fit of ln J
  // over the cell's points at X_q (StabilisationFit::linear), computed here through a QR of sqrt(W) X.
  const auto mesh = distorted_box<3>(41);
  std::vector<meld::Index> cells(static_cast<std::size_t>(mesh.num_cells()));
  for (std::size_t e = 0; e < cells.size(); ++e) cells[e] = static_cast<meld::Index>(e);
  const meld::Hencky mat({.E = 1000.0, .nu = 0.3});
  using Fit = meld::StabilisationFit;
  for (const auto& [mean, fit] :
       {std::pair{false, Fit::mean}, std::pair{true, Fit::mean}, std::pair{true, Fit::linear}}) {
    CAPTURE(mean);
    CAPTURE(fit == Fit::linear);
    meld::PointTable<3> table, centres;
    meld::add_fe_points<3>(mesh, cells, 2, table, mean ? nullptr : &centres);
    if (mean) meld::use_cell_mean_fbar(table);
    meld::DofMap<3> dofs(mesh.num_nodes());
    dofs.finalize();
    meld::Assembler<3> asmb(table, mean ? nullptr : &centres, dofs);
    asmb.set_volume_stabilisation_fit(fit);
    std::mt19937 rng(42);
    std::uniform_real_distribution<double> r(-0.05, 0.05);
    Eigen::VectorXd u(dofs.num_dofs());
    for (auto& v : u) v = r(rng);
    const double k = 250.0;
    auto energy = [&](const Eigen::VectorXd& x) {
      double E = 0.0;
      for (meld::Index c = 0; c < mesh.num_cells(); ++c) {
        double V = 0.0, JV = 0.0;
        for (meld::Index q = 8 * c; q < 8 * c + 8; ++q) {
          V += table.weight[static_cast<std::size_t>(q)];
          JV += table.weight[static_cast<std::size_t>(q)] *
                meld::deformation_gradient(table, q, x).determinant();
        }
        const double J0 = mean ? JV / V : meld::deformation_gradient(centres, c, x).determinant();
        Eigen::Matrix<double, 8, 4> A;  // sqrt(w_q) [1, X_q]
        Eigen::Matrix<double, 8, 1> b;  // sqrt(w_q) ln J_q
        for (int i = 0; i < 8; ++i) {
          const auto q = static_cast<std::size_t>(8 * c + i);
          const double sw = std::sqrt(table.weight[q]);
          A(i, 0) = sw;
          A.row(i).tail<3>() = sw * table.X[q].transpose();
          b[i] = sw * std::log(meld::deformation_gradient(table, 8 * c + i, x).determinant());
        }
        const Eigen::Matrix<double, 4, 1> coef = A.colPivHouseholderQr().solve(b);
        for (int i = 0; i < 8; ++i) {
          const auto q = static_cast<std::size_t>(8 * c + i);
          const double lnJ = std::log(meld::deformation_gradient(table, 8 * c + i, x).determinant());
          const double d =
              fit == Fit::linear ? lnJ - coef[0] - table.X[q].dot(coef.tail<3>()) : lnJ - std::log(J0);
          E += 0.5 * k * table.weight[q] * d * d;
        }
      }
      return E;
    };
    std::vector<meld::Hencky::State> s(static_cast<std::size_t>(table.size()), mat.initial_state());
    auto s2 = s;
    Eigen::VectorXd f0, fk;
    asmb.assemble(mat, u, s, s2, f0, meld::Tangent::skip);
    asmb.set_volume_stabilisation(k, k);
    asmb.assemble(mat, u, s, s2, fk, meld::Tangent::skip);
    const Eigen::VectorXd fs = fk - f0;
    REQUIRE(energy(u) > 0.0);
    double err = 0.0;
    for (meld::Index d = 0; d < u.size(); ++d) {
      Eigen::VectorXd up = u, um = u;
      up[d] += 1e-6;
      um[d] -= 1e-6;
      err = std::max(err, std::abs((energy(up) - energy(um)) / 2e-6 - fs[d]));
    }
    CHECK(err < 1e-6 * fs.cwiseAbs().maxCoeff());
    // A homogeneous deformation has no stabilisation force.
    meld::Mat<3> H;
    H << 0.1, 0.02, -0.03, 0.01, -0.05, 0.04, 0.0, 0.03, 0.07;
    for (meld::Index I = 0; I < mesh.num_nodes(); ++I) u.segment<3>(3 * I) = H * mesh.nodes.col(I);
    asmb.assemble(mat, u, s, s2, fk, meld::Tangent::skip);
    asmb.set_volume_stabilisation(0.0, 0.0);
    asmb.assemble(mat, u, s, s2, f0, meld::Tangent::skip);
    CHECK((fk - f0).cwiseAbs().maxCoeff() < 1e-10 * f0.cwiseAbs().maxCoeff());
  }
}
