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

TEST_CASE("meld::Error messages are one printable line: control bytes and broken UTF-8 are escaped") {
  using meld::detail::printable;
  // A terminal escape sequence echoed from a file, a newline, DEL and a tab.
  CHECK(printable("bad '\x1b[31mred\x1b[0m'") == "bad '\\x1b[31mred\\x1b[0m'");
  CHECK(printable("two\nlines\r\x7f\t") == "two\\x0alines\\x0d\\x7f\\x09");
  // Valid UTF-8 stays (2, 3 and 4 bytes); a C1 control (U+009B, CSI) and malformed bytes do not.
  CHECK(printable("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80") ==
        "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80");
  CHECK(printable("\xc2\x9b") == "\\xc2\\x9b");
  CHECK(printable("\xff\xc3") == "\\xff\\xc3");           // invalid byte, truncated sequence
  CHECK(printable("\xe0\x80\x80") == "\\xe0\\x80\\x80");  // overlong form
  CHECK(printable("\xed\xa0\x80") == "\\xed\\xa0\\x80");  // a UTF-16 surrogate
  CHECK(printable(std::string("nul\0byte", 8)) == "nul\\x00byte");
  // Idempotent, so a message that quotes another meld::Error is not escaped twice.
  const std::string once = printable("\x1b\\x1b");
  CHECK(printable(once) == once);
  try {
    meld::raise("field '", "\x1b]0;title\x07", "'");
    FAIL("raise returned");
  } catch (const meld::Error& e) {
    CHECK(std::string(e.what()) == "field '\\x1b]0;title\\x07'");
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
