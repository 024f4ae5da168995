#include <meld/core/config.hpp>

#include <doctest/doctest.h>

#include <string>

// The root CMakeLists.txt gives this target the version it passed to project() (and so to the
// installed meldConfigVersion.cmake).
#if !defined(MELD_CMAKE_PROJECT_VERSION)
#error "MELD_CMAKE_PROJECT_VERSION is set for meld_test_core by the root CMakeLists.txt"
#endif

TEST_CASE("the version in core/config.hpp is the CMake project version") {
  const std::string from_macros = std::to_string(MELD_VERSION_MAJOR) + "." +
                                  std::to_string(MELD_VERSION_MINOR) + "." +
                                  std::to_string(MELD_VERSION_PATCH);
  CHECK(std::string(meld::version_string) == from_macros);
  CHECK(from_macros == MELD_CMAKE_PROJECT_VERSION);
}

TEST_CASE("have_openmp says whether this translation unit is compiled with OpenMP") {
#if defined(_OPENMP)
  CHECK(meld::have_openmp);
#else
  CHECK_FALSE(meld::have_openmp);
#endif
}
