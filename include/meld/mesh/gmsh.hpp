#pragma once
/// @file
/// Reader for Gmsh MSH 4.1 ASCII meshes of one cell type (a meld::ReferenceCell: hexahedra in 3D
/// and quadrangles in 2D by default), read by the cell's Gmsh element type; boundary elements are
/// of the type of the cell's faces. Gmsh's node order of the linear cells is VTK's, meld's.
///
/// Physical groups become named sets: every group gives a node set (the nodes of its elements);
/// a group of boundary dimension (Dim - 1) also gives a face set, its elements matched to cell
/// faces; a group of dimension Dim gives a cell set. Groups without a name are called by their tag.
/// Every error names the file and the line.

#include <meld/core/error.hpp>
#include <meld/core/line_reader.hpp>
#include <meld/mesh/mesh.hpp>
#include <meld/mesh/topology.hpp>

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <istream>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace meld {

namespace detail {

/// Whitespace-separated tokens of a text input, read a line at a time (meld::LineReader: lines of
/// at most 1 MiB), with line numbers for error messages and the bytes left for checking counts.
class GmshLexer {
 public:
  explicit GmshLexer(LineReader& reader) : reader_(reader) {}

  bool at_end() {
    skip_space();
    return pos_ >= line_.size();
  }
  long line() const { return reader_.line_number(); }
  const std::string& file() const { return reader_.name(); }

  /// The next token; a quoted string ends on its line. The view lives until the next call.
  std::string_view token(const char* what) {
    skip_space();
    if (pos_ >= line_.size()) fail("unexpected end of file, expected ", what);
    const std::size_t start = pos_;
    if (line_[pos_] == '"') {
      const auto end = line_.find('"', pos_ + 1);
      if (end == std::string::npos) fail("unterminated string");
      pos_ = end + 1;
      return std::string_view(line_).substr(start + 1, end - start - 1);
    }
    while (pos_ < line_.size() && !is_space(line_[pos_])) ++pos_;
    return std::string_view(line_).substr(start, pos_ - start);
  }
  long long integer(const char* what) {
    const auto t = token(what);
    long long v = 0;
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size())
      fail("expected ", what, " (an integer), found '", std::string(t), "'");
    return v;
  }
  /// integer() that must lie in [lo, hi].
  long long integer(const char* what, long long lo, long long hi) {
    const auto v = integer(what);
    if (v < lo || v > hi) fail("expected ", what, " from ", lo, " to ", hi, ", found ", v);
    return v;
  }
  double real(const char* what) {
    const auto t = token(what);
    double v = 0;
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size())
      fail("expected ", what, " (a number), found '", std::string(t), "'");
    return v;
  }
  void expect(std::string_view word) {
    const auto t = token(std::string(word).c_str());
    if (t != word) fail("expected '", std::string(word), "', found '", std::string(t), "'");
  }
  /// Skip everything up to and including the token `word`.
  void skip_to(std::string_view word) {
    while (!at_end())
      if (token("a section end") == word) return;
    fail("missing '", std::string(word), "'");
  }
  /// Raises meld::Error unless `count` records of at least `min_bytes` each fit in what is left.
  void check_count(long long count, std::uintmax_t min_bytes, const char* what) const {
    reader_.check_count(count, min_bytes, what, line_.size() - pos_);
  }
  /// How many of `count` records to reserve (meld::LineReader::reservable).
  std::size_t reservable(long long count) const { return reader_.reservable(count); }
  template <class... Parts>
  [[noreturn]] void fail(const Parts&... parts) const {
    raise(file(), ":", line(), ": ", parts...);
  }

 private:
  static bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
  void skip_space() {
    for (;;) {
      while (pos_ < line_.size() && is_space(line_[pos_])) ++pos_;
      if (pos_ < line_.size() || !reader_.next(line_)) return;
      pos_ = 0;
    }
  }
  LineReader& reader_;
  std::string line_;
  std::size_t pos_ = 0;
};

