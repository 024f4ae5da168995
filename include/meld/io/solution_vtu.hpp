#pragma once
/// @file
/// The VTU file of one solution of a hybrid discretisation (DESIGN 10.3): point data
/// `displacement`, `effective_plastic_strain`, `von_mises`; cell data `zone` (0 FE, 1 EFG),
/// `level`, and the cell averages `effective_plastic_strain`, `von_mises`.

#include <meld/core/error.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/vtu.hpp>

#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace meld::io {

/// The fields of a solution as they are written.
template <int Dim>
struct SolutionFields {
  PointMatrix<Dim> displacement;  ///< at every node, `Dim x nodes`
  /// Effective plastic strain (row 0) and von Mises stress (row 1) averaged from the integration
  /// points to the nodes (`2 x nodes`) and over each cell (`2 x cells`).
  Eigen::MatrixXd node_averages, cell_averages;
};

/// Write `f` on the layout `d` to `path` (atomically); with `cells`, only those cells (ascending),
/// with the nodes they use in ascending order: one piece of a partitioned solution (write_pvtu).
/// Raises meld::Error if the sizes disagree.
template <int Dim>
void write_solution_vtu(const std::filesystem::path& path, const Discretisation<Dim>& d,
                        const SolutionFields<Dim>& f, std::span<const Index> cells = {}) {
  const Index nn = d.mesh.num_nodes(), nc = d.mesh.num_cells();
  if (f.displacement.cols() != nn || f.node_averages.cols() != nn || f.cell_averages.cols() != nc ||
      f.node_averages.rows() != 2 || f.cell_averages.rows() != 2 ||
      static_cast<Index>(d.is_efg.size()) != nc || static_cast<Index>(d.level.size()) != nc)
    raise("write_solution_vtu: fields of ", f.displacement.cols(), " / ", f.node_averages.cols(),
          " nodes and ", f.cell_averages.cols(), " cells for a mesh of ", nn, " nodes and ", nc, " cells");
  // The cells written and their nodes, renumbered in ascending order (all of them without `cells`).
  std::vector<Index> cell_ids(cells.begin(), cells.end());
  if (cells.empty()) {
    cell_ids.resize(static_cast<std::size_t>(nc));
    for (Index c = 0; c < nc; ++c) cell_ids[static_cast<std::size_t>(c)] = c;
  }
  std::vector<Index> local(static_cast<std::size_t>(nn), -1), node_ids;
  for (const Index c : cell_ids) {
    if (c < 0 || c >= nc) raise("write_solution_vtu: cell ", c, " of a mesh of ", nc, " cells");
    for (const Index I : d.mesh.cells[static_cast<std::size_t>(c)]) local[static_cast<std::size_t>(I)] = 0;
  }
  for (Index I = 0; I < nn; ++I)
    if (local[static_cast<std::size_t>(I)] == 0) {
      local[static_cast<std::size_t>(I)] = static_cast<Index>(node_ids.size());
      node_ids.push_back(I);
    }
  const auto n = static_cast<Eigen::Index>(node_ids.size()), m = static_cast<Eigen::Index>(cell_ids.size());
  PointMatrix<Dim> X(Dim, n);
  Eigen::MatrixXd disp = Eigen::MatrixXd::Zero(3, n), nodal(2, n), zone(1, m), level(1, m), cellwise(2, m);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Index I = node_ids[static_cast<std::size_t>(i)];
    X.col(i) = d.mesh.nodes.col(I);
    disp.col(i).template head<Dim>() = f.displacement.col(I);
    nodal.col(i) = f.node_averages.col(I);
  }
  std::vector<CornerNodes<typename Mesh<Dim>::CellType>> corners(static_cast<std::size_t>(m));
  for (Eigen::Index j = 0; j < m; ++j) {
    const auto c = static_cast<std::size_t>(cell_ids[static_cast<std::size_t>(j)]);
    corners[static_cast<std::size_t>(j)] = d.mesh.cells[c];
    for (auto& I : corners[static_cast<std::size_t>(j)]) I = local[static_cast<std::size_t>(I)];
    zone(0, j) = d.is_efg[c] ? 1.0 : 0.0;
    level(0, j) = d.level[c];
    cellwise.col(j) = f.cell_averages.col(static_cast<Eigen::Index>(c));
  }
  write_vtu<Dim>(
      path, X, corners,
      {{"displacement", disp}, {"effective_plastic_strain", nodal.row(0)}, {"von_mises", nodal.row(1)}},
      {{"zone", zone},
       {"level", level},
       {"effective_plastic_strain", cellwise.row(0)},
       {"von_mises", cellwise.row(1)}});
}

/// The parallel index (.pvtu) of the pieces `pieces` (file names relative to the index) that
/// write_solution_vtu wrote for the cells of each process: ParaView reads them as one dataset.
inline void write_solution_pvtu(const std::filesystem::path& path, const std::vector<std::string>& pieces) {
  write_pvtu(path, pieces, {{"displacement", 3}, {"effective_plastic_strain", 1}, {"von_mises", 1}},
             {{"zone", 1}, {"level", 1}, {"effective_plastic_strain", 1}, {"von_mises", 1}});
}

}  // namespace meld::io
