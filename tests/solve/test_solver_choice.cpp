// The runtime choice of a linear solver by name (solve/solver_choice.hpp): the names compiled in,
// the rule for "auto", the refusal of a symmetric-only solver for an unsymmetric system and of an
// unknown name, and the dispatch from a name to the policy type.

#include <meld/solve/solver_choice.hpp>
#if defined(MELD_HAVE_PETSC)
#include <meld/solve/petsc.hpp>
#endif

#include <doctest/doctest.h>

#include <algorithm>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace {

bool listed(std::string_view name) {
  return std::find(meld::linear_solver_names.begin(), meld::linear_solver_names.end(), name) !=
         meld::linear_solver_names.end();
}

// The message of the meld::Error that `f` raises ("" when it raises none).
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const meld::Error& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, std::string_view part) { return s.find(part) != std::string::npos; }

// A symmetric positive-definite system with an unsymmetric companion on the same pattern: the 1D
// Laplacian (2, -1) of size n and the same with the super-diagonal scaled by 1.5.
Eigen::SparseMatrix<double> laplacian(int n, double upper = 1.0) {
  std::vector<Eigen::Triplet<double>> t;
  for (int i = 0; i < n; ++i) {
    t.emplace_back(i, i, 2.0);
    if (i + 1 < n) {
      t.emplace_back(i, i + 1, -upper);
      t.emplace_back(i + 1, i, -1.0);
    }
  }
  Eigen::SparseMatrix<double> K(n, n);
  K.setFromTriplets(t.begin(), t.end());
  return K;
}

}  // namespace

TEST_CASE("the solver names of this build: Eigen's three always, SuiteSparse's where linked") {
  CHECK(listed("ldlt"));
  CHECK(listed("lu"));
  CHECK(listed("cg"));
  CHECK_FALSE(listed("auto"));
#if defined(MELD_HAVE_CHOLMOD)
  CHECK(listed("cholmod"));
#else
  CHECK_FALSE(listed("cholmod"));
#endif
#if defined(MELD_HAVE_UMFPACK)
  CHECK(listed("umfpack"));
#else
  CHECK_FALSE(listed("umfpack"));
#endif
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
  CHECK(listed("cholmod_gmres"));
#else
  CHECK_FALSE(listed("cholmod_gmres"));
#endif
  for (std::size_t i = 0; i < meld::linear_solver_names.size(); ++i) {
    CHECK(meld::has_linear_solver(meld::linear_solver_names[i]));
    for (std::size_t j = 0; j < i; ++j) CHECK(meld::linear_solver_names[i] != meld::linear_solver_names[j]);
  }
  CHECK_FALSE(meld::has_linear_solver("auto"));
  CHECK_FALSE(meld::has_linear_solver("LDLT"));
  CHECK_FALSE(meld::has_linear_solver(""));
  static_assert(meld::has_linear_solver("lu"), "the names are known at compile time");
}

TEST_CASE(
    "auto: an LU-type solver for an unsymmetric system, the fastest Cholesky-type for a symmetric one") {
  const std::string_view unsym = meld::auto_linear_solver({.unsymmetric = true});
  const std::string_view sym = meld::auto_linear_solver({.unsymmetric = false});
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
  CHECK(unsym == "cholmod_gmres");
#elif defined(MELD_HAVE_UMFPACK)
  CHECK(unsym == "umfpack");
#else
  CHECK(unsym == "lu");
#endif
#if defined(MELD_HAVE_CHOLMOD)
  CHECK(sym == "cholmod");
#else
  CHECK(sym == "ldlt");
#endif
  // Whatever the build: the choice exists, an unsymmetric system never gets a symmetric-only
  // solver, and a symmetric one gets a direct solver (CG may not converge past a limit point).
  const auto symmetric_only = [](std::string_view name) {
    return meld::with_linear_solver(name, []<class S>(std::type_identity<S>) { return S::symmetric_only; });
  };
  CHECK(meld::has_linear_solver(unsym));
  CHECK(meld::has_linear_solver(sym));
  CHECK_FALSE(symmetric_only(unsym));
  CHECK(sym != "cg");
  CHECK(meld::resolve_linear_solver("auto", {.unsymmetric = true}) == unsym);
  CHECK(meld::resolve_linear_solver("auto", {}) == sym);
  // Without PETSc running (this program does not initialise it), size changes nothing.
  CHECK(meld::auto_linear_solver({.unsymmetric = true, .equations = 100 * meld::auto_petsc_equations}) ==
        unsym);
  CHECK(meld::auto_linear_solver({.unsymmetric = false, .equations = 100 * meld::auto_petsc_equations}) ==
        sym);
}

