// The two pieces StaticSolver::newton and advance/equilibrate are built from, on their own: the energy
// line search on one-dimensional work functions G(s) whose root is known, and the bisection of an
// increment on attempts that fail by a known rule.

#include <meld/solve/bisection.hpp>
#include <meld/solve/line_search.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <vector>

namespace {

// What a Newton iteration does with the search: assemble at the full step, then at every step
// length the search asks for. `admissible(s)` says whether the material points succeed at s.
struct Search {
  std::vector<double> lengths;  // every step length assembled at, in order
  double accepted = 0.0;
  bool admissible = false;
};
Search run(
    meld::EnergyLineSearch& ls, const std::function<double(double)>& G,
    const std::function<bool(double)>& admissible = [](double) { return true; }) {
  Search out;
  ls.restart(G(0.0));
  double s = ls.length();
  out.lengths.push_back(s);
  while (const auto next = ls.next(admissible(s), admissible(s) ? G(s) : 0.0)) {
    s = *next;
    out.lengths.push_back(s);
  }
  out.accepted = s;
  out.admissible = admissible(s);
  CHECK(ls.length() == s);
  return out;
}

// G(s) = g0 (1 - s / s_min): the work along a correction on a quadratic potential with its minimum
// at s_min.
std::function<double(double)> quadratic(double g0, double s_min) {
  return [=](double s) { return g0 * (1.0 - s / s_min); };
}

}  // namespace

TEST_CASE("energy line search: the full step when it removes enough of the work") {
  meld::EnergyLineSearch ls(8, 0.8);
  const auto r = run(ls, quadratic(-3.0, 1.1));  // |G(1)| = 0.09 |G(0)|
  CHECK(r.lengths == std::vector<double>{1.0});
  CHECK(ls.trials() == 0);
}

TEST_CASE("energy line search: on a quadratic potential the secant finds the minimum in one trial") {
  for (const double s_min : {0.4, 0.7, 0.15}) {
    meld::EnergyLineSearch ls(8, 0.1);
    const auto r = run(ls, quadratic(2.5, s_min));
    REQUIRE(r.lengths.size() == 2);
    CHECK(r.accepted == doctest::Approx(s_min).epsilon(1e-14));
    CHECK(ls.trials() == 1);
  }
}

TEST_CASE("energy line search: the secant is clamped to [0.1 s, 1]") {
  SUBCASE("a minimum far below the full step: one tenth per trial at most") {
    meld::EnergyLineSearch ls(8, 0.8);
    const auto r = run(ls, quadratic(1.0, 1e-4));
    REQUIRE(r.lengths.size() >= 3);
    CHECK(r.lengths[1] == 0.1);
    for (std::size_t k = 1; k < r.lengths.size(); ++k)
      CHECK(r.lengths[k] >= 0.1 * r.lengths[k - 1] * (1.0 - 1e-15));
    CHECK(r.accepted == doctest::Approx(1e-4).epsilon(1e-12));
  }
  SUBCASE("a secant beyond the full step keeps the full step") {
    // G(1) = 0.9 G(0): too much work left, but the secant root is at s = 10.
    meld::EnergyLineSearch ls(8, 0.8);
    const auto r = run(ls, quadratic(1.0, 10.0));
    CHECK(r.lengths == std::vector<double>{1.0});
  }
  SUBCASE("a secant that would hardly move the step length is not tried") {
    // Root at 0.97: within 5 % of the full step.
    meld::EnergyLineSearch ls(8, 0.01);
    const auto r = run(ls, quadratic(1.0, 0.97));
    CHECK(r.lengths == std::vector<double>{1.0});
  }
}

TEST_CASE("energy line search: at most max_trials step lengths per correction") {
  for (const int trials : {0, 1, 3}) {
    meld::EnergyLineSearch ls(trials, 0.8);
    const auto r = run(ls, quadratic(1.0, 1e-6));  // would take 6 trials of one tenth
    CHECK(ls.trials() == trials);
    CHECK(r.lengths.size() == static_cast<std::size_t>(trials) + 1);
  }
}

TEST_CASE("energy line search: failing step lengths are bracketed, never revisited, and fallen back from") {
  // The material fails beyond s = 0.3; the energy minimum (0.6) lies in the failing range, so the
  // secant keeps pointing into it. Six trials end on a failing length.
  const auto works = [](double s) { return s <= 0.3; };
  meld::EnergyLineSearch ls(6, 0.01);
  const auto r = run(ls, quadratic(1.0, 0.6), works);
  REQUIRE(r.lengths.size() >= 3);
  CHECK(r.lengths[1] == 0.5);  // a failure halves the step length
  CHECK(r.lengths[2] == 0.25);
  double smallest_failure = 2.0;
  for (double s : r.lengths) {
    CHECK(s < smallest_failure);
    if (!works(s)) smallest_failure = std::min(smallest_failure, s);
  }
  CHECK(ls.trials() == 6);
  // Out of trials on a failing length: the accepted length is the last one that worked.
  REQUIRE(r.lengths.size() == 8);
  CHECK_FALSE(works(r.lengths[6]));
  double last_working = 0.0;
  for (std::size_t k = 0; k + 1 < r.lengths.size(); ++k)
    if (works(r.lengths[k])) last_working = r.lengths[k];
  CHECK(r.admissible);
  CHECK(r.accepted == last_working);
  CHECK(r.accepted > 0.25);  // the bracket moved the working end up towards the failures
}

