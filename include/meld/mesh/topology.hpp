#pragma once
/// @file
/// Mesh topology: boundary faces, face sets selected by geometry.

#include <meld/mesh/mesh.hpp>

#include <algorithm>
#include <array>
#include <functional>
#include <vector>

namespace meld {

/// Every face that belongs to exactly one cell, sorted by (cell, face).
template <int Dim>
std::vector<CellFace> boundary_faces(const Mesh<Dim>& mesh) {
  using Key = std::array<Index, corners_per_face<Dim>>;
  std::vector<std::pair<Key, CellFace>> faces;
  faces.reserve(mesh.cells.size() * faces_per_cell<Dim>);
  for (Index e = 0; e < mesh.num_cells(); ++e)
    for (int f = 0; f < faces_per_cell<Dim>; ++f) {
      Key k;
      const auto fc = face_corners<Dim>(f);
      for (int a = 0; a < corners_per_face<Dim>; ++a)
        k[a] = mesh.cells[static_cast<std::size_t>(e)][static_cast<std::size_t>(fc[a])];
      std::sort(k.begin(), k.end());
      faces.push_back({k, {e, f}});
    }
  std::sort(faces.begin(), faces.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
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

/// Centroid of a cell face.
template <int Dim>
Vec<Dim> face_centroid(const Mesh<Dim>& mesh, const CellFace& cf) {
  Vec<Dim> c = Vec<Dim>::Zero();
  for (int a : face_corners<Dim>(cf.face))
    c += mesh.nodes.col(mesh.cells[static_cast<std::size_t>(cf.cell)][static_cast<std::size_t>(a)]);
  return c / corners_per_face<Dim>;
}

/// Define face set `name` (and the node set of the same name) from the boundary faces whose corner
/// nodes all satisfy `on(X)`. Returns the number of faces found.
template <int Dim>
std::size_t add_boundary_set(Mesh<Dim>& mesh, const std::string& name, const std::vector<CellFace>& boundary,
                             const std::function<bool(const Vec<Dim>&)>& on) {
  auto& set = mesh.face_sets[name];
  set.clear();
  for (const auto& cf : boundary) {
    bool all = true;
    for (int a : face_corners<Dim>(cf.face))
      all = all &&
            on(mesh.nodes.col(mesh.cells[static_cast<std::size_t>(cf.cell)][static_cast<std::size_t>(a)]));
    if (all) set.push_back(cf);
  }
  mesh.node_set_from_faces(name);
  return set.size();
}

}  // namespace meld
