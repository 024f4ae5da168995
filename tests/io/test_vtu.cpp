// io/vtu.hpp read back by two readers that share nothing with the writer: a strict XML parser
// written here (every element closed by its own name, attributes quoted and not repeated, one root)
// with the arrays parsed from the text, and VTK's own reader, run through tests/io/read_vtu.py
// when a Python with VTK is installed (python3-vtk9 on Debian).

#include <meld/core/types.hpp>
#include <meld/io/vtu.hpp>

#include <doctest/doctest.h>

#include <sys/wait.h>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace fs = std::filesystem;

namespace {

// --- a strict, small XML parser -----------------------------------------------------------------

struct XmlElement {
  std::string name;
  std::map<std::string, std::string> attributes;
  std::string text;  // the character data directly inside this element
  std::vector<XmlElement> children;

  std::vector<const XmlElement*> all(std::string_view child_name) const {
    std::vector<const XmlElement*> found;
    for (const auto& c : children)
      if (c.name == child_name) found.push_back(&c);
    return found;
  }
  // The one child of that name (an error if there is none or more than one).
  const XmlElement& only(std::string_view child_name) const {
    const auto found = all(child_name);
    if (found.size() != 1)
      throw std::runtime_error("<" + name + "> has " + std::to_string(found.size()) + " <" +
                               std::string(child_name) + ">, expected one");
    return *found.front();
  }
  const std::string& attribute(const std::string& key) const {
    const auto it = attributes.find(key);
    if (it == attributes.end()) throw std::runtime_error("<" + name + "> has no attribute " + key);
    return it->second;
  }
};

// Parses a document: an optional <?xml ...?> prolog and one root element. Throws std::runtime_error
// naming the offset of the first violation. Entities are refused: the writer never needs one.
class XmlParser {
 public:
  explicit XmlParser(std::string text) : s_(std::move(text)) {}

  XmlElement document() {
    skip_space();
    if (at("<?xml")) {
      const auto end = s_.find("?>", pos_);
      if (end == std::string::npos) fail("unterminated <?xml ... ?>");
      pos_ = end + 2;
    }
    skip_space();
    XmlElement root = element();
    skip_space();
    if (pos_ != s_.size()) fail("content after the root element");
    return root;
  }

 private:
  XmlElement element() {
    expect('<');
    XmlElement e;
    e.name = name();
    for (;;) {
      const bool spaced = skip_space();
      if (at("/>")) {
        pos_ += 2;
        return e;
      }
      if (at(">")) {
        ++pos_;
        break;
      }
      if (!spaced) fail("no space before an attribute of <" + e.name + ">");
      const std::string key = name();
      skip_space();
      expect('=');
      skip_space();
      expect('"');
      const auto end = s_.find('"', pos_);
      if (end == std::string::npos) fail("unterminated attribute value");
      std::string value = s_.substr(pos_, end - pos_);
      plain(value);
      pos_ = end + 1;
      if (!e.attributes.emplace(key, std::move(value)).second) fail("attribute " + key + " repeated");
    }
    for (;;) {
      const auto lt = s_.find('<', pos_);
      if (lt == std::string::npos) fail("<" + e.name + "> is never closed");
      std::string chunk = s_.substr(pos_, lt - pos_);
      plain(chunk);
      e.text += chunk;
      pos_ = lt;
      if (at("</")) {
        pos_ += 2;
        const std::string closing = name();
        if (closing != e.name) fail("</" + closing + "> closes <" + e.name + ">");
        skip_space();
        expect('>');
        return e;
      }
      e.children.push_back(element());
    }
  }

  std::string name() {
    const auto start = pos_;
    auto first = [](char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '_' || c == ':'; };
    auto rest = [&](char c) {
      return first(c) || std::isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '.';
    };
    if (pos_ < s_.size() && first(s_[pos_]))
      while (pos_ < s_.size() && rest(s_[pos_])) ++pos_;
    if (pos_ == start) fail("expected a name");
    return s_.substr(start, pos_ - start);
  }
  void plain(const std::string& text) const {
    if (text.find_first_of("<&") != std::string::npos) fail("'<' or '&' in text or an attribute value");
  }
  bool skip_space() {
    const auto start = pos_;
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    return pos_ > start;
  }
  bool at(std::string_view token) const { return std::string_view(s_).substr(pos_).starts_with(token); }
  void expect(char c) {
    if (pos_ >= s_.size() || s_[pos_] != c) fail(std::string("expected '") + c + "'");
    ++pos_;
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error("XML offset " + std::to_string(pos_) + ": " + what);
  }

