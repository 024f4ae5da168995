#pragma once
/// @file
/// Total-Lagrangian internal force and consistent tangent over a PointTable (FE and EFG points
/// alike), with the F-bar method of de Souza Neto, Peric, Dutko & Owen (1996): `J_0` from the
/// element's centre in FE elements, from the volume average of `det F` over the cell in EFG
/// background cells (docs/theory.md#f-bar-in-the-efg-zone).
///
/// @f[ F = I + \sum_a u_a \otimes \nabla_X N_a, \quad
///     f_a = \int_{\Omega_0} P \nabla_X N_a \, dV_0, \quad
///     K_{ab} = \int_{\Omega_0} \nabla_X N_a \cdot \mathsf{A} \cdot \nabla_X N_b \, dV_0 @f]
///
/// The sparsity pattern (free DOFs only) is built once per discretisation; each cell's local
/// matrix is scattered through precomputed offsets. Cells are coloured so that no two cells of
/// one colour share a node: with OpenMP the cells of a colour are assembled in parallel, and every
/// matrix entry receives its contributions in the same order whatever the thread count.

#include <meld/assemble/dof_map.hpp>
#include <meld/assemble/point_table.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/material_response.hpp>
#include <meld/core/parallel_errors.hpp>
#include <meld/material/tangent.hpp>

#include <Eigen/LU>
#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#if defined(MELD_HAVE_OPENMP)
#include <omp.h>
#endif

namespace meld {

/// What an assembly pass found: the first material point that failed (by point index), if any.
struct AssemblyReport {
  MaterialStatus status = MaterialStatus::ok;
  Index point = -1;  ///< first failing point (lowest index), -1 if none
  Index cell = -1;   ///< its cell
  Index plastic_points = 0;
  bool ok() const { return status == MaterialStatus::ok; }
};

/// Assembles residual and tangent of a fixed discretisation (point table + DOF map).
/// Deformation gradient `F = I + sum_a u_a (x) grad N_a` at point q of a table for displacements `u`
/// (full DOF vector, node * Dim + k).
template <int Dim>
Mat<Dim> deformation_gradient(const PointTable<Dim>& T, Index q, const Eigen::VectorXd& u) {
  Mat<Dim> F = Mat<Dim>::Identity();
  const auto ids = T.nodes(q);
  const auto G = T.grads(q);
  for (std::size_t a = 0; a < ids.size(); ++a)
    F.noalias() += u.template segment<Dim>(ids[a] * Dim) * G.col(static_cast<Eigen::Index>(a)).transpose();
  return F;
}

/// The points of point q's cell that share its F-bar link, `[first, last)` (points of one cell are
/// contiguous in a table).
template <int Dim>
std::pair<Index, Index> cell_point_range(const PointTable<Dim>& T, Index q) {
  const auto same = [&](Index p) {
    const auto i = static_cast<std::size_t>(p), j = static_cast<std::size_t>(q);
    return T.cell[i] == T.cell[j] && T.fbar_point[i] == T.fbar_point[j];
  };
  Index first = q, last = q + 1;
  while (first > 0 && same(first - 1)) --first;
  while (last < T.size() && same(last)) ++last;
  return {first, last};
}

/// `J_0` of an F-bar cell whose points `[first, last)` have the deformation gradients `F`
/// (`F[p - first]`): the volume average `sum_p w_p det F_p / sum_p w_p`; 0 if a determinant is not
/// positive.
template <int Dim>
double cell_mean_jacobian(const PointTable<Dim>& T, Index first, Index last, std::span<const Mat<Dim>> F) {
  double V = 0.0, JV = 0.0;
  for (Index p = first; p < last; ++p) {
    const double J = F[static_cast<std::size_t>(p - first)].determinant();
    if (!(J > 0.0)) return 0.0;
    V += T.weight[static_cast<std::size_t>(p)];
    JV += T.weight[static_cast<std::size_t>(p)] * J;
  }
  return JV / V;
}

/// The deformation gradients the material sees at every point of a table for displacements `u`:
/// `F`, or `F-bar = (J0 / J)^(1/Dim) F` at F-bar points (`J0` from the centre point of `centres`
/// that the point names, or the cell mean of `det F`; `centres` nullptr: centre links are ignored).
/// A point keeps `F` where a determinant is not positive.
template <int Dim>
std::vector<Mat<Dim>> material_deformation_gradients(const PointTable<Dim>& T, const PointTable<Dim>* centres,
                                                     const Eigen::VectorXd& u) {
  std::vector<Mat<Dim>> F(static_cast<std::size_t>(T.size()));
  for (Index q = 0; q < T.size(); ++q) F[static_cast<std::size_t>(q)] = deformation_gradient(T, q, u);
  for (Index q = 0; q < T.size();) {
    const auto [first, last] = cell_point_range(T, q);
    const Index z = T.fbar_point[static_cast<std::size_t>(q)];
    q = last;
    double J0 = 0.0;
    if (z == PointTable<Dim>::cell_mean)
      J0 = cell_mean_jacobian(T, first, last,
                              std::span<const Mat<Dim>>(F).subspan(static_cast<std::size_t>(first)));
    else if (z >= 0 && centres)
      J0 = deformation_gradient(*centres, z, u).determinant();
    if (!(J0 > 0.0)) continue;
    for (Index p = first; p < last; ++p) {
      Mat<Dim>& Fp = F[static_cast<std::size_t>(p)];
      const double J = Fp.determinant();
      if (J > 0.0) Fp *= std::pow(J0 / J, 1.0 / Dim);
    }
  }
  return F;
}

/// The deformation gradient the material sees at point q (one point of
/// material_deformation_gradients; for many points call that instead).
template <int Dim>
Mat<Dim> material_deformation_gradient(const PointTable<Dim>& T, const PointTable<Dim>* centres, Index q,
                                       const Eigen::VectorXd& u) {
  const Mat<Dim> F = deformation_gradient(T, q, u);
  const Index z = T.fbar_point[static_cast<std::size_t>(q)];
  double J0 = 0.0;
  if (z == PointTable<Dim>::cell_mean) {
    const auto [first, last] = cell_point_range(T, q);
    std::vector<Mat<Dim>> Fc;
    for (Index p = first; p < last; ++p) Fc.push_back(deformation_gradient(T, p, u));
    J0 = cell_mean_jacobian(T, first, last, std::span<const Mat<Dim>>(Fc));
  } else if (z >= 0 && centres) {
    J0 = deformation_gradient(*centres, z, u).determinant();
  }
  const double J = F.determinant();
  if (!(J > 0.0) || !(J0 > 0.0)) return F;
  return std::pow(J0 / J, 1.0 / Dim) * F;
}

template <int Dim>
class Assembler {
 public:
  using SparseMatrix = Eigen::SparseMatrix<double>;  // column major, free DOFs only

