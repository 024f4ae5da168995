// Material-point updates with the consistent tangent (the per-integration-point cost of assembly).
//   BM_J2Update/elastic   J2FiniteStrain, plastic history, elastic (unloading) step, P + A + tau
//   BM_J2Update/plastic   J2FiniteStrain, return map from the virgin state, P + A + tau
//   BM_J2Update/plastic_stress_only   the same with Tangent::skip (residual-only evaluation)
//   BM_HenckyUpdate       Hencky hyperelasticity, P + A + tau
//   BM_SymEig3            the Jacobi eigensolver alone
#include <meld/material/elastic.hpp>
#include <meld/material/j2_finite_strain.hpp>

#include <benchmark/benchmark.h>

#include <Eigen/Geometry>

#include <array>

namespace {

using meld::Mat;
using meld::Vec;

constexpr int n_cases = 16;

// Deformation gradients Q diag(stretch) with varied rotations, so branch prediction and the number
// of Jacobi sweeps are representative. `scale` sets the deviatoric stretch.
std::array<Mat<3>, n_cases> make_gradients(double scale) {
  std::array<Mat<3>, n_cases> F;
  for (int c = 0; c < n_cases; ++c) {
    const double t = 0.37 * c;
    const Mat<3> Q = Eigen::AngleAxisd(0.4 * c, Vec<3>(1.0, t, 0.5 - t).normalized()).toRotationMatrix();
    const Vec<3> s(1.0 + scale, 1.0 - 0.4 * scale * (1.0 + 0.1 * c / n_cases), 1.0 - 0.5 * scale);
    F[static_cast<std::size_t>(c)] = Q * s.asDiagonal();
  }
  return F;
}

const meld::J2FiniteStrain j2({.E = 1.0e5, .nu = 0.3, .sigma_y = 1.0e3, .H = 0.0});

void BM_J2Update(benchmark::State& st, bool plastic, meld::Tangent tangent) {
  // Elastic: load to 6 % first, then evaluate slightly unloaded states from that history.
  meld::J2FiniteStrain::State history = j2.initial_state();
  const auto F_load = make_gradients(0.06);
  const auto F = plastic ? make_gradients(0.04) : make_gradients(0.057);
  std::array<meld::J2FiniteStrain::State, n_cases> old_states{};
  for (int c = 0; c < n_cases; ++c) {
    meld::MaterialResponse r;
    history = j2.initial_state();
    if (!plastic) j2.update(F_load[static_cast<std::size_t>(c)], history, history, r);
    old_states[static_cast<std::size_t>(c)] = history;
  }
  meld::MaterialResponse out;
  meld::J2FiniteStrain::State next;
  int c = 0, n_plastic = 0;
  for (auto _ : st) {
    const auto i = static_cast<std::size_t>(c);
    const meld::MaterialStatus s = j2.update(F[i], old_states[i], next, out, tangent);
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(out);
    benchmark::DoNotOptimize(next);
    n_plastic += out.plastic ? 1 : 0;
    c = (c + 1) % n_cases;
  }
  st.SetItemsProcessed(st.iterations());
  st.counters["plastic_fraction"] = static_cast<double>(n_plastic) / static_cast<double>(st.iterations());
}
BENCHMARK_CAPTURE(BM_J2Update, elastic, false, meld::Tangent::compute);
BENCHMARK_CAPTURE(BM_J2Update, plastic, true, meld::Tangent::compute);
BENCHMARK_CAPTURE(BM_J2Update, plastic_stress_only, true, meld::Tangent::skip);

void BM_HenckyUpdate(benchmark::State& st) {
  const meld::Hencky hk({.E = 1.0e5, .nu = 0.3});
  const auto F = make_gradients(0.05);
  meld::MaterialResponse out;
  meld::Hencky::State none;
  int c = 0;
  for (auto _ : st) {
    const meld::MaterialStatus s = hk.update(F[static_cast<std::size_t>(c)], none, none, out);
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(out);
    c = (c + 1) % n_cases;
  }
  st.SetItemsProcessed(st.iterations());
}
BENCHMARK(BM_HenckyUpdate);

void BM_SymEig3(benchmark::State& st) {
  const auto F = make_gradients(0.05);
  std::array<Mat<3>, n_cases> b;
  for (int c = 0; c < n_cases; ++c)
    b[static_cast<std::size_t>(c)] =
        F[static_cast<std::size_t>(c)] * F[static_cast<std::size_t>(c)].transpose();
  int c = 0;
  for (auto _ : st) {
    meld::SymEig3 e = meld::sym_eig3(b[static_cast<std::size_t>(c)]);
    benchmark::DoNotOptimize(e);
    c = (c + 1) % n_cases;
  }
  st.SetItemsProcessed(st.iterations());
}
BENCHMARK(BM_SymEig3);

}  // namespace
