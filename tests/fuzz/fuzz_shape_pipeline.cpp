// Fuzz target: the meshless pipeline of examples/shape_functions on a node cloud read as CSV
// (2 or 3 columns, at most 64 nodes): kd-tree, Voronoi spacing, supports d_I = 1.5 h_I, then
// max-ent and MLS at every node, at the midpoints of consecutive nodes and at the centroid. It must
// end (no hang), raise only meld::Error, and keep the status promise: a `converged` result has
// finite N and grad N that reproduce linear fields (docs/concepts.md#shapefunctionfamily; checked
// here at 10 times the library's tolerance, with its scaling).

#include <meld/approx/maxent.hpp>
#include <meld/approx/mls.hpp>
#include <meld/approx/support.hpp>
#include <meld/core/shape_values.hpp>
#include <meld/geometry/box.hpp>
#include <meld/geometry/kdtree.hpp>
#include <meld/geometry/voronoi.hpp>
#include <meld/io/csv.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

namespace {

// The consistency conditions of a converged result at x (largest-component norms, R the largest
// distance from x to a support node: every node of a support has a non-zero weight, as in the
// library's own check). Max-ent on a hull face reproduces the face's
// projector instead of I, so for it only the partition of unity and the reproduction of x are
// required here.
template <int Dim>
bool consistent(const meld::Vec<Dim>& x, const meld::Support<Dim>& s, const meld::ShapeValues<Dim>& v,
                bool full) {
  if (!v.N().allFinite() || !v.dN().allFinite()) return false;
  double R = 0.0;
  for (int a = 0; a < s.n; ++a) R = std::max(R, (s.X().col(a) - x).template lpNorm<Eigen::Infinity>());
  const double tol = 10.0 * meld::shape_consistency_tolerance;
  if (std::abs(v.N().sum() - 1.0) > tol) return false;
  const meld::Vec<Dim> lin = (s.X().colwise() - x) * v.N();
  if (lin.template lpNorm<Eigen::Infinity>() > tol * R) return false;
  if (!full) return true;
  if (R * v.dN().rowwise().sum().template lpNorm<Eigen::Infinity>() > tol) return false;
  const meld::Mat<Dim> G = (s.X().colwise() - x) * v.dN().transpose() - meld::Mat<Dim>::Identity();
  return G.template lpNorm<Eigen::Infinity>() <= tol;
}

template <int Dim>
void run(const Eigen::MatrixXd& rows) {
  const meld::PointMatrix<Dim> X = rows.transpose();
  const meld::KdTree<Dim> tree(X);
  const auto vor = meld::voronoi(tree, meld::Box<Dim>::around(X));
  const meld::SupportSearch<Dim> search(tree, 1.5 * vor.h);
  std::vector<meld::Vec<Dim>> points;
  for (meld::Index i = 0; i < X.cols(); ++i) {
    points.push_back(X.col(i));
    if (i + 1 < X.cols()) points.push_back(0.5 * (X.col(i) + X.col(i + 1)));
  }
  points.push_back(X.rowwise().mean());
  const meld::MaxEnt<Dim> maxent;
  const meld::MLS<Dim> mls;
  meld::Support<Dim> s;
  meld::ShapeValues<Dim> v;
  for (const auto& x : points) {
    search.query(x, s);
    if (maxent.evaluate(x, s.X(), s.d(), v) == meld::ShapeStatus::converged &&
        !consistent<Dim>(x, s, v, false))
      __builtin_trap();
    if (mls.evaluate(x, s.X(), s.d(), v) == meld::ShapeStatus::converged && !consistent<Dim>(x, s, v, true))
      __builtin_trap();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    const auto t = meld::io::read_csv(in, "nodes.csv", size, 2, 3);
    if (t.values.rows() > 64) return 0;
    if (t.values.cols() == 2)
      run<2>(t.values);
    else
      run<3>(t.values);
  } catch (const meld::Error&) {
  }
  return 0;
}