  /// @param points integration points, grouped by cell (points of one cell contiguous);
  /// @param centres F-bar centre points (nullptr: no F-bar); @param dofs finalized DOF map.
  /// The tables and the DOF map are referenced and must outlive the assembler.
  Assembler(const PointTable<Dim>& points, const PointTable<Dim>* centres, const DofMap<Dim>& dofs)
      : pts_(&points), centres_(centres), dofs_(&dofs) {
    build_cells();
    build_pattern();
    colour_cells();
  }

  const SparseMatrix& matrix() const { return K_; }

  /// The moduli `k` of the F-bar cells' volume stabilisation, the energy
  /// `(k / 2) sum_q w_q ln(J_q / J_0)^2` per cell: `centre` for cells whose `J_0` is a centre
  /// point's (FE elements), `cell_mean` for cells whose `J_0` is the cell's mean (EFG cells; with
  /// StabilisationFit::linear, `ln J_0` is replaced by the cell's linear fit of `ln J`,
  /// set_volume_stabilisation_fit); 0: off.
  /// docs/theory.md#volume-stabilisation-of-f-bar.
  void set_volume_stabilisation(double centre, double cell_mean) {
    for (const double k : {centre, cell_mean})
      if (!(k >= 0.0) || !std::isfinite(k))
        raise("the volume stabilisation modulus must be finite and >= 0, not ", k);
    stab_centre_ = centre;
    stab_mean_ = cell_mean;
  }
  /// What the cell-mean cells' stabilisation holds `ln J_q` to (meld::StabilisationFit; centre-linked
  /// cells always hold it to `ln J_0`).
  void set_volume_stabilisation_fit(StabilisationFit fit) { stab_linear_ = fit == StabilisationFit::linear; }
  StabilisationFit volume_stabilisation_fit() const {
    return stab_linear_ ? StabilisationFit::linear : StabilisationFit::mean;
  }
  double volume_stabilisation_centre() const { return stab_centre_; }
  double volume_stabilisation_cell_mean() const { return stab_mean_; }
  Index num_cells() const { return static_cast<Index>(cell_pt_.size()) - 1; }
  const std::vector<std::vector<Index>>& colours() const { return colours_; }

