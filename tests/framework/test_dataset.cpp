// The data readers and writers (framework/src/dataset.cpp): every kind of bad input
// gets a DataError naming the file, the line (1-based, counting blank and comment
// lines) and the column; good files of every accepted shape read exactly.
#include <bayesid/dataset.hpp>
#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <nlohmann/json.hpp>
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "support.hpp"

namespace {

using namespace bayesid;
namespace fs = std::filesystem;
using std::string;

struct BadCase {
  string what;
  string content;
  std::vector<string> columns;  // ReadOptions::columns
  std::size_t row;
  std::size_t column;
  std::vector<string> message;  // parts the message must contain
};

const std::vector<BadCase>& bad_cases() {
  static const std::vector<BadCase> cases = {
      {"ragged row (short)", "u,y\n1,2\n3\n4,5\n", {}, 3, 2, {"ragged row: 1 cell where the file has 2 columns"}},
      {"ragged row (long)", "u,y\n1,2\n3,4,5\n", {}, 3, 3, {"ragged row: 3 cells where the file has 2 columns"}},
      {"ragged row (trailing comma)", "u,y\n1,2,\n", {}, 2, 3, {"ragged row: 3 cells"}},
      {"ragged row without header", "1 2\n3\n", {"u", "y"}, 2, 2, {"ragged row: 1 cell"}},
      {"non-numeric cell", "u,y\n1,2\n3,abc\n", {}, 3, 2, {"non-numeric cell 'abc' in column 'y'"}},
      {"non-numeric cell without header", "1 2\n3 4x\n", {"u", "y"}, 2, 2, {"non-numeric cell '4x' in column 'y'"}},
      {"two signs", "u,y\n1,+-5\n", {}, 2, 2, {"non-numeric cell '+-5'"}},
      {"a lone sign", "u,y\n+,1\n", {}, 2, 1, {"non-numeric cell '+'"}},
      {"hexadecimal", "u,y\n0x10,1\n", {}, 2, 1, {"non-numeric cell '0x10'"}},
      {"decimal comma", "u y\n1,5 2\n", {}, 2, 1, {"non-numeric cell '1,5'"}},
      {"unbalanced quote", "u,y\n\"1,2\n", {}, 2, 1, {"non-numeric cell '\"1'"}},
      {"NaN", "u,y\n1,NaN\n", {}, 2, 2, {"non-finite value 'NaN' in column 'y'", "NaN and Inf are not data"}},
      {"nan", "u,y\nnan,1\n", {}, 2, 1, {"non-finite value 'nan' in column 'u'"}},
      {"Inf", "u,y\n1,2\nInf,1\n", {}, 3, 1, {"non-finite value 'Inf'"}},
      {"-inf", "u,y\n1,-inf\n", {}, 2, 2, {"non-finite value '-inf'"}},
      {"infinity", "u,y\n1,+infinity\n", {}, 2, 2, {"non-finite value '+infinity'"}},
      {"1e999", "u,y\n1e999,1\n", {}, 2, 1, {"value '1e999' in column 'u' is out of the range of a double"}},
      {"-1e999", "u,y\n1,-1e999\n", {}, 2, 2, {"'-1e999'", "out of the range of a double"}},
      {"1e-999", "u,y\n1,1e-999\n", {}, 2, 2, {"'1e-999'", "out of the range of a double"}},
      {"empty file", "", {}, 0, 0, {"the file is empty"}},
      {"only blank and comment lines", "\n  \n# a comment\n\t\n", {}, 0, 0, {"the file is empty"}},
      {"only a BOM", "\xEF\xBB\xBF", {}, 0, 0, {"the file is empty"}},
      {"header only", "u,y\n", {}, 1, 0, {"the file has a header but no data rows"}},
      {"header only, after comments", "# c\n\nu,y\n\n# x\n", {}, 3, 0, {"header but no data rows"}},
      {"headerless without --columns (2)", "1 2\n3 4\n", {}, 1, 0,
       {"the file has no header line: name its 2 columns with --columns (e.g. --columns u,y)"}},
      {"headerless without --columns (3)", "# c\n0 1 2\n", {}, 2, 0, {"name its 3 columns", "--columns t,u,y"}},
      {"--columns count mismatch", "1 2\n3 4\n", {"t", "u", "y"}, 1, 0, {"the file has 2 columns but --columns names 3"}},
      {"--columns for a file with a header", "u,y\n1,2\n", {"u", "y"}, 1, 0,
       {"the file has a header line", "instead of naming them with --columns"}},
      {"--columns names a column twice", "1 2\n", {"u", "u"}, 0, 0, {"--columns names 'u' twice"}},
      {"--columns with an empty name", "1 2\n", {"u", ""}, 0, 0, {"--columns has an empty name"}},
      {"duplicate header names", "u,y,u\n1,2,3\n", {}, 1, 3, {"column name 'u' appears twice in the header"}},
      {"duplicate quoted header names", "\"u\",u\n1,2\n", {}, 1, 2, {"column name 'u' appears twice"}},
      {"empty header name", "u,,y\n1,2,3\n", {}, 1, 2, {"empty column name in the header"}},
      {"empty quoted header name", "u,\"\"\n1,2\n", {}, 1, 2, {"empty column name"}},
      {"first line mixes names and numbers", "1.5,abc\n2,3\n", {}, 1, 2,
       {"the first line mixes numbers ('1.5' in column 1) and names ('abc' in column 2)"}},
      {"mixed first line with --columns", "1.5,abc\n2,3\n", {"u", "y"}, 1, 2, {"non-numeric cell 'abc' in column 'y'"}},
      {"empty cell", "u,y\n1,\n", {}, 2, 2, {"empty cell in column 'y'"}},
      {"empty cell (first)", "u,y\n1,2\n ,3\n", {}, 3, 1, {"empty cell in column 'u'"}},
      {"binary (NUL)", string("u,y\n1,2\n3,\0\x01\n", 13), {}, 3, 0, {"the file is binary, not text (byte 0x00)"}},
      {"binary (control byte)", "u,y\n\x07\x1b[31m\n", {}, 2, 0, {"binary", "0x07"}},
      {"binary (DEL)", "u\x7f,y\n", {}, 1, 0, {"binary", "0x7f"}},
      {"line numbers count comments and blank lines", "# comment\n\nu,y\n1,2\n\n# x\n3,x\n", {}, 7, 2,
       {"non-numeric cell 'x'"}},
      {"CRLF line numbers", "u,y\r\n1,2\r\n3,z\r\n", {}, 3, 2, {"non-numeric cell 'z'"}},
      {"CR-only line numbers", "u,y\r1,2\r\r3,w\r", {}, 4, 2, {"non-numeric cell 'w'"}},
      {"a long bad cell is shortened", "u,y\n1," + string(200, 'q') + "\n", {}, 2, 2, {"non-numeric cell 'qqqq", "...'"}},
      {"a cell beyond the cell bound", "u,y\n1," + string(1000, '1') + "\n", {}, 2, 2, {"longer than 256 bytes"}},
      {"a header name beyond the cell bound", "u," + string(300, 'y') + "\n1,2\n", {}, 1, 2, {"longer than 256 bytes"}},
  };
  return cases;
}

void check_data_error(const DataError& e, const BadCase& c, const string& file) {
  CAPTURE(e.what());
  CHECK(e.file() == file);
  CHECK(e.row() == c.row);
  CHECK(e.column() == c.column);
  for (const auto& part : c.message) CHECK_MESSAGE(e.message().find(part) != string::npos, "message lacks: ", part);
  CHECK(e.exit_code() == ExitCode::data);
  CHECK(string(e.what()).find(file) == 0);  // "FILE:ROW:COL: message"
}

TEST_CASE("bad input: each case is a DataError at the right file, line and column") {
  const fs::path dir = test::temp_dir("bad-data");
  for (const auto& c : bad_cases()) {
    CAPTURE(c.what);
    ReadOptions options;
    options.columns = c.columns;
    // In memory.
    bool thrown = false;
    try {
      (void)parse_table(c.content, "memory.csv", options);
    } catch (const DataError& e) {
      thrown = true;
      check_data_error(e, c, "memory.csv");
    }
    CHECK_MESSAGE(thrown, "no DataError");
    // The same bytes from a file.
    const fs::path file = dir / "bad.csv";
    test::write_file(file, c.content);
    thrown = false;
    try {
      (void)read_table(file, options);
    } catch (const DataError& e) {
      thrown = true;
      check_data_error(e, c, file.string());
    }
    CHECK_MESSAGE(thrown, "no DataError");
  }
}

TEST_CASE("bad input: files that cannot be read") {
  const fs::path dir = test::temp_dir("unreadable");
  const fs::path missing = dir / "no-such-file.csv";
  try {
    (void)read_table(missing);
    FAIL("no error");
  } catch (const DataError& e) {
    CHECK(e.file() == missing.string());
    CHECK(e.row() == 0);
    CHECK(e.message().find("cannot open the file") != string::npos);
  }
  try {
    (void)read_table(dir);
    FAIL("no error");
  } catch (const DataError& e) {
    CHECK(e.file() == dir.string());
    CHECK(e.message().find("is a folder") != string::npos);
  }
  // A real binary file (random bytes) is refused, never parsed into numbers.
  std::mt19937_64 rng(3);
  string bytes(4096, '\0');
  for (char& b : bytes) b = static_cast<char>(rng() & 0xff);
  test::write_file(dir / "random.bin", bytes);
  CHECK_THROWS_AS((void)read_table(dir / "random.bin"), DataError);
}

TEST_CASE("select: missing and repeated columns") {
  const Table t = parse_table("t,u,y\n0,1,2\n", "m.csv");
  try {
    (void)select(t, {"uu"}, {"y"});
    FAIL("no error");
  } catch (const DataError& e) {
    CHECK(e.file() == "m.csv");
    CHECK(e.message() == "no column named 'uu' (the columns are 't', 'u' and 'y') (did you mean 'u'?)");
  }
  try {
    (void)select(t, {"u"}, {"output"});
    FAIL("no error");
  } catch (const DataError& e) {
    CHECK(e.message().find("no column named 'output'") != string::npos);
  }
  CHECK_THROWS_WITH_AS((void)select(t, {"u", "u"}, {"y"}), doctest::Contains("column 'u' is chosen twice"), DataError);
  CHECK_THROWS_WITH_AS((void)select(t, {"u"}, {"u"}), doctest::Contains("column 'u' is chosen both as input and output"),
                       DataError);
  CHECK_THROWS_WITH_AS((void)select(t, {}, {"y"}), doctest::Contains("no input column"), DataError);
  CHECK_THROWS_WITH_AS((void)select(t, {"u"}, {}), doctest::Contains("no output column"), DataError);
}

// ------------------------------------------------------------------ good input

TEST_CASE("CSV with a header") {
  const Table t = parse_table("t,u,y\n0,1.5,-2\n1,  2.5e-3 ,+3\n", "m.csv");
  CHECK(t.had_header);
  CHECK(t.names == std::vector<string>{"t", "u", "y"});
  REQUIRE(t.values.rows() == 2);
  REQUIRE(t.values.cols() == 3);
  CHECK(t.values(0, 1) == 1.5);
  CHECK(t.values(0, 2) == -2.0);
  CHECK(t.values(1, 1) == 2.5e-3);
  CHECK(t.values(1, 2) == 3.0);
  CHECK(t.column("y") == 2);
  const Dataset d = select(t);
  CHECK(d.source == "m.csv");
  CHECK(d.samples() == 2);
  CHECK(d.u(1, 0) == 2.5e-3);
  CHECK(d.y(0, 0) == -2.0);
}

TEST_CASE("CRLF, lone CR, BOM, comments, blank lines, quoted and padded header names") {
  const Table reference = parse_table("u,y\n1,2\n3,4\n", "ref");
  for (const string& text : {
           string("u,y\r\n1,2\r\n3,4\r\n"),
           string("u,y\r1,2\r3,4"),
           string("\xEF\xBB\xBFu,y\n1,2\n3,4\n"),
           string("# recorded 2024\n\nu,y\n# first\n1,2\n\n   \n3,4\n# end"),
           string("\"u\",\"y\"\n1,2\n3,4\n"),
           string("  u , y  \n 1 , 2 \n\t3,4\t\n"),
           string("u y\n1 2\n3\t 4\n"),
       }) {
    CAPTURE(text);
    const Table t = parse_table(text, "t");
    CHECK(t.names == reference.names);
    CHECK(t.values == reference.values);
  }
}

TEST_CASE("whitespace-separated files without a header, with --columns") {
  ReadOptions options;
  options.columns = {"u", "y"};
  const Table t = parse_table("   6.41e+00\t 4.7660989e+00\t\n   3.41\t4.76\n", "x.dat", options);
  CHECK_FALSE(t.had_header);
  CHECK(t.names == options.columns);
  CHECK(t.values(0, 0) == 6.41);
  CHECK(t.values(1, 1) == 4.76);
}

// The first data line of a whitespace-separated file, read independently of the reader.
std::vector<double> first_row(const fs::path& file) {
  std::ifstream in(file);
  string line;
  std::getline(in, line);
  std::istringstream cells(line);
  std::vector<double> out;
  for (double x; cells >> x;) out.push_back(x);
  return out;
}

std::size_t line_count(const fs::path& file) {
  std::ifstream in(file);
  std::size_t n = 0;
  for (string line; std::getline(in, line);)
    if (line.find_first_not_of(" \t\r") != string::npos) ++n;
  return n;
}

TEST_CASE("the DaISy files read with --columns") {
  const auto dryer = test::shared_data("daisy/dryer.dat");
  const auto heating = test::shared_data("daisy/heating_system.dat");
  if (!dryer || !heating) {
    MESSAGE("skipped: the shared data folder (../shared/data/daisy) is absent");
    return;
  }
  ReadOptions two;
  two.columns = {"u", "y"};
  const Table d = read_table(*dryer, two);
  CHECK(d.values.cols() == 2);
  CHECK(static_cast<std::size_t>(d.values.rows()) == line_count(*dryer));
  const auto d0 = first_row(*dryer);
  REQUIRE(d0.size() == 2);
  CHECK(d.values(0, 0) == d0[0]);
  CHECK(d.values(0, 1) == d0[1]);
  const Dataset ds = select(d);
  CHECK(ds.samples() == d.values.rows());

  ReadOptions three;
  three.columns = {"t", "u", "y"};
  const Table h = read_table(*heating, three);  // CRLF line endings
  CHECK(h.values.cols() == 3);
  CHECK(static_cast<std::size_t>(h.values.rows()) == line_count(*heating));
  const auto h0 = first_row(*heating);
  REQUIRE(h0.size() == 3);
  for (int c = 0; c < 3; ++c) CHECK(h.values(0, c) == h0[static_cast<std::size_t>(c)]);
  // Without --columns: the clear error, not a guess.
  CHECK_THROWS_WITH_AS((void)read_table(*heating), doctest::Contains("--columns t,u,y"), DataError);
}

TEST_CASE("MIMO selection: several inputs and outputs, in the order asked") {
  const Table t = parse_table("t,u1,u2,y1,y2\n0,1,2,3,4\n1,5,6,7,8\n2,9,10,11,12\n", "mimo.csv");
  const Dataset d = select(t, {"u2", "u1"}, {"y2", "y1"});
  CHECK(d.inputs() == 2);
  CHECK(d.outputs() == 2);
  CHECK(d.input_names == std::vector<string>{"u2", "u1"});
  CHECK(d.u(0, 0) == 2.0);
  CHECK(d.u(2, 1) == 9.0);
  CHECK(d.y(1, 0) == 8.0);
  CHECK(d.y(1, 1) == 7.0);
  const Dataset s = d.slice(1, 2);
  CHECK(s.samples() == 2);
  CHECK(s.u(0, 0) == 6.0);
  CHECK_THROWS_AS((void)d.slice(2, 2), DataError);
  CHECK_THROWS_AS((void)d.slice(-1, 1), DataError);
  const Dataset y1 = d.output(1);
  CHECK(y1.output_names == std::vector<string>{"y1"});
  CHECK(y1.y(1, 0) == 7.0);
  CHECK_THROWS_AS((void)d.output(2), DataError);  // (was std::out_of_range)
  CHECK_THROWS_AS((void)d.output(-1), DataError);
}

// ------------------------------------------------------------------ writing

std::vector<string> files_in(const fs::path& dir) {
  std::vector<string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

TEST_CASE("write_csv round-trips every double bit-exactly") {
  std::mt19937_64 rng(11);
  Eigen::MatrixXd values(300, 3);
  const double specials[] = {0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
                             -1.7976931348623157e308, 0.1, 1.0 / 3.0, 1e22, 123456789012345678.0};
  for (Eigen::Index r = 0; r < values.rows(); ++r)
    for (Eigen::Index c = 0; c < values.cols(); ++c) {
      double x;
      do x = std::bit_cast<double>(rng());
      while (!std::isfinite(x));
      values(r, c) = x;
    }
  for (std::size_t i = 0; i < std::size(specials); ++i) values(static_cast<Eigen::Index>(i), 1) = specials[i];
  const fs::path dir = test::temp_dir("write-csv");
  const fs::path file = dir / "out.csv";
  write_csv(file, {"a", "b_2", "c.d"}, values);
  CHECK(files_in(dir) == std::vector<string>{"out.csv"});  // no temporary left behind
  const Table t = read_table(file);
  CHECK(t.names == std::vector<string>{"a", "b_2", "c.d"});
  REQUIRE(t.values.rows() == values.rows());
  REQUIRE(t.values.cols() == values.cols());
  for (Eigen::Index r = 0; r < values.rows(); ++r)
    for (Eigen::Index c = 0; c < values.cols(); ++c) {
      CAPTURE(values(r, c));
      REQUIRE(std::bit_cast<std::uint64_t>(t.values(r, c)) == std::bit_cast<std::uint64_t>(values(r, c)));
    }
}

TEST_CASE("write_csv never leaves a partial file") {
  const fs::path dir = test::temp_dir("write-csv-fail");
  Eigen::MatrixXd values(2, 2);
  values << 1, 2, 3, 4;
  // Into a folder that does not exist: OutputError, and nothing is created.
  const fs::path missing = dir / "no-such-folder" / "out.csv";
  CHECK_THROWS_AS(write_csv(missing, {"u", "y"}, values), OutputError);
  CHECK_FALSE(fs::exists(missing.parent_path()));
  CHECK(files_in(dir).empty());
  // A non-finite value: an error before anything is written; an existing file stays as it was.
  const fs::path file = dir / "out.csv";
  write_csv(file, {"u", "y"}, values);
  const string before = test::read_file(file);
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity()}) {
    Eigen::MatrixXd worse = values * 2;
    worse(1, 1) = bad;
    CHECK_THROWS_AS(write_csv(file, {"u", "y"}, worse), Error);
    CHECK(test::read_file(file) == before);
    CHECK(files_in(dir) == std::vector<string>{"out.csv"});
  }
  // Names that would not read back as themselves.
  for (const char* name : {"", "a,b", "say \"x\"", " u", "u ", "#u", "1.5", "nan", "tab\tname"}) {
    CAPTURE(name);
    CHECK_THROWS_AS(write_csv(dir / "names.csv", {name, "y"}, values), DataError);
  }
  CHECK_THROWS_AS(write_csv(dir / "names.csv", {"u", "u"}, values), DataError);
  CHECK(files_in(dir) == std::vector<string>{"out.csv"});
  // Writing over a folder fails cleanly too.
  fs::create_directory(dir / "folder.csv");
  CHECK_THROWS_AS(write_csv(dir / "folder.csv", {"u", "y"}, values), OutputError);
  CHECK(files_in(dir) == std::vector<string>{"folder.csv", "out.csv"});
}