/// Number of nodes of a Gmsh element type, or -1 when meld does not know it.
inline int gmsh_nodes_per_element(int type) {
  switch (type) {
    case 1:
      return 2;  // line
    case 2:
      return 3;  // triangle
    case 3:
      return 4;  // quadrangle
    case 4:
      return 4;  // tetrahedron
    case 5:
      return 8;  // hexahedron
    case 6:
      return 6;  // prism
    case 7:
      return 5;  // pyramid
    case 8:
      return 3;  // second-order line
    case 9:
      return 6;  // second-order triangle
    case 10:
      return 9;  // second-order quadrangle
    case 11:
      return 10;  // second-order tetrahedron
    case 12:
      return 27;  // second-order hexahedron
    case 15:
      return 1;  // point
    case 16:
      return 8;  // serendipity quadrangle
    case 17:
      return 20;  // serendipity hexahedron
    default:
      return -1;
  }
}

inline const char* gmsh_type_name(int type) {
  switch (type) {
    case 1:
      return "line";
    case 2:
      return "triangle";
    case 3:
      return "quadrangle";
    case 4:
      return "tetrahedron";
    case 5:
      return "hexahedron";
    case 6:
      return "prism";
    case 7:
      return "pyramid";
    case 15:
      return "point";
    default:
      return "higher-order element";
  }
}

}  // namespace detail