  /// Internal forces `f_int` (full DOF vector) and, with `Tangent::compute`, the tangent on the free
  /// DOFs (in matrix()) for displacements `u` (full DOF vector). Material histories: `old_states`
  /// (start of step) and `new_states` (written), one per point.
  ///
  /// When `du_prescribed` is given (full DOF vector of prescribed increments, zero on free DOFs),
  /// `K_fc du_prescribed` is accumulated into `*k_fc_du` (free-DOF vector): the tangent predictor
  /// of a prescribed-displacement step.
  template <ConstitutiveModel Material>
  AssemblyReport assemble(const Material& material, const Eigen::VectorXd& u,
                          std::span<const typename Material::State> old_states,
                          std::span<typename Material::State> new_states, Eigen::VectorXd& f_int,
                          Tangent tangent = Tangent::compute, const Eigen::VectorXd* du_prescribed = nullptr,
                          Eigen::VectorXd* k_fc_du = nullptr) {
    MELD_ASSERT(u.size() == dofs_->num_dofs(), "assemble: u must be a full DOF vector");
    MELD_ASSERT(static_cast<Index>(old_states.size()) == pts_->size() &&
                    static_cast<Index>(new_states.size()) == pts_->size(),
                "assemble: one material state per integration point");
    f_int.setZero(dofs_->num_dofs());
    if (tangent == Tangent::compute) std::fill(K_.valuePtr(), K_.valuePtr() + K_.nonZeros(), 0.0);
    if (k_fc_du) k_fc_du->setZero(dofs_->num_equations());
    const bool with_predictor = du_prescribed != nullptr && k_fc_du != nullptr;

    int threads = 1;
#if defined(MELD_HAVE_OPENMP)
    threads = omp_get_max_threads();
#endif
    work_.resize(static_cast<std::size_t>(threads));
    std::vector<AssemblyReport> reports(static_cast<std::size_t>(threads));

    // An exception in a cell (bad_alloc of a workspace) is rethrown here, not std::terminate.
    ParallelErrors errors;
    for (const auto& colour : colours_) {
      const auto n_colour = static_cast<std::int64_t>(colour.size());
#if defined(MELD_HAVE_OPENMP)
#pragma omp parallel for schedule(dynamic, 1) if (n_colour > 1)
#endif
      for (std::int64_t ci = 0; ci < n_colour; ++ci) {
        errors.run(ci, [&] {
          int tid = 0;
#if defined(MELD_HAVE_OPENMP)
          tid = omp_get_thread_num();
#endif
          Work& w = work_[static_cast<std::size_t>(tid)];
          AssemblyReport& rep = reports[static_cast<std::size_t>(tid)];
          const Index c = colour[static_cast<std::size_t>(ci)];
          assemble_cell(material, c, u, old_states, new_states, tangent, w, rep);
          scatter_cell(c, w, f_int, tangent, with_predictor ? du_prescribed : nullptr, k_fc_du);
        });
      }
      if (errors.failed()) break;  // the colours run in turn: this one's lowest cell is the first
    }
    errors.rethrow();
    AssemblyReport total;
    for (const auto& r : reports) {
      total.plastic_points += r.plastic_points;
      if (r.status != MaterialStatus::ok && (total.point < 0 || r.point < total.point)) {
        total.status = r.status;
        total.point = r.point;
        total.cell = r.cell;
      }
    }
    return total;
  }

  /// The deformation gradient the material sees at point q: `F`, or `F-bar = (J0 / J)^(1/Dim) F`
  /// for an F-bar point. Returns `F` unchanged if a determinant is not positive.
  Mat<Dim> material_deformation_gradient(Index q, const Eigen::VectorXd& u) const {
    return meld::material_deformation_gradient(*pts_, centres_, q, u);
  }

  /// Deformation gradient at point q of a table for displacements u (full DOF vector).
  static Mat<Dim> deformation_gradient(const PointTable<Dim>& T, Index q, const Eigen::VectorXd& u) {
    return meld::deformation_gradient(T, q, u);
  }

 private:
  struct Work {
    Eigen::MatrixXd K;
    Eigen::VectorXd f;
    Eigen::Matrix<double, Dim, Eigen::Dynamic> t, t0, Q, R;  // F-bar: t0 and R on the cell's nodes
    // Stabilisation of the points' own volume (k > 0): tt = F^{-T} (test gradients) at a point,
    // t0t the test-gradient twin of t0, s and st the cell sums of w t and w tt.
    Eigen::Matrix<double, Dim, Eigen::Dynamic> tt, t0t, s, st;
    double J0 = 1.0;
    double D = 0.0;  // sum_q w_q ln(J_q / J0) (cell-mean cells)
    double V = 0.0;  // sum_q w_q
    // The linear-projection stabilisation (cell-mean cells): ln J_q, the projector M, c = k M ln J,
    // and the cell's d(ln J_q)/du (test, trial) as columns.
    Eigen::VectorXd lnJ, c;
    Eigen::MatrixXd M, TTm, Tm;
    MaterialResponse resp;
  };
  using TangentD = Eigen::Matrix<double, Dim * Dim, Dim * Dim>;

  // Cells: contiguous point ranges with the same cell id; local node lists (union of the points').
  void build_cells() {
    const PointTable<Dim>& T = *pts_;
    cell_pt_.assign(1, 0);
    cell_node_off_.assign(1, 0);
    cell_nodes_.clear();
    local_.assign(T.node.size(), 0);
    std::vector<Index> mark(static_cast<std::size_t>(dofs_->num_nodes()), -1);
    for (Index q = 0; q < T.size();) {
      const Index c = T.cell[static_cast<std::size_t>(q)];
      Index end = q;
      const Index start_nodes = static_cast<Index>(cell_nodes_.size());
      while (end < T.size() && T.cell[static_cast<std::size_t>(end)] == c) {
        for (Index k = T.offset[static_cast<std::size_t>(end)];
             k < T.offset[static_cast<std::size_t>(end) + 1]; ++k) {
          const Index I = T.node[static_cast<std::size_t>(k)];
          if (I < 0 || I >= dofs_->num_nodes())
            raise("assembly: point ", end, " refers to node ", I, ", which does not exist");
          auto& m = mark[static_cast<std::size_t>(I)];
          if (m < start_nodes) {
            m = static_cast<Index>(cell_nodes_.size());
            cell_nodes_.push_back(I);
          }
          local_[static_cast<std::size_t>(k)] = static_cast<std::int32_t>(m - start_nodes);
        }
        ++end;
      }
      cell_pt_.push_back(end);
      cell_node_off_.push_back(static_cast<Index>(cell_nodes_.size()));
      q = end;
    }
    // F-bar links: one per cell; a centre has the nodes of the points it serves.
    for (Index c = 0; c + 1 < static_cast<Index>(cell_pt_.size()); ++c) {
      const Index q0 = cell_pt_[static_cast<std::size_t>(c)];
      const Index z = T.fbar_point[static_cast<std::size_t>(q0)];
      for (Index q = q0; q < cell_pt_[static_cast<std::size_t>(c) + 1]; ++q) {
        if (T.fbar_point[static_cast<std::size_t>(q)] != z)
          raise("assembly: the points of cell ", T.cell[static_cast<std::size_t>(q)],
                " have different F-bar links (point ", q, ")");
        if (z < 0 || !centres_) continue;
        if (z >= centres_->size())
          raise("assembly: point ", q, " names F-bar centre ", z, ", which does not exist");
        const auto a = T.nodes(q), b = centres_->nodes(z);
        if (!std::equal(a.begin(), a.end(), b.begin(), b.end()))
          raise("assembly: F-bar centre point ", z, " does not have the nodes of point ", q);
      }
    }
  }