// ------------------------------------------------------------------ the guarantees of bayesid/io.hpp

TEST_CASE("reader bounds: a line or the whole file beyond its bound is a DataError at file:row") {
  ReadOptions small;
  small.max_line_bytes = 16;
  const string text = "u,y\n1,2\n" + string(17, '3') + ",4\n";
  try {
    (void)parse_table(text, "f.csv", small);
    FAIL("no error");
  } catch (const DataError& e) {
    CHECK(e.row() == 3);
    CHECK(e.message().find("longer than 16 bytes") != string::npos);
  }
  const fs::path dir = test::temp_dir("read-bounds");
  test::write_file(dir / "d.csv", "u,y\n1,2\n3,4\n");
  small.max_line_bytes = 1024;
  small.max_bytes = 10;
  CHECK_THROWS_WITH_AS((void)read_table(dir / "d.csv", small), doctest::Contains("more than the 10 bytes"), DataError);
  // Non-regular files are refused before they are opened (a FIFO would block, /dev/zero never ends).
  REQUIRE(::mkfifo((dir / "pipe").c_str(), 0644) == 0);
  CHECK_THROWS_WITH_AS((void)read_table(dir / "pipe"), doctest::Contains("is a FIFO"), DataError);
  CHECK_THROWS_WITH_AS((void)read_table("/dev/zero"), doctest::Contains("is a character device"), DataError);
  CHECK_THROWS_WITH_AS((void)read_table(dir), doctest::Contains("is a folder"), DataError);
}