  std::string s_;
  std::size_t pos_ = 0;
};

XmlElement parse_xml_file(const fs::path& path) {
  std::ifstream in(path);
  REQUIRE(in);
  std::stringstream ss;
  ss << in.rdbuf();
  return XmlParser(ss.str()).document();
}

// Every whitespace-separated token of `text` read as a T; an error if any token is not one.
template <class T>
std::vector<T> numbers(const std::string& text) {
  std::istringstream is(text);
  std::vector<T> v;
  T x;
  while (is >> x) v.push_back(x);
  if (!is.eof()) throw std::runtime_error("not a number in '" + text.substr(0, 80) + "'");
  return v;
}

// --- what was written -----------------------------------------------------------------------------

struct Field {
  int components = 0;
  std::vector<double> values;  // tuple after tuple
};

struct Written {
  double time = 0.0;
  std::string file;
  std::vector<double> coordinates;  // x y z per point
  std::vector<std::vector<long long>> cells;
  int vtk_type = 0;
  std::map<std::string, Field> point_data, cell_data;
};

Field to_field(const Eigen::MatrixXd& m) {
  Field f{static_cast<int>(m.rows()), {}};
  for (Eigen::Index j = 0; j < m.cols(); ++j)
    for (Eigen::Index i = 0; i < m.rows(); ++i) f.values.push_back(m(i, j));
  return f;
}

// The corners of a mesh's cell, in VTK order: quad4 in 2D, hex8 in 3D.
template <int Dim>
using Corners = std::array<meld::Index, Dim == 3 ? 8 : 4>;

// VTK's own ids of these cells (vtkCellType.h): VTK_QUAD and VTK_HEXAHEDRON.
template <int Dim>
constexpr int vtk_cell_type = Dim == 3 ? 12 : 9;

// A structured block of `div` cells (quad4 in 2D, hex8 in 3D) with a 1- and a 3-component field on
// the points and on the cells, written to dir/file. Values such as 1/7 need all the digits the
// writer keeps.
template <int Dim>
Written write_block(const fs::path& dir, const std::string& file, const std::array<int, Dim>& div) {
  std::array<int, 3> n{1, 1, 1};
  for (int k = 0; k < Dim; ++k) n[static_cast<std::size_t>(k)] = div[static_cast<std::size_t>(k)] + 1;
  const int num_points = n[0] * n[1] * n[2];
  auto id = [&](int i, int j, int k) { return i + n[0] * (j + n[1] * k); };
  meld::PointMatrix<Dim> X(Dim, num_points);
  for (int k = 0; k < n[2]; ++k)
    for (int j = 0; j < n[1]; ++j)
      for (int i = 0; i < n[0]; ++i) {
        const Eigen::Vector3d x(0.5 * i + 0.01 * j, 0.25 * j - 1.0 / 3.0, 0.125 * k + 0.001 * i);
        X.col(id(i, j, k)) = x.head<Dim>();
      }
  std::vector<Corners<Dim>> cells;
  const int layers = Dim == 3 ? n[2] - 1 : 1;
  for (int k = 0; k < layers; ++k)
    for (int j = 0; j + 1 < n[1]; ++j)
      for (int i = 0; i + 1 < n[0]; ++i) {
        // The bottom face counter-clockwise, then (hex8) the top face above it.
        const std::array<int, 4> face{id(i, j, k), id(i + 1, j, k), id(i + 1, j + 1, k), id(i, j + 1, k)};
        Corners<Dim> c{};
        for (std::size_t a = 0; a < c.size(); ++a) c[a] = face[a % 4] + (a < 4 ? 0 : n[0] * n[1]);
        cells.push_back(c);
      }
  const auto nc = static_cast<Eigen::Index>(cells.size());
  Eigen::MatrixXd temperature(1, num_points), displacement(3, num_points), level(1, nc), stress(3, nc);
  for (int p = 0; p < num_points; ++p) {
    temperature(0, p) = 1.0 / (7.0 + p);
    displacement.col(p) << 1e-3 * p, -2.5e-4 * p * p, (p % 2 ? 1.0 : -1.0) * std::sqrt(p + 2.0);
  }
  for (Eigen::Index e = 0; e < nc; ++e) {
    level(0, e) = static_cast<double>(e % 3);
    stress.col(e) << 100.0 + e / 3.0, -50.0 * e, 0.0;
  }
  const std::vector<meld::io::VtuField> point_data{{"temperature", temperature},
                                                   {"displacement", displacement}};
  const std::vector<meld::io::VtuField> cell_data{{"level", level}, {"stress", stress}};
  meld::io::write_vtu<Dim>(dir / file, X, cells, point_data, cell_data);

  Written w;
  w.file = file;
  w.vtk_type = vtk_cell_type<Dim>;
  for (int p = 0; p < num_points; ++p)
    for (int k = 0; k < 3; ++k) w.coordinates.push_back(k < Dim ? X(k, p) : 0.0);
  for (const auto& c : cells) w.cells.emplace_back(c.begin(), c.end());
  for (const auto& f : point_data) w.point_data[f.name] = to_field(f.values);
  for (const auto& f : cell_data) w.cell_data[f.name] = to_field(f.values);
  return w;
}

// The writer keeps 10 significant digits.
void check_values(const std::vector<double>& read, const std::vector<double>& written,
                  const std::string& what) {
  INFO(what);
  REQUIRE(read.size() == written.size());
  for (std::size_t i = 0; i < read.size(); ++i) {
    INFO("value ", i);
    CHECK(std::abs(read[i] - written[i]) <= 1e-9 * std::abs(written[i]));
  }
}

// --- reader 1: the XML text -------------------------------------------------------------------------

std::vector<double> data_array(const XmlElement& a, const std::string& type, int components,
                               std::size_t tuples) {
  CHECK(a.attribute("type") == type);
  CHECK(a.attribute("format") == "ascii");
  CHECK(std::stoi(a.attribute("NumberOfComponents")) == components);
  const auto v = numbers<double>(a.text);
  CHECK(v.size() == tuples * static_cast<std::size_t>(components));
  return v;
}

void check_xml(const fs::path& path, const Written& w) {
  INFO(path.string());
  const XmlElement root = parse_xml_file(path);
  CHECK(root.name == "VTKFile");
  CHECK(root.attribute("type") == "UnstructuredGrid");
  const auto& piece = root.only("UnstructuredGrid").only("Piece");
  const std::size_t n = w.coordinates.size() / 3, nc = w.cells.size();
  CHECK(std::stoul(piece.attribute("NumberOfPoints")) == n);
  CHECK(std::stoul(piece.attribute("NumberOfCells")) == nc);

  check_values(data_array(piece.only("Points").only("DataArray"), "Float64", 3, n), w.coordinates, "points");

  std::map<std::string, const XmlElement*> cell_arrays;
  for (const auto* a : piece.only("Cells").all("DataArray")) cell_arrays[a->attribute("Name")] = a;
  REQUIRE(cell_arrays.size() == 3);
  std::vector<long long> connectivity, offsets;
  for (const auto& c : w.cells) {
    connectivity.insert(connectivity.end(), c.begin(), c.end());
    offsets.push_back(static_cast<long long>(connectivity.size()));
  }
  CHECK(cell_arrays.at("connectivity")->attribute("type") == "Int64");
  CHECK(numbers<long long>(cell_arrays.at("connectivity")->text) == connectivity);
  CHECK(cell_arrays.at("offsets")->attribute("type") == "Int64");
  CHECK(numbers<long long>(cell_arrays.at("offsets")->text) == offsets);
  CHECK(cell_arrays.at("types")->attribute("type") == "UInt8");
  CHECK(numbers<int>(cell_arrays.at("types")->text) == std::vector<int>(nc, w.vtk_type));

  auto check_data = [&](const XmlElement& data, const std::map<std::string, Field>& fields,
                        std::size_t count) {
    const auto arrays = data.all("DataArray");
    CHECK(arrays.size() == fields.size());
    for (const auto* a : arrays) {
      const auto& f = fields.at(a->attribute("Name"));
      check_values(data_array(*a, "Float64", f.components, count), f.values, a->attribute("Name"));
    }
  };
  check_data(piece.only("PointData"), w.point_data, n);
  check_data(piece.only("CellData"), w.cell_data, nc);
}

void check_pvd_xml(const fs::path& path, const std::vector<Written>& series) {
  const XmlElement root = parse_xml_file(path);
  CHECK(root.name == "VTKFile");
  CHECK(root.attribute("type") == "Collection");
  const auto sets = root.only("Collection").all("DataSet");
  REQUIRE(sets.size() == series.size());
  for (std::size_t s = 0; s < sets.size(); ++s) {
    CHECK(std::stod(sets[s]->attribute("timestep")) == doctest::Approx(series[s].time).epsilon(1e-15));
    CHECK(sets[s]->attribute("file") == series[s].file);
    CHECK(sets[s]->children.empty());
  }
}

// --- reader 2: VTK ----------------------------------------------------------------------------------

struct VtkRead {
  double time = 0.0;
  std::string file;
  std::size_t points = 0, cells = 0;
  std::vector<double> coordinates;
  std::vector<int> types;
  std::vector<std::vector<long long>> cell_ids;
  std::map<std::string, Field> point_data, cell_data;
};

// Runs read_vtu.py on `pvd` with the first interpreter that has VTK, or returns nothing when none
// has. Besides `python3` on PATH it tries /usr/bin/python3, where Debian's python3-vtk9 lives and
// which a pyenv or venv python3 earlier on PATH hides; MELD_TEST_PYTHON names another one.
std::optional<std::string> run_vtk_reader(const fs::path& pvd) {
  const fs::path script = fs::path(__FILE__).parent_path() / "read_vtu.py";
  REQUIRE(fs::exists(script));
  std::vector<std::string> pythons{"python3", "/usr/bin/python3"};
  if (const char* p = std::getenv("MELD_TEST_PYTHON")) pythons.insert(pythons.begin(), p);
  for (const auto& python : pythons) {
    for (const auto& word : {python, script.string(), pvd.string()})
      REQUIRE(word.find('\'') == std::string::npos);
    const std::string command = "'" + python + "' '" + script.string() + "' '" + pvd.string() + "' 2>&1";
    FILE* pipe = popen(command.c_str(), "r");
    REQUIRE(pipe != nullptr);
    std::string out;
    char buffer[4096];
    for (std::size_t got; (got = std::fread(buffer, 1, sizeof buffer, pipe)) > 0;) out.append(buffer, got);
    const int status = pclose(pipe);
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    if (code == 0) {
      MESSAGE("VTK reader: ", python);
      return out;
    }
    // 3: this interpreter has no VTK; 127: no such interpreter.
    if (code != 3 && code != 127) FAIL("read_vtu.py with ", python, " failed (", code, "):\n", out);
  }
  return std::nullopt;
}

std::vector<VtkRead> parse_vtk_output(const std::string& out) {
  std::vector<VtkRead> sets;
  std::istringstream lines(out);
  for (std::string line; std::getline(lines, line);) {
    std::istringstream is(line);
    std::string tag;
    is >> tag;
    if (tag == "dataset") {
      sets.emplace_back();
      is >> sets.back().time >> sets.back().file;
      continue;
    }
    REQUIRE_MESSAGE(!sets.empty(), "unexpected line from read_vtu.py: ", line);
    auto& d = sets.back();
    if (tag == "size") {
      is >> d.points >> d.cells;
    } else if (tag == "point") {
      for (double x; is >> x;) d.coordinates.push_back(x);
    } else if (tag == "cell") {
      int type = 0;
      is >> type;
      d.types.push_back(type);
      d.cell_ids.emplace_back();
      for (long long i; is >> i;) d.cell_ids.back().push_back(i);
    } else if (tag == "pointdata" || tag == "celldata") {
      std::string name;
      Field f;
      is >> name >> f.components;
      for (double x; is >> x;) f.values.push_back(x);
      (tag == "pointdata" ? d.point_data : d.cell_data)[name] = f;
    } else {
      FAIL("unexpected line from read_vtu.py: ", line);
    }
    CHECK_MESSAGE(is.eof(), "unparsed rest of: ", line);
  }
  return sets;
}

void check_vtk(const VtkRead& d, const Written& w) {
  INFO(w.file);
  CHECK(d.time == doctest::Approx(w.time).epsilon(1e-15));
  CHECK(d.file == w.file);
  CHECK(d.points == w.coordinates.size() / 3);
  CHECK(d.cells == w.cells.size());
  check_values(d.coordinates, w.coordinates, "points");
  CHECK(d.cell_ids == w.cells);
  CHECK(d.types == std::vector<int>(w.cells.size(), w.vtk_type));
  auto check_data = [](const std::map<std::string, Field>& read,
                       const std::map<std::string, Field>& written) {
    CHECK(read.size() == written.size());
    for (const auto& [name, f] : written) {
      INFO(name);
      REQUIRE(read.count(name) == 1);
      CHECK(read.at(name).components == f.components);
      check_values(read.at(name).values, f.values, name);
    }
  };
  check_data(d.point_data, w.point_data);
  check_data(d.cell_data, w.cell_data);
}

fs::path fresh_dir(const std::string& name) {
  const auto dir = fs::temp_directory_path() / "meld_test_io" / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

}  // namespace

TEST_CASE("the strict XML parser of this test refuses what is not well formed") {
  CHECK(XmlParser("<?xml version=\"1.0\"?>\n<a x=\"1\"><b/>text<c y=\"2\" z=\"3\"></c></a>\n")
            .document()
            .children.size() == 2);
  for (const char* bad : {"<a><b></a>", "<a>", "<a></b>", "<a/><b/>", "<a x=\"1\" x=\"2\"/>", "<a x=1/>",
                          "<a x=\"1\"y=\"2\"/>", "<a>&amp;</a>", "<a x=\"1/>", "text<a/>"})
    CHECK_THROWS_AS(XmlParser(bad).document(), std::runtime_error);
}

TEST_CASE("write_vtu and PvdIndex: hex8 in 3D and quad4 in 2D read back by an XML parse and by VTK") {
  const auto dir = fresh_dir("vtu");
  meld::io::PvdIndex pvd(dir / "series.pvd");
  std::vector<Written> series;
  series.push_back(write_block<3>(dir, "hex8.vtu", {2, 2, 1}));
  series.back().time = 0.25;
  pvd.add(series.back().time, dir / series.back().file);
  check_pvd_xml(pvd.path(), series);  // complete after every step
  series.push_back(write_block<2>(dir, "quad4.vtu", {3, 2}));
  series.back().time = 1.0 / 3.0;
  pvd.add(series.back().time, dir / series.back().file);

  CHECK(series[0].cells.size() == 4);
  CHECK(series[1].cells.size() == 6);
  for (const auto& w : series) check_xml(dir / w.file, w);
  check_pvd_xml(pvd.path(), series);
  CHECK(!fs::exists(dir / "hex8.vtu.tmp"));

  const auto out = run_vtk_reader(pvd.path());
  if (!out) {
    MESSAGE("no Python with VTK (python3-vtk9): only the XML check ran");
    return;
  }
  const auto sets = parse_vtk_output(*out);
  REQUIRE(sets.size() == series.size());
  for (std::size_t s = 0; s < sets.size(); ++s) check_vtk(sets[s], series[s]);
}

TEST_CASE("write_vtu refuses a field of the wrong length and writes nothing") {
  const auto dir = fresh_dir("vtu_bad");
  meld::PointMatrix<2> X = meld::PointMatrix<2>::Zero(2, 4);
  X.col(1) << 1.0, 0.0;
  X.col(2) << 1.0, 1.0;
  X.col(3) << 0.0, 1.0;
  const std::vector<Corners<2>> cells{{0, 1, 2, 3}};
  const auto path = dir / "bad.vtu";
  const std::vector<meld::io::VtuField> three_points{{"u", Eigen::MatrixXd::Zero(2, 3)}};
  const std::vector<meld::io::VtuField> two_cells{{"s", Eigen::MatrixXd::Zero(1, 2)}};
  const std::vector<meld::io::VtuField> none;
  auto write = [&](const std::vector<meld::io::VtuField>& point_data,
                   const std::vector<meld::io::VtuField>& cell_data) {
    meld::io::write_vtu<2>(path, X, cells, point_data, cell_data);
  };
  CHECK_THROWS_WITH_AS(write(three_points, none),
                       doctest::Contains("point field 'u' has 3 values for 4 points"), meld::Error);
  CHECK_THROWS_WITH_AS(write(none, two_cells), doctest::Contains("cell field 's' has 2 values for 1 cells"),
                       meld::Error);
  CHECK(fs::is_empty(dir));
}
