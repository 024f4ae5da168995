#pragma once
/// @file
/// meld::Petsc, the linear-solver policy on PETSc (KSP): MUMPS LU or LDL^T by default, GMRES with
/// GAMG (rigid-body near-null space) or hypre BoomerAMG for the largest models (and, from
/// solve/petsc_session.hpp, meld::PetscSession, which initialises and finalises PETSc).
/// Optional: declared where MELD_HAVE_PETSC is defined, which the CMake target meld::petsc does
/// (`find_package(meld COMPONENTS petsc)`) along with PETSc's and MPI's include paths and libraries;
/// elsewhere this header is empty, so it may be included unconditionally.
///
/// The application initialises PETSc (a meld::PetscSession in main(), or PetscInitialize) before
/// the first call of a Petsc solver and finalises it after the last solver is destroyed; a solver
/// used outside that window makes no PETSc call and reports SolverStatus::invalid.
/// docs/design.md#petsc describes the options, the defaults and the rules.

#if defined(MELD_HAVE_PETSC)

#include <meld/core/concepts.hpp>
#include <meld/core/dof_layout.hpp>
#include <meld/core/error.hpp>
#include <meld/solve/detail/forcing.hpp>
#include <meld/solve/detail/petsc_options.hpp>
#include <meld/solve/direct_solver.hpp>
#include <meld/solve/petsc_session.hpp>

#include <petscksp.h>
#include <unistd.h>

#include <Eigen/SparseCore>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace meld {

/// Parameters of meld::Petsc.
///
/// The typed fields choose the method; PETSc's options database refines it. The solver reads the
/// options under its `prefix` (`-meld_ksp_type`, `-meld_pc_type`, `-meld_mat_mumps_icntl_14`, ...)
/// and, with `global_options`, the plain ones of the same families (`-ksp_*`, `-pc_*`, `-mg_*`,
/// `-mat_mumps_*`) as if they were given under the prefix, so a command line written for a plain
/// PETSc program applies; the prefixed ones win. `options` are applied under the prefix for this
/// solver only, above both.
struct PetscParams {
  enum class Method {
    mumps,  ///< direct: KSPPREONLY + LU (or Cholesky, `symmetric`) by MUMPS
    gamg,   ///< GMRES (right preconditioned) + PETSc GAMG, rigid-body near-null space from the layout
    hypre,  ///< GMRES (right preconditioned) + hypre BoomerAMG, HMIS coarsening, ext+i interpolation
    /// mumps where MUMPS's analysis of the pattern estimates that its factorisation fits in
    /// memory_budget, gamg otherwise; decided once per pattern (docs/design.md#petsc)
    automatic,
  };
  /// The method; the option `-<prefix>method mumps|gamg|hypre|auto` (`-meld_method gamg`) overrides it.
  Method method = Method::mumps;
  /// The matrix is symmetric: MUMPS LDL^T (Cholesky with SYM = 2, negative pivots allowed: the
  /// tangent past a limit point is indefinite) instead of LU. Ignored by the Krylov methods.
  bool symmetric = false;
  /// Method::automatic: the memory (bytes per process) a MUMPS factorisation may take, against
  /// MUMPS's own estimate after its analysis (INFOG(16), the largest of the processes, in-core);
  /// 0: memory_fraction of this machine's physical memory, shared among the processes on it.
  double memory_budget = 0.0;
  double memory_fraction = 0.5;
  /// Options-database prefix of this solver (the KSP, its PC and the factor matrix).
  std::string prefix = "meld_";
  /// Read the plain options too (-ksp_*, -pc_*, -mg_*, -mat_mumps_*), where no prefixed one is given.
  bool global_options = true;
  /// PETSc options for this solver, written without the prefix: "-ksp_max_it 50 -pc_gamg_threshold 0.01".
  std::string options{};

  // Krylov methods (gamg, hypre)
  /// Relative tolerance of the Krylov solve (true residual, |b - K x| <= rtol |b|): the lower bound of
  /// the forcing term, and the tolerance itself without `forcing`.
  double rtol = 1e-10;
  /// Upper bound of the forcing term (the first solve of a load step).
  double rtol_max = 1e-4;
  /// Eisenstat-Walker forcing: the tolerance of the k-th solve is
  /// `clamp(0.9 (|b_k| / |b_{k-1}|)^2, rtol, rtol_max)` (docs/design.md#petsc).
  bool forcing = true;
  int max_iterations = 1000;
  int gmres_restart = 100;
  /// Keep the AMG hierarchy across factorisations while it converges well: it is rebuilt when a
  /// solve's convergence rate (decades of residual per iteration) falls below `reuse_rate` times the
  /// rate of the first solve after the last rebuild, or when a solve with it fails.
  bool reuse = true;
  double reuse_rate = 0.5;
};

/// The rows one process owns in a system distributed over the processes of `comm`: equations
/// `[begin, end)` of the global system, the blocks of the processes following each other in rank
/// order and covering every equation (meld::owned_equations gives them for a meld::Partition).
struct PetscDistribution {
  MPI_Comm comm = PETSC_COMM_WORLD;
  Index begin = 0, end = 0;
  /// What solve()'s right-hand side is: false, this process's contributions (summed over the
  /// processes, like the matrix); true, the whole right-hand side, the same on every process (a
  /// Newton loop whose internal forces are summed over the processes, StaticSolver::distribute), of
  /// which each process passes on its own rows.
  bool replicated_rhs = false;
};

