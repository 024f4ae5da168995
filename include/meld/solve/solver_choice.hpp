#pragma once
/// @file
/// The runtime choice of a linear solver by name, for drivers and command lines: the names of the
/// policies compiled into this build, the rule for "auto", a check that the named solver suits
/// the system, and a dispatcher that calls generic code with the solver type for a name, so a
/// driver instantiates its code once per solver without an if-chain of its own:
///
/// @code
/// const auto name = meld::resolve_linear_solver(options.solver, {.unsymmetric = fbar});
/// return meld::with_linear_solver(name, [&]<class S>(std::type_identity<S>) { return run<S>(options); });
/// @endcode
///
/// A new backend (PETSc, an AMG solver) joins by its entry in detail::LinearSolverList below,
/// guarded by its MELD_HAVE_* macro, and, where it is the faster path, by the rule of
/// auto_linear_solver.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/solve/linear_solvers.hpp>

#include <array>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

namespace meld {

/// What a system asks of its linear solver, for "auto" and for the check of a named solver.
struct SolverNeeds {
  /// The matrix is not symmetric (the F-bar tangent, the VCI of an EFG zone, a material without
  /// meld::has_symmetric_tangent): a `symmetric_only` solver would silently lose Newton's
  /// quadratic convergence, so it is refused.
  bool unsymmetric = false;
  /// The system's size where known (0: not known), for "auto": from meld::auto_petsc_equations
  /// on, PETSc's automatic method.
  Index equations = 0;
};

/// From this many equations on, "auto" takes meld::Petsc (where it is in the build and PETSc is
/// running) with PetscParams::Method::automatic: MUMPS while MUMPS's own estimate of its factor
/// fits in this machine's memory, GMRES + GAMG on all DOFs beyond. Below it UMFPACK (or CHOLMOD)
/// needs no MPI and is as fast as MUMPS on one process; from about 2 x 10^5 equations on, a direct
/// factor of a 3D tangent takes gigabytes (the F-bar plate at 151k equations: UMFPACK 1.7 GB, MUMPS
/// 5 GB) and grows as n^(4/3), so the memory check matters (docs/benchmarks.md).
inline constexpr Index auto_petsc_equations = 200'000;

namespace detail {

template <class... S>
struct TypeList {};
template <class... A, class... B>
constexpr TypeList<A..., B...> operator+(TypeList<A...>, TypeList<B...>) {
  return {};
}

/// The linear-solver policies of this build, in the order of meld::linear_solver_names.
using LinearSolverList = decltype(TypeList<SimplicialLDLT, SparseLU, ConjugateGradient>{}
#if defined(MELD_HAVE_CHOLMOD)
                                  + TypeList<Cholmod>{}
#endif
#if defined(MELD_HAVE_UMFPACK)
                                  + TypeList<Umfpack>{}
#endif
#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)
                                  + TypeList<CholmodGmres>{}
#endif
#if defined(MELD_HAVE_PETSC)
                                  + TypeList<Petsc>{}
#endif
);

template <class... S>
constexpr std::array<std::string_view, sizeof...(S)> names_of(TypeList<S...>) {
  return {S::name...};
}

/// "a, b, c": the names of linear_solver_names, with "auto" first when `with_auto`; with
/// `unsymmetric_only`, only those that accept an unsymmetric matrix.
inline std::string linear_solver_list(bool with_auto, bool unsymmetric_only = false);

template <class F, class S, class... Rest>
decltype(auto) dispatch_linear_solver(std::string_view name, F& f, TypeList<S, Rest...>) {
  if (name == S::name) return f(std::type_identity<S>{});
  if constexpr (sizeof...(Rest) > 0) {
    return dispatch_linear_solver(name, f, TypeList<Rest...>{});
  } else {
    raise("unknown linear solver '", name, "': this build of meld has ", linear_solver_list(false));
  }
}

}  // namespace detail

/// The names (`S::name`) of the linear solvers compiled into this build: ldlt, lu, cg, then
/// cholmod, umfpack, cholmod_gmres (both of those) and petsc where their CMake components are
/// linked (MELD_HAVE_CHOLMOD, MELD_HAVE_UMFPACK, MELD_HAVE_PETSC).
inline constexpr auto linear_solver_names = detail::names_of(detail::LinearSolverList{});

/// Whether `name` is one of linear_solver_names ("auto" is not).
constexpr bool has_linear_solver(std::string_view name) noexcept {
  for (const auto n : linear_solver_names)
    if (n == name) return true;
  return false;
}

/// The solver "auto" stands for: petsc (its automatic method) for a system of at least
/// auto_petsc_equations where PETSc is in the build and running; otherwise for an unsymmetric
/// system cholmod_gmres where CHOLMOD and UMFPACK are both present, else UMFPACK, else SparseLU;
/// for a symmetric one CHOLMOD where present, else SimplicialLDLT (LDL^T: the tangent past a limit
/// point is indefinite). The SuiteSparse ones are the faster where they exist (docs/benchmarks.md):
/// CHOLMOD about 3 times LDL^T on the 3905-node plate, UMFPACK about 3 times SparseLU on the refined
/// EFG zones, and GMRES on the Cholesky factorisation of the symmetric part (5 iterations to 1e-10
/// on the F-bar plate) 1.3-1.9 times as fast as UMFPACK at 41k equations and twice at 151k.
inline std::string_view auto_linear_solver(SolverNeeds needs) noexcept {
#if defined(MELD_HAVE_PETSC)
  if (needs.equations >= auto_petsc_equations && petsc_running()) return "petsc";
#endif
  if (needs.unsymmetric) {
    if (has_linear_solver("cholmod_gmres")) return "cholmod_gmres";
    return has_linear_solver("umfpack") ? "umfpack" : "lu";
  }
  return has_linear_solver("cholmod") ? "cholmod" : "ldlt";
}

/// Call `f(std::type_identity<S>{})` with `S` the linear-solver policy named `name` (one of
/// linear_solver_names) and return what it returns; `f` must return the same type for every
/// solver. Raises meld::Error when no solver of this build has that name.
template <class F>
decltype(auto) with_linear_solver(std::string_view name, F&& f) {
  return detail::dispatch_linear_solver(name, f, detail::LinearSolverList{});
}

/// Raise meld::Error, with a sentence saying why and what to choose instead, unless `name` is
/// "auto" or one of linear_solver_names, and suits the system: a `symmetric_only` solver is
/// refused for an unsymmetric one.
inline void check_linear_solver(std::string_view name, SolverNeeds needs) {
  if (name == "auto") return;
  if (!has_linear_solver(name))
    raise("unknown linear solver '", name, "': this build of meld has ", detail::linear_solver_list(true));
  const bool symmetric_only =
      with_linear_solver(name, []<class S>(std::type_identity<S>) { return S::symmetric_only; });
  if (symmetric_only && needs.unsymmetric)
    raise("linear solver '", name, "' assumes a symmetric matrix, but this system is unsymmetric (F-bar, ",
          "an EFG zone or the material's tangent): choose one of ", detail::linear_solver_list(true, true));
}

/// The solver to use for `name` on a system with `needs`: `name` itself, or for "auto" the
/// solver of auto_linear_solver; raises meld::Error as check_linear_solver does.
inline std::string_view resolve_linear_solver(std::string_view name, SolverNeeds needs) {
  check_linear_solver(name, needs);
  return name == "auto" ? auto_linear_solver(needs) : name;
}

/// with_linear_solver for the solver resolve_linear_solver(name, needs) gives.
template <class F>
decltype(auto) with_linear_solver(std::string_view name, SolverNeeds needs, F&& f) {
  return with_linear_solver(resolve_linear_solver(name, needs), std::forward<F>(f));
}

inline std::string detail::linear_solver_list(bool with_auto, bool unsymmetric_only) {
  std::string list = with_auto ? "auto" : "";
  for (const auto n : linear_solver_names) {
    if (unsymmetric_only &&
        with_linear_solver(n, []<class S>(std::type_identity<S>) { return S::symmetric_only; }))
      continue;
    if (!list.empty()) list += ", ";
    list += n;
  }
  return list;
}

}  // namespace meld
