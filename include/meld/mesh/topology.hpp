#pragma once
/// @file
/// Mesh topology: the faces of all cells matched by their nodes, boundary faces, face sets
/// selected by geometry. Any meld::ReferenceCell.

#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <array>
#include <functional>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace meld {

/// The node ids of a face, sorted: equal for the faces of two cells that share it.
template <ReferenceCell Cell>
using FaceKey = std::array<Index, Cell::Face::num_corners>;

/// Every face of every cell with its key, sorted by (key, cell, face): the faces shared by several
/// cells are neighbours, the one of the lowest cell first. With `ids` (one per node) the keys are
/// made of `ids[I]` instead of the node ids `I`: the order of the faces of the mesh the nodes were
/// renumbered from, when `ids` are their ids there (meld::Partition::old_id).
template <int Dim, ReferenceCell Cell>
std::vector<std::pair<FaceKey<Cell>, CellFace>> sorted_cell_faces(const Mesh<Dim, Cell>& mesh,
                                                                  std::span<const Index> ids = {}) {
  std::vector<std::pair<FaceKey<Cell>, CellFace>> faces;
  faces.reserve(mesh.cells.size() * Cell::num_faces);
  for (Index e = 0; e < mesh.num_cells(); ++e)
    for (int f = 0; f < Cell::num_faces; ++f) {
      auto k = mesh.face_nodes({e, f});
      if (!ids.empty())
        for (auto& I : k) I = ids[static_cast<std::size_t>(I)];
      std::sort(k.begin(), k.end());
      faces.push_back({k, {e, f}});
    }
  std::sort(faces.begin(), faces.end());
  return faces;
}

/// Every face that belongs to exactly one cell, sorted by (cell, face).
template <int Dim, ReferenceCell Cell>
std::vector<CellFace> boundary_faces(const Mesh<Dim, Cell>& mesh) {
  const auto faces = sorted_cell_faces(mesh);
  std::vector<CellFace> out;
  for (std::size_t i = 0; i < faces.size();) {
    std::size_t j = i + 1;
    while (j < faces.size() && faces[j].first == faces[i].first) ++j;
    if (j == i + 1) out.push_back(faces[i].second);
    i = j;
  }
  std::sort(out.begin(), out.end());
  return out;
}

/// Centroid of a cell face (the mean of its corners).
template <int Dim, ReferenceCell Cell>
Vec<Dim> face_centroid(const Mesh<Dim, Cell>& mesh, const CellFace& cf) {
  Vec<Dim> c = Vec<Dim>::Zero();
  for (Index I : mesh.face_nodes(cf)) c += mesh.nodes.col(I);
  return c / Cell::Face::num_corners;
}

/// Define face set `name` (and the node set of the same name) from the boundary faces whose corner
/// nodes all satisfy `on(X)`. Returns the number of faces found.
template <int Dim, ReferenceCell Cell>
std::size_t add_boundary_set(Mesh<Dim, Cell>& mesh, const std::string& name,
                             const std::vector<CellFace>& boundary,
                             const std::type_identity_t<std::function<bool(const Vec<Dim>&)>>& on) {
  auto& set = mesh.face_sets[name];
  set.clear();
  for (const auto& cf : boundary) {
    bool all = true;
    for (Index I : mesh.face_nodes(cf)) all = all && on(mesh.nodes.col(I));
    if (all) set.push_back(cf);
  }
  mesh.node_set_from_faces(name);
  return set.size();
}

}  // namespace meld