TEST_CASE("resolve_linear_solver passes a suitable name through and refuses the others with a sentence") {
  for (const auto name : meld::linear_solver_names) CHECK(meld::resolve_linear_solver(name, {}) == name);
  CHECK(meld::resolve_linear_solver("lu", {.unsymmetric = true}) == "lu");
#if defined(MELD_HAVE_UMFPACK)
  CHECK(meld::resolve_linear_solver("umfpack", {.unsymmetric = true}) == "umfpack");
#endif

  SUBCASE("an unknown name: the message lists every name of this build and auto") {
    const std::string what = error_of([] { meld::check_linear_solver("mumps", {}); });
    REQUIRE_FALSE(what.empty());
    MESSAGE(what);
    CHECK(contains(what, "'mumps'"));
    CHECK(contains(what, "auto"));
    for (const auto name : meld::linear_solver_names) CHECK(contains(what, name));
    CHECK_THROWS_AS(meld::resolve_linear_solver("mumps", {.unsymmetric = true}), meld::Error);
    CHECK_THROWS_AS(meld::resolve_linear_solver("", {}), meld::Error);
  }

  SUBCASE("a symmetric-only solver for an unsymmetric system: the message offers the LU-type ones") {
    std::vector<std::string_view> refused;
    for (const auto name : meld::linear_solver_names) {
      const std::string what = error_of([&] { meld::check_linear_solver(name, {.unsymmetric = true}); });
      const bool symmetric_only =
          meld::with_linear_solver(name, []<class S>(std::type_identity<S>) { return S::symmetric_only; });
      CHECK(what.empty() != symmetric_only);
      if (what.empty()) continue;
      refused.push_back(name);
      MESSAGE(what);
      CHECK(contains(what, "'" + std::string(name) + "'"));
      CHECK(contains(what, "unsymmetric"));
      // What it offers instead: auto and the LU-type solvers only.
      const auto offer = what.find("choose one of");
      REQUIRE(offer != std::string::npos);
      // The names offered, one by one ("cholmod" is not offered, "cholmod_gmres" may be).
      std::vector<std::string> offered;
      std::string tail = what.substr(offer + std::string_view("choose one of ").size());
      for (std::size_t at = 0; at <= tail.size();) {
        const std::size_t end = std::min(tail.find(", ", at), tail.size());
        offered.push_back(tail.substr(at, end - at));
        at = end + 2;
      }
      const auto is_offered = [&](const std::string& n) {
        return std::find(offered.begin(), offered.end(), n) != offered.end();
      };
      CHECK(is_offered("auto"));
      CHECK(is_offered("lu"));
      CHECK_FALSE(is_offered("ldlt"));
      CHECK_FALSE(is_offered("cg"));
      CHECK_FALSE(is_offered("cholmod"));
      for (const auto& n : offered)
        if (n != "auto") CHECK(meld::has_linear_solver(n));
    }
    CHECK(std::find(refused.begin(), refused.end(), "ldlt") != refused.end());
    CHECK(std::find(refused.begin(), refused.end(), "cg") != refused.end());
    CHECK(std::find(refused.begin(), refused.end(), "lu") == refused.end());
  }
}

TEST_CASE("with_linear_solver calls the generic code with the policy type of the name") {
  // Each name reaches the type that carries it.
  for (const auto name : meld::linear_solver_names)
    CHECK(meld::with_linear_solver(name, []<class S>(std::type_identity<S>) { return S::name; }) == name);
  CHECK(meld::with_linear_solver(
      "ldlt", []<class S>(std::type_identity<S>) { return std::is_same_v<S, meld::SimplicialLDLT>; }));
  CHECK(meld::with_linear_solver(
      "lu", []<class S>(std::type_identity<S>) { return std::is_same_v<S, meld::SparseLU>; }));
  CHECK(meld::with_linear_solver(
      "cg", []<class S>(std::type_identity<S>) { return std::is_same_v<S, meld::ConjugateGradient>; }));
#if defined(MELD_HAVE_CHOLMOD)
  CHECK(meld::with_linear_solver(
      "cholmod", []<class S>(std::type_identity<S>) { return std::is_same_v<S, meld::Cholmod>; }));
#endif
#if defined(MELD_HAVE_UMFPACK)
  CHECK(meld::with_linear_solver(
      "umfpack", []<class S>(std::type_identity<S>) { return std::is_same_v<S, meld::Umfpack>; }));
#endif

  // The instantiated code runs: every solver of this build solves the symmetric system, and the
  // "auto" choice for the unsymmetric one solves that.
#if defined(MELD_HAVE_PETSC)
  // meld::Petsc is one of them: the application initialises PETSc (until the program ends).
  static const meld::PetscSession petsc;
#endif
  const Eigen::SparseMatrix<double> K = laplacian(40), U = laplacian(40, 1.5);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(40, -1.0, 1.0);
  const auto residual = [&b](const Eigen::SparseMatrix<double>& A) {
    return [&]<class S>(std::type_identity<S>) {
      S s;
      Eigen::VectorXd x;
      if (s.analyze(A) != meld::SolverStatus::ok || s.factorize(A) != meld::SolverStatus::ok ||
          s.solve(b, x) != meld::SolverStatus::ok)
        return 1.0;
      return (A * x - b).norm() / b.norm();
    };
  };
  for (const auto name : meld::linear_solver_names) {
    CAPTURE(name);
    CHECK(meld::with_linear_solver(name, residual(K)) < 1e-9);
  }
  CHECK(meld::with_linear_solver("auto", {.unsymmetric = true}, residual(U)) < 1e-9);
  CHECK(meld::with_linear_solver("auto", {}, residual(K)) < 1e-9);

  // A callable that returns nothing, and a refused choice that never reaches it.
  int calls = 0;
  meld::with_linear_solver("lu", [&]<class S>(std::type_identity<S>) { ++calls; });
  CHECK(calls == 1);
  CHECK_THROWS_AS(meld::with_linear_solver("ldlt", {.unsymmetric = true},
                                           [&]<class S>(std::type_identity<S>) { ++calls; }),
                  meld::Error);
  const std::string what = error_of(
      [&] { meld::with_linear_solver("superlu", [&]<class S>(std::type_identity<S>) { ++calls; }); });
  CHECK(contains(what, "'superlu'"));
  CHECK(contains(what, "ldlt"));
  CHECK(calls == 1);
}
