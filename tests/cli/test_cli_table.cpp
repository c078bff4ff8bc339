// The CLI test table (issue 6): hostile but realistic command lines, each run as a real
// process in a fresh folder. Every row asserts the exit code, that stderr is exactly one
// line (three for a spec error: message, spec, carets) naming the problem, and that no
// file in the folder was created, changed or removed (names, contents and modes before
// and after). Rows that succeed assert an empty stderr instead.
//
// Arguments starting with '@' name files in the row's folder; `files` are written there
// first and `setup` makes what text cannot (FIFOs, links, read-only files).
#include <fmt/format.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "support.hpp"

namespace fs = std::filesystem;
using bayesid::test::CliResult;
using bayesid::test::read_file;
using bayesid::test::run_cli;
using bayesid::test::run_program;
using bayesid::test::temp_dir;
using bayesid::test::write_file;

namespace {

struct Case {
  std::string name;
  std::vector<std::string> args;
  std::map<std::string, std::string> files = {};
  int code = 0;
  std::string message = {};  ///< a substring of the stderr report
  int lines = 1;             ///< stderr lines: 1, 3 for a spec error, 0 for success
  std::function<void(const fs::path&)> setup = {};
  /// Run through `sh -c` with stdout redirected here (e.g. /dev/full) instead of captured.
  std::string stdout_to = {};
  /// Environment for the run (BAYESID_PLUGIN_PATH=... : a fixture folder).
  std::map<std::string, std::string> env = {};
};

// ---------------------------------------------------------------- data

/// y(t) = Σ g(k) u(t−k) + e(t), g(k) = 0.8^k, white u and e; columns t,u,y (scaled by a, b).
std::string fir_csv(int rows, double a = 1.0, double b = 1.0, std::uint64_t seed = 7, const char* eol = "\n",
                    const char* sep = ",", bool header = true) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<double> u(static_cast<std::size_t>(rows));
  for (auto& x : u) x = normal(rng);
  std::string out = header ? fmt::format("t{}u{}y{}", sep, sep, eol) : std::string();
  for (int t = 0; t < rows; ++t) {
    double y = 0.1 * normal(rng);
    for (int k = 1; k <= 10 && k <= t; ++k) y += std::pow(0.8, k) * u[static_cast<std::size_t>(t - k)];
    out += fmt::format("{}{}{:.17g}{}{:.17g}{}", t, sep, a * u[static_cast<std::size_t>(t)], sep, b * y, eol);
  }
  return out;
}

const std::string good = fir_csv(300);
const std::string spec = "fir(n=10) | ls";

std::string constant_y(int rows, double value) {
  std::string out = "t,u,y\n";
  for (int t = 0; t < rows; ++t) out += fmt::format("{},{},{}\n", t, std::sin(0.37 * t + 0.1 * t * t), value);
  return out;
}
std::string zero_u(int rows) {
  std::string out = "t,u,y\n";
  for (int t = 0; t < rows; ++t) out += fmt::format("{},0,{}\n", t, std::cos(0.3 * t));
  return out;
}

// ---------------------------------------------------------------- snapshots

struct Entry {
  std::string content;
  unsigned mode = 0;
  bool operator==(const Entry&) const = default;
};

std::map<std::string, Entry> snapshot(const fs::path& dir) {
  std::map<std::string, Entry> out;
  for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it) {
    struct stat st {};
    ::lstat(it->path().c_str(), &st);
    Entry e;
    e.mode = st.st_mode;
    if (S_ISREG(st.st_mode)) e.content = read_file(it->path());
    else if (S_ISLNK(st.st_mode)) e.content = fs::read_symlink(it->path()).string();
    out[fs::relative(it->path(), dir).string()] = e;
  }
  return out;
}

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out.append("'\\''");
    else out.push_back(c);
  }
  out.push_back('\'');
  return out;
}

CliResult run_case(const Case& c, const fs::path& dir) {
  std::vector<std::string> args;
  for (const auto& a : c.args) {
    if (!a.empty() && a.front() == '@') args.push_back((dir / fs::path(a.c_str() + 1)).string());
    else args.push_back(a);
  }
  if (c.stdout_to.empty()) return run_cli(args, c.env);
  std::string command = "exec " + shell_quote(BAYESID_CLI);
  for (const auto& a : args) command += " " + shell_quote(a);
  command += " > " + c.stdout_to;
  return run_program("/bin/sh", {"-c", command}, c.env);
}

std::map<std::string, std::string> plugin_path(const char* fixture) {
  return {{"BAYESID_PLUGIN_PATH", (bayesid::test::fixture_dir() / fixture).string()}};
}

// ---------------------------------------------------------------- the table