  void build_pattern() {
    const DofMap<Dim>& D = *dofs_;
    const Index nn = D.num_nodes();
    // Node adjacency from cells.
    std::vector<std::vector<Index>> adj(static_cast<std::size_t>(nn));
    for (Index c = 0; c < num_cells(); ++c) {
      const auto nodes = cell_nodes(c);
      for (Index A : nodes)
        for (Index B : nodes) adj[static_cast<std::size_t>(A)].push_back(B);
    }
    for (auto& a : adj) {
      std::sort(a.begin(), a.end());
      a.erase(std::unique(a.begin(), a.end()), a.end());
    }
    auto free_comps = [&](Index node) {
      int k = 0;
      for (int i = 0; i < Dim; ++i) k += D.eq(node, i) >= 0;
      return k;
    };
    const Index neq = D.num_equations();
    K_.resize(neq, neq);
    std::vector<Index> col_nnz(static_cast<std::size_t>(neq), 0);
    Index nnz = 0;
    for (Index B = 0; B < nn; ++B) {
      Index rows = 0;
      for (Index A : adj[static_cast<std::size_t>(B)]) rows += free_comps(A);
      for (int k = 0; k < Dim; ++k)
        if (D.eq(B, k) >= 0) {
          col_nnz[static_cast<std::size_t>(D.eq(B, k))] = rows;
          nnz += rows;
        }
    }
    K_.resizeNonZeros(nnz);
    auto* outer = K_.outerIndexPtr();
    auto* inner = K_.innerIndexPtr();
    outer[0] = 0;
    for (Index j = 0; j < neq; ++j)
      outer[j + 1] = outer[j] + static_cast<int>(col_nnz[static_cast<std::size_t>(j)]);
    for (Index B = 0; B < nn; ++B)
      for (int k = 0; k < Dim; ++k) {
        const Index j = D.eq(B, k);
        if (j < 0) continue;
        int p = outer[j];
        for (Index A : adj[static_cast<std::size_t>(B)])
          for (int i = 0; i < Dim; ++i)
            if (D.eq(A, i) >= 0) inner[p++] = static_cast<int>(D.eq(A, i));
      }
    std::fill(K_.valuePtr(), K_.valuePtr() + nnz, 0.0);
    // Offsets of each (a, b) block of each cell relative to the start of B's columns.
    block_off_.assign(1, 0);
    rel_.clear();
    for (Index c = 0; c < num_cells(); ++c) {
      const auto nodes = cell_nodes(c);
      for (Index B : nodes) {
        Index j = -1;
        for (int k = 0; k < Dim && j < 0; ++k) j = D.eq(B, k);
        for (Index A : nodes) {
          Index first = -1;
          for (int i = 0; i < Dim && first < 0; ++i) first = D.eq(A, i);
          if (j < 0 || first < 0) {
            rel_.push_back(-1);
            continue;
          }
          const int* b = inner + outer[j];
          const int* e = inner + outer[j + 1];
          const int* it = std::lower_bound(b, e, static_cast<int>(first));
          MELD_ASSERT(it != e && *it == first, "assembly pattern is missing a block");
          rel_.push_back(static_cast<std::int32_t>(it - b));
        }
      }
      block_off_.push_back(static_cast<Index>(rel_.size()));
    }
  }

  // Greedy colouring: no two cells of one colour share a node.
  void colour_cells() {
    colours_.clear();
    std::vector<std::vector<Index>> node_cells(static_cast<std::size_t>(dofs_->num_nodes()));
    for (Index c = 0; c < num_cells(); ++c)
      for (Index I : cell_nodes(c)) node_cells[static_cast<std::size_t>(I)].push_back(c);
    std::vector<int> colour(static_cast<std::size_t>(num_cells()), -1);
    std::vector<char> used;
    for (Index c = 0; c < num_cells(); ++c) {
      used.assign(colours_.size() + 1, 0);
      for (Index I : cell_nodes(c))
        for (Index o : node_cells[static_cast<std::size_t>(I)])
          if (colour[static_cast<std::size_t>(o)] >= 0)
            used[static_cast<std::size_t>(colour[static_cast<std::size_t>(o)])] = 1;
      int k = 0;
      while (used[static_cast<std::size_t>(k)]) ++k;
      colour[static_cast<std::size_t>(c)] = k;
      if (k == static_cast<int>(colours_.size())) colours_.emplace_back();
      colours_[static_cast<std::size_t>(k)].push_back(c);
    }
  }

