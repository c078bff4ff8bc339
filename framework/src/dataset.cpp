// Data readers and writers: CSV with a header, whitespace columns without one.
#include "bayesid/dataset.hpp"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "bayesid/error.hpp"
#include "bayesid/pipeline.hpp"
#include "text.hpp"

namespace bayesid {

namespace fs = std::filesystem;

Dataset Dataset::slice(Eigen::Index first, Eigen::Index count) const {
  if (first < 0 || count < 0 || first + count > samples())
    throw DataError(fmt::format("rows [{}, {}) are outside the record of {} samples", first, first + count, samples()),
                    source);
  Dataset d = *this;
  d.u = u.middleRows(first, count);
  d.y = y.middleRows(first, count);
  return d;
}

Dataset Dataset::output(Eigen::Index index) const {
  Dataset d = *this;
  d.y = y.col(index);
  d.output_names = {output_names.at(static_cast<std::size_t>(index))};
  return d;
}

Eigen::Index Table::column(const std::string& name) const {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<Eigen::Index>(i);
  throw DataError(fmt::format("no column named '{}' (the columns are {}){}", name, text::quoted_list(names),
                              text::did_you_mean(text::closest(name, names))),
                  source);
}

namespace {

struct Line {
  std::size_t number;  // 1-based
  std::string_view text;
};

// Cells of one line: comma-separated when the file uses commas, else whitespace.
std::vector<std::string_view> cells(std::string_view line, bool comma) {
  std::vector<std::string_view> out;
  if (comma) {
    std::size_t start = 0;
    while (true) {
      const std::size_t at = line.find(',', start);
      std::string_view cell = text::trim(line.substr(start, at == std::string_view::npos ? line.npos : at - start));
      if (cell.size() >= 2 && cell.front() == '"' && cell.back() == '"') cell = cell.substr(1, cell.size() - 2);
      out.push_back(cell);
      if (at == std::string_view::npos) break;
      start = at + 1;
    }
  } else {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
      if (i >= line.size()) break;
      const std::size_t start = i;
      while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
      out.push_back(line.substr(start, i - start));
    }
  }
  return out;
}

enum class CellStatus { ok, empty, non_numeric, non_finite };

CellStatus parse_number(std::string_view cell, double& x) {
  if (cell.empty()) return CellStatus::empty;
  const char* first = cell.data();
  const char* last = cell.data() + cell.size();
  if (*first == '+') ++first;
  auto [ptr, ec] = std::from_chars(first, last, x);
  if (ec == std::errc::result_out_of_range) return CellStatus::non_finite;
  if (ec != std::errc() || ptr != last) return CellStatus::non_numeric;
  if (!std::isfinite(x)) return CellStatus::non_finite;
  return CellStatus::ok;
}

bool looks_like_header(const std::vector<std::string_view>& row) {
  for (auto cell : row) {
    double x;
    const CellStatus s = parse_number(cell, x);
    if (s == CellStatus::non_numeric) {
      // "nan"/"inf" parse as numbers; anything else that is not a number is a name.
      return true;
    }
  }
  return false;
}

}  // namespace