TEST_CASE("every writer refuses to replace a file the process read, by device and inode") {
  const fs::path dir = test::temp_dir("write-guard");
  const string text = "u,y\n1,2\n3,4\n";
  test::write_file(dir / "in.csv", text);
  fs::create_hard_link(dir / "in.csv", dir / "alias.csv");
  Eigen::MatrixXd values(1, 2);
  values << 5, 6;
  // Before it is read, the file may be replaced ...
  CHECK(input_named_by(dir / "alias.csv").empty());
  (void)read_table(dir / "in.csv");
  // ... after, no writer replaces it under any of its names.
  CHECK(input_named_by(dir / "alias.csv") == (dir / "in.csv").string());
  for (const fs::path& target : {dir / "in.csv", dir / "alias.csv", dir / "." / "in.csv"}) {
    CAPTURE(target);
    CHECK_THROWS_WITH_AS(write_csv(target, {"u", "y"}, values), doctest::Contains("input"), OutputError);
    CHECK_THROWS_AS(write_file_atomically(target, "x"), OutputError);
    CHECK_THROWS_AS(write_json_atomically(target, nlohmann::json::object()), OutputError);
    CHECK_THROWS_AS(check_output_file(target), OutputError);
  }
  CHECK(test::read_file(dir / "in.csv") == text);
  CHECK(files_in(dir) == std::vector<string>{"alias.csv", "in.csv"});
}

