#pragma once
/// @file
/// meld::Umfpack, the linear-solver policy on SuiteSparse UMFPACK, through UMFPACK's 64-bit
/// interface (`umfpack_dl_*`). Optional: it is declared where MELD_HAVE_UMFPACK is defined, which
/// the CMake target meld::umfpack does (`find_package(meld COMPONENTS umfpack)`) along with
/// UMFPACK's include path and libraries; elsewhere this header is empty, so it may be included
/// unconditionally.

#if defined(MELD_HAVE_UMFPACK)

#include <meld/core/concepts.hpp>
#include <meld/solve/direct_solver.hpp>

#include <Eigen/SparseCore>

#include <umfpack.h>

#include <array>
#include <limits>
#include <string_view>
#include <vector>

namespace meld {

/// The fill-reducing ordering of meld::Umfpack.
enum class UmfpackOrdering {
  /// AMD and METIS both, keeping the one with the smaller flop estimate (as meld::Cholmod's
  /// `try_metis`); AMD alone where UMFPACK was built without METIS
  best_of_amd_metis,
  amd,    ///< AMD (on A + A^T with the symmetric strategy, COLAMD with the unsymmetric one)
  metis,  ///< METIS nested dissection (AMD where UMFPACK has no METIS)
  /// UMFPACK_ORDERING_CHOLMOD: AMD, then METIS only when AMD's fill is very large
  umfpack_default,
};

/// Parameters of meld::Umfpack.
struct UmfpackParams {
  bool symmetric_strategy = true;  ///< false: UMFPACK_STRATEGY_AUTO
  int blas_threads = 1;            ///< OpenMP threads while UMFPACK runs (0: leave the count alone)
  /// UMFPACK's iterative refinement steps per solve (its own default is 2). Newton corrects an
  /// inexact solve in its next iteration, and on the footing's refined EFG tangent (5,579
  /// equations) the solve is accurate to 1e-15 without refinement, which made it 5 times slower.
  int refinement_steps = 0;
  /// The ordering. METIS wins on every 3D tangent measured (docs/benchmarks.md): the plate's
  /// 41k-equation F-bar tangent factorises in a third of AMD's time and with less than half of its
  /// memory; the second symbolic analysis costs a fraction of one factorisation and is done once
  /// per sparsity pattern.
  UmfpackOrdering ordering = UmfpackOrdering::best_of_amd_metis;
};

namespace detail {

/// UMFPACK's 64-bit interface behind the engine interface detail::DirectSolver drives
/// (analyzePattern / factorize / solve / info / rows). The 32-bit interface (`umfpack_di_*`, the
/// one Eigen's UmfPackLU uses for an `int` matrix) runs out of its integer workspace on large
/// factors: on the plate's 151k-equation F-bar tangent it reports UMFPACK_ERROR_out_of_memory with
/// 2.2 GB in use, while the 64-bit one factorises it. The matrix's indices are copied to 64 bits
/// once per pattern; its values are read in place by the factorisation (and copied only for
/// iterative refinement, which needs them again in the solve).
class UmfpackEngine {
 public:
  using Long = SuiteSparse_long;

  UmfpackEngine() {
    umfpack_dl_defaults(control_.data());
    info_.fill(0.0);
  }
  UmfpackEngine(const UmfpackEngine&) = delete;
  UmfpackEngine& operator=(const UmfpackEngine&) = delete;
  ~UmfpackEngine() { release(); }

  void configure(const UmfpackParams& p) {
    control_[UMFPACK_STRATEGY] = p.symmetric_strategy ? UMFPACK_STRATEGY_SYMMETRIC : UMFPACK_STRATEGY_AUTO;
    control_[UMFPACK_IRSTEP] = p.refinement_steps;
    ordering_ = p.ordering;
  }