  std::span<const Index> cell_nodes(Index c) const {
    const auto b = static_cast<std::size_t>(cell_node_off_[static_cast<std::size_t>(c)]);
    const auto e = static_cast<std::size_t>(cell_node_off_[static_cast<std::size_t>(c) + 1]);
    return {cell_nodes_.data() + b, e - b};
  }

  // The F-bar `J_0` of cell c and `t0 = d(ln J_0)/du` on the cell's local DOFs (node-major):
  // the centre's `det F_0` with `t0_b = F_0^{-T} grad N_b`, or the cell mean
  // `J_0 = sum_p w_p J_p / V` with `t0_b = sum_p w_p J_p F_p^{-T} grad N_b(X_p) / (V J_0)`.
  // Returns false (and records the point) where a determinant is not positive.
  bool fbar_cell(Index c, const Eigen::VectorXd& u, bool with_t0, Work& w, AssemblyReport& rep) const {
    const PointTable<Dim>& T = *pts_;
    const Index q0 = cell_pt_[static_cast<std::size_t>(c)], q1 = cell_pt_[static_cast<std::size_t>(c) + 1];
    const Index z = T.fbar_point[static_cast<std::size_t>(q0)];
    const bool lin = z < 0 && stab_linear_ && stab_mean_ > 0.0;
    const bool stab = (z >= 0 ? stab_centre_ : stab_mean_) > 0.0 && !lin;
    const auto nc = static_cast<Index>(cell_nodes(c).size());
    if (lin) w.lnJ.resize(q1 - q0);
    if (with_t0) w.t0.setZero(Dim, nc);
    if (stab) w.t0t.setZero(Dim, nc);
    w.D = 0.0;
    w.V = 0.0;
    if (z >= 0) {
      if (stab)
        for (Index q = q0; q < q1; ++q) w.V += T.weight[static_cast<std::size_t>(q)];
      const Mat<Dim> F0 = deformation_gradient(*centres_, z, u);
      w.J0 = F0.determinant();
      if (!(w.J0 > 0.0)) {
        record(rep, MaterialStatus::inverted, q0, c);
        return false;
      }
      if (with_t0) {
        const Mat<Dim> F0invT = F0.inverse().transpose();
        const auto G0 = centres_->grads(z);  // the nodes of point q0, in its order
        const Index off = T.offset[static_cast<std::size_t>(q0)];
        for (int b = 0; b < T.num_nodes(q0); ++b) w.t0.col(local(off + b)) = F0invT * G0.col(b);
        if (stab) w.t0t = w.t0;
      }
      return true;
    }
    double JV = 0.0, lnJV = 0.0;
    for (Index q = q0; q < q1; ++q) {
      const Mat<Dim> F = deformation_gradient(T, q, u);
      const double J = F.determinant(), wq = T.weight[static_cast<std::size_t>(q)];
      if (!(J > 0.0)) {
        record(rep, MaterialStatus::inverted, q, c);
        return false;
      }
      w.V += wq;
      JV += wq * J;
      lnJV += wq * std::log(J);
      if (lin) w.lnJ[q - q0] = std::log(J);
      if (!with_t0) continue;
      const Mat<Dim> FinvT = F.inverse().transpose();
      const auto G = T.grads(q);
      const auto Gt = T.test_grads(q);
      const Index off = T.offset[static_cast<std::size_t>(q)];
      for (int b = 0; b < T.num_nodes(q); ++b) {
        w.t0.col(local(off + b)).noalias() += (wq * J) * FinvT * G.col(b);
        if (stab) w.t0t.col(local(off + b)).noalias() += (wq * J) * FinvT * Gt.col(b);
      }
    }
    w.J0 = JV / w.V;
    w.D = lnJV - w.V * std::log(w.J0);
    if (with_t0) w.t0 /= JV;
    if (stab) w.t0t /= JV;
    return true;
  }