/// Read a Gmsh 4.1 ASCII mesh from `in`, named `file` in messages (`size`: its length in bytes
/// where known), into a `Mesh<Dim, Cell>` and validate it (meld::Mesh::validate). Elements of
/// dimension Dim must be of type `Cell::gmsh_type`; boundary elements in physical groups of
/// dimension Dim - 1 of type `Cell::Face::gmsh_type`. The counts of the $Nodes and $Elements
/// headers are checked against the bytes left before anything is allocated from them.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
Mesh<Dim, Cell> read_gmsh(std::istream& in, const std::string& file, std::optional<std::uintmax_t> size) {
  LineReader reader(in, file, size);
  detail::GmshLexer lex(reader);

  constexpr int cell_type = Cell::gmsh_type, face_type = Cell::Face::gmsh_type;
  const char* const cell_noun = detail::gmsh_type_name(cell_type);
  std::map<std::pair<int, int>, std::string> physical_names;         // (dim, tag) -> name
  std::map<std::pair<int, int>, std::vector<int>> entity_physicals;  // (dim, entity) -> tags
  std::unordered_map<long long, Index> node_index;                   // Gmsh tag -> index
  std::vector<double> coords;
  struct Element {
    int dim, type;
    long line;
    long long tag;
    std::vector<Index> nodes;
    std::vector<int> physicals;
  };
  std::vector<Element> elements;
  bool have_format = false, have_nodes = false, have_elements = false;

  while (!lex.at_end()) {
    const std::string section(lex.token("a section name"));
    if (section == "$MeshFormat") {
      const long format_line = lex.line();
      const double version = lex.real("the format version");
      const long long file_type = lex.integer("the file type");
      lex.integer("the data size");
      if (version < 4.1 - 1e-9 || version >= 5.0)
        raise(file, ":", format_line, ": MSH format ", version, " is not supported (need 4.1)");
      if (file_type != 0)
        raise(file, ":", format_line, ": binary MSH files are not supported, save as ASCII");
      lex.expect("$EndMeshFormat");
      have_format = true;
    } else if (section == "$PhysicalNames") {
      const auto n = lex.integer("the number of physical names");
      for (long long i = 0; i < n; ++i) {
        const int d = static_cast<int>(lex.integer("a physical dimension"));
        const int t = static_cast<int>(lex.integer("a physical tag"));
        physical_names[{d, t}] = std::string(lex.token("a physical name"));
      }
      lex.expect("$EndPhysicalNames");
    } else if (section == "$Entities") {
      long long count[4];
      for (auto& c : count) c = lex.integer("an entity count");
      for (int d = 0; d < 4; ++d)
        for (long long i = 0; i < count[d]; ++i) {
          const int tag = static_cast<int>(lex.integer("an entity tag"));
          for (int k = 0; k < (d == 0 ? 3 : 6); ++k) lex.real("an entity bounding coordinate");
          const auto np = lex.integer("the number of physical tags");
          auto& ph = entity_physicals[{d, tag}];
          for (long long p = 0; p < np; ++p) ph.push_back(static_cast<int>(lex.integer("a physical tag")));
          if (d > 0) {
            const auto nb = lex.integer("the number of bounding entities");
            for (long long b = 0; b < nb; ++b) lex.integer("a bounding entity tag");
          }
        }
      lex.expect("$EndEntities");
    } else if (section == "$Nodes") {
      const auto blocks = lex.integer("the number of node blocks");
      const auto total = lex.integer("the number of nodes");
      lex.integer("the minimum node tag");
      lex.integer("the maximum node tag");
      // A node is at least its tag and three coordinates: "1\n0 0 0\n".
      lex.check_count(total, 8, "nodes");
      coords.reserve(lex.reservable(total) * Dim);
      for (long long b = 0; b < blocks; ++b) {
        lex.integer("an entity dimension");
        lex.integer("an entity tag");
        const auto parametric = lex.integer("the parametric flag");
        const auto n = lex.integer("the number of nodes in the block");
        lex.check_count(n, 8, "nodes");
        std::vector<long long> tags;
        tags.reserve(lex.reservable(n));
        for (long long i = 0; i < n; ++i) {
          const auto t = lex.integer("a node tag");
          const Index idx = static_cast<Index>(node_index.size());
          if (!node_index.emplace(t, idx).second) lex.fail("node tag ", t, " appears twice");
          tags.push_back(t);
        }
        for (long long i = 0; i < n; ++i) {
          double x[3];
          for (double& v : x) v = lex.real("a node coordinate");
          if (parametric) {
            // Parametric coordinates follow; their number depends on the entity, which Gmsh writes
            // only with the 'SaveParametric' option. meld does not need them.
            lex.fail("parametric node coordinates are not supported (save without SaveParametric)");
          }
          if constexpr (Dim == 2) {
            if (x[2] != 0.0)
              lex.fail("node ", tags[static_cast<std::size_t>(i)], " has z = ", x[2], " in a 2D mesh");
          }
          for (int k = 0; k < Dim; ++k) coords.push_back(x[k]);
        }
      }
      if (static_cast<long long>(node_index.size()) != total)
        lex.fail("the $Nodes header announced ", total, " nodes, the blocks hold ", node_index.size());
      lex.expect("$EndNodes");
      have_nodes = true;
    } else if (section == "$Elements") {
      if (!have_nodes) lex.fail("$Elements before $Nodes");
      const auto blocks = lex.integer("the number of element blocks");
      lex.integer("the number of elements");
      lex.integer("the minimum element tag");
      lex.integer("the maximum element tag");
      for (long long b = 0; b < blocks; ++b) {
        const int d = static_cast<int>(lex.integer("an entity dimension"));
        const int entity = static_cast<int>(lex.integer("an entity tag"));
        const int type = static_cast<int>(lex.integer("an element type"));
        const auto n = lex.integer("the number of elements in the block");
        const int nn = detail::gmsh_nodes_per_element(type);
        if (nn < 0) lex.fail("unknown Gmsh element type ", type);
        const auto it = entity_physicals.find({d, entity});
        const std::vector<int> physicals = it == entity_physicals.end() ? std::vector<int>{} : it->second;
        for (long long i = 0; i < n; ++i) {
          Element el{d, type, 0, 0, {}, physicals};
          el.tag = lex.integer("an element tag");
          el.line = lex.line();
          el.nodes.resize(static_cast<std::size_t>(nn));
          for (auto& id : el.nodes) {
            const auto t = lex.integer("a node tag");
            const auto f = node_index.find(t);
            if (f == node_index.end())
              lex.fail("element ", el.tag, " refers to node ", t, ", which is not defined");
            id = f->second;
          }
          if (d == Dim && type != cell_type)
            lex.fail("element ", el.tag, " is a ", detail::gmsh_type_name(type), "; this mesh reads ",
                     Cell::name, " cells (Gmsh ", cell_noun, ", type ", cell_type, ") only");
          elements.push_back(std::move(el));
        }
      }
      lex.expect("$EndElements");
      have_elements = true;
    } else if (!section.empty() && section[0] == '$') {
      lex.skip_to("$End" + section.substr(1));
    } else {
      lex.fail("expected a section such as $Nodes, found '", section, "'");
    }
  }
  if (!have_format) raise(file, ": not a Gmsh file (no $MeshFormat section)");
  if (!have_nodes || !have_elements) raise(file, ": no $Nodes or $Elements section");

  Mesh<Dim, Cell> mesh;
  const auto n_nodes = static_cast<Index>(coords.size() / Dim);
  mesh.nodes = Eigen::Map<const PointMatrix<Dim>>(coords.data(), Dim, n_nodes);
  auto group_name = [&](int d, int tag) {
    const auto f = physical_names.find({d, tag});
    return f != physical_names.end() ? f->second : std::to_string(tag);
  };
  // Cells first, so boundary elements can be matched to their faces.
  std::vector<long> cell_lines;
  for (const auto& el : elements)
    if (el.dim == Dim) {
      CornerNodes<Cell> c;
      if (el.nodes.size() != c.size())
        raise(file, ":", el.line, ": element ", el.tag, " has ", el.nodes.size(), " nodes, a ", Cell::name,
              " cell has ", c.size());
      std::copy(el.nodes.begin(), el.nodes.end(), c.begin());
      for (int p : el.physicals) mesh.cell_sets[group_name(Dim, p)].push_back(mesh.num_cells());
      mesh.cells.push_back(c);
      mesh.cell_ids.push_back(static_cast<Index>(el.tag));
      cell_lines.push_back(el.line);
    }
  if (mesh.cells.empty())
    raise(file, ": no ", Cell::name, " cells (Gmsh ", cell_noun, ", type ", cell_type, ") found (is this a ",
          Dim, "D mesh?)");

  // A boundary element is the face of the lowest cell that has its nodes.
  const auto faces = sorted_cell_faces(mesh);
  auto face_of = [&](const FaceKey<Cell>& k) {
    const auto f =
        std::lower_bound(faces.begin(), faces.end(), k,
                         [](const auto& entry, const FaceKey<Cell>& key) { return entry.first < key; });
    return f != faces.end() && f->first == k ? f->second : CellFace{-1, -1};
  };
  std::map<std::string, std::vector<Index>> node_sets;
  for (const auto& el : elements) {
    for (int p : el.physicals) {
      auto& ns = node_sets[group_name(el.dim, p)];
      ns.insert(ns.end(), el.nodes.begin(), el.nodes.end());
    }
    if (el.dim != Dim - 1 || el.physicals.empty()) continue;
    if (el.type != face_type)
      raise(file, ":", el.line, ": boundary element ", el.tag, " is a ", detail::gmsh_type_name(el.type),
            "; face sets need ", detail::gmsh_type_name(face_type), "s");
    FaceKey<Cell> k;
    std::copy(el.nodes.begin(), el.nodes.end(), k.begin());
    std::sort(k.begin(), k.end());
    const CellFace f = face_of(k);
    if (f.cell < 0)
      raise(file, ":", el.line, ": boundary element ", el.tag, " (physical group '",
            group_name(el.dim, el.physicals.front()), "') is not a face of any ", cell_noun);
    for (int p : el.physicals) mesh.face_sets[group_name(el.dim, p)].push_back(f);
  }
  for (auto& [name, ids] : node_sets) {
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    mesh.node_sets[name] = std::move(ids);
  }
  for (auto& [name, fs] : mesh.face_sets) {
    std::sort(fs.begin(), fs.end());
    fs.erase(std::unique(fs.begin(), fs.end()), fs.end());
  }
  try {
    mesh.validate();
  } catch (const Error& e) {
    raise(file, ": ", e.what());
  }
  return mesh;
}

/// read_gmsh of the file `path`; its messages name the file.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
Mesh<Dim, Cell> read_gmsh(const std::filesystem::path& path) {
  auto in = open_for_reading(path, "Gmsh file");
  return read_gmsh<Dim, Cell>(in, path.string(), LineReader::file_size(path));
}

}  // namespace meld