TEST_CASE("energy line search: a work that is not finite counts as a failure") {
  const auto G = [](double s) { return s > 0.5 ? std::numeric_limits<double>::quiet_NaN() : 1.0 - s / 0.4; };
  meld::EnergyLineSearch ls(8, 0.8);
  const auto r = run(ls, G);
  REQUIRE(r.lengths.size() >= 2);
  CHECK(r.lengths[1] == 0.5);  // halved, as at a failed material point
  CHECK(std::isfinite(G(r.accepted)));
  CHECK(std::abs(G(r.accepted)) <= 0.8);
}

TEST_CASE("energy line search: with no trials a failing full step is left to the caller") {
  meld::EnergyLineSearch ls(0, 0.8);
  const auto r = run(ls, quadratic(1.0, 0.5), [](double s) { return s < 0.9; });
  CHECK(r.lengths == std::vector<double>{1.0});
  CHECK_FALSE(r.admissible);
}

TEST_CASE("energy line search: restart forgets the bracket of the last correction") {
  meld::EnergyLineSearch ls(8, 0.01);
  run(ls, quadratic(1.0, 0.6), [](double s) { return s <= 0.3; });
  // Along a new correction every step length works: the secant goes straight to the minimum,
  // above the failures of the last correction.
  const auto r = run(ls, quadratic(1.0, 0.6));
  REQUIRE(r.lengths.size() == 2);
  CHECK(r.accepted == doctest::Approx(0.6).epsilon(1e-14));
  CHECK(ls.trials() == 1);
}

TEST_CASE("bisection: every attempt succeeds, no cut-back") {
  double x = 0.0;
  int attempts = 0;
  const auto b = meld::bisect(
      0.25, 8, [&] { return x < 1.0; },
      [&](double dx) {
        ++attempts;
        x += dx;
        return true;
      });
  CHECK(b.reached);
  CHECK(b.cutbacks == 0);
  CHECK(attempts == 4);
  CHECK(x == 1.0);
}

TEST_CASE("bisection: halved through a hard stretch, grown back to the first increment after it") {
  // Increments larger than 1/16 fail while 0.25 <= |x| < 0.5. In the stretch every success doubles
  // the increment, which fails and is halved again: 5 cut-backs in all, at most 2 deep.
  double x = 0.0;
  std::vector<double> tried;
  const auto b = meld::bisect(
      -0.25, 8, [&] { return x > -1.0; },  // towards -1: the sign of the increment is the direction
      [&](double dx) {
        tried.push_back(dx);
        const double to = std::max(x + dx, -1.0);
        if (-x >= 0.25 && -x < 0.5 && -dx > 1.0 / 16) return false;
        x = to;
        return true;
      });
  CHECK(b.reached);
  CHECK(x == -1.0);
  CHECK(b.cutbacks == 5);
  REQUIRE(tried.size() >= 4);
  CHECK(tried[1] == -0.25);
  CHECK(tried[2] == -0.125);
  CHECK(tried[3] == -0.0625);
  CHECK(tried.back() == -0.25);  // back to the first size
  for (double dx : tried) CHECK(dx < 0.0);
}

TEST_CASE("bisection: gives up when the cut-backs run out, naming the failing increment") {
  for (const int limit : {0, 1, 3}) {
    int attempts = 0;
    const auto b = meld::bisect(
        1.0, limit, [] { return true; },
        [&](double) {
          ++attempts;
          return false;
        });
    CHECK_FALSE(b.reached);
    CHECK(b.cutbacks == limit + 1);
    CHECK(attempts == limit + 1);
    CHECK(b.increment == std::ldexp(1.0, -limit));
  }
}

TEST_CASE("bisection: the limit counts every cut-back of the advance, not only the current depth") {
  // Alternate failure and success: the depth never exceeds 1, the total grows by one each time.
  double x = 0.0;
  bool fail_next = true;
  int failures = 0;
  const auto b = meld::bisect(
      0.5, 2, [&] { return x < 1.0; },
      [&](double dx) {
        const bool fail = fail_next;
        fail_next = !fail_next;
        if (fail) {
          ++failures;
          return false;
        }
        x += dx;
        return true;
      });
  CHECK_FALSE(b.reached);
  CHECK(failures == 3);
  CHECK(b.cutbacks == 3);
}