  template <class Material>
  void assemble_cell(const Material& material, Index c, const Eigen::VectorXd& u,
                     std::span<const typename Material::State> old_states,
                     std::span<typename Material::State> new_states, Tangent tangent, Work& w,
                     AssemblyReport& rep) const {
    const PointTable<Dim>& T = *pts_;
    const auto nodes = cell_nodes(c);
    const int nc = static_cast<int>(nodes.size());
    const int m = nc * Dim;
    w.f.setZero(m);
    if (tangent == Tangent::compute) w.K.setZero(m, m);
    const Index q0 = cell_pt_[static_cast<std::size_t>(c)];
    const Index link = T.fbar_point[static_cast<std::size_t>(q0)];
    const bool fbar = link == PointTable<Dim>::cell_mean || (link >= 0 && centres_);
    const bool mean = link == PointTable<Dim>::cell_mean;
    const double k = mean ? stab_mean_ : stab_centre_;
    const bool lin = fbar && mean && k > 0.0 && stab_linear_;
    const bool stab = fbar && k > 0.0 && !lin;
    if (fbar) {
      if (!fbar_cell(c, u, tangent == Tangent::compute || stab, w, rep)) return;
      if (tangent == Tangent::compute) w.R.setZero(Dim, nc);
    }
    if (stab && tangent == Tangent::compute) {
      w.s.setZero(Dim, nc);
      w.st.setZero(Dim, nc);
    }
    if (lin) linear_projection(c, k, tangent, w);
    double D = stab && mean ? w.D : 0.0;  // centre-linked cells: summed over the points below
    Mat<Dim> P;
    TangentD A;
    for (Index q = q0; q < cell_pt_[static_cast<std::size_t>(c) + 1]; ++q) {
      const auto G = T.grads(q);        // trial gradients: F and the tangent's columns
      const auto Gt = T.test_grads(q);  // test gradients: f and the tangent's rows
      const int n = T.num_nodes(q);
      const Index off = T.offset[static_cast<std::size_t>(q)];
      const Mat<Dim> F = deformation_gradient(T, q, u);
      // F-bar: Fbar = c F with c = (J0 / J)^(1/Dim).
      double cf = 1.0, Jq = 1.0;
      Mat<Dim> FinvT;  // F-bar points: F^{-T}, for the F-bar tangent and the stabilisation
      if (fbar) {
        Jq = F.determinant();
        if (!(Jq > 0.0)) {
          record(rep, MaterialStatus::inverted, q, c);
          continue;
        }
        cf = std::pow(w.J0 / Jq, 1.0 / Dim);
        FinvT = F.inverse().transpose();
      }
      const Mat<Dim> Fm = cf * F;
      const auto status =
          material.update(embed_deformation_gradient<Dim>(Fm), old_states[static_cast<std::size_t>(q)],
                          new_states[static_cast<std::size_t>(q)], w.resp, tangent);
      if (status != MaterialStatus::ok) {
        record(rep, status, q, c);
        continue;
      }
      rep.plastic_points += w.resp.plastic;
      restrict_response<Dim>(w.resp, P, A);
      const double wq = T.weight[static_cast<std::size_t>(q)];
      // f = int g P grad N with g = c^(1 - Dim) (g = 1 without F-bar): the Cauchy stress of Fbar
      // integrated over the current volume.
      const double g = fbar ? std::pow(cf, 1 - Dim) : 1.0;
      const Eigen::Matrix<double, Dim, Eigen::Dynamic> PG = (wq * g) * P * Gt;
      for (int a = 0; a < n; ++a) w.f.template segment<Dim>(local(off + a) * Dim) += PG.col(a);
      if (stab) stabilise_point(q, Jq, FinvT, k, mean, tangent, w, D);
      if (lin) stabilise_point_linear(q, q - q0, FinvT, tangent, w);
      if (tangent == Tangent::skip) continue;
      const double s = wq * g * cf;
      for (int a = 0; a < n; ++a) {
        // Ma(i, k + Dim L) = sum_J G(J, a) A(i + Dim J, k + Dim L)
        Eigen::Matrix<double, Dim, Dim* Dim> Ma = Eigen::Matrix<double, Dim, Dim * Dim>::Zero();
        for (int J = 0; J < Dim; ++J) Ma.noalias() += Gt(J, a) * A.template middleRows<Dim>(Dim * J);
        const int ra = local(off + a) * Dim;
        for (int b = 0; b < n; ++b) {
          Mat<Dim> blk = Mat<Dim>::Zero();
          for (int L = 0; L < Dim; ++L) blk.noalias() += G(L, b) * Ma.template middleCols<Dim>(Dim * L);
          w.K.template block<Dim, Dim>(ra, local(off + b) * Dim) += s * blk;
        }
      }
      if (fbar) {
        // Linearisation of c and g: delta = dc / c = (1/Dim) (t0 . du - F^{-T} : dF), so
        // K_{ai,bk} += w g Q^a_i (1/Dim) (t0_b - t_b)_k with Q^a = (c (A : F) + (1 - Dim) P) grad N_a.
        // The t0 part is the same for every point of the cell: R = sum_q w g Q / Dim, one rank-one
        // update R t0^T after the loop.
        if (!stab) w.t = FinvT * G;  // stabilise_point has set it
        Eigen::Matrix<double, Dim * Dim, 1> AF =
            A * Eigen::Map<const Eigen::Matrix<double, Dim * Dim, 1>>(F.data());
        const Mat<Dim> S = cf * Eigen::Map<const Mat<Dim>>(AF.data()) + (1.0 - Dim) * P;
        w.Q = S * Gt;
        const double s2 = wq * g / Dim;
        for (int a = 0; a < n; ++a) {
          w.R.col(local(off + a)) += s2 * w.Q.col(a);
          for (int b = 0; b < n; ++b)
            w.K.template block<Dim, Dim>(local(off + a) * Dim, local(off + b) * Dim).noalias() -=
                s2 * w.Q.col(a) * w.t.col(b).transpose();
        }
      }
    }
    if (fbar && tangent == Tangent::compute)
      w.K.noalias() += Eigen::Map<const Eigen::VectorXd>(w.R.data(), m) *
                       Eigen::Map<const Eigen::VectorXd>(w.t0.data(), m).transpose();
    if (stab) stabilise_cell_terms(c, k, mean, D, tangent, w);
    if (lin && tangent == Tangent::compute) w.K.noalias() += k * (w.TTm * w.M * w.Tm.transpose());
  }