std::vector<Case> table() {
  const std::string huge_line = "t,u,y\n" + std::string(std::size_t{2} << 20, '1') + "\n";
  const std::string long_cell = "t,u,y\n0,1," + std::string(300, '1') + "\n";
  const auto fifo = [](const char* name) {
    return [name](const fs::path& d) { REQUIRE(::mkfifo((d / name).c_str(), 0644) == 0); };
  };
  return {
      // --- usage: the command line itself (exit 2) -----------------------------
      {"no arguments", {}, {}, 2, "no command given"},
      {"unknown command", {"frobnicate"}, {}, 2, "unknown command 'frobnicate'"},
      {"newline in a command name", {"fro\nb"}, {}, 2, "'fro\\nb'"},
      {"escape in a command name", {"fro\x1b[31mb"}, {}, 2, "fro\\x1b[31mb"},
      {"help for an unknown command", {"help", "bogus"}, {}, 2, "unknown command 'bogus'"},
      {"fit without --spec", {"fit", "--data", "@d.csv"}, {{"d.csv", good}}, 2, "spec"},
      {"fit without --data", {"fit", "--spec", spec}, {}, 2, "data"},
      {"fit with an unknown option", {"fit", "--spec", spec, "--data", "@d.csv", "--bogus"}, {{"d.csv", good}}, 2,
       "bogus"},
      {"fit with a bad --format", {"fit", "--spec", spec, "--data", "@d.csv", "--format", "xml"}, {{"d.csv", good}}, 2,
       "--format must be json or summary"},
      {"--seed -1", {"fit", "--spec", spec, "--data", "@d.csv", "--seed", "-1"}, {{"d.csv", good}}, 2,
       "--seed must be an integer"},
      {"--seed 1e3", {"fit", "--spec", spec, "--data", "@d.csv", "--seed", "1e3"}, {{"d.csv", good}}, 2,
       "--seed must be an integer"},
      {"--seed beyond 2^64", {"fit", "--spec", spec, "--data", "@d.csv", "--seed", "18446744073709551616"},
       {{"d.csv", good}}, 2, "--seed must be an integer"},
      {"--seed +5", {"fit", "--spec", spec, "--data", "@d.csv", "--seed", "+5"}, {{"d.csv", good}}, 2, "'+5'"},
      {"--seed empty", {"fit", "--spec", spec, "--data", "@d.csv", "--seed", ""}, {{"d.csv", good}}, 2, "--seed"},
      {"--split 0", {"fit", "--spec", spec, "--data", "@d.csv", "--split", "0"}, {{"d.csv", good}}, 2,
       "--split must be a fraction"},
      {"--split 1.5", {"fit", "--spec", spec, "--data", "@d.csv", "--split", "1.5"}, {{"d.csv", good}}, 2,
       "--split must be a fraction"},
      {"--split nan", {"fit", "--spec", spec, "--data", "@d.csv", "--split", "nan"}, {{"d.csv", good}}, 2, "--split"},
      {"--split abc", {"fit", "--spec", spec, "--data", "@d.csv", "--split", "abc"}, {{"d.csv", good}}, 2, "split"},
      {"--split with --validate", {"fit", "--spec", spec, "--data", "@d.csv", "--split", "0.5", "--validate", "@d.csv"},
       {{"d.csv", good}}, 2, "give one of them"},
      {"--input twice", {"fit", "--spec", spec, "--data", "@d.csv", "--input", "u,u"}, {{"d.csv", good}}, 2, "twice"},
      {"input is output", {"fit", "--spec", spec, "--data", "@d.csv", "--input", "u", "--output", "u"},
       {{"d.csv", good}}, 2, "chosen twice"},
      {"empty --input", {"fit", "--spec", spec, "--data", "@d.csv", "--input", ""}, {{"d.csv", good}}, 2, "empty name"},
      {"empty name in --output", {"fit", "--spec", spec, "--data", "@d.csv", "--output", "y,,z"}, {{"d.csv", good}}, 2,
       "empty name"},
      {"option errors before a missing file", {"fit", "--spec", spec, "--data", "@nope.csv", "--seed", "-1"}, {}, 2,
       "--seed"},
      {"explain without a spec", {"explain"}, {}, 2, "spec"},
      {"simulate without --out", {"simulate", "--spec", "bank(systems=1, N=20)"}, {}, 2, "out"},

      // --- spec errors: before any data are read (exit 2, three lines) ---------
      {"out-of-range parameter", {"fit", "--spec", "fir(n=0) | ls", "--data", "@d.csv"}, {{"d.csv", good}}, 2, "n", 3},
      {"unknown stage", {"fit", "--spec", "fir(n=10) | bogus", "--data", "@d.csv"}, {{"d.csv", good}}, 2, "bogus", 3},
      {"syntax error", {"fit", "--spec", "fir(n=10 | ls", "--data", "@d.csv"}, {{"d.csv", good}}, 2, "", 3},
      {"stage without a model", {"fit", "--spec", "ls", "--data", "@d.csv"}, {{"d.csv", good}}, 2, "needs a model", 3},
      {"a model alone", {"fit", "--spec", "fir(n=50)", "--data", "@d.csv"}, {{"d.csv", good}}, 2,
       "a model alone estimates nothing", 3},
      {"two models", {"fit", "--spec", "fir(n=50) | ls | fir(n=10) | ls", "--data", "@d.csv"}, {{"d.csv", good}}, 2,
       "a pipeline has one model", 3},
      {"a second estimate", {"fit", "--spec", "fir(n=30) | ml | eb | ls", "--data", "@d.csv"}, {{"d.csv", good}}, 2,
       "would replace the estimate of 'eb'", 3},
      {"an estimate that ignores ml", {"fit", "--spec", "fir(n=30) | ml | ls", "--data", "@d.csv"}, {{"d.csv", good}},
       2, "does not use the hyperparameters set by 'ml'", 3},
      {"tuned twice", {"fit", "--spec", "fir(n=30) | ml | fixed(lambda=1, beta=0.5) | eb", "--data", "@d.csv"},
       {{"d.csv", good}}, 2, "would replace the hyperparameters of 'ml'", 3},
      {"fixed out of range, missing data", {"fit", "--spec", "fir(n=20) | fixed(lambda=1, beta=1.5) | eb", "--data",
                                            "@nope.csv"},
       {}, 2, "beta = 1.5 is outside its range", 3},
      {"fixed incomplete, missing data", {"fit", "--spec", "fir(n=20) | fixed(lambda=1) | eb", "--data", "@nope.csv"},
       {}, 2, "missing: beta", 3},
      {"fixed with an unknown name", {"fit", "--spec", "fir(n=20) | fixed(gamma=1) | eb", "--data", "@d.csv"},
       {{"d.csv", good}}, 2, "no hyperparameter 'gamma'", 3},
      {"fixed names for two inputs", {"fit", "--spec", "fir(n=20) | fixed(lambda=1, beta=0.5) | eb", "--data", "@d.csv",
                                      "--input", "u,t"},
       {{"d.csv", good}}, 2, "no hyperparameter 'lambda'", 3},
      {"explain: fixed out of range", {"explain", "fir(n=20) | fixed(lambda=1, beta=1.5) | eb"}, {}, 2,
       "outside its range", 3},
      {"explain: two models", {"explain", "fir(n=50) | ls | fir(n=10) | ls"}, {}, 2, "one model", 3},
      {"explain: a model alone", {"explain", "fir(n=50)"}, {}, 2, "a model alone", 3},
      {"explain: second estimate", {"explain", "fir(n=30) | ml | eb | ls"}, {}, 2, "would replace the estimate", 3},
      {"explain: names for two inputs", {"explain", "fir(n=20) | fixed(lambda=1, beta=0.5) | eb", "--input", "u1,u2"},
       {}, 2, "no hyperparameter 'lambda' (it has u1.lambda", 3},
      {"spec error before a bad --out", {"fit", "--spec", "fir(n=0) | ls", "--data", "@d.csv", "--out", "@d.csv"},
       {{"d.csv", good}}, 2, "", 3},
      {"simulate: a bank too large", {"simulate", "--spec", "bank(systems=1000000000, N=10000000)", "--out", "@bank"}, {}, 2,
       "more than the 1e+09", 3},
      {"simulate: N too large", {"simulate", "--spec", "bank(systems=1, N=1e8)", "--out", "@bank"}, {}, 2, "N", 3},
      {"simulate: a model is no generator", {"simulate", "--spec", "fir(n=10)", "--out", "@bank"}, {}, 2, "", 3},

      // --- data errors (exit 3), naming file:row:col ----------------------------
      {"missing data file", {"fit", "--spec", spec, "--data", "@nope.csv"}, {}, 3, "nope.csv: cannot open the file"},
      {"newline in a file name", {"fit", "--spec", spec, "--data", "@no\npe.csv"}, {}, 3, "no\\npe.csv"},
      {"data is a folder", {"fit", "--spec", spec, "--data", "@sub"}, {}, 3, "is a folder",
       1, [](const fs::path& d) { fs::create_directory(d / "sub"); }},
      {"data is /dev/zero", {"fit", "--spec", spec, "--data", "/dev/zero"}, {}, 3, "/dev/zero: is a character device"},
      {"data is a FIFO", {"fit", "--spec", spec, "--data", "@pipe"}, {}, 3, "is a FIFO", 1, fifo("pipe")},
      {"empty file", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", ""}}, 3, "the file is empty"},
      {"blank and comment lines only", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "# u,y\n\n  \n"}}, 3,
       "the file is empty"},
      {"header only", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n"}}, 3, "no data rows"},
      {"ragged row", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,1,2\n1,2\n"}}, 3,
       "d.csv:3:3: ragged row"},
      {"too many cells", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,1,2,3\n"}}, 3, "ragged row"},
      {"non-numeric cell", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,1,2\n1,abc,3\n"}}, 3,
       "d.csv:3:2: non-numeric cell 'abc'"},
      {"two signs", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,+-5,2\n"}}, 3, "non-numeric"},
      {"NaN", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,1,2\n1,NaN,3\n"}}, 3, "non-finite"},
      {"Inf", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,1,inf\n"}}, 3, "d.csv:2:3: non-finite"},
      {"beyond a double", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,1e999,1\n"}}, 3,
       "out of the range of a double"},
      {"empty cell", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "t,u,y\n0,,1\n"}}, 3, "empty cell"},
      {"duplicate column", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "u,y,u\n0,1,2\n"}}, 3,
       "'u' appears twice"},
      {"unknown column", {"fit", "--spec", spec, "--data", "@d.csv", "--input", "x"}, {{"d.csv", good}}, 3,
       "no column named 'x'"},
      {"header mixed with numbers", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "u,1.5\n0,1\n"}}, 3,
       "mixes numbers"},
      {"no header, no --columns", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "0 1\n1 2\n"}}, 3,
       "no header line"},
      {"--columns of the wrong count", {"fit", "--spec", spec, "--data", "@d.csv", "--columns", "u,y,z"},
       {{"d.csv", "0 1\n1 2\n"}}, 3, "--columns names 3"},
      {"--columns with a header", {"fit", "--spec", spec, "--data", "@d.csv", "--columns", "t,u,y"}, {{"d.csv", good}},
       3, "has a header line"},
      {"binary file", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", std::string("t,u,y\n0,1\0,2\n", 13)}}, 3,
       "binary"},
      {"a line beyond the bound", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", huge_line}}, 3,
       "d.csv:2: line is longer than"},
      {"a cell beyond the bound", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", long_cell}}, 3,
       "d.csv:2:3: cell"},
      {"N < n", {"fit", "--spec", "fir(n=50) | ls", "--data", "@d.csv"}, {{"d.csv", fir_csv(30)}}, 3,
       "needs at least 51 samples"},
      {"--split leaves too few rows", {"fit", "--spec", "fir(n=50) | ls", "--data", "@d.csv", "--split", "0.1"},
       {{"d.csv", fir_csv(200)}}, 3, "--split leaves 20 of the record's 200 rows"},
      {"--split 0.999", {"fit", "--spec", spec, "--data", "@d.csv", "--split", "0.999"}, {{"d.csv", fir_csv(1000)}}, 3,
       "d.csv: the validation output is constant"},
      {"constant --validate", {"fit", "--spec", spec, "--data", "@d.csv", "--validate", "@v.csv"},
       {{"d.csv", good}, {"v.csv", constant_y(50, 2.0)}}, 3, "v.csv: the validation output is constant"},
      {"missing --validate", {"fit", "--spec", spec, "--data", "@d.csv", "--validate", "@nope.csv"}, {{"d.csv", good}},
       3, "nope.csv: cannot open"},
      {"zero input", {"fit", "--spec", "fir(n=10, kernel=dc) | ml | eb", "--data", "@d.csv"}, {{"d.csv", zero_u(200)}},
       3, "input 'u' is zero in every estimation row"},
      {"zero output", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", constant_y(200, 0.0)}}, 3,
       "output 'y' is zero"},
      {"truth without a header", {"fit", "--spec", spec, "--data", "@d.csv", "--truth", "@g.csv", "--columns", "t,u,y"},
       {{"d.csv", fir_csv(300, 1, 1, 7, "\n", ",", false)}, {"g.csv", "0.5\n0.25\n"}}, 3, "no header line"},
      {"truth identically zero", {"fit", "--spec", spec, "--data", "@d.csv", "--truth", "@g.csv"},
       {{"d.csv", good}, {"g.csv", "g\n0\n0\n"}}, 3, "g.csv: the true impulse response is identically zero"},
      {"truth with two columns", {"fit", "--spec", spec, "--data", "@d.csv", "--truth", "@g.csv"},
       {{"d.csv", good}, {"g.csv", "a,b\n1,2\n"}}, 3, "has 2 columns"},

      // --- output errors (exit 6): nothing is lost ------------------------------
      {"--out is the data file", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@d.csv"}, {{"d.csv", good}}, 6,
       "is an input of this run"},
      {"--out is the data by another name", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@./sub/../d.csv"},
       {{"d.csv", good}}, 6, "input", 1, [](const fs::path& d) { fs::create_directory(d / "sub"); }},
      {"--out is a hard link to the data", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@link.csv"},
       {{"d.csv", good}}, 6, "is the same file as the input",
       1, [](const fs::path& d) { fs::create_hard_link(d / "d.csv", d / "link.csv"); }},
      {"--out is the truth file", {"fit", "--spec", spec, "--data", "@d.csv", "--truth", "@g.csv", "--out", "@g.csv"},
       {{"d.csv", good}, {"g.csv", "g\n0.8\n0.64\n"}}, 6, "input"},
      {"--out is the validation file", {"fit", "--spec", spec, "--data", "@d.csv", "--validate", "@v.csv", "--out",
                                        "@v.csv"},
       {{"d.csv", good}, {"v.csv", fir_csv(100, 1, 1, 9)}}, 6, "input"},
      {"--out is a symbolic link", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@ln.json"},
       {{"d.csv", good}, {"r.json", "{}\n"}}, 6, "symbolic link",
       1, [](const fs::path& d) { fs::create_symlink("r.json", d / "ln.json"); }},
      {"--out is a dangling link", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@ln.json"}, {{"d.csv", good}}, 6,
       "symbolic link", 1, [](const fs::path& d) { fs::create_symlink("nowhere.json", d / "ln.json"); }},
      {"--out is a FIFO", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@pipe"}, {{"d.csv", good}}, 6, "FIFO",
       1, fifo("pipe")},
      {"--out is a device", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "/dev/full"}, {{"d.csv", good}}, 6,
       "/dev/full: is a character device"},
      {"--out is a folder", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@sub"}, {{"d.csv", good}}, 6,
       "is a folder", 1, [](const fs::path& d) { fs::create_directory(d / "sub"); }},
      {"--out ends in a slash", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@sub/"}, {{"d.csv", good}}, 6,
       "folder", 1, [](const fs::path& d) { fs::create_directory(d / "sub"); }},
      {"--out in a missing folder", {"fit", "--spec", spec, "--data", "@d.csv", "--out", "@no/r.json"}, {{"d.csv", good}},
       6, "folder does not exist"},
      {"--out checked before the run", {"fit", "--spec", "fir(n=50) | ls", "--data", "@d.csv", "--out", "@pipe"},
       {{"d.csv", fir_csv(30)}}, 6, "FIFO", 1, fifo("pipe")},
      {"plugins > /dev/full", {"plugins"}, {}, 6, "cannot write to standard output", 1, {}, "/dev/full"},
      {"explain > /dev/full", {"explain", spec}, {}, 6, "standard output", 1, {}, "/dev/full"},
      {"help > /dev/full", {"help"}, {}, 6, "standard output", 1, {}, "/dev/full"},
      {"fit > /dev/full", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", good}}, 6, "standard output", 1, {},
       "/dev/full"},
      {"simulate into a non-empty folder", {"simulate", "--spec", "bank(systems=2, N=20)", "--out", "@bank"},
       {{"bank/001.csv", "u,y\n1,2\n"}, {"bank/spec.txt", "old\n"}}, 6, "not empty"},
      {"simulate onto a file", {"simulate", "--spec", "bank(systems=1, N=20)", "--out", "@d.csv"}, {{"d.csv", good}}, 6,
       "not a folder"},
      {"simulate onto a symbolic link", {"simulate", "--spec", "bank(systems=1, N=20)", "--out", "@ln"}, {}, 6,
       "symbolic link", 1, [](const fs::path& d) {
         fs::create_directory(d / "real");
         fs::create_symlink("real", d / "ln");
       }},

      // --- plugin errors (exit 4): before any data are read ----------------------
      {"a plugin for another API, fit", {"fit", "--spec", spec, "--data", "@nope.csv"}, {}, 4, "was built for plugin API 999",
       1, {}, {}, plugin_path("bad_api")},
      {"a throwing plugin, explain", {"explain", spec}, {}, 4, "plugin error: ", 1, {}, {}, plugin_path("throws")},
      {"a plugin path entry that does not exist, simulate", {"simulate", "--spec", "bank(systems=1, N=20)", "--out", "@bank"},
       {}, 4, "does not exist", 1, {}, {}, {{"BAYESID_PLUGIN_PATH", "/nonexistent/bayesid-plugins"}}},
      {"a plugin with an undefined symbol", {"plugins"}, {}, 4, "plugin error: ", 1, {}, {}, plugin_path("undefined")},
      {"a duplicate of a built-in", {"plugins"}, {}, 4, "plugin error: ", 1, {}, {}, plugin_path("dup_builtin")},

      // --- the later stages' bad options and inputs (a probe of 2026-12-24) -------
      {"confidence with a tiny alpha", {"fit", "--spec", "fir(n=10) | ml | eb | confidence(alpha=1e-6)", "--data", "@d.csv"},
       {{"d.csv", good}}, 2, "would draw about", 3},
      {"stabilize: a margin beyond the LMI region", {"fit", "--spec", "arx(na=2, nb=2) | ml | eb | stabilize(margin=0.3)",
                                                     "--data", "@d.csv"},
       {{"d.csv", good}}, 2, "reaches beyond what margin=0.3 calls stable", 3},
      {"online: a forgetting factor that underflows",
       {"online", "--spec", "fir(n=10) | online(init=100, forget=ff, gamma=1e-5)", "--data", "@d.csv"}, {{"d.csv", good}},
       2, "below the smallest double", 3},
      {"online: an estimated forgetting factor started outside its box",
       {"online", "--spec", "fir(n=10) | online(init=100, forget=estimate, gamma=0.1)", "--data", "@d.csv"},
       {{"d.csv", good}}, 2, "outside the box [0.5, 1]", 3},
      {"online on a zero input", {"online", "--spec", "fir(n=10) | online(every=10, init=100)", "--data", "@z.csv"},
       {{"z.csv", zero_u(300)}}, 3, "input 'u' is zero in each of the first 100 samples"},
      {"online: a column chosen twice", {"online", "--spec", "fir(n=10) | online(init=100)", "--data", "@d.csv", "--output",
                                         "y,y"},
       {{"d.csv", good}}, 2, "chosen twice"},
      {"online: --out is no option of online (no guessing --output)",
       {"online", "--spec", "fir(n=10) | online(init=100)", "--data", "@d.csv", "--out", "r.json"}, {{"d.csv", good}}, 2,
       "--out"},
      {"online: a header naming a column twice, at its line", {"online", "--spec", "fir(n=10) | online(init=100)", "--data",
                                                               "@dup.csv"},
       {{"dup.csv", "# a comment\nu,u,y\n1,2,3\n"}}, 3, "dup.csv:2:"},
      {"rpem: init below what the largest order needs", {"fit", "--spec", "oe(nb=20, nf=20) | rpem(init=10)", "--data",
                                                         "@d.csv"},
       {{"d.csv", good}}, 2, "init = 10 is too small", 3},
      {"rpem on a record shorter than init", {"fit", "--spec", "oe(nb=2, nf=2) | rpem(init=1000)", "--data", "@d.csv"},
       {{"d.csv", good}}, 3, "rpem(init=1000) needs at least 1000 samples"},
      {"study: --data a missing folder", {"study", "--data", "@nosuch/dir", "--estimator", "fir(n=10) | ls", "--out", "@s"},
       {}, 3, "no such folder"},
      {"study: --out a folder of other files", {"study", "--data", "bank(systems=1, N=50)", "--estimator", "fir(n=10) | ls",
                                                "--out", "@ne"},
       {{"ne/x", "mine\n"}}, 6, "is not a study folder"},
      {"study: --out where no folder can be made", {"study", "--data", "bank(systems=1, N=50)", "--estimator",
                                                    "fir(n=10) | ls", "--out", "/proc/bayesid-study"},
       {}, 6, "cannot create the folder"},
      {"study --only: --result into the study's own folder",
       {"study", "--study", "@st/study.json", "--only", "bank/0/LS", "--result", "@st/runs.jsonl"}, {}, 6,
       "is inside the study folder",  1,
       [](const fs::path& d) {
         REQUIRE(run_cli({"study", "--quiet", "--plot", "none", "--data", "bank(systems=1, N=50)", "--estimator",
                          "LS=fir(n=10) | ls", "--out", (d / "st").string()})
                     .code == 0);
       }},
      {"simulate --out a regular file", {"simulate", "--spec", "bank(systems=1, N=20)", "--out", "@f"}, {{"f", "x\n"}}, 6,
       "is a regular file, not a folder"},
      {"simulate: arm with a sensor link the robot does not have", {"simulate", "--spec", "arm(samples=50, sensor='nosuch')",
                                                                   "--out", "@o"},
       {}, 2, "link 'nosuch' is not on the chain"},
      {"simulate: armax beyond its size bound", {"simulate", "--spec", "armax(systems=1000000000)", "--out", "@o"}, {}, 2,
       "more than the 1e+09 an armax bank may hold", 3},

      {"check: negative --points", {"check", "kernel", "tc", "--points", "-5"}, {}, 2,
       "--points -5: the number of random interior points is 0 to 100000"},
      {"check: --points beyond its bound", {"check", "kernel", "tc", "--points", "2000000000"}, {}, 2,
       "the number of random interior points is 0 to 100000"},

      // --- what must work (exit 0, nothing on stderr, no file touched) ---------
      {"help", {"help"}, {}, 0, "", 0},
      {"help fit", {"help", "fit"}, {}, 0, "", 0},
      {"--version", {"--version"}, {}, 0, "", 0},
      {"explain", {"explain", "fir(n=20) | ml | eb"}, {}, 0, "", 0},
      {"explain fixed for two inputs", {"explain", "fir(n=20) | fixed(u1.lambda=1, u1.beta=0.5, u2.lambda=2, u2.beta=0.6) | eb",
                                        "--input", "a,b"},
       {}, 0, "", 0},
      {"plugins", {"plugins"}, {}, 0, "", 0},
      {"fit", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", good}}, 0, "", 0},
      {"BOM and CRLF", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", "\xEF\xBB\xBF" + fir_csv(300, 1, 1, 7, "\r\n")}},
       0, "", 0},
      {"lone CR line ends", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", fir_csv(300, 1, 1, 7, "\r")}}, 0, "", 0},
      {"tabs, no header", {"fit", "--spec", spec, "--data", "@d.txt", "--columns", "t,u,y"},
       {{"d.txt", fir_csv(300, 1, 1, 7, "\n", "\t", false)}}, 0, "", 0},
      {"quoted header", {"fit", "--spec", spec, "--data", "@d.csv"},
       {{"d.csv", "\"t\",\"u\",\"y\"" + good.substr(good.find('\n'))}}, 0, "", 0},
      {"huge values", {"fit", "--spec", "fir(n=10) | ml | eb", "--data", "@d.csv"}, {{"d.csv", fir_csv(300, 1e150, 1e150)}},
       0, "", 0},
      {"tiny values", {"fit", "--spec", "fir(n=10) | ml | eb", "--data", "@d.csv"},
       {{"d.csv", fir_csv(300, 1e-150, 1e-150)}}, 0, "", 0},
      {"tiny input, huge output", {"fit", "--spec", "fir(n=10) | ml | eb", "--data", "@d.csv"},
       {{"d.csv", fir_csv(300, 1e-70, 1e70)}}, 0, "", 0},
      {"g beyond a double", {"fit", "--spec", "fir(n=10) | ml | eb", "--data", "@d.csv"},
       {{"d.csv", fir_csv(300, 1e-160, 1e160)}}, 5, "beyond the range of a double"},
      {"input at 1e-300", {"fit", "--spec", "fir(n=10) | ml(sigma2=hyper) | eb", "--data", "@d.csv"},
       {{"d.csv", fir_csv(300, 1e-300, 1e-150)}}, 0, "", 0},
      {"noise variance beyond a double", {"fit", "--spec", "fir(n=10) | ml | eb", "--data", "@d.csv"},
       {{"d.csv", fir_csv(300, 1e-300, 1e-300)}}, 5, "sigma2 would be about 1e-60"},
      {"nonzero constant output", {"fit", "--spec", spec, "--data", "@d.csv"}, {{"d.csv", constant_y(200, 3.0)}}, 0, "",
       0},
      {"simulate into an empty folder", {"simulate", "--spec", "bank(systems=1, N=20)", "--out", "@empty"}, {}, 0,
       "wrote 1 record", 1, [](const fs::path& d) { fs::create_directory(d / "empty"); }},
  };
}

}  // namespace