  /// Symbolic analysis (with the ordering chosen as UmfpackParams::ordering says).
  void analyzePattern(const Eigen::SparseMatrix<double>& K) {
    release();
    if (!copy_pattern(K)) return;
    switch (ordering_) {
      case UmfpackOrdering::amd:
        symbolic(K, UMFPACK_ORDERING_AMD, symbolic_);
        break;
      case UmfpackOrdering::metis:
        symbolic(K, UMFPACK_ORDERING_METIS, symbolic_);
        break;
      case UmfpackOrdering::umfpack_default:
        symbolic(K, UMFPACK_ORDERING_CHOLMOD, symbolic_);
        break;
      case UmfpackOrdering::best_of_amd_metis: {
        symbolic(K, UMFPACK_ORDERING_AMD, symbolic_);
        const double amd_flops = info_[UMFPACK_FLOPS_ESTIMATE];
        const auto amd_info = info_;
        if (status_ != UMFPACK_OK) return;
        void* metis = nullptr;
        symbolic(K, UMFPACK_ORDERING_METIS, metis);
        // METIS failed (UMFPACK built without it) or is not cheaper: keep AMD.
        if (status_ != UMFPACK_OK || info_[UMFPACK_ORDERING_USED] != UMFPACK_ORDERING_METIS ||
            !(info_[UMFPACK_FLOPS_ESTIMATE] < amd_flops)) {
          if (metis) umfpack_dl_free_symbolic(&metis);
          info_ = amd_info;
          status_ = UMFPACK_OK;
        } else {
          umfpack_dl_free_symbolic(&symbolic_);
          symbolic_ = metis;
        }
        break;
      }
    }
  }

  /// Numerical factorisation with the symbolic analysis of the last analyzePattern.
  void factorize(const Eigen::SparseMatrix<double>& K) {
    if (numeric_) umfpack_dl_free_numeric(&numeric_);
    if (!symbolic_) {
      if (status_ == UMFPACK_OK) status_ = UMFPACK_ERROR_invalid_Symbolic_object;
      return;
    }
    const double* values = K.valuePtr();
    if (!K.isCompressed()) {
      values_copy_.assign(K.nonZeros(), 0.0);
      Long k = 0;
      for (Eigen::Index j = 0; j < K.outerSize(); ++j)
        for (Eigen::SparseMatrix<double>::InnerIterator it(K, j); it; ++it) values_copy_[k++] = it.value();
      values = values_copy_.data();
    } else if (control_[UMFPACK_IRSTEP] > 0) {
      values_copy_.assign(values, values + K.nonZeros());
      values = values_copy_.data();
    }
    solve_ok_ = true;
    status_ = umfpack_dl_numeric(ap_.data(), ai_.data(), values, symbolic_, &numeric_, control_.data(),
                                 info_.data());
    refine_values_ = control_[UMFPACK_IRSTEP] > 0 ? values_copy_.data() : nullptr;
  }

  /// x = K^{-1} b with the last factorisation.
  Eigen::VectorXd solve(const Eigen::VectorXd& b) {
    Eigen::VectorXd x(b.size());
    if (!numeric_ || !factored_ok()) {
      solve_ok_ = false;
      x.setConstant(std::numeric_limits<double>::quiet_NaN());
      return x;
    }
    std::array<double, UMFPACK_INFO> info{};
    const bool refine = refine_values_ != nullptr;
    const Long st =
        umfpack_dl_solve(UMFPACK_A, refine ? ap_.data() : nullptr, refine ? ai_.data() : nullptr,
                         refine_values_, x.data(), b.data(), numeric_, control_.data(), info.data());
    solve_ok_ = st == UMFPACK_OK;
    return x;
  }

  /// Success when the last call succeeded (a singular matrix is a NumericalIssue).
  Eigen::ComputationInfo info() const {
    if (factored_ok()) return solve_ok_ ? Eigen::Success : Eigen::NumericalIssue;
    return status_ == UMFPACK_WARNING_singular_matrix ? Eigen::NumericalIssue : Eigen::InvalidInput;
  }
  Eigen::Index rows() const { return rows_; }

  /// UMFPACK's status of the last symbolic or numeric call (UMFPACK_OK, UMFPACK_ERROR_...).
  Long status() const { return status_; }
  /// UMFPACK's statistics of the last symbolic or numeric call (indices UMFPACK_...).
  const std::array<double, UMFPACK_INFO>& statistics() const { return info_; }

