#pragma once
/// @file
/// A hybrid discretisation (mesh with its named sets, the zone and refinement level of every
/// cell) as a text file, so that an adaptive stage can be saved and re-used as a fixed starting
/// discretisation (DESIGN.md section 1; the seed's comparison of adaptive and fixed runs).
///
/// Format (version 1), one record per line, `#` starts a comment line:
/// @code
/// meld-discretisation 1
/// dim 3
/// nodes <n>                      then n lines: x y [z]
/// cells <m>                      then m lines: id zone level c0 .. c(k - 1)   (zone: fe | efg)
/// node_set <name> <k>            then one line of k node indices
/// face_set <name> <k>            then one line of k pairs: cell face
/// cell_set <name> <k>            then one line of k cell indices
/// end
/// @endcode
/// with `k` the corners of the mesh's cell type (4 for quad4, 8 for hex8), which the file does not
/// name: the reader is told it (`read_discretisation<Dim, Cell>`). Coordinates are written with 17
/// significant digits, so a round trip is exact.

#include <meld/adapt/refinement.hpp>
#include <meld/core/error.hpp>
#include <meld/io/atomic_file.hpp>
#include <meld/mesh/mesh.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace meld {

/// A mesh with the zone (1: EFG background cell, 0: FE element) and refinement level of each cell.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
struct Discretisation {
  Mesh<Dim, Cell> mesh;
  std::vector<char> is_efg;
  std::vector<int> level;
};

/// Raises meld::Error when an FE element of `d` has a hanging node: a node of the mesh strictly
/// inside one of its edges or faces (meld::elements_with_hanging_nodes). The FE field is not
/// continuous there, and a solver would run on and give a wrong answer (issue 17: refined EFG cells
/// relabelled FE gave 2.5 times the reaction). `where` prefixes the message. A cell type that is
/// not a TensorProductCell has no refinement, and so no check.
template <int Dim, ReferenceCell Cell>
void check_no_hanging_nodes(const Discretisation<Dim, Cell>& d, const std::string& where) {
  if constexpr (TensorProductCell<Cell>) {
    if (d.is_efg.size() != static_cast<std::size_t>(d.mesh.num_cells()))
      return;  // the caller's size check says so
    const std::vector<Index> bad = elements_with_hanging_nodes(d.mesh, d.is_efg);
    if (bad.empty()) return;
    std::string ids;
    const std::size_t shown = std::min<std::size_t>(bad.size(), 20);
    for (std::size_t i = 0; i < shown; ++i) ids += (i ? ", " : "") + std::to_string(d.mesh.cell_id(bad[i]));
    if (shown < bad.size()) ids += meld::detail::cat(" and ", bad.size() - shown, " more");
    raise(
        where, bad.size() == 1 ? "FE element " : "FE elements ", ids, bad.size() == 1 ? " has" : " have",
        " hanging nodes (a node of the mesh inside one of their edges or faces): the neighbours of a refined",
        " EFG cell must be EFG cells (meld::refine_cells converts them)");
  }
}