TEST_CASE("the CLI table: exit codes, one-line errors, nothing created or changed") {
  const auto rows = table();
  CHECK(rows.size() >= 80);
  MESSAGE("CLI table: " << rows.size() << " cases");
  for (const auto& c : rows) {
    CAPTURE(c.name);
    const fs::path dir = temp_dir("table");
    for (const auto& [name, content] : c.files) {
      fs::create_directories((dir / name).parent_path());
      write_file(dir / name, content);
    }
    if (c.setup) c.setup(dir);
    const auto before = snapshot(dir);
    const CliResult r = run_case(c, dir);
    INFO("stdout: " << r.out.substr(0, 400));
    INFO("stderr: " << r.err);
    CHECK(r.code == c.code);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == c.lines);
    if (c.lines > 0) {
      CHECK(r.err.back() == '\n');
      CHECK(r.err.find(c.message) != std::string::npos);
    }
    if (c.code != 0) CHECK(r.err.rfind(c.lines == 3 ? "spec error: " : "", 0) == 0);
    if (c.code == 0 && c.args.size() > 1 && c.args[0] == "fit") {
      // A fit that succeeds says nothing alarming about the data's scale.
      CHECK(r.out.find("exactly") == std::string::npos);
      CHECK(r.out.find("\"g\"") != std::string::npos);
    }
    if (c.name.rfind("simulate into an empty", 0) == 0) {
      CHECK(fs::exists(dir / "empty" / "001.csv"));
      CHECK(fs::exists(dir / "empty" / "spec.txt"));
    } else {
      CHECK(snapshot(dir) == before);
    }
    fs::remove_all(dir);
  }
}