TEST_CASE("writers: only regular files or new names, and an existing file keeps its mode") {
  const fs::path dir = test::temp_dir("write-kinds");
  test::write_file(dir / "target", "old");
  fs::create_symlink("target", dir / "link");
  REQUIRE(::mkfifo((dir / "pipe").c_str(), 0644) == 0);
  CHECK_THROWS_WITH_AS(write_file_atomically(dir / "link", "new"), doctest::Contains("symbolic link"), OutputError);
  CHECK_THROWS_WITH_AS(write_file_atomically(dir / "pipe", "new"), doctest::Contains("FIFO"), OutputError);
  CHECK_THROWS_WITH_AS(write_file_atomically("/dev/null", "new"), doctest::Contains("character device"), OutputError);
  CHECK(fs::is_symlink(dir / "link"));
  CHECK(fs::is_fifo(dir / "pipe"));
  CHECK(test::read_file(dir / "target") == "old");
  // Modes survive the replacement (the temporary file is renamed over the old one).
  fs::permissions(dir / "target", fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read);
  write_file_atomically(dir / "target", "new");
  CHECK(test::read_file(dir / "target") == "new");
  CHECK(fs::status(dir / "target").permissions() == (fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read));
  // A read-only file: refused unless the process may write it (root may: then its mode is kept).
  fs::permissions(dir / "target", fs::perms::owner_read);
  if (::geteuid() != 0) {
    CHECK_THROWS_WITH_AS(write_file_atomically(dir / "target", "newer"), doctest::Contains("not writable"), OutputError);
    CHECK(test::read_file(dir / "target") == "new");
  } else {
    write_file_atomically(dir / "target", "newer");
    CHECK(fs::status(dir / "target").permissions() == fs::perms::owner_read);
  }
  CHECK(files_in(dir) == std::vector<string>{"link", "pipe", "target"});
}

