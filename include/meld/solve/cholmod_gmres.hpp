#pragma once
/// @file
/// meld::CholmodGmres, a linear-solver policy for unsymmetric tangents that are close to symmetric
/// (the F-bar tangent, the tangent of a VCI EFG zone): GMRES on K, right-preconditioned by CHOLMOD's
/// supernodal Cholesky factorisation of the symmetric part (K + K^T) / 2, with UMFPACK's LU of K
/// behind it where that part is not positive definite or GMRES does not converge. Optional: it is
/// declared where both MELD_HAVE_CHOLMOD and MELD_HAVE_UMFPACK are defined (the CMake targets
/// meld::cholmod and meld::umfpack); elsewhere this header is empty.

#if defined(MELD_HAVE_CHOLMOD) && defined(MELD_HAVE_UMFPACK)

#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/solve/cholmod.hpp>
#include <meld/solve/detail/forcing.hpp>
#include <meld/solve/direct_solver.hpp>
#include <meld/solve/umfpack.hpp>

#include <Eigen/Dense>
#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <string_view>
#include <vector>

namespace meld {

/// Parameters of meld::CholmodGmres.
struct CholmodGmresParams {
  int blas_threads = 1;   ///< OpenMP threads while CHOLMOD and UMFPACK run (0: leave the count alone)
  bool try_metis = true;  ///< the symmetric part's ordering: AMD and METIS, the one with less fill
  /// Relative tolerance of a solve (true residual, |b - K x| <= rtol |b|): the lower bound of the
  /// forcing term, and the tolerance itself without `forcing`.
  double rtol = 1e-10;
  double rtol_max = 1e-4;  ///< upper bound of the forcing term (the first solve after an analysis)
  /// Eisenstat-Walker forcing (detail::ForcingTerm), as meld::Petsc's Krylov methods. Off by
  /// default: every solve to `rtol`, as a direct solver, so that a load step takes UMFPACK's path.
  /// With it, the first solves of a step are looser (1e-4); on a softening step of the coupled
  /// plate (`--steps 3 --efg-region ...`) that made Newton fail where it had converged, and the
  /// cut-back reached another equilibrium branch (0.7 % in the reaction). GMRES iterations are
  /// cheap here (5 to 1e-10, 2 to 1e-4), so little is lost.
  bool forcing = false;
  /// GMRES iterations of one solve (restarted from the true residual when it has drifted from
  /// GMRES's own estimate) before that solve is redone by the LU of K.
  int max_iterations = 60;
  /// Keep the symmetric part's factorisation across factorize() calls while the solves with it
  /// converge within this many iterations (0: a new factorisation every time). A solve that does
  /// not converge with a kept factorisation is tried once more with a new one. An iteration costs
  /// a few percent of a factorisation (two triangular solves and a product with K), so a kept
  /// factorisation pays up to well beyond 20: the footing's default run spends 8.9 s in its linear
  /// solves with it, 19.8 s with a new factorisation every time (docs/benchmarks.md).
  int reuse_iterations = 20;
  /// After the symmetric part was found not positive definite, or GMRES failed with a new
  /// factorisation, this many factorize() calls go to the LU directly before Cholesky is tried again.
  int lu_hold = 8;
  UmfpackParams lu{};  ///< the LU of K behind it
};

/// GMRES on the tangent K, right-preconditioned by the supernodal Cholesky factorisation
/// (meld::Cholmod, LL^T) of its symmetric part S = (K + K^T) / 2. Where the unsymmetric part is
/// small against S, as in an F-bar or VCI tangent, the preconditioned operator K S^{-1} is close to
/// the identity and a few iterations solve to 1e-10 (`rtol`; optionally to a forcing term); a Cholesky
/// factorisation of S has about half the flops of an LU factorisation of K and runs on BLAS-3
/// supernodes (docs/benchmarks.md, "Symmetric part and GMRES"). With right preconditioning the
/// residual GMRES minimises is K's own, so the tolerance is on |b - K x|.
///
/// - S is built once per sparsity pattern: the lower triangle of the pattern of K + K^T, each entry
///   with the positions in K of K_ij and K_ji; its values are refreshed from K at each
///   factorisation.
/// - The LU of K (meld::Umfpack) takes over, for the current matrix and the next `lu_hold`
///   factorisations, where S is not positive definite (past a limit point, or a strongly
///   unsymmetric tangent: the hybrid plate's EFG zone, whose S has negative pivots from its first
///   load step on) or GMRES does not reach its tolerance in `max_iterations` with a new
///   factorisation. `lu()` says whether the last factorisation is the LU.
/// - K is copied at each factorisation (values in place while the pattern is unchanged), so a solve
///   after the matrix has changed still solves with the matrix that was factorised, as a direct
///   solver would.
/// - Copies have the same Params and no factorisation (detail::DirectSolver's rule).
/// - Statuses: the LU's when the LU solves; `out_of_memory` from either factorisation;
///   `invalid` for a solve before a successful factorisation or with the wrong size.
class CholmodGmres {
 public:
  using Params = CholmodGmresParams;
  static constexpr std::string_view name = "cholmod_gmres";
  static constexpr bool symmetric_only = false;

