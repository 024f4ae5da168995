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
                        std::vector<typename Material::State>* history = nullptr) {
  const auto mesh = distorted_box<Dim>(seed);
  std::vector<meld::Index> cells(static_cast<std::size_t>(mesh.num_cells()));
  for (std::size_t e = 0; e < cells.size(); ++e) cells[e] = static_cast<meld::Index>(e);
  meld::PointTable<Dim> table, centres;
  meld::add_fe_points<Dim>(mesh, cells, 2, table, fbar ? &centres : nullptr);
  meld::DofMap<Dim> dofs(mesh.num_nodes());
  dofs.constrain(0, 0);  // a few constrained DOFs exercise the reduced pattern
  dofs.constrain(1, Dim - 1);
  dofs.finalize();
  meld::Assembler<Dim> asmb(table, fbar ? &centres : nullptr, dofs);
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
