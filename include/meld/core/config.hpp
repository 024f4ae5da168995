#pragma once
/// @file
/// Build-time configuration of meld: version and optional backends.
///
/// The version is written here and nowhere else: the root CMakeLists.txt reads the three
/// `MELD_VERSION_*` lines below (keep their form `#define MELD_VERSION_X <digits>`) and gives them to
/// `project()`, so the CMake package version and this header cannot disagree.

#define MELD_VERSION_MAJOR 0
#define MELD_VERSION_MINOR 1
#define MELD_VERSION_PATCH 0

// Two levels so that the macro arguments are expanded before they are turned into strings.
#define MELD_DETAIL_STR_(x) #x
#define MELD_DETAIL_STR(x) MELD_DETAIL_STR_(x)
#define MELD_DETAIL_VERSION_STRING    \
  MELD_DETAIL_STR(MELD_VERSION_MAJOR) \
  "." MELD_DETAIL_STR(MELD_VERSION_MINOR) "." MELD_DETAIL_STR(MELD_VERSION_PATCH)

namespace meld {

/// Library version as a string, "major.minor.patch", built from the `MELD_VERSION_*` macros.
inline constexpr const char* version_string = MELD_DETAIL_VERSION_STRING;

/// True when meld was configured with OpenMP (assembly and table building run in parallel).
#if defined(MELD_HAVE_OPENMP)
inline constexpr bool have_openmp = true;
#else
inline constexpr bool have_openmp = false;
#endif

}  // namespace meld

#undef MELD_DETAIL_VERSION_STRING
#undef MELD_DETAIL_STR
#undef MELD_DETAIL_STR_