/// A LinearSolver on PETSc's KSP: on one process (PETSC_COMM_SELF) by default, or distributed over
/// the processes of a communicator (PetscDistribution; see docs/design.md#petsc and
/// docs/design.md#distributed-runs).
///
/// - Distributed: every call is collective. Each process passes its own contributions, in the
///   global equation numbering: `K` holds the entries of its own cells' points (an Assembler over
///   its point table), `b` in solve() its part of the right-hand side; PETSc sums the contributions
///   into one MPIAIJ matrix and one Vec whose rows are distributed as PetscDistribution says
///   (COO insertion sends the rows owned elsewhere), and solve() gives every process the whole
///   solution. Every call returns the same status on every process (a process that fails tells the
///   others before any collective call that would wait for it). The Krylov methods run on the
///   system on all DOFs there too, when the layout is given (each process owning its nodes' DOFs).
///
/// - Assembly: the matrix is a PETSc AIJ matrix filled by COO insertion (MatSetPreallocationCOO
///   once per sparsity pattern, MatSetValuesCOO per factorisation), so the symbolic work (the COO
///   map, MUMPS's analysis, the KSP) is kept while the pattern is unchanged (detail::PatternKey).
/// - DOF layout (optional hook DofLayoutAware): with a layout whose equations match the matrix, the
///   Krylov methods solve on all `dim * n_nodes` DOFs with identity rows for the prescribed ones
///   (block size `dim`), which keeps the node blocks for AMG; GAMG gets the rigid-body modes of
///   the coordinates as its near-null space. Without one, the reduced system (plain AMG).
/// - Statuses: a failed factorisation or PC setup (MUMPS zero pivot, KSP_DIVERGED_PC_FAILED) is
///   `factorization_failed`, MUMPS out of memory (INFOG(1) = -5, -7, -8, -9, -11 to -15, -17, -19,
///   -20) or PETSC_ERR_MEM `out_of_memory`, a diverged Krylov solve `not_converged`, a PETSc error
///   of another kind (an unknown option value, PETSc not initialised) `invalid`. Nothing throws and
///   nothing aborts: PETSc's error handler is replaced during each call, and last_reason() keeps
///   PETSc's words (a KSPConvergedReason, a PCFailedReason, MUMPS's INFOG(1), an error message).
/// - Copies: a copy has the same Params (and distribution) and nothing else (no matrix,
///   factorisation or layout).
class Petsc {
 public:
  using Params = PetscParams;
  using Method = PetscParams::Method;
  static constexpr std::string_view name = "petsc";
  static constexpr bool symmetric_only = false;

  Petsc() : Petsc(Params{}) {}
  explicit Petsc(const Params& p) : p_(p), method_(p.method) {}
  /// A solver distributed as `d` says (collective over `d.comm` from the first analysis on).
  Petsc(const Params& p, const PetscDistribution& d)
      : p_(p),
        method_(p.method),
        distributed_(true),
        comm_(d.comm),
        row0_(d.begin),
        row1_(d.end),
        replicated_rhs_(d.replicated_rhs) {}
  Petsc(const Petsc& o) : Petsc(o.p_) {
    distributed_ = o.distributed_;
    comm_ = o.comm_;
    row0_ = o.row0_;
    row1_ = o.row1_;
    replicated_rhs_ = o.replicated_rhs_;
  }
  Petsc(Petsc&& o) noexcept { swap(o); }
  Petsc& operator=(const Petsc& o) {
    if (this != &o) {
      Petsc fresh(o);
      swap(fresh);
    }
    return *this;
  }
  Petsc& operator=(Petsc&& o) noexcept {
    Petsc moved(std::move(o));
    swap(moved);
    return *this;
  }
  ~Petsc() { destroy(); }

  const Params& params() const { return p_; }

  /// Whether the system is distributed (PetscDistribution), and the rows this process owns.
  bool distributed() const { return distributed_; }
  std::pair<Index, Index> owned_rows() const { return {row0_, distributed_ ? row1_ : n_}; }
  /// The PETSc matrix and right-hand side of the last factorisation and solve (null before), to
  /// inspect: for a distributed system they hold the sums of every process's contributions.
  ::Mat matrix() const { return A_; }
  ::Vec rhs() const { return b_; }

  /// The DofLayoutAware hook: the layout of the matrices to come (copied).
  void set_dof_layout(const DofLayout& layout) {
    layout_ = layout;
    key_ = {};  // the next factorisation builds its system again
  }

  /// The PETSc system for the pattern of `K` (equations x equations): the COO map, the matrix, the
  /// configured KSP; on all DOFs for the Krylov methods when the layout matches `K`.
  SolverStatus analyze(const Eigen::SparseMatrix<double>& K) {
    factored_ = false;
    if (!petsc_running()) return not_initialised();
    const Guard g(*this);
    return build(K);
  }

  /// The values of `K` into the kept pattern (a new pattern is analysed first), then the
  /// preconditioner: MUMPS's numeric factorisation, or the AMG hierarchy unless the last one is
  /// still reused.
  SolverStatus factorize(const Eigen::SparseMatrix<double>& K) {
    factored_ = false;
    if (!petsc_running()) return not_initialised();
    const Guard g(*this);
    reason_.clear();
    // Distributed: a new pattern on one process is a new system on all of them.
    if (any_process(!ksp_ || !key_.same(K))) {
      if (const auto st = build(K); st != SolverStatus::ok) return st;
    }
    bool filled = false;
    if (method_ == Method::automatic) {
      if (const auto st = settle_automatic(K); st != SolverStatus::ok) return st;
      filled = method_ == Method::mumps;  // the trial analysis left K's values in the matrix
    }
    if (!filled) {
      fill_values(K);
      if (!call(MatSetValuesCOO(A_, values_.data(), INSERT_VALUES), "MatSetValuesCOO"))
        return agreed(error_status());
    }
    const bool krylov = krylov_method();
    const bool reuse = krylov && p_.reuse && !rebuild_ && setups_ > 0;
    if (!call(PCSetReusePreconditioner(pc_, reuse ? PETSC_TRUE : PETSC_FALSE), "PCSetReusePreconditioner"))
      return error_status();
    const auto st = agreed(set_up());
    if (st != SolverStatus::ok) return st;
    if (!reuse) {
      ++setups_;
      rebuild_ = false;
      rate0_ = 0.0;
    }
    reused_ = reuse;
    factored_ = true;
    return SolverStatus::ok;
  }

