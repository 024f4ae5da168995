#pragma once
/// @file
/// VTK XML unstructured-grid output (.vtu, ASCII) of the cells of a mesh (any meld::ReferenceCell,
/// written with its VTK cell type) with point and cell data,
/// and the ParaView collection index (.pvd) of a time series. Files are written atomically.

#include <meld/core/error.hpp>
#include <meld/core/types.hpp>
#include <meld/fe/cells/default_cell.hpp>
#include <meld/fe/reference_cell.hpp>
#include <meld/io/atomic_file.hpp>

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace meld::io {

/// A field on the points or on the cells: `values` is `components x count`.
struct VtuField {
  std::string name;
  Eigen::MatrixXd values;
};

/// Write cells of type `Cell` (corner ids, VTK order) over points `X` (`Dim x n`, written as 3D)
/// to `path`.
template <int Dim, ReferenceCell Cell = DefaultCell<Dim>>
void write_vtu(const std::filesystem::path& path, const PointMatrix<Dim>& X,
               const std::vector<CornerNodes<Cell>>& cells, const std::vector<VtuField>& point_data,
               const std::vector<VtuField>& cell_data) {
  const auto n = X.cols();
  const auto nc = static_cast<Eigen::Index>(cells.size());
  for (const auto& f : point_data)
    if (f.values.cols() != n)
      raise("write_vtu: point field '", f.name, "' has ", f.values.cols(), " values for ", n, " points");
  for (const auto& f : cell_data)
    if (f.values.cols() != nc)
      raise("write_vtu: cell field '", f.name, "' has ", f.values.cols(), " values for ", nc, " cells");
  AtomicFile out(path);
  auto& os = out.stream();
  os.precision(10);
  os << "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" "
        "byte_order=\"LittleEndian\">\n"
     << "<UnstructuredGrid>\n<Piece NumberOfPoints=\"" << n << "\" NumberOfCells=\"" << nc << "\">\n";
  auto write_field = [&](const VtuField& f) {
    os << "<DataArray type=\"Float64\" Name=\"" << f.name << "\" NumberOfComponents=\"" << f.values.rows()
       << "\" format=\"ascii\">\n";
    for (Eigen::Index j = 0; j < f.values.cols(); ++j) {
      for (Eigen::Index i = 0; i < f.values.rows(); ++i) os << f.values(i, j) << ' ';
      os << '\n';
    }
    os << "</DataArray>\n";
  };
  os << "<PointData>\n";
  for (const auto& f : point_data) write_field(f);
  os << "</PointData>\n<CellData>\n";
  for (const auto& f : cell_data) write_field(f);
  os << "</CellData>\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) os << (k < Dim ? X(k, i) : 0.0) << ' ';
    os << '\n';
  }
  os << "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" "
        "format=\"ascii\">\n";
  for (const auto& c : cells) {
    for (Index id : c) os << id << ' ';
    os << '\n';
  }
  os << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (Eigen::Index e = 0; e < nc; ++e) os << (e + 1) * Cell::num_corners << '\n';
  os << "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
  for (Eigen::Index e = 0; e < nc; ++e) os << Cell::vtk_type << '\n';
  os << "</DataArray>\n</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
  out.commit();
}

/// The parallel index (.pvtu) of the pieces `pieces` of one unstructured grid (file names
/// relative to the index, as write_vtu writes them: Float64 points and fields), declaring the
/// point and cell fields every piece holds (name, components). Written atomically.
inline void write_pvtu(const std::filesystem::path& path, const std::vector<std::string>& pieces,
                       const std::vector<std::pair<std::string, int>>& point_fields,
                       const std::vector<std::pair<std::string, int>>& cell_fields) {
  AtomicFile out(path);
  auto& os = out.stream();
  os << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" "
        "byte_order=\"LittleEndian\">\n<PUnstructuredGrid GhostLevel=\"0\">\n<PPointData>\n";
  auto declare = [&](const std::pair<std::string, int>& f) {
    os << "<PDataArray type=\"Float64\" Name=\"" << f.first << "\" NumberOfComponents=\"" << f.second
       << "\"/>\n";
  };
  for (const auto& f : point_fields) declare(f);
  os << "</PPointData>\n<PCellData>\n";
  for (const auto& f : cell_fields) declare(f);
  os << "</PCellData>\n<PPoints>\n<PDataArray type=\"Float64\" NumberOfComponents=\"3\"/>\n</PPoints>\n";
  for (const auto& p : pieces) os << "<Piece Source=\"" << p << "\"/>\n";
  os << "</PUnstructuredGrid>\n</VTKFile>\n";
  out.commit();
}

/// ParaView collection (.pvd): one dataset per time value, file names relative to the index.
class PvdIndex {
 public:
  explicit PvdIndex(std::filesystem::path path) : path_(std::move(path)) {}
  /// An index that already lists `entries` (time, file name), as a run that continues (a restart)
  /// had written it; the file is rewritten by the next add().
  PvdIndex(std::filesystem::path path, std::vector<std::pair<double, std::string>> entries)
      : path_(std::move(path)), entries_(std::move(entries)) {}
  /// Add a dataset and rewrite the index (so it is complete after every step).
  void add(double time, const std::filesystem::path& file) {
    entries_.push_back({time, file.filename().string()});
    AtomicFile out(path_);
    auto& os = out.stream();
    os << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n";
    for (const auto& [t, f] : entries_)
      os << "<DataSet timestep=\"" << t << "\" part=\"0\" file=\"" << f << "\"/>\n";
    os << "</Collection>\n</VTKFile>\n";
    out.commit();
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  std::vector<std::pair<double, std::string>> entries_;
};

}  // namespace meld::io
