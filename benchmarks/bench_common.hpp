#pragma once
// Shared set-up for the shape-function benchmarks: an evaluation point with exactly k support
// nodes taken from a randomly perturbed unit lattice, radii set so every node has a non-zero weight.

#include <meld/core/types.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace meld::bench {

template <int Dim>
struct SupportCase {
  Vec<Dim> x;
  PointMatrix<Dim> nodes;  // Dim x k
  Eigen::VectorXd radii;   // k
};

/// `cases` evaluation points (uniform in the central lattice cell), each with its k nearest nodes
/// of a lattice of spacing 1 perturbed by up to +-0.25 in every direction. Every radius is 1.3 times
/// the distance to the k-th nearest node, so all k nodes carry a non-zero weight.
template <int Dim>
std::vector<SupportCase<Dim>> make_support_cases(int k, int cases, unsigned seed = 12345) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.25, 0.25), cell(0.0, 1.0);
  // Lattice of (m+1)^Dim nodes around the origin, at least 4k of them so the k nearest nodes of a
  // point in the central cell never reach its edge (m = 8 in 3D; 2D needs more for large k).
  int m = 8;
  while (static_cast<int>(std::pow(m + 1, Dim)) < 4 * k) m += 2;
  std::vector<Vec<Dim>> lattice;
  Eigen::Array<int, Dim, 1> ijk = Eigen::Array<int, Dim, 1>::Constant(-m / 2);
  for (;;) {
    Vec<Dim> p = ijk.template cast<double>().matrix();
    for (int d = 0; d < Dim; ++d) p[d] += jitter(rng);
    lattice.push_back(p);
    int d = 0;
    while (d < Dim && ++ijk[d] > m / 2) ijk[d++] = -m / 2;
    if (d == Dim) break;
  }
  std::vector<SupportCase<Dim>> out;
  std::vector<std::pair<double, int>> order(lattice.size());
  for (int c = 0; c < cases; ++c) {
    SupportCase<Dim> sc;
    for (int d = 0; d < Dim; ++d) sc.x[d] = cell(rng);
    for (std::size_t i = 0; i < lattice.size(); ++i)
      order[i] = {(lattice[i] - sc.x).norm(), static_cast<int>(i)};
    std::partial_sort(order.begin(), order.begin() + k, order.end());
    sc.nodes.resize(Dim, k);
    for (int a = 0; a < k; ++a) sc.nodes.col(a) = lattice[static_cast<std::size_t>(order[a].second)];
    sc.radii = Eigen::VectorXd::Constant(k, 1.3 * order[static_cast<std::size_t>(k - 1)].first);
    out.push_back(std::move(sc));
  }
  return out;
}

}  // namespace meld::bench
