#pragma once
/// @file
/// The VTU file of one solution of a hybrid discretisation (DESIGN 10.3): point data
/// `displacement`, `effective_plastic_strain`, `von_mises`; cell data `zone` (0 FE, 1 EFG),
/// `level`, and the cell averages `effective_plastic_strain`, `von_mises`.

#include <meld/core/error.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/io/vtu.hpp>

#include <filesystem>

namespace meld::io {

/// The fields of a solution as they are written.
template <int Dim>
struct SolutionFields {
  PointMatrix<Dim> displacement;  ///< at every node, `Dim x nodes`
  /// Effective plastic strain (row 0) and von Mises stress (row 1) averaged from the integration
  /// points to the nodes (`2 x nodes`) and over each cell (`2 x cells`).
  Eigen::MatrixXd node_averages, cell_averages;
};

/// Write `f` on the layout `d` to `path` (atomically). Raises meld::Error if the sizes disagree.
template <int Dim>
void write_solution_vtu(const std::filesystem::path& path, const Discretisation<Dim>& d,
                        const SolutionFields<Dim>& f) {
  const Index nn = d.mesh.num_nodes(), nc = d.mesh.num_cells();
  if (f.displacement.cols() != nn || f.node_averages.cols() != nn || f.cell_averages.cols() != nc ||
      f.node_averages.rows() != 2 || f.cell_averages.rows() != 2 ||
      static_cast<Index>(d.is_efg.size()) != nc || static_cast<Index>(d.level.size()) != nc)
    raise("write_solution_vtu: fields of ", f.displacement.cols(), " / ", f.node_averages.cols(),
          " nodes and ", f.cell_averages.cols(), " cells for a mesh of ", nn, " nodes and ", nc, " cells");
  Eigen::MatrixXd disp = Eigen::MatrixXd::Zero(3, nn);
  disp.topRows<Dim>() = f.displacement;
  Eigen::MatrixXd zone(1, nc), level(1, nc);
  for (Index c = 0; c < nc; ++c) {
    zone(0, c) = d.is_efg[static_cast<std::size_t>(c)] ? 1.0 : 0.0;
    level(0, c) = d.level[static_cast<std::size_t>(c)];
  }
  write_vtu<Dim>(path, d.mesh.nodes, d.mesh.cells,
                 {{"displacement", disp},
                  {"effective_plastic_strain", f.node_averages.row(0)},
                  {"von_mises", f.node_averages.row(1)}},
                 {{"zone", zone},
                  {"level", level},
                  {"effective_plastic_strain", f.cell_averages.row(0)},
                  {"von_mises", f.cell_averages.row(1)}});
}

}  // namespace meld::io
