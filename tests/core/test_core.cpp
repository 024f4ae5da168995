#include <meld/core/concepts.hpp>
#include <meld/core/error.hpp>
#include <meld/core/types.hpp>

#include <doctest/doctest.h>

#include <string>

TEST_CASE("meld::raise builds a message from its parts and throws meld::Error") {
  try {
    meld::raise("node ", 7, " coincides with node ", 12);
    FAIL("raise returned");
  } catch (const meld::Error& e) {
    CHECK(std::string(e.what()) == "node 7 coincides with node 12");
  }
}

TEST_CASE("MELD_ASSERT throws meld::AssertionError when asserts are enabled") {
  CHECK_THROWS_AS(MELD_ASSERT(1 + 1 == 3, "arithmetic"), meld::AssertionError);
  CHECK_NOTHROW(MELD_ASSERT(1 + 1 == 2, "arithmetic"));
}

TEST_CASE("ShapeValues grows its storage and keeps it") {
  meld::ShapeValues<3> v;
  v.resize(10);
  CHECK(v.N().size() == 10);
  CHECK(v.dN().cols() == 10);
  const auto cap = v.capacity();
  v.resize(4);
  CHECK(v.capacity() == cap);
  CHECK(v.N().size() == 4);
  CHECK(meld::to_string(meld::ShapeStatus::outside_hull) == "outside_hull");
}
