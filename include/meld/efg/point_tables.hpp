#pragma once
/// @file
/// The integration-point tables of a coupled discretisation, built in one place for one process
/// (meld::HybridDiscretisation) and for the ranks of a distributed run (each its own cells): FE
/// points with their F-bar centres, EFG points over the zone's supports, the VCI correction and
/// the EFG zone's F-bar links (DESIGN.md sections 4 and 5).

#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/mesh/mesh.hpp>

#include <span>
#include <vector>

namespace meld {

/// How the integration points of a discretisation are laid out (the FE and EFG parts of
/// HybridSolver::Params).
struct DiscretisationParams {
  bool fbar = true;      ///< F-bar FE points (the centre of each element gives J0)
  int fe_order = 2;      ///< Gauss points per direction in FE elements
  double dmax = 1.5;     ///< support size factor d_max^a of the EFG zone, d_I = dmax h_I
  int efg_order = 3;     ///< Gauss points per direction in EFG background cells
  bool vci = true;       ///< variationally consistent integration of the EFG points (meld::apply_vci)
  bool efg_fbar = true;  ///< F-bar EFG points (the cell mean of det F gives J0, meld::use_cell_mean_fbar)
  /// Volume stabilisation of the F-bar FE elements / EFG cells, as fractions of the material's stress
  /// scale (meld::volume_stabilisation_scale; applied by the stage's engine through
  /// Assembler::set_volume_stabilisation, not by the tables)
  double fe_stabilisation = 0.0;
  double efg_stabilisation = 0.0;
  /// What the EFG cells' stabilisation holds the points' ln J to (meld::StabilisationFit)
  StabilisationFit efg_stabilisation_fit = StabilisationFit::mean;
};

/// Fill `points` (and `centres` with F-bar) for the cells of `mesh` that `mine` selects (one flag
/// per cell; nullptr: all): FE points of its FE elements (each F-bar centre is a point of the
/// element it serves, so an element's points and centre are built together), then EFG points of its
/// background cells over the supports of `zone` (which holds every EFG cell), with the VCI
/// correction (supports may widen, the EFG points are then rebuilt) and the cell-mean F-bar links.
/// Points are grouped by cell, FE cells first, each part in cell order; `points` and `centres` are
/// replaced.
///
/// Several processes (`comm`): collective; each process builds the cells of its own `mine` over
/// the same mesh and zone, and they agree on widened supports, VCI sums and errors (an error
/// raises on every process), so each holds exactly the points a one-process build gives its cells
/// (up to the summation order of the VCI domain sums). `serial_id` (one per node; empty: the
/// mesh's ids): the node ids the VCI correction takes its face order from (meld::apply_vci), so
/// that a mesh renumbered for the processes widens the supports one process widens on the mesh it
/// came from.
template <int Dim, ShapeFunctionFamily Family, ReferenceCell Cell, Collective Comm = SingleProcess>
void build_point_tables(const Mesh<Dim, Cell>& mesh, const std::vector<char>& is_efg, EfgZone<Dim>& zone,
                        const Family& family, const DiscretisationParams& p, PointTable<Dim>& points,
                        PointTable<Dim>& centres, const std::vector<char>* mine = nullptr,
                        const Comm& comm = {}, std::span<const Index> serial_id = {}) {
  const Index nc = mesh.num_cells();
  if (static_cast<Index>(is_efg.size()) != nc || (mine && static_cast<Index>(mine->size()) != nc))
    raise("build_point_tables: one zone flag and one selection flag per cell needed, got ", is_efg.size(),
          " and ", mine ? mine->size() : is_efg.size(), " for ", nc, " cells");
  std::vector<Index> fe;
  for (Index c = 0; c < nc; ++c)
    if (!is_efg[static_cast<std::size_t>(c)] && (!mine || (*mine)[static_cast<std::size_t>(c)]))
      fe.push_back(c);
  points = {};
  centres = {};
  collectively(comm, [&] { add_fe_points<Dim>(mesh, fe, p.fe_order, points, p.fbar ? &centres : nullptr); });
  if (!zone.empty()) {
    const PointTable<Dim> fe_only = points;
    for (int round = 0;; ++round) {
      points = fe_only;
      add_efg_points<Dim>(mesh, zone, family, p.efg_order, points, 8, mine, comm);
      if (!p.vci) break;
      // Boundary points of thin cells may widen supports; then the EFG points are rebuilt.
      if (apply_vci<Dim>(mesh, is_efg, zone, family, p.efg_order, points, round < 4, mine, comm, serial_id))
        break;
    }
    if (p.efg_fbar) use_cell_mean_fbar(points, fe_only.size());
  }
  points.shrink();
}

}  // namespace meld
