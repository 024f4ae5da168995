#pragma once
/// @file
/// What the two convex cells (detail/convex_polygon.hpp, detail/convex_polyhedron.hpp) share: the
/// vertex labels of a clip, the outcome of a clip, and the face labels of the starting box.

#include <meld/core/types.hpp>

#include <cstdint>

namespace meld::detail {

/// Vertex labels with respect to one clipping plane.
enum : std::int8_t { kVoroIn = 0, kVoroOn = 1, kVoroOut = 2 };

/// Outcome of clipping a convex cell by one half-space.
enum class Clip : std::uint8_t {
  kUnchanged,     ///< no vertex is outside the band: the plane does not cut
  kCut,           ///< the cell lost the part outside the plane
  kInconsistent,  ///< the vertex labels do not describe one convex cut (possible only when
                  ///< rounding broke convexity); the cell is unchanged, and the caller rebuilds it
                  ///< with a wider band
};

/// Ids of the box faces as cell-face labels: `-1 - (2 * axis + side)`, side 0 = lo, 1 = hi.
/// Node ids are >= 0, so a face label tells a natural neighbour from the box.
constexpr Index box_face_label(int axis, int side) { return -1 - (2 * axis + side); }

}  // namespace meld::detail