TEST_CASE("simulate --force replaces a larger earlier bank whole: no stale records") {
  const fs::path dir = temp_dir("simulate-force");
  const std::string out = (dir / "bank").string();
  const auto first = run_cli({"simulate", "--spec", "bank(systems=5, N=30)", "--out", out});
  REQUIRE(first.code == 0);
  CHECK(fs::exists(dir / "bank" / "005.truth.csv"));
  // Without --force a non-empty folder is refused and left as it was.
  const auto before = snapshot(dir);
  const auto refused = run_cli({"simulate", "--spec", "bank(systems=2, N=30)", "--out", out});
  CHECK(refused.code == 6);
  CHECK(refused.err.find("--force") != std::string::npos);
  CHECK(snapshot(dir) == before);
  // With --force: exactly the new bank, and nothing hidden left beside it.
  const auto second = run_cli({"simulate", "--spec", "bank(systems=2, N=30)", "--out", out, "--force"});
  REQUIRE(second.code == 0);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir / "bank")) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  CHECK(names == std::vector<std::string>{"001.csv", "001.truth.csv", "002.csv", "002.truth.csv", "spec.txt"});
  CHECK(read_file(dir / "bank" / "spec.txt").find("systems=2") != std::string::npos);
  std::vector<std::string> top;
  for (const auto& e : fs::directory_iterator(dir)) top.push_back(e.path().filename().string());
  CHECK(top == std::vector<std::string>{"bank"});
}