TEST_CASE("AtomicFolder: whole or nothing, a non-empty target only with replace, and then replaced whole") {
  const fs::path dir = test::temp_dir("atomic-folder");
  const fs::path out = dir / "bank";
  {
    AtomicFolder f(out, false);
    write_file_atomically(f.path() / "a.txt", "a");
    CHECK_FALSE(fs::exists(out));  // nothing visible before commit
    f.commit();
  }
  CHECK(test::read_file(out / "a.txt") == "a");
  CHECK_THROWS_WITH_AS(AtomicFolder(out, false), doctest::Contains("not empty"), OutputError);
  {
    AtomicFolder f(out, true);
    write_file_atomically(f.path() / "b.txt", "b");
    // An exception before commit: the old folder stays as it was, the temporary goes.
  }
  CHECK(files_in(out) == std::vector<string>{"a.txt"});
  CHECK(files_in(dir) == std::vector<string>{"bank"});
  {
    AtomicFolder f(out, true);
    write_file_atomically(f.path() / "b.txt", "b");
    f.commit();
  }
  CHECK(files_in(out) == std::vector<string>{"b.txt"});  // no stale a.txt
  CHECK(files_in(dir) == std::vector<string>{"bank"});
  // A folder that holds an input of the run is never replaced.
  (void)read_table((test::write_file(out / "in.csv", "u,y\n1,2\n"), out / "in.csv"));
  CHECK_THROWS_WITH_AS(AtomicFolder(out, true), doctest::Contains("an input of this run"), OutputError);
  test::write_file(dir / "file", "x");
  CHECK_THROWS_WITH_AS(AtomicFolder(dir / "file", true), doctest::Contains("not a folder"), OutputError);
}

TEST_CASE("split_names") {
  CHECK(split_names("u") == std::vector<string>{"u"});
  CHECK(split_names(" u1 , u2,y ") == std::vector<string>{"u1", "u2", "y"});
  CHECK_THROWS_AS((void)split_names(""), UsageError);
  CHECK_THROWS_AS((void)split_names("u,,y"), UsageError);
  CHECK_THROWS_AS((void)split_names("u, "), UsageError);
}

}  // namespace