  // The linear-projection stabilisation of a cell-mean cell: the energy (k / 2) l^T M l, l_q = ln J_q,
  // M = W - W X (X^T W X)^{-1} X^T W with W = diag(w_q) and the rows of X = [1, (X_q - Xc) / h]:
  // (k / 2) sum_q w_q (l_q - fit(X_q))^2 with fit the weighted least-squares linear fit of l over the
  // cell's points. Constant and linear ln J cost nothing; only the spread beyond them does. Its force
  // is f = sum_q c_q tt_q (c = k M l, tt_q = d l_q/du with the test gradients), its tangent
  //   K = k sum_qp M_qp tt_q t_p^T + sum_q c_q H_q,
  // H_q the derivative of tt_q (blocks -t_b tt_a^T). With fewer points than Dim + 2, or points that do
  // not span the cell, the fit is the weighted mean (M = W - w w^T / V).
  void linear_projection(Index c, double k, Tangent tangent, Work& w) const {
    const PointTable<Dim>& T = *pts_;
    const Index q0 = cell_pt_[static_cast<std::size_t>(c)];
    const int nq = static_cast<int>(w.lnJ.size());
    Eigen::VectorXd wt(nq);
    Vec<Dim> xc = Vec<Dim>::Zero();
    for (int i = 0; i < nq; ++i) {
      wt[i] = T.weight[static_cast<std::size_t>(q0 + i)];
      xc += wt[i] * T.X[static_cast<std::size_t>(q0 + i)];
    }
    const double V = wt.sum();
    xc /= V;
    const double h = std::pow(V, 1.0 / Dim);
    Eigen::MatrixXd WX(nq, Dim + 1);
    for (int i = 0; i < nq; ++i) {
      WX(i, 0) = wt[i];
      WX.row(i).template tail<Dim>() = (wt[i] / h) * (T.X[static_cast<std::size_t>(q0 + i)] - xc).transpose();
    }
    w.M = -(wt * wt.transpose()) / V;
    if (nq >= Dim + 2) {
      Eigen::MatrixXd X = WX;
      for (int i = 0; i < nq; ++i) X.row(i) /= wt[i];
      const Eigen::MatrixXd G = X.transpose() * WX;
      Eigen::LDLT<Eigen::MatrixXd> ldlt(G);
      const Eigen::VectorXd dg = ldlt.vectorD();
      if (ldlt.info() == Eigen::Success && dg.minCoeff() > 1e-8 * dg.maxCoeff())
        w.M = -WX * ldlt.solve(WX.transpose());
    }
    w.M.diagonal() += wt;
    w.c = k * (w.M * w.lnJ);
    if (tangent == Tangent::skip) return;
    const int m = static_cast<int>(cell_nodes(c).size()) * Dim;
    w.TTm.setZero(m, nq);
    w.Tm.setZero(m, nq);
  }

  // Point q's part of the linear-projection stabilisation (i: its index in the cell).
  void stabilise_point_linear(Index q, int i, const Mat<Dim>& FinvT, Tangent tangent, Work& w) const {
    const PointTable<Dim>& T = *pts_;
    const auto G = T.grads(q);
    const auto Gt = T.test_grads(q);
    const int n = T.num_nodes(q);
    const Index off = T.offset[static_cast<std::size_t>(q)];
    const double ci = w.c[i];
    w.tt = FinvT * Gt;
    for (int a = 0; a < n; ++a) w.f.template segment<Dim>(local(off + a) * Dim) += ci * w.tt.col(a);
    if (tangent == Tangent::skip) return;
    const Eigen::Matrix<double, Dim, Eigen::Dynamic> t = FinvT * G;
    for (int a = 0; a < n; ++a) {
      const int ra = local(off + a);
      w.TTm.col(i).template segment<Dim>(ra * Dim) = w.tt.col(a);
      w.Tm.col(i).template segment<Dim>(ra * Dim) = t.col(a);
      for (int b = 0; b < n; ++b)
        w.K.template block<Dim, Dim>(ra * Dim, local(off + b) * Dim).noalias() -=
            ci * t.col(b) * w.tt.col(a).transpose();
    }
  }

  // Volume stabilisation: the energy (k / 2) sum_q w_q (ln J_q - ln J_0)^2 of a cell (k: stab_centre_ or
  // stab_mean_), J_q = det F at point q and J_0 the cell's F-bar volume. Its force is
  //   f = k sum_q w_q d_q (tt_q - t0t),   d_q = ln(J_q / J_0),
  // with tt_q = F_q^{-T} (test gradients) = d ln J_q (test) and t0t the same of ln J_0; its tangent
  //   K = k [sum_q w_q (tt_q - t0t)(t_q - t0)^T + sum_q w_q d_q H_q - D M],  D = sum_q w_q d_q,
  // where H_q (blocks -t_b tt_a^T) is the derivative of tt_q and M that of t0t. For a cell mean,
  // M = sum_p om_p (tt_p t_p^T + H_p) - t0t t0^T with om_p = w_p J_p / (V J_0), so each point adds
  // (w_q - D om_q) tt_q t_q^T + (w_q d_q - D om_q) H_q and the cell the rank-one terms of
  // stabilise_cell_terms. Point q's part here; D is summed for centre-linked cells.
  // J = det F_q, FinvT = F_q^{-T}; sets w.t = FinvT grad N (trial) when the tangent is computed.
  void stabilise_point(Index q, double J, const Mat<Dim>& FinvT, double k, bool mean, Tangent tangent,
                       Work& w, double& D) const {
    const PointTable<Dim>& T = *pts_;
    const auto G = T.grads(q);
    const auto Gt = T.test_grads(q);
    const int n = T.num_nodes(q);
    const Index off = T.offset[static_cast<std::size_t>(q)];
    const double wq = T.weight[static_cast<std::size_t>(q)];
    const double d = std::log(J / w.J0);
    w.tt = FinvT * Gt;
    for (int a = 0; a < n; ++a) w.f.template segment<Dim>(local(off + a) * Dim) += (k * wq * d) * w.tt.col(a);
    if (!mean) D += wq * d;
    if (tangent == Tangent::skip) return;
    w.t = FinvT * G;
    const double om = mean ? wq * J / (w.V * w.J0) : 0.0;
    const double c1 = k * (wq - D * om), c2 = k * (wq * d - D * om);
    for (int a = 0; a < n; ++a) {
      const int ra = local(off + a);
      w.st.col(ra) += wq * w.tt.col(a);
      for (int b = 0; b < n; ++b)
        w.K.template block<Dim, Dim>(ra * Dim, local(off + b) * Dim).noalias() +=
            c1 * w.tt.col(a) * w.t.col(b).transpose() - c2 * w.t.col(b) * w.tt.col(a).transpose();
    }
    for (int b = 0; b < n; ++b) w.s.col(local(off + b)) += wq * w.t.col(b);
  }