  /// `x = K^{-1} b` (equations), to the forcing term's tolerance for the Krylov methods; a failure
  /// with a reused hierarchy is retried once with a new one.
  SolverStatus solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (!factored_ || (!distributed_ && b.size() != n_eq_)) return SolverStatus::invalid;
    if (!petsc_running()) return not_initialised();
    if (distributed_ && any_process(b.size() != n_eq_)) return SolverStatus::invalid;
    const Guard g(*this);
    reason_.clear();
    double bnorm = b.norm();
    if (distributed_)
      if (const auto st = agreed(load_distributed_rhs(b, bnorm)); st != SolverStatus::ok) return st;
    bnorm_ = bnorm;
    last_rtol_ = tolerance(bnorm);
    auto st = agreed(krylov_solve(b, x));
    if (st == SolverStatus::not_converged && reused_) {
      // A reused hierarchy that no longer serves: build it for the current matrix and try again.
      const std::string first = reason_;
      if (!call(PCSetReusePreconditioner(pc_, PETSC_FALSE), "PCSetReusePreconditioner"))
        return error_status();
      if (const auto su = agreed(set_up()); su != SolverStatus::ok) return su;
      ++setups_;
      reused_ = false;
      rate0_ = 0.0;
      st = agreed(krylov_solve(b, x));
      if (st != SolverStatus::ok) reason_ = first + "; with a new preconditioner: " + reason_;
    }
    if (st == SolverStatus::ok) forcing_.accepted(bnorm);
    return st;
  }

  /// Why the last call failed, in PETSc's words ("KSP_DIVERGED_ITS after 1 iterations", "MUMPS
  /// INFOG(1) = -10", ...); empty after a call that succeeded.
  const std::string& last_reason() const { return reason_; }
  /// Krylov iterations of the last solve (1 for the direct method).
  int last_iterations() const { return iterations_; }
  /// Relative tolerance of the last solve (the forcing term).
  double last_rtol() const { return last_rtol_; }
  /// Preconditioners built since the last analysis (factorisations, AMG hierarchies); fewer than
  /// the factorize() calls when a hierarchy is reused.
  int setups() const { return setups_; }
  /// The method in use: Params::method, or the one the option `-<prefix>method` chose at the last
  /// analysis; for Method::automatic, what it chose at the last factorisation (automatic between an
  /// analysis and the factorisation that decides).
  Method method() const { return method_; }
  /// Method::automatic: MUMPS's estimate (bytes, the largest of the processes) of its factorisation
  /// of the current pattern, and the budget it was held against (0 before the first decision).
  double direct_memory_estimate() const { return direct_estimate_; }
  double memory_budget() const { return budget_; }
  /// Whether the last solve ran on all DOFs with identity rows for the prescribed ones (the layout).
  bool all_dofs() const { return full_; }
  /// The KSP and PC types after the options were applied ("" before the first analysis).
  std::string ksp_type() const { return type_of(ksp_); }
  std::string pc_type() const { return type_of(pc_); }
  /// The KSP (owned by the solver, null before the first analysis), to inspect (KSPView) or to set
  /// what neither Params nor the options reach.
  ::KSP ksp() const { return ksp_; }

 private:
  /// PETSc's error handler for the scope of a call: the first (innermost) message is kept for
  /// last_reason() instead of being printed, and the error returns to us as a code.
  struct Guard {
    explicit Guard(Petsc& s) : self(s) {
      self.message_.clear();
      PetscPushErrorHandler(&Guard::handler, &self.message_);
    }
    ~Guard() { PetscPopErrorHandler(); }
    Guard(const Guard&) = delete;
    Guard& operator=(const Guard&) = delete;
    static PetscErrorCode handler(MPI_Comm, int, const char* fun, const char*, PetscErrorCode n,
                                  PetscErrorType, const char* mess, void* ctx) {
      auto& m = *static_cast<std::string*>(ctx);
      if (m.empty()) m = detail::cat(mess ? mess : "", " (in ", fun ? fun : "?", ")");
      return n;
    }
    Petsc& self;
  };

  using ScopedOptions = detail::PetscScopedOptions;

  static bool petsc_running() { return meld::petsc_running(); }
  SolverStatus not_initialised() {
    reason_ = "PETSc is not initialised (create a meld::PetscSession in main(), or call PetscInitialize)";
    return SolverStatus::invalid;
  }
  static std::string type_of(void* obj) {
    const char* t = nullptr;
    if (obj && petsc_running()) PetscObjectGetType(static_cast<PetscObject>(obj), &t);
    return t ? t : "";
  }

  void swap(Petsc& o) noexcept {
    std::swap(p_, o.p_);
    std::swap(method_, o.method_);
    std::swap(direct_estimate_, o.direct_estimate_);
    std::swap(budget_, o.budget_);
    std::swap(layout_, o.layout_);
    std::swap(key_, o.key_);
    std::swap(A_, o.A_);
    std::swap(b_, o.b_);
    std::swap(x_, o.x_);
    std::swap(ksp_, o.ksp_);
    std::swap(pc_, o.pc_);
    std::swap(values_, o.values_);
    std::swap(dof_of_eq_, o.dof_of_eq_);
    std::swap(prescribed_, o.prescribed_);
    std::swap(n_eq_, o.n_eq_);
    std::swap(n_, o.n_);
    std::swap(full_, o.full_);
    std::swap(factored_, o.factored_);
    std::swap(reused_, o.reused_);
    std::swap(rebuild_, o.rebuild_);
    std::swap(setups_, o.setups_);
    std::swap(iterations_, o.iterations_);
    std::swap(forcing_, o.forcing_);
    std::swap(rate0_, o.rate0_);
    std::swap(last_rtol_, o.last_rtol_);
    std::swap(fixed_rtol_, o.fixed_rtol_);
    std::swap(last_code_, o.last_code_);
    std::swap(reason_, o.reason_);
    std::swap(message_, o.message_);
    std::swap(distributed_, o.distributed_);
    std::swap(comm_, o.comm_);
    std::swap(row0_, o.row0_);
    std::swap(row1_, o.row1_);
    std::swap(dof0_, o.dof0_);
    std::swap(dof1_, o.dof1_);
    std::swap(replicated_rhs_, o.replicated_rhs_);
    std::swap(rhs_rows_, o.rhs_rows_);
    std::swap(rhs_values_, o.rhs_values_);
    std::swap(in_rhs_, o.in_rhs_);
    std::swap(gather_, o.gather_);
    std::swap(x_all_, o.x_all_);
    std::swap(bnorm_, o.bnorm_);
  }

  void destroy() {
    // After PetscFinalize the objects are gone with PETSc's memory; nothing to call.
    if (petsc_running()) {
      KSPDestroy(&ksp_);
      MatDestroy(&A_);
      VecDestroy(&b_);
      VecDestroy(&x_);
      VecScatterDestroy(&gather_);
      VecDestroy(&x_all_);
    }
    gather_ = nullptr;
    x_all_ = nullptr;
    ksp_ = nullptr;
    pc_ = nullptr;
    A_ = nullptr;
    b_ = x_ = nullptr;
    key_ = {};
    factored_ = false;
    setups_ = 0;
    forcing_.reset();
  }

  /// Record the PETSc error `code` of `what` (nonzero): false. True for 0.
  bool call(PetscErrorCode code, const char* what) {
    if (code == 0) return true;
    last_code_ = code;
    const char* text = nullptr;
    PetscErrorMessage(code, &text, nullptr);
    reason_ = detail::cat(what, ": PETSc error ", static_cast<int>(code), " (", text ? text : "?", ")",
                          message_.empty() ? "" : ": ", message_);
    return false;
  }
  SolverStatus error_status() const {
    if (last_code_ == PETSC_ERR_MEM) return SolverStatus::out_of_memory;
    if (last_code_ == PETSC_ERR_NOT_CONVERGED) return SolverStatus::not_converged;
    if (last_code_ == PETSC_ERR_MAT_LU_ZRPVT || last_code_ == PETSC_ERR_MAT_CH_ZRPVT ||
        last_code_ == PETSC_ERR_LIB)
      return SolverStatus::factorization_failed;
    return SolverStatus::invalid;
  }

  /// The system for the pattern of K: the COO map, the matrix, the vectors and the configured KSP.
  /// With `decided` (Method::automatic's choice for this pattern) instead of the configured method.
  SolverStatus build(const Eigen::SparseMatrix<double>& K, Method decided = Method::automatic) {
    destroy();
    reason_.clear();
    if (distributed_) {
      // Before the first collective call: every process's method and rows, checked by all.
      if (const auto st = agree_on_rows(K, choose_method()); st != SolverStatus::ok) return st;
    } else if (const auto st = choose_method(); st != SolverStatus::ok) {
      return st;
    }
    if (method_ == Method::automatic && decided != Method::automatic) method_ = decided;
    n_eq_ = K.rows();
    const bool krylov = krylov_method();
    full_ = krylov && layout_.dim > 0 && layout_.num_dofs() == layout_.dim * layout_.num_nodes() &&
            layout_.num_equations() == n_eq_ && K.rows() == K.cols();
    // The COO entries: K's in its storage order (row and column mapped to DOFs when full), then one
    // identity entry per prescribed DOF. The values are written in the same order each time.
    dof_of_eq_.clear();
    prescribed_.clear();
    if (full_) {
      dof_of_eq_.assign(static_cast<std::size_t>(n_eq_), -1);
      for (Index d = 0; d < layout_.num_dofs() && full_; ++d) {
        const Index q = layout_.equation[static_cast<std::size_t>(d)];
        if (q < 0)
          prescribed_.push_back(static_cast<PetscInt>(d));
        else if (q < n_eq_ && dof_of_eq_[static_cast<std::size_t>(q)] < 0)
          dof_of_eq_[static_cast<std::size_t>(q)] = static_cast<PetscInt>(d);
        else
          full_ = false;  // not a numbering of these equations: the reduced system
      }
    }
    if (!full_) {
      dof_of_eq_.clear();
      prescribed_.clear();
    }
    n_ = full_ ? layout_.num_dofs() : n_eq_;
    // Distributed on all DOFs: this process owns the DOFs from the first DOF of the node of its
    // first equation to that of the next process's (the nodes whose DOFs are all prescribed go with
    // the process before them), and puts the identity rows of those only.
    dof0_ = 0;
    dof1_ = n_;
    if (full_ && distributed_) {
      const auto node_start = [&](Index q) {
        return q < n_eq_ ? dof_of_eq_[static_cast<std::size_t>(q)] / layout_.dim * layout_.dim
                         : static_cast<PetscInt>(n_);
      };
      dof0_ = row0_ == 0 ? 0 : node_start(row0_);
      dof1_ = node_start(row1_);
      std::erase_if(prescribed_, [&](PetscInt d) { return d < dof0_ || d >= dof1_; });
    }
    const auto map = [&](Index q) {
      return full_ ? dof_of_eq_[static_cast<std::size_t>(q)] : static_cast<PetscInt>(q);
    };
    std::vector<PetscInt> ci, cj;
    ci.reserve(static_cast<std::size_t>(K.nonZeros()) + prescribed_.size());
    cj.reserve(ci.capacity());
    for (Index c = 0; c < K.outerSize(); ++c)
      for (Eigen::SparseMatrix<double>::InnerIterator it(K, c); it; ++it) {
        ci.push_back(map(it.row()));
        cj.push_back(map(it.col()));
      }
    for (const PetscInt d : prescribed_) {
      ci.push_back(d);
      cj.push_back(d);
    }
    values_.assign(ci.size(), 0.0);
    const auto n = static_cast<PetscInt>(n_);
    const MPI_Comm comm = distributed_ ? comm_ : PETSC_COMM_SELF;
    const auto n_local = static_cast<PetscInt>(!distributed_ ? n_ : full_ ? dof1_ - dof0_ : row1_ - row0_);
    if (const auto st = agreed(create_system(comm, n_local, n, ci, cj)); st != SolverStatus::ok) return st;
    key_.set(K);
    rebuild_ = true;
    return SolverStatus::ok;
  }

  /// The matrix (COO pattern `ci`, `cj`), its vectors and the configured KSP on `comm`, `n_local`
  /// of the `n` rows here; distributed, also the right-hand side's COO pattern (the rows of the
  /// matrix entries given here) and the scatter that gathers the solution on every process.
  SolverStatus create_system(MPI_Comm comm, PetscInt n_local, PetscInt n, std::vector<PetscInt>& ci,
                             std::vector<PetscInt>& cj) {
    if (!call(MatCreate(comm, &A_), "MatCreate") ||
        !call(MatSetSizes(A_, n_local, n_local, n, n), "MatSetSizes") ||
        !call(MatSetType(A_, MATAIJ), "MatSetType") ||
        !call(MatSetOptionsPrefix(A_, p_.prefix.c_str()), "MatSetOptionsPrefix") ||
        (full_ && !call(MatSetBlockSize(A_, layout_.dim), "MatSetBlockSize")) ||
        !call(MatSetPreallocationCOO(A_, static_cast<PetscCount>(ci.size()), ci.data(), cj.data()),
              "MatSetPreallocationCOO"))
      return error_status();
    if (p_.symmetric && !krylov_method() &&
        (!call(MatSetOption(A_, MAT_SYMMETRIC, PETSC_TRUE), "MatSetOption") ||
         !call(MatSetOption(A_, MAT_SYMMETRY_ETERNAL, PETSC_TRUE), "MatSetOption")))
      return error_status();
    if (!call(MatCreateVecs(A_, &x_, &b_), "MatCreateVecs")) return error_status();
    if (distributed_) {
      rhs_rows_ = ci;
      std::sort(rhs_rows_.begin(), rhs_rows_.end());
      rhs_rows_.erase(std::unique(rhs_rows_.begin(), rhs_rows_.end()), rhs_rows_.end());
      rhs_values_.assign(rhs_rows_.size(), 0.0);
      in_rhs_.assign(static_cast<std::size_t>(n), 0);
      for (const PetscInt r : rhs_rows_) in_rhs_[static_cast<std::size_t>(r)] = 1;
      if (!call(VecSetPreallocationCOO(b_, static_cast<PetscCount>(rhs_rows_.size()), rhs_rows_.data()),
                "VecSetPreallocationCOO") ||
          !call(VecScatterCreateToAll(x_, &gather_, &x_all_), "VecScatterCreateToAll"))
        return error_status();
    }
    if (full_ && method_ == Method::gamg)
      if (const auto st = near_null_space(); st != SolverStatus::ok) return st;
    if (!call(KSPCreate(comm, &ksp_), "KSPCreate") ||
        !call(KSPSetOperators(ksp_, A_, A_), "KSPSetOperators") || !call(KSPGetPC(ksp_, &pc_), "KSPGetPC"))
      return error_status();
    return configure();
  }

  /// Distributed: the same status on every process, the worst of theirs (a process that was fine
  /// says which status another one had). One process: `st`.
  SolverStatus agreed(SolverStatus st) {
    if (!distributed_) return st;
    int mine = static_cast<int>(st), worst = mine;
    MPI_Allreduce(&mine, &worst, 1, MPI_INT, MPI_MAX, comm_);
    if (worst != mine && st == SolverStatus::ok)
      reason_ = detail::cat("another process failed (", to_string(static_cast<SolverStatus>(worst)), ")");
    return static_cast<SolverStatus>(worst);
  }
  /// Distributed: whether `flag` holds on any process. One process: `flag`.
  bool any_process(bool flag) const {
    if (!distributed_) return flag;
    int in = flag ? 1 : 0, out = 0;
    MPI_Allreduce(&in, &out, 1, MPI_INT, MPI_MAX, comm_);
    return out != 0;
  }

  /// Distributed: every process's status `st` of the method, rows and matrix size, gathered and
  /// checked by every process (the same verdict everywhere): the sizes agree and the row blocks
  /// follow each other in rank order from 0 to the last equation.
  SolverStatus agree_on_rows(const Eigen::SparseMatrix<double>& K, SolverStatus st) {
    int size = 1;
    MPI_Comm_size(comm_, &size);
    const long long mine[5] = {static_cast<long long>(st), static_cast<long long>(row0_),
                               static_cast<long long>(row1_), static_cast<long long>(K.rows()),
                               static_cast<long long>(K.cols())};
    std::vector<long long> all(5 * static_cast<std::size_t>(size));
    MPI_Allgather(mine, 5, MPI_LONG_LONG, all.data(), 5, MPI_LONG_LONG, comm_);
    long long expected = 0;
    for (int p = 0; p < size; ++p) {
      const long long* r = all.data() + 5 * p;
      if (r[0] != static_cast<long long>(SolverStatus::ok)) {
        if (st == SolverStatus::ok)
          reason_ = detail::cat("process ", p, " failed (", to_string(static_cast<SolverStatus>(r[0])), ")");
        return static_cast<SolverStatus>(r[0]);
      }
      if (r[3] != all[3] || r[4] != all[3] || r[1] != expected || r[2] < r[1]) {
        reason_ = detail::cat(
            "distributed system: process ", p, " has rows [", r[1], ", ", r[2], ") of a ", r[3], " x ", r[4],
            " matrix; expected square matrices of one size on every process and rows from ", expected, " on");
        return SolverStatus::invalid;
      }
      expected = r[2];
    }
    if (expected != all[3]) {
      reason_ = detail::cat("distributed system: the rows of the processes end at ", expected,
                            ", the matrix has ", all[3]);
      return SolverStatus::invalid;
    }
    return SolverStatus::ok;
  }

  /// Distributed: this process's right-hand side contributions into the COO pattern of `b_`, and
  /// the norm of the summed vector. A contribution outside the rows of this process's matrix
  /// entries is refused (it has no place in the pattern). A replicated right-hand side
  /// (PetscDistribution::replicated_rhs) contributes its owned rows only; every owned row is in the
  /// pattern when the process's cells touch every node it owns (meld::Partition's ownership rule),
  /// and one that is not is refused the same way.
  SolverStatus load_distributed_rhs(const Eigen::VectorXd& b, double& bnorm) {
    // The PETSc row of equation q, and the equation of a PETSc row (-1: a prescribed DOF's).
    const auto row_of = [&](Index q) -> Index { return full_ ? dof_of_eq_[static_cast<std::size_t>(q)] : q; };
    const auto eq_of = [&](Index r) -> Index {
      return full_ ? layout_.equation[static_cast<std::size_t>(r)] : r;
    };
    if (replicated_rhs_) {
      for (Index q = row0_; q < row1_; ++q)
        if (b[q] != 0.0 && !in_rhs_[static_cast<std::size_t>(row_of(q))]) {
          reason_ = detail::cat("distributed solve: equation ", q,
                                " is owned by this process, but none of its matrix entries touches it");
          return SolverStatus::invalid;
        }
      for (std::size_t k = 0; k < rhs_rows_.size(); ++k) {
        const Index q = eq_of(rhs_rows_[k]);
        rhs_values_[k] = q >= row0_ && q < row1_ ? b[q] : 0.0;
      }
    } else {
      for (Index q = 0; q < n_eq_; ++q)
        if (b[q] != 0.0 && !in_rhs_[static_cast<std::size_t>(row_of(q))]) {
          reason_ = detail::cat("distributed solve: the right-hand side has an entry in equation ", q,
                                ", which no matrix entry of this process touches");
          return SolverStatus::invalid;
        }
      for (std::size_t k = 0; k < rhs_rows_.size(); ++k) {
        const Index q = eq_of(rhs_rows_[k]);
        rhs_values_[k] = q >= 0 ? b[q] : 0.0;
      }
    }
    PetscReal norm = 0.0;
    if (!call(VecSetValuesCOO(b_, rhs_values_.data(), INSERT_VALUES), "VecSetValuesCOO") ||
        !call(VecNorm(b_, NORM_2, &norm), "VecNorm"))
      return error_status();
    bnorm = norm;
    return SolverStatus::ok;
  }

  /// The method: Params::method unless the options database gives `-<prefix>method mumps|gamg|hypre`
  /// (Params::options may give it as `-method`).
  SolverStatus choose_method() {
    method_ = p_.method;
    const ScopedOptions own(p_.options, p_.prefix, false);
    if (!call(own.code(), "PetscOptionsInsertString (Params::options)")) return error_status();
    char value[64] = {};
    PetscBool set = PETSC_FALSE;
    if (!call(PetscOptionsGetString(nullptr, p_.prefix.c_str(), "-method", value, sizeof value, &set),
              "PetscOptionsGetString"))
      return error_status();
    if (!set) return SolverStatus::ok;
    const std::string_view v = value;
    if (v == "mumps")
      method_ = Method::mumps;
    else if (v == "auto")
      method_ = Method::automatic;
    else if (v == "gamg")
      method_ = Method::gamg;
    else if (v == "hypre")
      method_ = Method::hypre;
    else {
      reason_ = detail::cat("-", p_.prefix, "method: expected mumps, gamg, hypre or auto, got '", v, "'");
      return SolverStatus::invalid;
    }
    return SolverStatus::ok;
  }

  /// Method::automatic on a new system (set up for MUMPS, as an undecided automatic is): MUMPS's
  /// analysis of `K` on a factor of its own gives the estimate of its factorisation's memory
  /// (INFOG(16), MB, the largest of the processes; the same on every process); within the budget
  /// the system stays MUMPS's (PCSetUp analyses again: one more analysis per pattern, about 5 % of
  /// a factorisation at 2 x 10^5 equations), beyond it, or when the analysis itself runs out of memory, the
  /// system is built again for GAMG on all DOFs.
  SolverStatus settle_automatic(const Eigen::SparseMatrix<double>& K) {
    fill_values(K);
    if (!call(MatSetValuesCOO(A_, values_.data(), INSERT_VALUES), "MatSetValuesCOO"))
      return agreed(error_status());
    ::Mat F = nullptr;
    MatFactorInfo info;
    MatFactorInfoInitialize(&info);
    const MatFactorType type = p_.symmetric ? MAT_FACTOR_CHOLESKY : MAT_FACTOR_LU;
    PetscInt mb = -1, infog1 = 0;
    // The factor reads the MUMPS options the real one will (-meld_mat_mumps_icntl_7 and the like,
    // plain and Params::options too): the estimate is of the factorisation that would be made.
    const Options scope(*this);
    bool ok = call(scope.code(), "PetscOptionsInsertString") &&
              call(MatGetFactor(A_, MATSOLVERMUMPS, type, &F), "MatGetFactor") &&
              call(MatSetOptionsPrefix(F, p_.prefix.c_str()), "MatSetOptionsPrefix");
    if (ok) {
      const PetscErrorCode code = p_.symmetric ? MatCholeskyFactorSymbolic(F, A_, nullptr, &info)
                                               : MatLUFactorSymbolic(F, A_, nullptr, nullptr, &info);
      MatMumpsGetInfog(F, 1, &infog1);
      if (code == 0 && infog1 >= 0)
        ok = call(MatMumpsGetInfog(F, 16, &mb), "MatMumpsGetInfog");
      else if (code != 0 && infog1 == 0)
        ok = call(code, p_.symmetric ? "MatCholeskyFactorSymbolic" : "MatLUFactorSymbolic");  // not MUMPS's
    }
    MatDestroy(&F);
    if (const auto st = agreed(ok ? SolverStatus::ok : error_status()); st != SolverStatus::ok) return st;
    budget_ = budget();
    direct_estimate_ = mb >= 0 ? 1e6 * static_cast<double>(mb) : std::numeric_limits<double>::infinity();
    if (direct_estimate_ <= budget_) {
      method_ = Method::mumps;
      return SolverStatus::ok;
    }
    return build(K, Method::gamg);
  }

  /// The memory a direct factorisation may take on this process (Params::memory_budget, or its
  /// share of the physical memory of the machine it runs on); the smallest of the processes.
  double budget() const {
    double b = p_.memory_budget;
    if (!(b > 0.0)) {
      const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
      int local = 1;
      if (distributed_) {
        MPI_Comm node = MPI_COMM_NULL;
        if (MPI_Comm_split_type(comm_, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node) == MPI_SUCCESS) {
          MPI_Comm_size(node, &local);
          MPI_Comm_free(&node);
        }
      }
      b = p_.memory_fraction * static_cast<double>(pages) * static_cast<double>(page) / std::max(local, 1);
    }
    if (distributed_) MPI_Allreduce(MPI_IN_PLACE, &b, 1, MPI_DOUBLE, MPI_MIN, comm_);
    return b;
  }

  /// The six (three in 2D) rigid-body modes of the node coordinates, GAMG's near-null space.
  SolverStatus near_null_space() {
    ::Vec coords = nullptr;
    MatNullSpace nsp = nullptr;
    // Distributed: the coordinates of the DOFs this process owns (its rows of the matrix).
    const MPI_Comm comm = distributed_ ? comm_ : PETSC_COMM_SELF;
    bool ok = call(VecCreate(comm, &coords), "VecCreate") &&
              call(VecSetSizes(coords, static_cast<PetscInt>(dof1_ - dof0_), static_cast<PetscInt>(n_)),
                   "VecSetSizes") &&
              call(VecSetBlockSize(coords, layout_.dim), "VecSetBlockSize") &&
              call(VecSetType(coords, VECSTANDARD), "VecSetType");
    if (ok) {
      PetscScalar* c = nullptr;
      ok = call(VecGetArray(coords, &c), "VecGetArray");
      if (ok) {
        std::copy(layout_.coordinates.data() + dof0_, layout_.coordinates.data() + dof1_, c);
        ok = call(VecRestoreArray(coords, &c), "VecRestoreArray");
      }
    }
    ok = ok && call(MatNullSpaceCreateRigidBody(coords, &nsp), "MatNullSpaceCreateRigidBody") &&
         call(MatSetNearNullSpace(A_, nsp), "MatSetNearNullSpace");
    MatNullSpaceDestroy(&nsp);
    VecDestroy(&coords);
    return ok ? SolverStatus::ok : error_status();
  }

  /// The method of the typed Params, then the options database (global, prefixed, Params::options).
  SolverStatus configure() {
    const bool krylov = krylov_method();
    bool ok = true;
    if (krylov) {
      ok = call(KSPSetType(ksp_, KSPGMRES), "KSPSetType") &&
           call(KSPGMRESSetRestart(ksp_, p_.gmres_restart), "KSPGMRESSetRestart") &&
           call(KSPSetTolerances(ksp_, p_.rtol, PETSC_DEFAULT, PETSC_DEFAULT, p_.max_iterations),
                "KSPSetTolerances") &&
           call(PCSetType(pc_, method_ == Method::gamg ? PCGAMG : PCHYPRE), "PCSetType");
      if (ok && method_ == Method::hypre) ok = call(PCHYPRESetType(pc_, "boomeramg"), "PCHYPRESetType");
    } else {
      ok = call(KSPSetType(ksp_, KSPPREONLY), "KSPSetType") &&
           call(PCSetType(pc_, p_.symmetric ? PCCHOLESKY : PCLU), "PCSetType") &&
           call(PCFactorSetMatSolverType(pc_, MATSOLVERMUMPS), "PCFactorSetMatSolverType");
    }
    if (!ok) return error_status();
    const Options scope(*this);
    if (!call(scope.code(), "PetscOptionsInsertString")) return error_status();
    if (!call(KSPSetOptionsPrefix(ksp_, p_.prefix.c_str()), "KSPSetOptionsPrefix") ||
        !call(KSPSetFromOptions(ksp_), "KSPSetFromOptions"))
      return error_status();
    // GMRES tests the true residual with right preconditioning, the norm Newton's rule speaks of.
    PetscBool gmres = PETSC_FALSE, side_given = PETSC_FALSE;
    PetscObjectTypeCompare(reinterpret_cast<PetscObject>(ksp_), KSPGMRES, &gmres);
    PetscOptionsHasName(nullptr, p_.prefix.c_str(), "-ksp_pc_side", &side_given);
    if (gmres && !side_given && !call(KSPSetPCSide(ksp_, PC_RIGHT), "KSPSetPCSide")) return error_status();
    // A tolerance given as an option (-ksp_rtol) is used as it is, without the forcing rule.
    PetscReal rtol = 0.0;
    if (!call(KSPGetTolerances(ksp_, &rtol, nullptr, nullptr, nullptr), "KSPGetTolerances"))
      return error_status();
    fixed_rtol_ = krylov && rtol != p_.rtol ? rtol : 0.0;
    return SolverStatus::ok;
  }

  /// The option scopes of a call: with `global_options` the plain solver options copied under the
  /// prefix where it gives none, then the method's defaults where nothing gives them, then
  /// Params::options over everything.
  struct Options {
    explicit Options(const Petsc& s)
        : plain(s.p_.global_options ? ScopedOptions::plain_solver_options(s.p_.prefix) : "", s.p_.prefix,
                true, true),
          defaults(method_defaults(s.method_), s.p_.prefix, true),
          own(s.p_.options, s.p_.prefix, false) {}
    PetscErrorCode code() const {
      return plain.code() ? plain.code() : defaults.code() ? defaults.code() : own.code();
    }
    ScopedOptions plain, defaults, own;
  };
  static std::string method_defaults(Method m) {
    // BoomerAMG as measured for the plate (issue 14): HMIS coarsening with ext+i interpolation.
    if (m == Method::hypre)
      return "-pc_hypre_boomeramg_coarsen_type HMIS -pc_hypre_boomeramg_interp_type ext+i";
    return "";
  }

  /// KSPSetUp (the factorisation, or the AMG hierarchy unless it is reused) with the option scopes
  /// active (the factor matrix and the hierarchy read theirs here), and its failure classified.
  SolverStatus set_up() {
    PetscErrorCode code = 0;
    {
      const Options scope(*this);
      code = KSPSetUp(ksp_);
    }
    if (const auto st = pc_failure(); st != SolverStatus::ok) return st;
    if (!call(code, "KSPSetUp")) return error_status();
    return SolverStatus::ok;
  }

  /// The status of a failed PC setup (ok when it did not fail): MUMPS's INFOG(1) tells memory from
  /// a singular matrix.
  SolverStatus pc_failure() {
    PCFailedReason why = PC_NOERROR;
    if (PCGetFailedReason(pc_, &why) != 0 || why == PC_NOERROR) return SolverStatus::ok;
    reason_ = detail::cat("PC setup failed: ", why >= 0 ? PCFailedReasons[why] : "PC_SETUP_ERROR");
    SolverStatus st =
        why == PC_FACTOR_OUTMEMORY ? SolverStatus::out_of_memory : SolverStatus::factorization_failed;
    if (const PetscInt info = mumps_infog1(); info != 0) {
      reason_ += detail::cat(", MUMPS INFOG(1) = ", static_cast<long>(info));
      for (const PetscInt m : {-5, -7, -8, -9, -11, -12, -13, -14, -15, -17, -19, -20})
        if (info == m) st = SolverStatus::out_of_memory;
    }
    return st;
  }
  PetscInt mumps_infog1() {
    MatSolverType type = nullptr;
    ::Mat F = nullptr;
    PetscBool factor = PETSC_FALSE;
    PetscObjectTypeCompareAny(reinterpret_cast<PetscObject>(pc_), &factor, PCLU, PCCHOLESKY, "");
    if (!factor || PCFactorGetMatSolverType(pc_, &type) != 0 || !type ||
        std::strcmp(type, MATSOLVERMUMPS) != 0 || PCFactorGetMatrix(pc_, &F) != 0 || !F)
      return 0;
    PetscInt info = 0;
    if (MatMumpsGetInfog(F, 1, &info) != 0) return 0;
    return info;
  }

  /// The COO values of K (the identity rows scaled like K's diagonal, so AMG sees one scale).
  void fill_values(const Eigen::SparseMatrix<double>& K) {
    std::size_t k = 0;
    for (Index c = 0; c < K.outerSize(); ++c)
      for (Eigen::SparseMatrix<double>::InnerIterator it(K, c); it; ++it) values_[k++] = it.value();
    if (prescribed_.empty()) return;
    const double d = K.rows() > 0 ? K.diagonal().cwiseAbs().mean() : 1.0;
    std::fill(values_.begin() + static_cast<std::ptrdiff_t>(k), values_.end(), d > 0.0 ? d : 1.0);
  }

  /// The Eisenstat-Walker tolerance of a solve with right-hand side norm `bnorm`.
  double tolerance(double bnorm) const {
    if (fixed_rtol_ > 0.0) return fixed_rtol_;
    return forcing_.tolerance(bnorm, p_.rtol, p_.rtol_max, krylov_method() && p_.forcing);
  }

  /// One KSPSolve with the current preconditioner; x on the equations.
  SolverStatus krylov_solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    iterations_ = 0;
    if (!call(KSPSetTolerances(ksp_, last_rtol_, PETSC_DEFAULT, PETSC_DEFAULT, PETSC_DEFAULT),
              "KSPSetTolerances"))
      return error_status();
    if (!distributed_) {  // distributed: solve() has loaded it
      PetscScalar* v = nullptr;
      if (!call(VecSet(b_, 0.0), "VecSet") || !call(VecGetArray(b_, &v), "VecGetArray"))
        return error_status();
      for (Index q = 0; q < n_eq_; ++q) v[full_ ? dof_of_eq_[static_cast<std::size_t>(q)] : q] = b[q];
      if (!call(VecRestoreArray(b_, &v), "VecRestoreArray")) return error_status();
    }
    PetscErrorCode code = 0;
    {
      const Options scope(*this);  // -ksp_view and the like are read at the end of the solve
      code = KSPSolve(ksp_, b_, x_);
    }
    if (const auto st = pc_failure(); st != SolverStatus::ok) return st;
    if (!call(code, "KSPSolve")) return error_status();
    KSPConvergedReason why = KSP_CONVERGED_ITERATING;
    PetscInt its = 0;
    PetscReal rnorm = 0.0;
    KSPGetConvergedReason(ksp_, &why);
    KSPGetIterationNumber(ksp_, &its);
    KSPGetResidualNorm(ksp_, &rnorm);
    iterations_ = static_cast<int>(its);
    if (why < 0) {
      const char* text = nullptr;
      KSPGetConvergedReasonString(ksp_, &text);
      reason_ = detail::cat(text ? text : "KSP diverged", " after ", its, " iterations (relative residual ",
                            bnorm_ > 0.0 ? rnorm / bnorm_ : 0.0, ", tolerance ", last_rtol_, ")");
      return why == KSP_DIVERGED_PC_FAILED ? SolverStatus::factorization_failed : SolverStatus::not_converged;
    }
    // Distributed: the whole solution on every process.
    ::Vec whole = x_;
    if (distributed_) {
      if (!call(VecScatterBegin(gather_, x_, x_all_, INSERT_VALUES, SCATTER_FORWARD), "VecScatterBegin") ||
          !call(VecScatterEnd(gather_, x_, x_all_, INSERT_VALUES, SCATTER_FORWARD), "VecScatterEnd"))
        return error_status();
      whole = x_all_;
    }
    const PetscScalar* r = nullptr;
    if (!call(VecGetArrayRead(whole, &r), "VecGetArrayRead")) return error_status();
    x.resize(n_eq_);
    for (Index q = 0; q < n_eq_; ++q) x[q] = r[full_ ? dof_of_eq_[static_cast<std::size_t>(q)] : q];
    if (!call(VecRestoreArrayRead(whole, &r), "VecRestoreArrayRead")) return error_status();
    if (!x.allFinite()) {
      reason_ = "the solution is not finite";
      return !krylov_method() ? SolverStatus::factorization_failed : SolverStatus::not_converged;
    }
    // Reuse rule: decades of residual reduction per iteration against the first solve after a build.
    if (krylov_method() && its > 0 && rnorm > 0.0 && bnorm_ > 0.0) {
      const double rate = std::log10(bnorm_ / rnorm) / static_cast<double>(its);
      if (rate0_ <= 0.0)
        rate0_ = rate;
      else if (rate < p_.reuse_rate * rate0_)
        rebuild_ = true;
    }
    return SolverStatus::ok;
  }

  Params p_;
  Method method_ = Method::mumps;  // Params::method, or the option -<prefix>method
  bool krylov_method() const { return method_ == Method::gamg || method_ == Method::hypre; }
  double direct_estimate_ = 0.0, budget_ = 0.0;  // Method::automatic's last decision
  DofLayout layout_;
  detail::PatternKey key_;
  ::Mat A_ = nullptr;
  ::Vec b_ = nullptr, x_ = nullptr;
  ::KSP ksp_ = nullptr;
  ::PC pc_ = nullptr;                 // owned by ksp_
  std::vector<PetscScalar> values_;   // COO values, K's entries in storage order then the identity rows
  std::vector<PetscInt> dof_of_eq_;   // full system: the DOF of each equation
  std::vector<PetscInt> prescribed_;  // full system: the prescribed DOFs (identity rows)
  Index n_eq_ = 0, n_ = 0;            // equations; rows of the PETSc system
  bool full_ = false;                 // the PETSc system has all DOFs (layout)
  bool factored_ = false;
  bool reused_ = false;  // the last factorize kept the previous hierarchy
  bool rebuild_ = true;  // the next factorize builds the preconditioner
  int setups_ = 0;
  int iterations_ = 0;
  detail::ForcingTerm forcing_;  // the tolerance of the next solve
  double rate0_ = 0.0;           // convergence rate of the first solve after the last build
  double last_rtol_ = 0.0;
  double fixed_rtol_ = 0.0;  // > 0: a -ksp_rtol of the options database, used instead of the forcing
  PetscErrorCode last_code_ = 0;
  std::string reason_, message_;
  // Distributed systems (PetscDistribution)
  bool distributed_ = false;
  MPI_Comm comm_ = MPI_COMM_NULL;
  Index row0_ = 0, row1_ = 0;            // the rows owned here
  PetscInt dof0_ = 0, dof1_ = 0;         // on all DOFs: the DOFs owned here
  bool replicated_rhs_ = false;          // PetscDistribution::replicated_rhs
  std::vector<PetscInt> rhs_rows_;       // COO pattern of the right-hand side: the rows of our entries
  std::vector<PetscScalar> rhs_values_;  // their values, in that order
  std::vector<char> in_rhs_;             // per equation: in rhs_rows_
  VecScatter gather_ = nullptr;          // x_ to x_all_, the whole solution on every process
  ::Vec x_all_ = nullptr;
  double bnorm_ = 0.0;  // |b| of the current solve
};

static_assert(LinearSolver<Petsc>);
static_assert(DofLayoutAware<Petsc>);

}  // namespace meld

#endif  // MELD_HAVE_PETSC
