#pragma once
// Small helpers shared by the EFG-zone tests: meshes with a "boundary" node set, selecting cells by
// their centroid, and fields evaluated with a point table's own shape functions.

#include <meld/assemble/point_table.hpp>
#include <meld/mesh/generators.hpp>
#include <meld/mesh/topology.hpp>

#include <algorithm>
#include <array>
#include <functional>
#include <vector>

namespace efg_test {

// Box [lo, hi] with `div` cells per direction and the node set "boundary" (every node on a
// boundary face), besides the generator's xmin ... zmax sets.
template <int Dim>
meld::Mesh<Dim> box_with_boundary(const meld::Vec<Dim>& lo, const meld::Vec<Dim>& hi,
                                  const std::array<int, Dim>& div) {
  auto m = meld::box_mesh<Dim>(lo, hi, div);
  std::vector<meld::Index> b;
  for (const auto& cf : meld::boundary_faces(m))
    for (int a : meld::face_corners<Dim>(cf.face)) b.push_back(m.cells[static_cast<std::size_t>(cf.cell)][a]);
  std::sort(b.begin(), b.end());
  b.erase(std::unique(b.begin(), b.end()), b.end());
  m.node_sets["boundary"] = b;
  return m;
}

// Cells whose centroid satisfies `inside`.
template <int Dim>
std::vector<meld::Index> cells_where(const meld::Mesh<Dim>& m,
                                     const std::function<bool(const meld::Vec<Dim>&)>& inside) {
  std::vector<meld::Index> c;
  for (meld::Index e = 0; e < m.num_cells(); ++e)
    if (inside(m.centroid(e))) c.push_back(e);
  return c;
}

// u_h(x_q) = sum_a N_a(x_q) u_a and grad u_h(x_q) = sum_a u_a (x) grad N_a(x_q) with the trial
// functions of point q (u: full DOF vector of nodal parameters).
template <int Dim>
meld::Vec<Dim> value_at(const meld::PointTable<Dim>& T, meld::Index q, const Eigen::VectorXd& u) {
  meld::Vec<Dim> v = meld::Vec<Dim>::Zero();
  const auto ids = T.nodes(q);
  const auto N = T.values(q);
  for (std::size_t a = 0; a < ids.size(); ++a)
    v += N[static_cast<Eigen::Index>(a)] * u.template segment<Dim>(ids[a] * Dim);
  return v;
}
template <int Dim>
meld::Mat<Dim> gradient_at(const meld::PointTable<Dim>& T, meld::Index q, const Eigen::VectorXd& u) {
  meld::Mat<Dim> H = meld::Mat<Dim>::Zero();
  const auto ids = T.nodes(q);
  const auto G = T.grads(q);
  for (std::size_t a = 0; a < ids.size(); ++a)
    H += u.template segment<Dim>(ids[a] * Dim) * G.col(static_cast<Eigen::Index>(a)).transpose();
  return H;
}

}  // namespace efg_test