namespace io {

/// Write `d` to `path` (temporary name, then rename). Raises meld::Error if a set name contains
/// white space or the sizes disagree.
template <int Dim, ReferenceCell Cell>
void write_discretisation(const std::filesystem::path& path, const Discretisation<Dim, Cell>& d) {
  const auto& m = d.mesh;
  if (d.is_efg.size() != m.cells.size() || d.level.size() != m.cells.size())
    raise("write_discretisation: one zone flag and one level per cell expected");
  auto check_name = [](const std::string& n) {
    if (n.empty() || n.find_first_of(" \t\r\n") != std::string::npos)
      raise("write_discretisation: set name '", n, "' must be a single word");
  };
  AtomicFile f(path);
  auto& os = f.stream();
  os.precision(17);
  os << "meld-discretisation 1\ndim " << Dim << "\nnodes " << m.num_nodes() << '\n';
  for (Index i = 0; i < m.num_nodes(); ++i) {
    for (int k = 0; k < Dim; ++k) os << (k ? " " : "") << m.nodes(k, i);
    os << '\n';
  }
  os << "cells " << m.num_cells() << '\n';
  for (Index e = 0; e < m.num_cells(); ++e) {
    os << m.cell_id(e) << ' ' << (d.is_efg[static_cast<std::size_t>(e)] ? "efg" : "fe") << ' '
       << d.level[static_cast<std::size_t>(e)];
    for (Index I : m.cells[static_cast<std::size_t>(e)]) os << ' ' << I;
    os << '\n';
  }
  for (const auto& [name, ids] : m.node_sets) {
    check_name(name);
    os << "node_set " << name << ' ' << ids.size() << '\n';
    for (std::size_t i = 0; i < ids.size(); ++i) os << (i ? " " : "") << ids[i];
    os << '\n';
  }
  for (const auto& [name, faces] : m.face_sets) {
    check_name(name);
    os << "face_set " << name << ' ' << faces.size() << '\n';
    for (std::size_t i = 0; i < faces.size(); ++i)
      os << (i ? " " : "") << faces[i].cell << ' ' << faces[i].face;
    os << '\n';
  }
  for (const auto& [name, ids] : m.cell_sets) {
    check_name(name);
    os << "cell_set " << name << ' ' << ids.size() << '\n';
    for (std::size_t i = 0; i < ids.size(); ++i) os << (i ? " " : "") << ids[i];
    os << '\n';
  }
  os << "end\n";
  f.commit();
}

/// Read a discretisation written by write_discretisation. Raises meld::Error naming the file and
/// line of the first problem (unknown record, wrong counts, numbers that do not parse, a
/// dimension other than `Dim`), and validates the mesh (Mesh::validate).
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
Discretisation<Dim, Cell> read_discretisation(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) raise("cannot open discretisation file '", path.string(), "'");
  Discretisation<Dim, Cell> d;
  auto& m = d.mesh;
  std::string line;
  long number = 0;
  auto fail = [&](auto&&... what) -> void { raise(path.string(), ":", number, ": ", what...); };
  auto next = [&]() -> std::istringstream {
    while (std::getline(in, line)) {
      ++number;
      const auto p = line.find_first_not_of(" \t\r");
      if (p == std::string::npos || line[p] == '#') continue;
      return std::istringstream(line);
    }
    ++number;
    fail("unexpected end of file");
    return {};
  };
  auto expect_end = [&](std::istringstream& s) {
    std::string extra;
    if (s >> extra) fail("unexpected '", extra, "' at the end of the line");
  };
  auto count = [&](std::istringstream& s, const char* what) {
    long long k = -1;
    if (!(s >> k) || k < 0) fail("expected a non-negative ", what, " count");
    return static_cast<Index>(k);
  };
  {
    auto s = next();
    std::string magic;
    int version = 0;
    if (!(s >> magic >> version) || magic != "meld-discretisation")
      fail("not a meld discretisation file (expected 'meld-discretisation 1')");
    if (version != 1) fail("unsupported version ", version, " (this reader knows version 1)");
  }
  {
    auto s = next();
    std::string key;
    int dim = 0;
    if (!(s >> key >> dim) || key != "dim") fail("expected 'dim <2|3>'");
    if (dim != Dim) fail("the file holds a ", dim, "D discretisation, a ", Dim, "D one was expected");
  }
  {
    auto s = next();
    std::string key;
    if (!(s >> key) || key != "nodes") fail("expected 'nodes <count>'");
    const Index n = count(s, "node");
    m.nodes.resize(Dim, n);
    for (Index i = 0; i < n; ++i) {
      auto r = next();
      for (int k = 0; k < Dim; ++k)
        if (!(r >> m.nodes(k, i))) fail("node ", i, ": expected ", Dim, " coordinates");
      expect_end(r);
    }
  }
  {
    auto s = next();
    std::string key;
    if (!(s >> key) || key != "cells") fail("expected 'cells <count>'");
    const Index n = count(s, "cell");
    m.cells.resize(static_cast<std::size_t>(n));
    m.cell_ids.resize(static_cast<std::size_t>(n));
    d.is_efg.resize(static_cast<std::size_t>(n));
    d.level.resize(static_cast<std::size_t>(n));
    for (Index e = 0; e < n; ++e) {
      auto r = next();
      std::string zone;
      const auto ue = static_cast<std::size_t>(e);
      if (!(r >> m.cell_ids[ue] >> zone >> d.level[ue]))
        fail("cell ", e, ": expected 'id zone level corners'");
      if (zone != "fe" && zone != "efg") fail("cell ", e, ": zone must be fe or efg, got '", zone, "'");
      if (d.level[ue] < 0) fail("cell ", e, ": negative refinement level");
      d.is_efg[ue] = zone == "efg";
      for (auto& c : m.cells[ue])
        if (!(r >> c)) fail("cell ", e, ": expected ", Cell::num_corners, " corner node indices");
      expect_end(r);
    }
  }
  for (;;) {
    auto s = next();
    std::string key, name;
    if (!(s >> key)) fail("empty record");
    if (key == "end") break;
    if (key != "node_set" && key != "face_set" && key != "cell_set")
      fail("unknown record '", key, "' (expected node_set, face_set, cell_set or end)");
    if (!(s >> name)) fail(key, ": expected a name");
    const Index k = count(s, "entry");
    expect_end(s);
    auto r = next();
    if (key == "face_set") {
      auto& faces = m.face_sets[name];
      faces.resize(static_cast<std::size_t>(k));
      for (auto& f : faces)
        if (!(r >> f.cell >> f.face) || f.cell < 0 || f.cell >= m.num_cells() || f.face < 0 ||
            f.face >= Cell::num_faces)
          fail("face set '", name, "': expected ", k, " valid 'cell face' pairs");
    } else {
      auto& ids = key == "node_set" ? m.node_sets[name] : m.cell_sets[name];
      const Index limit = key == "node_set" ? m.num_nodes() : m.num_cells();
      ids.resize(static_cast<std::size_t>(k));
      for (auto& i : ids)
        if (!(r >> i) || i < 0 || i >= limit)
          fail(key, " '", name, "': expected ", k, " indices below ", limit);
    }
    expect_end(r);
  }
  try {
    m.validate();
  } catch (const Error& e) {
    raise(path.string(), ": ", e.what());
  }
  check_no_hanging_nodes(d, path.string() + ": ");
  return d;
}

}  // namespace io
}  // namespace meld