  CholmodGmres() : CholmodGmres(Params{}) {}
  explicit CholmodGmres(const Params& p) : p_(p), chol_(cholmod_params(p)), lu_(p.lu) {}
  CholmodGmres(const CholmodGmres& o) : CholmodGmres(o.p_) {}
  CholmodGmres& operator=(const CholmodGmres& o) {
    if (this != &o) {
      p_ = o.p_;
      chol_ = Cholmod(cholmod_params(p_));
      lu_ = Umfpack(p_.lu);
      key_ = {};
      K_ = {};
      S_ = {};
      lower_.clear();
      upper_.clear();
      reset_state();
    }
    return *this;
  }
  ~CholmodGmres() = default;

  const Params& params() const { return p_; }

  /// Symbolic analysis: the pattern of S and its Cholesky analysis (the LU's is done the first time
  /// the LU is needed).
  SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    if (K.rows() != K.cols()) return SolverStatus::invalid;
    copy_matrix(K, true);
    build_symmetric_pattern();
    reset_state();
    return chol_.analyze(S_);
  }

  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    if (K.rows() != K.cols()) return SolverStatus::invalid;
    factored_ = false;
    if (!key_.same(K) || !K.isCompressed()) {
      if (const auto st = analyze(K); st != SolverStatus::ok) return st;
    } else {
      copy_matrix(K, false);
    }
    reason_.clear();
    if (hold_ > 0) {
      --hold_;
      return factorize_lu();
    }
    if (keepable_ && p_.reuse_iterations > 0 && last_iterations_ > 0 &&
        last_iterations_ <= p_.reuse_iterations) {
      chol_current_ = false;  // kept: K has changed since it was factorised
      on_lu_ = false;
      factored_ = true;
      return SolverStatus::ok;
    }
    return factorize_cholesky();
  }

  /// `x = K^{-1} b`, to `rtol` or the forcing term's tolerance (or exactly, by the LU).
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!factored_ || b.size() != K_.rows()) return SolverStatus::invalid;
    const double bnorm = b.norm();
    last_rtol_ = forcing_.tolerance(bnorm, p_.rtol, p_.rtol_max, p_.forcing);
    SolverStatus st = SolverStatus::ok;
    if (on_lu_) {
      last_iterations_ = 0;
      st = lu_.solve(b, x);
    } else {
      st = gmres(b, x, last_rtol_);
      if (st != SolverStatus::ok && !chol_current_) {
        // A kept factorisation that no longer serves: factorise the current matrix and try again.
        if (factorize_cholesky() == SolverStatus::ok && !on_lu_) st = gmres(b, x, last_rtol_);
      }
      if (st != SolverStatus::ok && !on_lu_) {
        reason_ = detail::cat("GMRES with the Cholesky factorisation of the symmetric part did not reach ",
                              last_rtol_, " in ", p_.max_iterations, " iterations (relative residual ",
                              last_residual_, "); solved by the LU");
        hold_ = p_.lu_hold;
        st = factorize_lu();
        if (st == SolverStatus::ok) st = lu_.solve(b, x);
      } else if (on_lu_ && st != SolverStatus::ok) {
        st = lu_.solve(b, x);
      }
    }
    if (st == SolverStatus::ok) forcing_.accepted(bnorm);
    return st;
  }

  /// A load step begins (the LoadStepAware hook): the next factorisation is a new one, the LU's
  /// hold ends and the forcing term starts again, so a step's path does not depend on the steps
  /// before it (a run restarted from a checkpoint, with a new solver, takes the same path).
  void new_load_step() {
    keepable_ = false;
    hold_ = 0;
    forcing_.reset();
  }

  /// Whether the last factorisation is the LU of K (the fallback).
  bool lu() const { return on_lu_; }
  /// GMRES iterations of the last solve (0 when the LU solved it).
  int last_iterations() const { return last_iterations_; }
  /// Relative tolerance of the last solve (the forcing term) and the true relative residual GMRES
  /// reached.
  double last_rtol() const { return last_rtol_; }
  double last_residual() const { return last_residual_; }
  /// Why the LU took over at the last factorisation or solve; empty otherwise.
  const std::string& last_reason() const { return reason_; }
  /// Factorisations since the last analysis: Cholesky of S, LU of K.
  int cholesky_factorizations() const { return cholesky_count_; }
  int lu_factorizations() const { return lu_count_; }

 private:
  static CholmodParams cholmod_params(const Params& p) {
    return {.blas_threads = p.blas_threads, .indefinite_fallback = false, .try_metis = p.try_metis};
  }

  void reset_state() {
    factored_ = keepable_ = chol_current_ = on_lu_ = false;
    hold_ = 0;
    last_iterations_ = 0;
    last_rtol_ = last_residual_ = 0.0;
    cholesky_count_ = lu_count_ = 0;
    reason_.clear();
    forcing_.reset();
  }

  // K's values into K_: in place while the pattern is unchanged (so the LU's analysis, keyed on
  // K_'s storage, is kept), as a new compressed copy otherwise.
  void copy_matrix(const Eigen::SparseMatrix<double>& K, bool new_pattern) {
    if (new_pattern || K_.nonZeros() != K.nonZeros() || K_.rows() != K.rows()) {
      K_ = K;
      K_.makeCompressed();
      key_.set(K);
    } else {
      std::copy(K.valuePtr(), K.valuePtr() + K.nonZeros(), K_.valuePtr());
    }
  }

  // The lower triangle of the pattern of K + K^T (column-major, rows sorted), and for each of its
  // entries (i, j), i >= j, the position in K_ of K_ij (`lower_`) and of K_ji (`upper_`), or -1
  // where K has no such entry.
  void build_symmetric_pattern() {
    const Eigen::Index n = K_.rows();
    std::vector<Eigen::Index> count(static_cast<std::size_t>(n) + 1, 0);
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index k = K_.outerIndexPtr()[j]; k < K_.outerIndexPtr()[j + 1]; ++k) {
        const Eigen::Index i = K_.innerIndexPtr()[k];
        ++count[static_cast<std::size_t>(std::min(i, j)) + 1];  // (i, j) or its mirror (j, i)
      }
    std::partial_sum(count.begin(), count.end(), count.begin());
    struct Entry {
      Eigen::Index row, lower, upper;
    };
    std::vector<Entry> e(static_cast<std::size_t>(count.back()));
    std::vector<Eigen::Index> next(count.begin(), count.end() - 1);
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index k = K_.outerIndexPtr()[j]; k < K_.outerIndexPtr()[j + 1]; ++k) {
        const Eigen::Index i = K_.innerIndexPtr()[k];
        if (i >= j)
          e[static_cast<std::size_t>(next[static_cast<std::size_t>(j)]++)] = {i, k, i == j ? k : -1};
        else
          e[static_cast<std::size_t>(next[static_cast<std::size_t>(i)]++)] = {j, -1, k};
      }
    // Sort each column by row and merge K_ij with K_ji.
    std::vector<Eigen::Index> outer(static_cast<std::size_t>(n) + 1, 0);
    lower_.clear();
    upper_.clear();
    std::vector<Eigen::Index> rows;
    lower_.reserve(e.size());
    upper_.reserve(e.size());
    rows.reserve(e.size());
    for (Eigen::Index j = 0; j < n; ++j) {
      const auto b = e.begin() + count[static_cast<std::size_t>(j)];
      const auto f = e.begin() + count[static_cast<std::size_t>(j) + 1];
      std::sort(b, f, [](const Entry& x, const Entry& y) { return x.row < y.row; });
      for (auto it = b; it != f; ++it) {
        if (!rows.empty() && static_cast<Eigen::Index>(rows.size()) > outer[static_cast<std::size_t>(j)] &&
            rows.back() == it->row) {
          if (it->lower >= 0) lower_.back() = it->lower;
          if (it->upper >= 0) upper_.back() = it->upper;
          continue;
        }
        rows.push_back(it->row);
        lower_.push_back(it->lower);
        upper_.push_back(it->upper);
      }
      outer[static_cast<std::size_t>(j) + 1] = static_cast<Eigen::Index>(rows.size());
    }
    S_ = Eigen::SparseMatrix<double>(n, n);
    S_.resizeNonZeros(static_cast<Eigen::Index>(rows.size()));
    for (Eigen::Index j = 0; j <= n; ++j)
      S_.outerIndexPtr()[j] =
          static_cast<typename Eigen::SparseMatrix<double>::StorageIndex>(outer[static_cast<std::size_t>(j)]);
    for (std::size_t k = 0; k < rows.size(); ++k)
      S_.innerIndexPtr()[k] = static_cast<typename Eigen::SparseMatrix<double>::StorageIndex>(rows[k]);
    std::fill(S_.valuePtr(), S_.valuePtr() + S_.nonZeros(), 0.0);
  }

  // S's values from K_'s: (K_ij + K_ji) / 2, K_jj on the diagonal.
  void refresh_symmetric_part() {
    const double* v = K_.valuePtr();
    double* s = S_.valuePtr();
    for (std::size_t k = 0; k < lower_.size(); ++k) {
      const Eigen::Index a = lower_[k], c = upper_[k];
      s[k] = 0.5 * ((a >= 0 ? v[a] : 0.0) + (c >= 0 ? v[c] : 0.0));
    }
  }

  SolverStatus factorize_cholesky() {
    refresh_symmetric_part();
    const auto st = chol_.factorize(S_);
    keepable_ = st == SolverStatus::ok;
    chol_current_ = keepable_;
    last_iterations_ = 0;
    if (st == SolverStatus::ok) {
      ++cholesky_count_;
      on_lu_ = false;
      factored_ = true;
      return st;
    }
    if (st == SolverStatus::out_of_memory) return st;
    reason_ = "the symmetric part of the tangent is not positive definite; factorised by the LU";
    hold_ = p_.lu_hold;
    return factorize_lu();
  }

  SolverStatus factorize_lu() {
    const auto st = lu_.factorize(K_);
    ++lu_count_;
    on_lu_ = st == SolverStatus::ok;
    factored_ = on_lu_;
    return st;
  }

  // Right-preconditioned GMRES, x_0 = 0, Givens rotations, classical Gram-Schmidt applied twice;
  // restarted from the true residual when it is above the tolerance where GMRES's estimate is
  // below it, within max_iterations in all.
  SolverStatus gmres(const Eigen::VectorXd& b, Eigen::VectorXd& x, double tol) {
    const Eigen::Index n = b.size();
    const int m = std::max(1, p_.max_iterations);
    const double bnorm = b.norm();
    x.setZero(n);
    last_iterations_ = 0;
    last_residual_ = 0.0;
    if (!std::isfinite(bnorm)) return SolverStatus::not_converged;
    if (bnorm == 0.0) return SolverStatus::ok;
    // The bases grow as the iterations need them (a few columns in the usual solve).
    const auto reserve = [&](Eigen::Index columns) {
      if (V_.rows() != n) {
        V_.resize(n, 0);
        Z_.resize(n, 0);
      }
      if (V_.cols() >= columns + 1) return;
      const Eigen::Index c = std::min<Eigen::Index>(m, std::max<Eigen::Index>(2 * V_.cols(), columns));
      V_.conservativeResize(Eigen::NoChange, c + 1);
      Z_.conservativeResize(Eigen::NoChange, c);
    };
    reserve(std::min(m, 8));
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(m + 1, m);
    Eigen::VectorXd g(m + 1), cs(m), sn(m), v, z, w, h;
    Eigen::VectorXd r = b;
    int used = 0;
    while (used < m) {
      const double beta = r.norm();
      g.setZero();
      g[0] = beta;
      V_.col(0) = r / beta;
      int k = 0;
      for (; k < m - used; ++k) {
        reserve(k + 1);
        v = V_.col(k);
        if (chol_.solve(v, z) != SolverStatus::ok) return SolverStatus::not_converged;
        Z_.col(k) = z;
        w = K_ * z;
        for (int pass = 0; pass < 2; ++pass) {
          h = V_.leftCols(k + 1).transpose() * w;
          w.noalias() -= V_.leftCols(k + 1) * h;
          H.col(k).head(k + 1) += h;
        }
        const double hn = w.norm();
        H(k + 1, k) = hn;
        if (hn > 0.0) V_.col(k + 1) = w / hn;
        for (int i = 0; i < k; ++i) {
          const double t = cs[i] * H(i, k) + sn[i] * H(i + 1, k);
          H(i + 1, k) = -sn[i] * H(i, k) + cs[i] * H(i + 1, k);
          H(i, k) = t;
        }
        const double d = std::hypot(H(k, k), H(k + 1, k));
        if (!(d > 0.0) || !std::isfinite(d)) return SolverStatus::not_converged;
        cs[k] = H(k, k) / d;
        sn[k] = H(k + 1, k) / d;
        H(k, k) = d;
        H(k + 1, k) = 0.0;
        g[k + 1] = -sn[k] * g[k];
        g[k] = cs[k] * g[k];
        if (std::abs(g[k + 1]) <= tol * bnorm || hn == 0.0) {
          ++k;
          break;
        }
      }
      used += k;
      const Eigen::VectorXd y = H.topLeftCorner(k, k).triangularView<Eigen::Upper>().solve(g.head(k));
      x.noalias() += Z_.leftCols(k) * y;
      r = b - K_ * x;
      last_residual_ = r.norm() / bnorm;
      last_iterations_ = used;
      if (!std::isfinite(last_residual_)) return SolverStatus::not_converged;
      if (last_residual_ <= tol) return SolverStatus::ok;
      H.setZero();
    }
    return SolverStatus::not_converged;
  }

  Params p_;
  Cholmod chol_;
  Umfpack lu_;
  detail::PatternKey key_;  // of the matrix passed in (the assembler's)
  Eigen::SparseMatrix<double> K_, S_;
  std::vector<Eigen::Index> lower_, upper_;  // per entry of S_: positions in K_ of K_ij and K_ji
  Eigen::MatrixXd V_, Z_;                    // GMRES's bases (preconditioned: Z = S^{-1} V)
  detail::ForcingTerm forcing_;
  std::string reason_;
  bool factored_ = false, chol_current_ = false, on_lu_ = false;
  // The factorisation of S may be kept by the next factorize(): it succeeded, and no load step
  // has begun since (new_load_step).
  bool keepable_ = false;
  int hold_ = 0, last_iterations_ = 0, cholesky_count_ = 0, lu_count_ = 0;
  double last_rtol_ = 0.0, last_residual_ = 0.0;
};

static_assert(LinearSolver<CholmodGmres> && LoadStepAware<CholmodGmres>);

}  // namespace meld

#endif  // MELD_HAVE_CHOLMOD && MELD_HAVE_UMFPACK
