#pragma once
/// @file
/// meld::RankDiscretisation: one rank's share of a distributed coupled discretisation: the layout
/// in the partition's node numbering, the EFG zone, the integration-point tables of the rank's own
/// cells (FE with their F-bar centres, EFG with VCI and the cell-mean F-bar) and its ghost layer
/// (docs/design.md#distributed-runs). An Assembler over its tables gives the rank's contributions
/// to the global tangent and internal force, in the global equation numbering.

#include <meld/assemble/point_table.hpp>
#include <meld/core/collective.hpp>
#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/efg/efg_zone.hpp>
#include <meld/hybrid/discretisation.hpp>
#include <meld/io/discretisation.hpp>
#include <meld/parallel/partition.hpp>

#include <memory>
#include <utility>
#include <vector>

namespace meld {

/// The share of rank `comm.rank()` of the discretisation `layout` partitioned by `partition` (one
/// part per rank; every rank passes the same layout and partition).
///
/// First stage of the distributed runs: the mesh and the EFG zone (nodes, Voronoi spacing, supports)
/// are whole on every rank; the point tables, the material states that go with them and the
/// assembly are the rank's own. Building is collective over `comm` (build_point_tables).
/// @tparam Family the shape-function family of the EFG zone
template <int Dim, ShapeFunctionFamily Family>
class RankDiscretisation {
 public:
  template <Collective Comm>
  RankDiscretisation(const Discretisation<Dim>& layout, Partition partition, const Family& family,
                     const DiscretisationParams& p, const Comm& comm)
      : partition_(std::move(partition)), rank_(comm.rank()) {
    // Every rank checks the same data, so a refusal is the same everywhere (no collective yet).
    if (partition_.parts != comm.size())
      raise("distributed discretisation: a partition into ", partition_.parts, " parts for ", comm.size(),
            " processes");
    const Index nc = layout.mesh.num_cells();
    if (static_cast<Index>(layout.is_efg.size()) != nc || static_cast<Index>(layout.level.size()) != nc)
      raise("distributed discretisation: one zone flag and one level per cell needed, got ",
            layout.is_efg.size(), " and ", layout.level.size(), " for ", nc, " cells");
    const auto mine = partition_.cell_mask(rank_);
    const AnyCollective any(comm);
    disc_ = std::make_unique<HybridDiscretisation<Dim, Family>>(
        Discretisation<Dim>{renumbered(layout.mesh, partition_), layout.is_efg, layout.level}, family, p,
        std::span<const Dirichlet<Dim>>(), &mine, &any, std::span<const Index>(partition_.old_id));
    ghosts_ = ghost_layer(disc_->mesh(), partition_, rank_, disc_->layout().is_efg, disc_->efg_zone());
  }

  RankDiscretisation(const RankDiscretisation&) = delete;
  RankDiscretisation& operator=(const RankDiscretisation&) = delete;

  /// The layout in the partition's node numbering (the same on every rank): a one-process
  /// HybridDiscretisation of it has the same equations.
  const Discretisation<Dim>& layout() const { return disc_->layout(); }
  const Mesh<Dim>& mesh() const { return disc_->mesh(); }
  const Partition& partition() const { return partition_; }
  const DiscretisationParams& params() const { return disc_->params(); }
  int rank() const { return rank_; }
  Index num_nodes() const { return disc_->num_nodes(); }
  /// The cells of this rank, ascending.
  std::vector<Index> cells() const { return partition_.cells_of(rank_); }
  const EfgZone<Dim>& efg_zone() const { return disc_->efg_zone(); }
  /// The integration points of this rank's cells (FE first, then EFG, each in cell order) and the
  /// F-bar centres of its FE elements (nullptr: no F-bar).
  const PointTable<Dim>& points() const { return disc_->points(); }
  const PointTable<Dim>* fbar_centres() const { return disc_->fbar_centres(); }
  /// The rank's share as a discretisation (its tables those of the rank's cells).
  const HybridDiscretisation<Dim, Family>& discretisation() const { return *disc_; }
  /// The nodes this rank owns and the ghosts its points read.
  const GhostLayer& ghosts() const { return ghosts_; }

 private:
  Partition partition_;
  int rank_ = 0;
  std::unique_ptr<HybridDiscretisation<Dim, Family>> disc_;
  GhostLayer ghosts_;
};

}  // namespace meld