 private:
  // UMFPACK_OK, or a warning that leaves a usable factorisation (its determinant is not ours).
  bool factored_ok() const {
    return status_ == UMFPACK_OK || status_ == UMFPACK_WARNING_determinant_underflow ||
           status_ == UMFPACK_WARNING_determinant_overflow;
  }
  void release() {
    if (numeric_) umfpack_dl_free_numeric(&numeric_);
    if (symbolic_) umfpack_dl_free_symbolic(&symbolic_);
    refine_values_ = nullptr;
  }
  bool copy_pattern(const Eigen::SparseMatrix<double>& K) {
    rows_ = K.rows();
    solve_ok_ = true;
    if (K.rows() != K.cols() || K.rows() == 0) {
      status_ = UMFPACK_ERROR_n_nonpositive;
      return false;
    }
    ap_.resize(K.outerSize() + 1);
    ai_.resize(K.nonZeros());
    Long k = 0;
    for (Eigen::Index j = 0; j < K.outerSize(); ++j) {
      ap_[j] = k;
      for (Eigen::SparseMatrix<double>::InnerIterator it(K, j); it; ++it) ai_[k++] = it.index();
    }
    ap_[K.outerSize()] = k;
    return true;
  }
  void symbolic(const Eigen::SparseMatrix<double>& K, int ordering, void*& out) {
    control_[UMFPACK_ORDERING] = ordering;
    status_ = umfpack_dl_symbolic(K.rows(), K.cols(), ap_.data(), ai_.data(), nullptr, &out, control_.data(),
                                  info_.data());
    if (status_ != UMFPACK_OK && out) umfpack_dl_free_symbolic(&out);
  }

  std::array<double, UMFPACK_CONTROL> control_{};
  std::array<double, UMFPACK_INFO> info_{};
  UmfpackOrdering ordering_ = UmfpackOrdering::best_of_amd_metis;
  std::vector<Long> ap_, ai_;
  std::vector<double> values_copy_;
  const double* refine_values_ = nullptr;
  void* symbolic_ = nullptr;
  void* numeric_ = nullptr;
  Long status_ = UMFPACK_OK;
  Eigen::Index rows_ = 0;
  bool solve_ok_ = true;
};

}  // namespace detail

/// Multifrontal sparse LU from SuiteSparse UMFPACK, through its 64-bit interface
/// (detail::UmfpackEngine), when present: the same systems as meld::SparseLU (unsymmetric,
/// indefinite); its dense frontal kernels run on BLAS. The tangents are structurally symmetric with
/// a non-zero diagonal, so the symmetric strategy (an ordering of A + A^T, diagonal pivots
/// preferred) is the default; UMFPACK's automatic choice may take the unsymmetric one (COLAMD) on
/// the VCI tangent of an EFG zone, with several times the fill. The ordering is AMD or METIS,
/// whichever has the smaller flop estimate (UmfpackParams::ordering). A factorisation that runs out
/// of memory is reported as SolverStatus::out_of_memory, a singular matrix as
/// factorization_failed. With OpenMP, UMFPACK runs with `blas_threads` OpenMP threads
/// (detail::BlasThreads): on the 2-core machine two BLAS threads made the factorisation of the
/// plate's refined stage 2-3 times slower.
class Umfpack : public detail::DirectSolver<Umfpack, detail::UmfpackEngine, UmfpackParams> {
 public:
  static constexpr std::string_view name = "umfpack";
  static constexpr bool symmetric_only = false;
  using DirectSolver::DirectSolver;

  /// UMFPACK's statistics of the last analysis or factorisation (UMFPACK_FLOPS_ESTIMATE,
  /// UMFPACK_ORDERING_USED, UMFPACK_PEAK_MEMORY, ...).
  const std::array<double, UMFPACK_INFO>& statistics() const { return engine().statistics(); }

 private:
  friend DirectSolver;
  static void configure(Engine& s, const Params& p) { s.configure(p); }
  static SolverStatus factorization_status(const Engine& s) {
    if (s.status() == UMFPACK_ERROR_out_of_memory) return SolverStatus::out_of_memory;
    return info_status(s);
  }
};

static_assert(LinearSolver<Umfpack>);

}  // namespace meld

#endif  // MELD_HAVE_UMFPACK