TEST_CASE("a simulate killed halfway leaves the target folder as it was") {
  const fs::path dir = temp_dir("simulate-killed");
  const fs::path out = dir / "bank";
  REQUIRE(run_cli({"simulate", "--spec", "bank(systems=1, N=20)", "--out", out.string()}).code == 0);
  const auto before = snapshot(out);
  // A bank that takes seconds to write, killed after a moment.
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    const std::string spec = "bank(systems=2000, N=5000)";
    ::execl(BAYESID_CLI, BAYESID_CLI, "simulate", "--spec", spec.c_str(), "--out", out.c_str(), "--force",
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::usleep(400000);
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  CHECK(WIFSIGNALED(status));
  CHECK(snapshot(out) == before);
  // SIGINT (Ctrl-C): the record in hand finishes, the hidden folder is removed, one line, exit 6.
  // (SIGKILL leaves its hidden folder behind: nothing can run then. Removed here first.)
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().filename() != "bank") fs::remove_all(entry.path());
  int pipe_fds[2];
  REQUIRE(::pipe(pipe_fds) == 0);
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    ::dup2(pipe_fds[1], 2);
    ::close(pipe_fds[0]);
    const std::string spec = "bank(systems=2000, N=5000)";
    ::execl(BAYESID_CLI, BAYESID_CLI, "simulate", "--spec", spec.c_str(), "--out", out.c_str(), "--force",
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(pipe_fds[1]);
  // Once its hidden folder exists the handler is in place (it is installed first).
  const auto hidden = [&] {
    for (const auto& entry : fs::directory_iterator(dir))
      if (entry.path().filename() != "bank") return true;
    return false;
  };
  for (int i = 0; i < 2000 && !hidden(); ++i) ::usleep(5000);
  REQUIRE(hidden());
  ::usleep(100000);
  ::kill(child, SIGINT);
  std::string err;
  char buffer[512];
  for (ssize_t n; (n = ::read(pipe_fds[0], buffer, sizeof buffer)) > 0;) err.append(buffer, static_cast<std::size_t>(n));
  ::close(pipe_fds[0]);
  ::waitpid(child, &status, 0);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 6);
  CHECK_MESSAGE(err.find("interrupted by SIGINT") != std::string::npos, err);
  CHECK(std::count(err.begin(), err.end(), '\n') == 1);
  CHECK(snapshot(out) == before);
  for (const auto& entry : fs::directory_iterator(dir))  // no hidden folder left beside it
    CHECK_MESSAGE(entry.path().filename() == "bank", entry.path().string());
}