Table parse_table(std::string_view content, const std::string& source, const ReadOptions& options) {
  if (content.find('\0') != std::string_view::npos) throw DataError("the file is binary, not text", source);
  std::vector<Line> lines;
  {
    std::size_t start = 0, number = 0;
    while (start <= content.size()) {
      std::size_t at = content.find('\n', start);
      std::string_view raw = content.substr(start, at == std::string_view::npos ? content.npos : at - start);
      ++number;
      if (!raw.empty() && raw.back() == '\r') raw.remove_suffix(1);
      if (number == 1 && raw.size() >= 3 && raw.substr(0, 3) == "\xEF\xBB\xBF") raw.remove_prefix(3);  // UTF-8 BOM
      const std::string_view trimmed = text::trim(raw);
      if (!trimmed.empty() && trimmed.front() != '#') lines.push_back({number, trimmed});
      if (at == std::string_view::npos) break;
      start = at + 1;
    }
  }
  if (lines.empty()) throw DataError("the file is empty (no data rows)", source);

  const bool comma = lines.front().text.find(',') != std::string_view::npos;
  Table table;
  table.source = source;
  std::size_t first_data = 0;
  const auto head = cells(lines.front().text, comma);
  if (looks_like_header(head)) {
    if (!options.columns.empty())
      throw DataError("the file has a header line; choose its columns by name (--input/--output) instead of "
                      "naming them with --columns",
                      source, lines.front().number);
    std::set<std::string> seen;
    for (std::size_t i = 0; i < head.size(); ++i) {
      std::string name(head[i]);
      if (name.size() >= 2 && name.front() == '"' && name.back() == '"') name = name.substr(1, name.size() - 2);
      if (name.empty()) throw DataError("empty column name in the header", source, lines.front().number, i + 1);
      if (!seen.insert(name).second)
        throw DataError(fmt::format("column name '{}' appears twice in the header", name), source, lines.front().number,
                        i + 1);
      table.names.push_back(std::move(name));
    }
    table.had_header = true;
    first_data = 1;
  } else {
    if (options.columns.empty())
      throw DataError(fmt::format("the file has no header line: name its {} column{} with --columns (e.g. --columns "
                                  "{})",
                                  head.size(), head.size() == 1 ? "" : "s",
                                  head.size() == 2 ? "u,y" : (head.size() == 3 ? "t,u,y" : "a,b,...")),
                      source, lines.front().number);
    if (options.columns.size() != head.size())
      throw DataError(fmt::format("the file has {} column{} but --columns names {}", head.size(),
                                  head.size() == 1 ? "" : "s", options.columns.size()),
                      source, lines.front().number);
    std::set<std::string> seen;
    for (const auto& n : options.columns)
      if (!seen.insert(n).second) throw DataError(fmt::format("--columns names '{}' twice", n), source);
    table.names = options.columns;
  }

  const std::size_t ncols = table.names.size();
  const std::size_t nrows = lines.size() - first_data;
  if (nrows == 0) throw DataError("the file has a header but no data rows", source, lines.front().number);
  table.values.resize(static_cast<Eigen::Index>(nrows), static_cast<Eigen::Index>(ncols));
  for (std::size_t r = 0; r < nrows; ++r) {
    const Line& line = lines[first_data + r];
    const auto row = cells(line.text, comma);
    if (row.size() != ncols)
      throw DataError(fmt::format("ragged row: {} cell{} where the file has {} column{}", row.size(),
                                  row.size() == 1 ? "" : "s", ncols, ncols == 1 ? "" : "s"),
                      source, line.number, std::min(row.size(), ncols) + 1);
    for (std::size_t c = 0; c < ncols; ++c) {
      double x = 0;
      switch (parse_number(row[c], x)) {
        case CellStatus::ok: break;
        case CellStatus::empty:
          throw DataError(fmt::format("empty cell in column '{}'", table.names[c]), source, line.number, c + 1);
        case CellStatus::non_numeric:
          throw DataError(fmt::format("non-numeric cell '{}' in column '{}'", row[c], table.names[c]), source,
                          line.number, c + 1);
        case CellStatus::non_finite:
          throw DataError(fmt::format("non-finite value '{}' in column '{}' (NaN and Inf are not data)", row[c],
                                      table.names[c]),
                          source, line.number, c + 1);
      }
      table.values(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = x;
    }
  }
  return table;
}

Table read_table(const fs::path& file, const ReadOptions& options) {
  std::error_code ec;
  if (fs::is_directory(file, ec)) throw DataError("is a folder, not a data file", file.string());
  std::ifstream in(file, std::ios::binary);
  if (!in) throw DataError("cannot open the file (does it exist?)", file.string());
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw DataError("cannot read the file", file.string());
  return parse_table(buffer.str(), file.string(), options);
}

Dataset select(const Table& table, const std::vector<std::string>& inputs, const std::vector<std::string>& outputs) {
  if (inputs.empty()) throw DataError("no input column chosen", table.source);
  if (outputs.empty()) throw DataError("no output column chosen", table.source);
  Dataset d;
  d.source = table.source;
  d.input_names = inputs;
  d.output_names = outputs;
  const Eigen::Index n = table.values.rows();
  d.u.resize(n, static_cast<Eigen::Index>(inputs.size()));
  d.y.resize(n, static_cast<Eigen::Index>(outputs.size()));
  std::set<std::string> used;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    if (!used.insert(inputs[i]).second) throw DataError(fmt::format("column '{}' is chosen twice", inputs[i]), table.source);
    d.u.col(static_cast<Eigen::Index>(i)) = table.values.col(table.column(inputs[i]));
  }
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    if (!used.insert(outputs[i]).second)
      throw DataError(fmt::format("column '{}' is chosen both as input and output (or twice)", outputs[i]), table.source);
    d.y.col(static_cast<Eigen::Index>(i)) = table.values.col(table.column(outputs[i]));
  }
  return d;
}

void write_csv(const fs::path& file, const std::vector<std::string>& names, const Eigen::MatrixXd& values) {
  if (static_cast<Eigen::Index>(names.size()) != values.cols())
    throw std::logic_error("bayesid::write_csv: names and columns differ");
  std::string out = text::join(names, ",") + "\n";
  char buf[64];
  for (Eigen::Index r = 0; r < values.rows(); ++r) {
    for (Eigen::Index c = 0; c < values.cols(); ++c) {
      if (!std::isfinite(values(r, c)))
        throw NumericalError(fmt::format("non-finite value in row {} column '{}'", r + 1, names[static_cast<std::size_t>(c)]),
                             "writing " + file.string());
      auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, values(r, c));
      if (c) out += ',';
      out.append(buf, ptr);
    }
    out += '\n';
  }
  write_file_atomically(file, out);
}

std::vector<std::string> split_names(const std::string& value) {
  std::vector<std::string> out;
  for (const auto& item : text::split(value, ',')) {
    std::string name(text::trim(item));
    if (name.empty()) throw UsageError(fmt::format("empty name in the list '{}'", value));
    out.push_back(std::move(name));
  }
  return out;
}

}  // namespace bayesid
