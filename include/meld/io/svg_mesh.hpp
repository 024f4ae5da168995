#pragma once
/// @file
/// Pictures of a 3D mesh (hex8 by default; any meld::ReferenceCell) as SVG, without ParaView: the
/// faces that bound the body, seen in an
/// orthographic view, each filled with the colour of a cell value (a continuous field such as the
/// effective plastic strain, or categories such as FE / EFG level), lit by a head light and outlined
/// so that the discretisation shows. Hidden faces are removed by back-face culling and drawn far to
/// near (painter's algorithm), which is exact for the convex parts of a body and close elsewhere.

#include <meld/core/error.hpp>
#include <meld/io/atomic_file.hpp>
#include <meld/io/svg_plot.hpp>
#include <meld/mesh/topology.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

namespace meld::io {

/// An orthographic view: `towards_viewer` points from the body to the eye, `up` is drawn upwards.
struct SvgView {
  Eigen::Vector3d towards_viewer{1.0, -1.0, 1.0};
  Eigen::Vector3d up{0.0, 0.0, 1.0};
  double width = 720.0, height = 560.0;  ///< picture size in pixels, legend included
};

/// How values become colours: categories (value k is category k, drawn in a fixed palette with
/// the names in the legend) when `categories` is non-empty, else a continuous viridis-like scale
/// over [min, max] (NaN: the range of the values) with `label` over the colour bar.
struct SvgColours {
  std::string label{};
  std::vector<std::string> categories{};
  double min = std::numeric_limits<double>::quiet_NaN();
  double max = std::numeric_limits<double>::quiet_NaN();
};

/// One planar polygon to draw (a cell face): its node indices, counter-clockwise seen from outside,
/// and its value.
struct SvgFace {
  std::vector<Index> nodes{};
  double value = 0.0;
};

/// The boundary faces of a 3D mesh that bound the body. meld::boundary_faces also returns, at a
/// hanging interface of a refined hexahedral mesh, the coarse face and the four faces of the refined
/// cells on it, whose corners do not match: both lie inside the body. The coarse one is recognised
/// by the node at its centroid (the centre node of the refined side), the fine ones by having that
/// node as a corner. A conforming mesh has no such faces.
template <ReferenceCell Cell>
std::vector<CellFace> outer_faces(const Mesh<3, Cell>& mesh) {
  const std::vector<CellFace> all = boundary_faces(mesh);
  // Nodes on the boundary faces, sorted by x, to find a node at a face centroid.
  std::vector<Index> nodes;
  for (const auto& cf : all)
    for (Index I : mesh.face_nodes(cf)) nodes.push_back(I);
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  std::sort(nodes.begin(), nodes.end(),
            [&](Index a, Index b) { return mesh.nodes(0, a) < mesh.nodes(0, b); });
  const double size =
      mesh.num_nodes() ? (mesh.nodes.rowwise().maxCoeff() - mesh.nodes.rowwise().minCoeff()).norm() : 1.0;
  const double tol = 1e-9 * size;
  std::vector<char> centre(static_cast<std::size_t>(mesh.num_nodes()), 0);
  std::vector<char> inside(all.size(), 0);
  for (std::size_t f = 0; f < all.size(); ++f) {
    const Vec<3> c = face_centroid(mesh, all[f]);
    auto it = std::lower_bound(nodes.begin(), nodes.end(), c[0] - tol,
                               [&](Index n, double x) { return mesh.nodes(0, n) < x; });
    for (; it != nodes.end() && mesh.nodes(0, *it) <= c[0] + tol; ++it)
      if ((mesh.nodes.col(*it) - c).norm() <= tol) {
        centre[static_cast<std::size_t>(*it)] = 1;
        inside[f] = 1;
      }
  }
  std::vector<CellFace> out;
  for (std::size_t f = 0; f < all.size(); ++f) {
    bool keep = !inside[f];
    for (Index I : mesh.face_nodes(all[f])) keep = keep && !centre[static_cast<std::size_t>(I)];
    if (keep) out.push_back(all[f]);
  }
  return out;
}

namespace detail {

inline std::array<double, 3> viridis(double t) {
  static constexpr double anchors[5][3] = {
      {68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0) * 4.0;
  const int k = std::min(3, static_cast<int>(t));
  const double s = t - k;
  return {(1 - s) * anchors[k][0] + s * anchors[k + 1][0], (1 - s) * anchors[k][1] + s * anchors[k + 1][1],
          (1 - s) * anchors[k][2] + s * anchors[k + 1][2]};
}

inline std::array<double, 3> category_colour(int k) {
  static constexpr double palette[6][3] = {{200, 200, 200}, {158, 202, 225}, {66, 146, 198},
                                           {8, 81, 156},    {8, 48, 107},    {255, 127, 14}};
  return {palette[std::clamp(k, 0, 5)][0], palette[std::clamp(k, 0, 5)][1], palette[std::clamp(k, 0, 5)][2]};
}

inline std::string rgb(const std::array<double, 3>& c, double shade = 1.0) {
  char s[32];
  std::snprintf(s, sizeof s, "#%02x%02x%02x", static_cast<int>(std::clamp(c[0] * shade, 0.0, 255.0)),
                static_cast<int>(std::clamp(c[1] * shade, 0.0, 255.0)),
                static_cast<int>(std::clamp(c[2] * shade, 0.0, 255.0)));
  return s;
}

}  // namespace detail

/// Write `faces` of the body whose node positions are the columns of `x` (3 x nodes, reference or
/// deformed) as an SVG picture with a title and a legend. Faces turned away from the viewer are
/// skipped. Raises meld::Error for a node index out of range or non-finite positions.
inline void write_faces_svg(const std::filesystem::path& path, const std::string& title,
                            const Eigen::Matrix3Xd& x, const std::vector<SvgFace>& faces,
                            const SvgColours& colours, const SvgView& view = {}) {
  if (!x.allFinite()) raise("write_faces_svg: node positions are not finite (", path.string(), ")");
  const double n_view = view.towards_viewer.norm();
  const Eigen::Vector3d side = view.up.cross(view.towards_viewer);
  if (!(n_view > 0.0) || !(side.norm() > 1e-12 * n_view * view.up.norm()))
    raise("write_faces_svg: the view direction is zero or parallel to the up direction (", path.string(),
          ")");
  const Eigen::Vector3d ez = view.towards_viewer / n_view, ex = side.normalized(), ey = ez.cross(ex);
  // Visible faces with their depth and head-light shading.
  struct Drawn {
    std::size_t face;
    double depth, shade;
  };
  std::vector<Drawn> drawn;
  double u0 = std::numeric_limits<double>::infinity(), u1 = -u0, v0 = u0, v1 = -u0;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const auto& n = faces[f].nodes;
    for (Index I : n)
      if (I < 0 || I >= x.cols()) raise("write_faces_svg: face ", f, " refers to node ", I, " of ", x.cols());
    if (n.size() < 3) raise("write_faces_svg: face ", f, " has ", n.size(), " nodes (a polygon needs 3)");
    // Newell's normal of the polygon (twice its area vector) and the mean of its corners.
    Eigen::Vector3d normal = Eigen::Vector3d::Zero(), c = Eigen::Vector3d::Zero();
    const double share = 1.0 / static_cast<double>(n.size());
    for (std::size_t a = 0; a < n.size(); ++a) {
      normal += x.col(n[a]).cross(x.col(n[(a + 1) % n.size()]));
      c += share * x.col(n[a]);
    }
    for (Index I : n) {
      const Eigen::Vector3d p = x.col(I);
      u0 = std::min(u0, p.dot(ex)), u1 = std::max(u1, p.dot(ex));
      v0 = std::min(v0, p.dot(ey)), v1 = std::max(v1, p.dot(ey));
    }
    if (std::isfinite(faces[f].value)) lo = std::min(lo, faces[f].value), hi = std::max(hi, faces[f].value);
    const double area = normal.norm();
    if (area == 0.0 || normal.dot(ez) <= 0.0) continue;  // degenerate or turned away
    drawn.push_back({f, c.dot(ez), 0.55 + 0.45 * normal.dot(ez) / area});
  }
  std::sort(drawn.begin(), drawn.end(), [](const Drawn& a, const Drawn& b) { return a.depth < b.depth; });
  const bool categorical = !colours.categories.empty();
  if (std::isfinite(colours.min)) lo = colours.min;
  if (std::isfinite(colours.max)) hi = colours.max;
  if (!(hi > lo)) hi = lo + (std::isfinite(lo) ? std::max(1e-12, std::abs(lo) * 1e-6) : 1.0);
  if (!std::isfinite(lo)) lo = 0.0;
  // Fit the picture into the left part; the legend takes the right 150 pixels.
  const double margin = 20.0, top = 44.0, legend = 150.0;
  const double W = view.width - legend - 2 * margin, H = view.height - top - margin;
  const double du = std::max(u1 - u0, 1e-300), dv = std::max(v1 - v0, 1e-300);
  const double scale = std::min(W / du, H / dv);
  const double ox = margin + 0.5 * (W - scale * du), oy = top + 0.5 * (H - scale * dv);
  auto px = [&](const Eigen::Vector3d& p) { return ox + (p.dot(ex) - u0) * scale; };
  auto py = [&](const Eigen::Vector3d& p) { return oy + (v1 - p.dot(ey)) * scale; };
  AtomicFile out(path);
  auto& os = out.stream();
  os.precision(5);
  os << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << view.width << "\" height=\"" << view.height
     << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" "
        "fill=\"white\"/>\n"
     << "<text x=\"" << view.width / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">"
     << detail::xml_escape(title)
     << "</text>\n<g stroke=\"#303030\" stroke-width=\"0.4\" stroke-linejoin=\"round\">\n";
  for (const auto& d : drawn) {
    const auto& f = faces[d.face];
    const auto colour = categorical ? detail::category_colour(static_cast<int>(std::lround(f.value)))
                                    : detail::viridis((f.value - lo) / (hi - lo));
    os << "<polygon points=\"";
    for (Index I : f.nodes) os << px(x.col(I)) << ',' << py(x.col(I)) << ' ';
    os << "\" fill=\"" << detail::rgb(colour, d.shade) << "\"/>\n";
  }
  os << "</g>\n";
  const double lx = view.width - legend + 10.0;
  if (categorical) {
    for (std::size_t k = 0; k < colours.categories.size(); ++k) {
      const double y = top + 22.0 * static_cast<double>(k);
      os << "<rect x=\"" << lx << "\" y=\"" << y << "\" width=\"16\" height=\"16\" stroke=\"#303030\" fill=\""
         << detail::rgb(detail::category_colour(static_cast<int>(k))) << "\"/>\n<text x=\"" << lx + 22
         << "\" y=\"" << y + 12.5 << "\">" << detail::xml_escape(colours.categories[k]) << "</text>\n";
    }
  } else {
    const double bar = std::min(240.0, H), y0 = top + 18.0;
    os << "<text x=\"" << lx << "\" y=\"" << top + 6 << "\">" << detail::xml_escape(colours.label)
       << "</text>\n";
    const int bands = 32;
    for (int k = 0; k < bands; ++k)
      os << "<rect x=\"" << lx << "\" y=\"" << y0 + bar * k / bands << "\" width=\"18\" height=\""
         << bar / bands + 0.5 << "\" fill=\"" << detail::rgb(detail::viridis(1.0 - (k + 0.5) / bands))
         << "\"/>\n";
    os << "<rect x=\"" << lx << "\" y=\"" << y0 << "\" width=\"18\" height=\"" << bar
       << "\" fill=\"none\" stroke=\"#303030\"/>\n";
    for (int k = 0; k <= 4; ++k) {
      char label[32];
      std::snprintf(label, sizeof label, "%.3g", hi - (hi - lo) * k / 4.0);
      os << "<text x=\"" << lx + 24 << "\" y=\"" << y0 + bar * k / 4.0 + 4 << "\">" << label << "</text>\n";
    }
  }
  os << "</svg>\n";
  out.commit();
}

/// The outer faces of `mesh` (outer_faces) as SvgFaces, each with the value of its cell.
template <ReferenceCell Cell>
std::vector<SvgFace> cell_faces(const Mesh<3, Cell>& mesh, const std::vector<double>& cell_values) {
  if (static_cast<Index>(cell_values.size()) != mesh.num_cells())
    raise("cell_faces: ", cell_values.size(), " cell values for ", mesh.num_cells(), " cells");
  std::vector<SvgFace> out;
  for (const auto& cf : outer_faces(mesh)) {
    SvgFace f;
    const auto ids = mesh.face_nodes(cf);
    f.nodes.assign(ids.begin(), ids.end());
    f.value = cell_values[static_cast<std::size_t>(cf.cell)];
    out.push_back(f);
  }
  return out;
}

}  // namespace meld::io
