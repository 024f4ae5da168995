#include <meld/approx/support.hpp>
#include <meld/geometry/kdtree.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <random>
#include <vector>

namespace {

template <int Dim>
meld::PointMatrix<Dim> random_cloud(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  meld::PointMatrix<Dim> P(Dim, n);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < Dim; ++k) P(k, i) = u(rng);
  return P;
}

// n support radii drawn uniformly from [lo, hi) with `rng` (which goes on for the caller).
Eigen::VectorXd random_radii(Eigen::Index n, double lo, double hi, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::VectorXd d(n);
  for (Eigen::Index i = 0; i < n; ++i) d[i] = u(rng);
  return d;
}

std::vector<meld::Index> ids(std::vector<meld::Neighbour> v) {
  std::vector<meld::Index> out;
  for (auto& h : v) out.push_back(h.index);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_CASE_TEMPLATE("kd-tree radius and k-nearest queries match brute force", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int Dim = T::value;
  const auto P = random_cloud<Dim>(2000, 7);
  meld::KdTree<Dim> tree(P);
  REQUIRE(tree.size() == 2000);
  const auto Q = random_cloud<Dim>(50, 11);
  std::vector<meld::Neighbour> hits;
  for (int q = 0; q < Q.cols(); ++q) {
    const meld::Vec<Dim> x = Q.col(q);
    tree.radius_query(x, 0.1, hits);
    std::vector<meld::Index> brute;
    for (int i = 0; i < P.cols(); ++i)
      if ((P.col(i) - x).squaredNorm() < 0.01) brute.push_back(i);
    CHECK(ids(hits) == brute);

    tree.nearest(x, 8, hits);
    REQUIRE(hits.size() == 8);
    std::vector<std::pair<double, meld::Index>> all;
    for (int i = 0; i < P.cols(); ++i) all.push_back({(P.col(i) - x).squaredNorm(), i});
    std::sort(all.begin(), all.end());
    for (int k = 0; k < 8; ++k) {
      CHECK(hits[k].index == all[k].second);
      CHECK(hits[k].dist2 == doctest::Approx(all[k].first));
    }
  }
}

TEST_CASE("support query with variable radii returns exactly the nodes whose support contains x") {
  const auto P = random_cloud<3>(3000, 3);
  meld::KdTree<3> tree(P);
  std::mt19937 rng(5);
  const Eigen::VectorXd d = random_radii(P.cols(), 0.05, 0.2, rng);
  meld::SupportSearch<3> search(tree, d);
  meld::Support<3> s;
  const auto Q = random_cloud<3>(100, 9);
  for (int q = 0; q < Q.cols(); ++q) {
    const meld::Vec<3> x = Q.col(q);
    search.query(x, s);
    std::vector<meld::Index> brute;
    for (int i = 0; i < P.cols(); ++i)
      if ((P.col(i) - x).norm() < d[i]) brute.push_back(i);
    REQUIRE(s.nodes == brute);
    for (int a = 0; a < s.n; ++a) {
      CHECK(s.X().col(a) == P.col(s.nodes[a]));
      CHECK(s.d()[a] == d[s.nodes[a]]);
    }
  }
}

TEST_CASE("support search rejects non-positive radii and mismatched sizes") {
  const auto P = random_cloud<2>(10, 1);
  meld::KdTree<2> tree(P);
  Eigen::VectorXd d = Eigen::VectorXd::Constant(10, 0.3);
  d[4] = 0.0;
  auto zero_radius = [&] { meld::SupportSearch<2> s(tree, d); };
  auto wrong_size = [&] { meld::SupportSearch<2> s(tree, Eigen::VectorXd::Ones(9)); };
  CHECK_THROWS_WITH_AS(zero_radius(), doctest::Contains("node 4"), meld::Error);
  CHECK_THROWS_AS(wrong_size(), meld::Error);
  meld::PointMatrix<2> bad = P;
  bad(1, 3) = std::numeric_limits<double>::quiet_NaN();
  auto nan_point = [&] { meld::KdTree<2> t(bad); };
  CHECK_THROWS_WITH_AS(nan_point(), doctest::Contains("point 3"), meld::Error);
}

TEST_CASE("the nodes reaching a ball are those with |x - X_I| < r + d_I") {
  const auto P = random_cloud<3>(3000, 21);
  meld::KdTree<3> tree(P);
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(0.02, 0.15);
  const Eigen::VectorXd d = random_radii(P.cols(), 0.02, 0.15, rng);
  const auto Q = random_cloud<3>(40, 25);
  std::vector<meld::Neighbour> hits;
  for (int q = 0; q < Q.cols(); ++q) {
    const meld::Vec<3> x = Q.col(q);
    const double r = u(rng);
    tree.reaching(x, r, d.data(), d.maxCoeff(), hits);
    std::vector<meld::Index> brute;
    for (int i = 0; i < P.cols(); ++i)
      if ((P.col(i) - x).norm() < r + d[i]) brute.push_back(i);
    CHECK(ids(hits) == brute);
  }
}