TEST_CASE("out of memory is exit 7 with one line that says so") {
  // fir(n=8000): R alone is 8000² doubles (512 MB), Φ more; allow the process 600 MB of
  // address space, so the first large allocation fails at once.
  const fs::path dir = temp_dir("oom");
  write_file(dir / "d.csv", fir_csv(9000));
  const std::string command = "ulimit -v 600000; exec " + shell_quote(BAYESID_CLI) + " fit --spec 'fir(n=8000) | ls' --data " +
                              shell_quote((dir / "d.csv").string());
  const CliResult r = run_program("/bin/sh", {"-c", command});
  INFO("stderr: " << r.err);
  if (r.err.find("Sanitizer") != std::string::npos) {
    // A sanitizer build reserves terabytes of shadow memory and cannot start under
    // ulimit -v: what can be checked is that it said so and did not report success.
    CHECK(r.code != 0);
    return;
  }
  CHECK(r.code == 7);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK(r.err.rfind("resource error: out of memory", 0) == 0);
}

TEST_CASE("the summary of a --split fit gives the record length and the estimation rows apart") {
  const fs::path dir = temp_dir("summary-split");
  write_file(dir / "d.csv", fir_csv(400));
  const CliResult r = run_cli({"fit", "--spec", "fir(n=10) | ls", "--data", (dir / "d.csv").string(), "--split", "0.25",
                               "--format", "summary"});
  INFO("stderr: " << r.err);
  CHECK(r.code == 0);
  CHECK(r.out.find("(400 samples, the first 100 for estimation)") != std::string::npos);
  CHECK(r.out.find("validation       300 rows") != std::string::npos);
}
