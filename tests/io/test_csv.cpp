#include <meld/io/atomic_file.hpp>
#include <meld/io/csv.hpp>

#include <doctest/doctest.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

std::filesystem::path write_temp(const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  std::filesystem::create_directories(dir);
  const auto p = dir / name;
  std::ofstream(p) << text;
  return p;
}

}  // namespace

TEST_CASE("read_csv: header, comments, blank lines and values") {
  const auto p = write_temp("ok.csv", "x,y,z\n# a comment\n0,0,0\n\n1.5, -2e-3 ,+3\n");
  const auto t = meld::io::read_csv(p, 2, 3);
  REQUIRE(t.values.rows() == 2);
  REQUIRE(t.values.cols() == 3);
  CHECK(t.header == std::vector<std::string>{"x", "y", "z"});
  CHECK(t.values(1, 0) == 1.5);
  CHECK(t.values(1, 1) == -2e-3);
  CHECK(t.values(1, 2) == 3.0);
  CHECK(t.lines == std::vector<int>{3, 5});
}

TEST_CASE("read_csv: errors name the file and the line") {
  const auto bad = write_temp("bad.csv", "0,0,0\n1,abc,0\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(bad, 2, 3), doctest::Contains("bad.csv:2: field 2 ('abc')"),
                       meld::Error);
  const auto ragged = write_temp("ragged.csv", "0,0,0\n1,1\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(ragged, 2, 3), doctest::Contains("ragged.csv:2: expected 3"),
                       meld::Error);
  const auto wide = write_temp("wide.csv", "0,0,0,0\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(wide, 2, 3), doctest::Contains("wide.csv:1: expected 2 to 3"),
                       meld::Error);
  const auto empty = write_temp("empty.csv", "x,y\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(empty, 2, 3), doctest::Contains("no data rows"), meld::Error);
  const auto nan = write_temp("nan.csv", "0,nan\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(nan, 2, 3), doctest::Contains("nan.csv:1"), meld::Error);
  CHECK_THROWS_WITH_AS(meld::io::read_csv("/nonexistent/file.csv", 2, 3), doctest::Contains("cannot open"),
                       meld::Error);
}

TEST_CASE("AtomicFile: the target appears only on commit, a previous file survives a failed write") {
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  const auto target = dir / "atomic.txt";
  std::filesystem::remove(target);
  {
    meld::io::AtomicFile f(target);
    f << "first";
    CHECK_FALSE(std::filesystem::exists(target));
    f.commit();
  }
  CHECK(std::filesystem::exists(target));
  try {
    meld::io::AtomicFile f(target);
    f << "second, never committed";
    throw std::runtime_error("simulated failure");
  } catch (const std::runtime_error&) {
  }
  std::ifstream in(target);
  std::string text;
  std::getline(in, text);
  CHECK(text == "first");
  CHECK_FALSE(std::filesystem::exists(dir / "atomic.txt.tmp"));
}

TEST_CASE(
    "AtomicFile and OutputFile: a failed write or open says why (issue 17: a full disk said only 'failed')") {
  if (std::filesystem::exists("/dev/full")) {
    // /dev/full: every write fails with ENOSPC, as on a full disk.
    meld::io::OutputFile f("/dev/full");
    f << std::string(100000, 'x');  // more than the buffer: a write happens here
    CHECK(f.error() == ENOSPC);
    CHECK_THROWS_WITH_AS(f.close(), doctest::Contains("writing '/dev/full' failed: No space left on device"),
                         meld::Error);
  }
  const auto dir = std::filesystem::temp_directory_path() / "meld_test_io";
  std::filesystem::create_directories(dir / "blocked.txt.tmp");  // the temporary's name is taken
  CHECK_THROWS_WITH_AS(meld::io::AtomicFile(dir / "blocked.txt"),
                       doctest::Contains("blocked.txt.tmp' for writing: Is a directory"), meld::Error);
  CHECK_FALSE(std::filesystem::exists(dir / "blocked.txt"));
  // Everything written arrives: more than one buffer, then commit.
  const std::string big(200000, 'y');
  {
    meld::io::AtomicFile f(dir / "big.txt");
    f << big << '\n';
    f.commit();
  }
  std::ifstream in(dir / "big.txt");
  std::string back;
  std::getline(in, back);
  CHECK(back == big);
}

TEST_CASE("read_csv_columns: named columns in the order asked, other columns may be empty") {
  // reaction.csv as the examples write it (DESIGN 10.3): error_percent is empty where no estimate was made.
  const auto p = write_temp("reaction.csv",
                            "step,displacement,reaction,newton_iterations,error_percent\n"
                            "1,0.01,12.5,3,\n"
                            "# a comment\n"
                            "\n"
                            "2, 0.02 ,2.25e1,4,7.5\n");
  const auto t = meld::io::read_csv_columns(p, {"reaction", "displacement"});
  CHECK(t.header == std::vector<std::string>{"reaction", "displacement"});
  REQUIRE(t.values.rows() == 2);
  REQUIRE(t.values.cols() == 2);
  CHECK(t.values(0, 0) == 12.5);
  CHECK(t.values(0, 1) == 0.01);
  CHECK(t.values(1, 0) == 22.5);
  CHECK(t.values(1, 1) == 0.02);
  CHECK(t.lines == std::vector<int>{2, 5});
  // A run that stopped before its first step: the header and no rows.
  const auto none = meld::io::read_csv_columns(write_temp("header_only.csv", "displacement,reaction\n"),
                                               {"displacement", "reaction"});
  CHECK(none.values.rows() == 0);
  CHECK(none.values.cols() == 2);
}

TEST_CASE("read_csv_columns: errors name the file, the line and the column") {
  const std::vector<std::string> names{"displacement", "reaction"};
  auto refused = [&](const std::string& file, const std::string& text, const std::string& message) {
    CHECK_THROWS_WITH_AS(meld::io::read_csv_columns(write_temp(file, text), names),
                         doctest::Contains(message.c_str()), meld::Error);
  };
  refused("nocol.csv", "step,displacement\n1,0.1\n",
          "nocol.csv:1: no column 'reaction' in the header 'step,displacement'");
  refused("short.csv", "# run 3\ndisplacement,x,reaction\n0.1,2,3\n0.2,2\n",
          "short.csv:4: 2 fields, so no 'reaction' (field 3)");
  refused("text.csv", "displacement,reaction\n0.1,abc\n",
          "text.csv:2: reaction 'abc' is not a finite number");
  refused("blank.csv", "displacement,reaction\n,1\n", "blank.csv:2: displacement '' is not a finite number");
  refused("inf.csv", "displacement,reaction\n0.1,inf\n", "inf.csv:2: reaction 'inf'");
  refused("empty.csv", "\n# nothing\n", "empty.csv: no header line");
  CHECK_THROWS_WITH_AS(meld::io::read_csv_columns("/nonexistent/reaction.csv", names),
                       doctest::Contains("cannot open"), meld::Error);
}

TEST_CASE("read_csv: a byte-order mark is dropped, a first row with a typo is an error, not a header") {
  // A spreadsheet's UTF-8 export: BOM, then data. The first row used to become a header.
  const auto bom = write_temp("bom.csv",
                              "\xEF\xBB\xBF"
                              "0.5,0.25\n1,2\n3,4\n");
  const auto t = meld::io::read_csv(bom, 2, 3);
  CHECK(t.header.empty());
  REQUIRE(t.values.rows() == 3);
  CHECK(t.values(0, 0) == 0.5);
  CHECK(t.values(0, 1) == 0.25);
  CHECK(t.lines == std::vector<int>{1, 2, 3});
  // A BOM before a header: the header's first name is clean.
  const auto bom_header = write_temp("bom_header.csv",
                                     "\xEF\xBB\xBF"
                                     "x,y\n1,2\n");
  const auto h = meld::io::read_csv(bom_header, 2, 3);
  CHECK(h.header == std::vector<std::string>{"x", "y"});
  CHECK(h.values.rows() == 1);
  // A first data row with a typo names its line and field instead of vanishing as a header.
  const auto typo = write_temp("typo.csv", "0.5,0.2x,0.1\n1,2,3\n4,5,6\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(typo, 2, 3), doctest::Contains("typo.csv:1: field 2 ('0.2x')"),
                       meld::Error);
  // After comments and blank lines too.
  const auto typo2 = write_temp("typo2.csv", "# nodes\n\n1,2,x3\n4,5,6\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(typo2, 2, 3), doctest::Contains("typo2.csv:3: field 3 ('x3')"),
                       meld::Error);
  // A header must name as many columns as the rows hold.
  const auto short_header = write_temp("short_header.csv", "x,y\n1,2,3\n");
  CHECK_THROWS_WITH_AS(meld::io::read_csv(short_header, 2, 3),
                       doctest::Contains("short_header.csv:2: 3 numbers, but the header on line 1 names 2"),
                       meld::Error);
}

TEST_CASE("read_csv_columns: a byte-order mark before the header is dropped") {
  const auto p = write_temp("bom_columns.csv",
                            "\xEF\xBB\xBF"
                            "step,u\n1,0.5\n");
  const auto t = meld::io::read_csv_columns(p, {"step", "u"});
  REQUIRE(t.values.rows() == 1);
  CHECK(t.values(0, 0) == 1.0);
  CHECK(t.values(0, 1) == 0.5);
}

TEST_CASE("read_csv: lines have a maximum length, directories and missing files say why") {
  if (std::filesystem::exists("/dev/zero")) {
    // Issue 17: reading /dev/zero grew one line without bound.
    CHECK_THROWS_WITH_AS(meld::io::read_csv("/dev/zero", 2, 3),
                         doctest::Contains("/dev/zero:1: line longer than 1048576 bytes"), meld::Error);
    CHECK_THROWS_WITH_AS(meld::io::read_csv_columns("/dev/zero", {"reaction"}),
                         doctest::Contains("/dev/zero:1: line longer than 1048576 bytes"), meld::Error);
  }
  const std::string long_line = "1,2\n" + std::string(2 << 20, '1') + "\n";
  CHECK_THROWS_WITH_AS(meld::io::read_csv(write_temp("long.csv", long_line), 2, 3),
                       doctest::Contains("long.csv:2: line longer than"), meld::Error);
  CHECK_THROWS_WITH_AS(meld::io::read_csv(std::filesystem::temp_directory_path(), 2, 3),
                       doctest::Contains("Is a directory"), meld::Error);
  CHECK_THROWS_WITH_AS(
      meld::io::read_csv("/nonexistent/file.csv", 2, 3),
      doctest::Contains("cannot open CSV file '/nonexistent/file.csv': No such file or directory"),
      meld::Error);
  // A field with a terminal escape sequence is quoted escaped.
  CHECK_THROWS_WITH_AS(meld::io::read_csv(write_temp("escape.csv", "1,2\n3,\x1b[2J\n"), 2, 3),
                       doctest::Contains("escape.csv:2: field 2 ('\\x1b[2J') is not a number"), meld::Error);
}
