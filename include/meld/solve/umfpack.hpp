#pragma once
/// @file
/// meld::Umfpack, the linear-solver policy on SuiteSparse UMFPACK (through Eigen's UmfPackSupport).
/// Optional: it is declared where MELD_HAVE_UMFPACK is defined, which the CMake target
/// meld::umfpack does (`find_package(meld COMPONENTS umfpack)`) along with UMFPACK's include path
/// and libraries; elsewhere this header is empty, so it may be included unconditionally.

#if defined(MELD_HAVE_UMFPACK)

#include <meld/core/concepts.hpp>
#include <meld/solve/direct_solver.hpp>

#include <Eigen/SparseCore>
#include <Eigen/UmfPackSupport>

#include <string_view>

namespace meld {

/// Parameters of meld::Umfpack.
struct UmfpackParams {
  bool symmetric_strategy = true;  ///< false: UMFPACK_STRATEGY_AUTO
  int blas_threads = 1;            ///< OpenMP threads while UMFPACK runs (0: leave the count alone)
  /// UMFPACK's iterative refinement steps per solve (its own default is 2). Newton corrects an
  /// inexact solve in its next iteration, and on the footing's refined EFG tangent (5,579
  /// equations) the solve is accurate to 1e-15 without refinement, which made it 5 times slower.
  int refinement_steps = 0;
};

/// Multifrontal sparse LU from SuiteSparse UMFPACK (through Eigen's UmfPackSupport), when present:
/// the same systems as meld::SparseLU (unsymmetric, indefinite); its dense frontal kernels run on
/// BLAS. The tangents are structurally symmetric with a non-zero diagonal, so the symmetric strategy
/// (AMD on A + A^T, diagonal pivots preferred) is the default; UMFPACK's automatic choice may take
/// the unsymmetric one (COLAMD) on the VCI tangent of an EFG zone, with several times the fill.
/// With OpenMP, UMFPACK runs with `blas_threads` OpenMP threads (detail::BlasThreads): on the 2-core
/// machine two BLAS threads made the factorisation of the plate's refined stage 2-3 times slower.
class Umfpack
    : public detail::DirectSolver<Umfpack, Eigen::UmfPackLU<Eigen::SparseMatrix<double>>, UmfpackParams> {
 public:
  static constexpr std::string_view name = "umfpack";
  static constexpr bool symmetric_only = false;
  using DirectSolver::DirectSolver;

 private:
  friend DirectSolver;
  static void configure(Engine& s, const Params& p) {
    s.umfpackControl()(UMFPACK_STRATEGY) =
        p.symmetric_strategy ? UMFPACK_STRATEGY_SYMMETRIC : UMFPACK_STRATEGY_AUTO;
    s.umfpackControl()(UMFPACK_IRSTEP) = p.refinement_steps;
  }
};

static_assert(LinearSolver<Umfpack>);

}  // namespace meld

#endif  // MELD_HAVE_UMFPACK