  // The cell-level terms of the volume stabilisation (see stabilise_point).
  void stabilise_cell_terms(Index c, double k, bool mean, double D, Tangent tangent, Work& w) const {
    const int m = static_cast<int>(cell_nodes(c).size()) * Dim;
    using VecMap = Eigen::Map<const Eigen::VectorXd>;
    const VecMap t0(w.t0.data(), m), t0t(w.t0t.data(), m);
    w.f.noalias() -= (k * D) * t0t;
    if (tangent == Tangent::skip) return;
    const VecMap s(w.s.data(), m), st(w.st.data(), m);
    // -st t0^T - t0t s^T + V t0t t0^T, and -D (d t0t / du) minus its point parts.
    w.K.noalias() -= k * (st * t0.transpose() + t0t * s.transpose());
    if (mean) {
      w.K.noalias() += (k * (w.V + D)) * (t0t * t0.transpose());
      return;
    }
    w.K.noalias() += (k * w.V) * (t0t * t0.transpose());
    // Centre-linked: d t0 / du = H_0, blocks (a, b) = -t0_b t0_a^T.
    const int nc = m / Dim;
    for (int a = 0; a < nc; ++a)
      for (int b = 0; b < nc; ++b)
        w.K.template block<Dim, Dim>(a * Dim, b * Dim).noalias() +=
            (k * D) * w.t0.col(b) * w.t0.col(a).transpose();
  }

  void scatter_cell(Index c, const Work& w, Eigen::VectorXd& f_int, Tangent tangent,
                    const Eigen::VectorXd* du_c, Eigen::VectorXd* k_fc_du) {
    const DofMap<Dim>& D = *dofs_;
    const auto nodes = cell_nodes(c);
    const int nc = static_cast<int>(nodes.size());
    for (int a = 0; a < nc; ++a)
      f_int.template segment<Dim>(nodes[static_cast<std::size_t>(a)] * Dim) +=
          w.f.template segment<Dim>(a * Dim);
    if (tangent == Tangent::skip) return;
    const auto* outer = K_.outerIndexPtr();
    double* val = K_.valuePtr();
    const std::int32_t* rel = rel_.data() + block_off_[static_cast<std::size_t>(c)];
    for (int b = 0; b < nc; ++b) {
      const Index B = nodes[static_cast<std::size_t>(b)];
      for (int a = 0; a < nc; ++a) {
        const Index A = nodes[static_cast<std::size_t>(a)];
        const std::int32_t r = rel[b * nc + a];
        for (int k = 0; k < Dim; ++k) {
          const Index j = D.eq(B, k);
          if (j < 0) {
            if (du_c && k_fc_du) {
              const double d = (*du_c)[B * Dim + k];
              if (d != 0.0)
                for (int i = 0; i < Dim; ++i) {
                  const Index ei = D.eq(A, i);
                  if (ei >= 0) (*k_fc_du)[ei] += w.K(a * Dim + i, b * Dim + k) * d;
                }
            }
            continue;
          }
          if (r < 0) continue;
          double* col = val + outer[j] + r;
          int p = 0;
          for (int i = 0; i < Dim; ++i)
            if (D.eq(A, i) >= 0) col[p++] += w.K(a * Dim + i, b * Dim + k);
        }
      }
    }
  }

  int local(Index k) const { return local_[static_cast<std::size_t>(k)]; }

  static void record(AssemblyReport& rep, MaterialStatus s, Index q, Index c) {
    if (rep.point < 0 || q < rep.point) {
      rep.status = s;
      rep.point = q;
      rep.cell = c;
    }
  }

  const PointTable<Dim>* pts_;
  const PointTable<Dim>* centres_;
  const DofMap<Dim>* dofs_;
  std::vector<Index> cell_pt_, cell_node_off_, cell_nodes_, block_off_;
  std::vector<std::int32_t> local_, rel_;
  std::vector<std::vector<Index>> colours_;
  SparseMatrix K_;
  std::vector<Work> work_;
  double stab_centre_ = 0.0, stab_mean_ = 0.0;
  bool stab_linear_ = false;
};

}  // namespace meld
