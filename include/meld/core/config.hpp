#pragma once
/// @file
/// Build-time configuration of meld: version and optional backends.

#define MELD_VERSION_MAJOR 0
#define MELD_VERSION_MINOR 1
#define MELD_VERSION_PATCH 0

namespace meld {

/// Library version as a string, "major.minor.patch".
inline constexpr const char* version_string = "0.1.0";

/// True when meld was configured with OpenMP (assembly and table building run in parallel).
#if defined(MELD_HAVE_OPENMP)
inline constexpr bool have_openmp = true;
#else
inline constexpr bool have_openmp = false;
#endif

}  // namespace meld
