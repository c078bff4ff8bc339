// libFuzzer harness for the data reader (framework/src/dataset.cpp).
//
// Any input either reads as a table or throws a DataError (UsageError for
// split_names); anything else, a crash or a sanitizer report is a bug. A table that
// reads must hold what the reader promises: unique non-empty names, one per column,
// at least one row, every value finite; written back as CSV it reads back the same.
#include <bayesid/dataset.hpp>
#include <bayesid/error.hpp>

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace {

[[noreturn]] void bug(const char* what) {
  std::fprintf(stderr, "fuzz_csv: invariant broken: %s\n", what);
  std::abort();
}

bool plain_name(const std::string& name) {
  if (name.empty() || name.front() == '#') return false;
  bool letter = false;
  for (char c : name) {
    const bool alpha = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
    if (!alpha && !(c >= '0' && c <= '9') && c != '.') return false;
    letter = letter || alpha;
  }
  return letter && name != "nan" && name != "inf" && name != "infinity";
}

void check_table(const bayesid::Table& t, const bayesid::ReadOptions& options) {
  if (t.values.rows() < 1) bug("a table without rows");
  if (static_cast<std::size_t>(t.values.cols()) != t.names.size()) bug("names and columns differ");
  if (t.had_header == !options.columns.empty()) bug("header and --columns both or neither");
  std::set<std::string> seen;
  for (const auto& n : t.names) {
    if (n.empty()) bug("empty column name");
    if (!seen.insert(n).second) bug("duplicate column name");
  }
  if (!t.values.allFinite()) bug("a non-finite value was read");
  if (t.names.size() >= 2) {
    const bayesid::Dataset d = bayesid::select(t, {t.names.front()}, {t.names.back()});
    if (d.samples() != t.values.rows() || d.u(0, 0) != t.values(0, 0)) bug("select picked other values");
  }
}

// The CSV that write_csv would write, read back: bit-exact.
void check_round_trip(const bayesid::Table& t) {
  for (const auto& n : t.names)
    if (!plain_name(n)) return;
  std::string csv;
  for (std::size_t i = 0; i < t.names.size(); ++i) csv += (i ? "," : "") + t.names[i];
  csv += '\n';
  char buf[64];
  for (Eigen::Index r = 0; r < t.values.rows(); ++r) {
    for (Eigen::Index c = 0; c < t.values.cols(); ++c) {
      auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, t.values(r, c));
      if (c) csv += ',';
      csv.append(buf, ptr);
    }
    csv += '\n';
  }
  const bayesid::Table back = bayesid::parse_table(csv, "round-trip");
  if (back.names != t.names || back.values.rows() != t.values.rows() || back.values.cols() != t.values.cols())
    bug("the written table reads back with another shape");
  for (Eigen::Index r = 0; r < t.values.rows(); ++r)
    for (Eigen::Index c = 0; c < t.values.cols(); ++c)
      if (std::bit_cast<std::uint64_t>(back.values(r, c)) != std::bit_cast<std::uint64_t>(t.values(r, c)))
        bug("a value does not read back bit-exactly");
}

void attempt(std::string_view text, std::vector<std::string> columns) {
  bayesid::ReadOptions options;
  options.columns = std::move(columns);
  try {
    const bayesid::Table t = bayesid::parse_table(text, "fuzz.csv", options);
    check_table(t, options);
    check_round_trip(t);
  } catch (const bayesid::DataError& e) {
    if (e.file() != "fuzz.csv" && e.file() != "round-trip") bug("a DataError names another file");
    if (std::string_view(e.what()).empty()) bug("an empty error message");
    if (e.file() == "round-trip") bug("the written table does not read back");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  attempt(text, {});
  attempt(text, {"u", "y"});
  attempt(text, {"t", "u", "y"});
  try {
    for (const auto& name : bayesid::split_names(std::string(text)))
      if (name.empty()) bug("split_names returned an empty name");
  } catch (const bayesid::UsageError&) {
  }
  return 0;
}
