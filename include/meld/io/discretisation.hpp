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
#include <meld/core/line_reader.hpp>
#include <meld/io/atomic_file.hpp>
#include <meld/mesh/mesh.hpp>

#include <filesystem>
#include <fstream>
#include <istream>
#include <optional>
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

/// The longest line read_discretisation accepts: 256 MiB (a set of some 30 million entries).
inline constexpr std::size_t discretisation_max_line = std::size_t{1} << 28;

/// Read a discretisation written by write_discretisation from `in`, named `name` in messages
/// (`size`: its length in bytes where known). Raises meld::Error naming the input and line of the
/// first problem (unknown record, wrong counts, numbers that do not parse, a dimension other than
/// `Dim`), and validates the mesh (Mesh::validate). A count is checked against the bytes left in
/// the input (each node, cell or set entry takes a few) before anything is allocated from it,
/// and a line is at most discretisation_max_line bytes (meld::LineReader).
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
Discretisation<Dim, Cell> read_discretisation(std::istream& in, const std::string& name,
                                              std::optional<std::uintmax_t> size) {
  LineReader reader(in, name, size, discretisation_max_line);
  Discretisation<Dim, Cell> d;
  auto& m = d.mesh;
  std::string line;
  auto fail = [&](auto&&... what) -> void { raise(name, ":", reader.line_number(), ": ", what...); };
  auto next = [&]() -> std::istringstream {
    while (reader.next(line)) {
      const auto p = line.find_first_not_of(" \t\r");
      if (p == std::string::npos || line[p] == '#') continue;
      return std::istringstream(line);
    }
    raise(name, ":", reader.line_number() + 1, ": unexpected end of file");
  };
  auto expect_end = [&](std::istringstream& s) {
    std::string extra;
    if (s >> extra) fail("unexpected '", extra, "' at the end of the line");
  };
  // A count, checked against the input left: `min_bytes` is the least one entry takes, its
  // separator included.
  auto count = [&](std::istringstream& s, const char* what, std::uintmax_t min_bytes) {
    long long k = -1;
    if (!(s >> k) || k < 0) fail("expected a non-negative number of ", what);
    reader.check_count(k, min_bytes, what);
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
    const Index n = count(s, "nodes", 2 * Dim);  // "x y z\n"
    expect_end(s);
    std::vector<double> coords;
    coords.reserve(reader.reservable(n) * Dim);
    for (Index i = 0; i < n; ++i) {
      auto r = next();
      double x[Dim];
      for (int k = 0; k < Dim; ++k)
        if (!(r >> x[k])) fail("node ", i, ": expected ", Dim, " coordinates");
      expect_end(r);
      coords.insert(coords.end(), x, x + Dim);
    }
    m.nodes = Eigen::Map<const PointMatrix<Dim>>(coords.data(), Dim, n);
  }
  {
    auto s = next();
    std::string key;
    if (!(s >> key) || key != "cells") fail("expected 'cells <count>'");
    const Index n = count(s, "cells", 2 * (3 + Cell::num_corners));  // "id fe level c0 .. ck\n"
    expect_end(s);
    const auto reserve = reader.reservable(n);
    m.cells.reserve(reserve);
    m.cell_ids.reserve(reserve);
    d.is_efg.reserve(reserve);
    d.level.reserve(reserve);
    for (Index e = 0; e < n; ++e) {
      auto r = next();
      std::string zone;
      Index id = 0;
      int level = 0;
      if (!(r >> id >> zone >> level)) fail("cell ", e, ": expected 'id zone level corners'");
      if (zone != "fe" && zone != "efg") fail("cell ", e, ": zone must be fe or efg, got '", zone, "'");
      if (level < 0) fail("cell ", e, ": negative refinement level");
      CornerNodes<Cell> corners;
      for (auto& c : corners)
        if (!(r >> c)) fail("cell ", e, ": expected ", Cell::num_corners, " corner node indices");
      expect_end(r);
      m.cells.push_back(corners);
      m.cell_ids.push_back(id);
      d.is_efg.push_back(zone == "efg");
      d.level.push_back(level);
    }
  }
  for (;;) {
    auto s = next();
    std::string key;
    if (!(s >> key)) fail("empty record");
    if (key == "end") break;
    if (key != "node_set" && key != "face_set" && key != "cell_set")
      fail("unknown record '", key, "' (expected node_set, face_set, cell_set or end)");
    std::string set;
    if (!(s >> set)) fail(key, ": expected a name");
    // Entries on the next line: "i " per index, "c f " per face; one line holds them all.
    const std::uintmax_t entry_bytes = key == "face_set" ? 4 : 2;
    const Index k = count(s, "set entries", entry_bytes);
    if (static_cast<std::uintmax_t>(k) > (reader.max_line() + 1) / entry_bytes)
      fail(key, " '", set, "': ", k, " entries do not fit on one line of at most ", reader.max_line(),
           " bytes");
    expect_end(s);
    auto r = next();
    if (key == "face_set") {
      auto& faces = m.face_sets[set];
      faces.resize(static_cast<std::size_t>(k));
      for (auto& f : faces)
        if (!(r >> f.cell >> f.face) || f.cell < 0 || f.cell >= m.num_cells() || f.face < 0 ||
            f.face >= Cell::num_faces)
          fail("face set '", set, "': expected ", k, " valid 'cell face' pairs");
    } else {
      auto& ids = key == "node_set" ? m.node_sets[set] : m.cell_sets[set];
      const Index limit = key == "node_set" ? m.num_nodes() : m.num_cells();
      ids.resize(static_cast<std::size_t>(k));
      for (auto& i : ids)
        if (!(r >> i) || i < 0 || i >= limit)
          fail(key, " '", set, "': expected ", k, " indices below ", limit);
    }
    expect_end(r);
  }
  try {
    m.validate();
  } catch (const Error& e) {
    raise(name, ": ", e.what());
  }
  check_no_hanging_nodes(d, name + ": ");
  return d;
}

/// read_discretisation of the file `path`; its messages name the file.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
Discretisation<Dim, Cell> read_discretisation(const std::filesystem::path& path) {
  auto in = open_for_reading(path, "discretisation file");
  return read_discretisation<Dim, Cell>(in, path.string(), LineReader::file_size(path));
}

}  // namespace io
}  // namespace meld
