// Data readers and writers: CSV with a header, whitespace columns without one.
#include "bayesid/dataset.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "bayesid/error.hpp"
#include "bayesid/io.hpp"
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

namespace {
std::vector<std::string> default_names(const char* stem, Eigen::Index count) {
  if (count == 1) return {stem};
  std::vector<std::string> names;
  for (Eigen::Index i = 0; i < count; ++i) names.push_back(fmt::format("{}{}", stem, i + 1));
  return names;
}
}  // namespace

void Dataset::name_columns() {
  if (input_names.empty()) input_names = default_names("u", inputs());
  if (output_names.empty()) output_names = default_names("y", outputs());
}

Dataset Dataset::from(const Eigen::Ref<const Eigen::MatrixXd>& u_columns, const Eigen::Ref<const Eigen::MatrixXd>& y_columns,
                      std::vector<std::string> inputs_named, std::vector<std::string> outputs_named,
                      std::string record_source) {
  Dataset d;
  d.source = std::move(record_source);
  d.input_names = std::move(inputs_named);
  d.output_names = std::move(outputs_named);
  d.u = u_columns;
  d.y = y_columns;
  d.name_columns();
  d.validate();
  return d;
}

Dataset Dataset::from(std::span<const double> u_values, std::span<const double> y_values, std::string record_source) {
  // (validate() refuses sequences of different lengths, as it refuses matrices)
  return from(Eigen::Map<const Eigen::MatrixXd>(u_values.data(), static_cast<Eigen::Index>(u_values.size()), 1),
              Eigen::Map<const Eigen::MatrixXd>(y_values.data(), static_cast<Eigen::Index>(y_values.size()), 1), {}, {},
              std::move(record_source));
}

void Dataset::validate() const {
  if (u.rows() != y.rows())
    throw DataError(fmt::format("the inputs have {} row{} and the outputs {}: every sample needs both", u.rows(),
                                u.rows() == 1 ? "" : "s", y.rows()),
                    source);
  if (y.cols() == 0) throw DataError("the record has no output column", source);
  const auto check_names = [&](const std::vector<std::string>& names, Eigen::Index columns, const char* what) {
    if (static_cast<Eigen::Index>(names.size()) != columns)
      throw DataError(fmt::format("{} {} name{} for {} {} column{}", names.size(), what, names.size() == 1 ? "" : "s",
                                  columns, what, columns == 1 ? "" : "s"),
                      source);
    for (std::size_t i = 0; i < names.size(); ++i)
      for (std::size_t j = 0; j < i; ++j)
        if (names[i] == names[j])
          throw DataError(fmt::format("two {} columns are both named '{}'", what, names[i]), source);
  };
  check_names(input_names, inputs(), "input");
  check_names(output_names, outputs(), "output");
  const auto check_finite = [&](const Eigen::MatrixXd& m, const std::vector<std::string>& names, std::size_t offset) {
    for (Eigen::Index j = 0; j < m.cols(); ++j)
      for (Eigen::Index i = 0; i < m.rows(); ++i)
        if (!std::isfinite(m(i, j)))
          throw DataError(fmt::format("{} in column '{}' at sample {}: every value must be finite",
                                      std::isnan(m(i, j)) ? "NaN" : "an infinite value",
                                      names[static_cast<std::size_t>(j)], i + 1),
                          source, static_cast<std::size_t>(i + 1), offset + static_cast<std::size_t>(j) + 1);
  };
  check_finite(u, input_names, 0);
  check_finite(y, output_names, static_cast<std::size_t>(inputs()));
}

Dataset Dataset::output(Eigen::Index index) const {
  if (index < 0 || index >= outputs())
    throw DataError(fmt::format("output {} is outside the record's {} outputs (0-based)", index, outputs()), source);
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

std::string_view unquote(std::string_view cell) {
  if (cell.size() >= 2 && cell.front() == '"' && cell.back() == '"') return cell.substr(1, cell.size() - 2);
  return cell;
}

// Cells of one line: comma-separated when the file uses commas, else whitespace.
// A cell in double quotes loses them ("u" is u).
std::vector<std::string_view> cells(std::string_view line, bool comma) {
  std::vector<std::string_view> out;
  if (comma) {
    std::size_t start = 0;
    while (true) {
      const std::size_t at = line.find(',', start);
      out.push_back(unquote(text::trim(line.substr(start, at == std::string_view::npos ? line.npos : at - start))));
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
      out.push_back(unquote(line.substr(start, i - start)));
    }
  }
  return out;
}

// A cell as quoted in a message: at most 40 bytes, control bytes shown as '?'.
std::string shown(std::string_view cell) {
  std::string out(cell.substr(0, 40));
  for (char& c : out)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  if (cell.size() > 40) out += "...";
  return out;
}

enum class CellStatus { ok, empty, non_numeric, non_finite, out_of_range };

CellStatus parse_number(std::string_view cell, double& x) {
  if (cell.empty()) return CellStatus::empty;
  const char* first = cell.data();
  const char* last = cell.data() + cell.size();
  // from_chars takes a leading '-' but not '+'; skip one '+', and never a second sign ("+-5").
  if (*first == '+') {
    ++first;
    if (first == last || *first == '-' || *first == '+') return CellStatus::non_numeric;
  }
  auto [ptr, ec] = std::from_chars(first, last, x);
  if (ec == std::errc::result_out_of_range && ptr == last) return CellStatus::out_of_range;
  if (ec != std::errc() || ptr != last) return CellStatus::non_numeric;
  if (!std::isfinite(x)) return CellStatus::non_finite;
  return CellStatus::ok;
}

bool is_number(std::string_view cell) {
  double x;
  const CellStatus s = parse_number(cell, x);
  return s == CellStatus::ok || s == CellStatus::non_finite || s == CellStatus::out_of_range;
}

}  // namespace

Table parse_table(std::string_view content, const std::string& source, const ReadOptions& options) {
  // Lines end in "\n", "\r\n" or a lone "\r"; numbers count every line, blank and comment ones too.
  std::vector<Line> lines;
  {
    std::size_t start = 0, number = 0;
    while (start <= content.size()) {
      const std::size_t at = content.find_first_of("\r\n", start);
      std::string_view raw = content.substr(start, at == std::string_view::npos ? content.npos : at - start);
      ++number;
      if (number == 1 && raw.size() >= 3 && raw.substr(0, 3) == "\xEF\xBB\xBF") raw.remove_prefix(3);  // UTF-8 BOM
      for (char c : raw) {
        const auto uc = static_cast<unsigned char>(c);
        if ((uc < 0x20 && c != '\t') || uc == 0x7f)
          throw DataError(fmt::format("the file is binary, not text (byte 0x{:02x})", static_cast<unsigned>(uc)),
                          source, number);
      }
      if (raw.size() > options.max_line_bytes)
        throw DataError(fmt::format("line is longer than {} bytes (is this a data file?)", options.max_line_bytes),
                        source, number);
      const std::string_view trimmed = text::trim(raw);
      if (!trimmed.empty() && trimmed.front() != '#') lines.push_back({number, trimmed});
      if (at == std::string_view::npos) break;
      start = at + 1;
      if (content[at] == '\r' && start < content.size() && content[start] == '\n') ++start;
    }
  }
  if (lines.empty()) throw DataError("the file is empty (no data rows)", source);

  const bool comma = lines.front().text.find(',') != std::string_view::npos;
  Table table;
  table.source = source;
  std::size_t first_data = 0;
  const auto check_cells = [&](const std::vector<std::string_view>& row, std::size_t number) {
    for (std::size_t c = 0; c < row.size(); ++c)
      if (row[c].size() > options.max_cell_bytes)
        throw DataError(fmt::format("cell '{}' is longer than {} bytes", shown(row[c]), options.max_cell_bytes), source,
                        number, c + 1);
  };
  const auto head = cells(lines.front().text, comma);
  check_cells(head, lines.front().number);
  // A header line has only names; a data row only numbers (and empty or bad cells,
  // reported below). A first line with both is neither: say so.
  std::size_t first_name = head.size(), first_number = head.size();
  for (std::size_t i = head.size(); i-- > 0;) {
    if (head[i].empty()) continue;
    (is_number(head[i]) ? first_number : first_name) = i;
  }
  const bool has_names = first_name < head.size(), has_numbers = first_number < head.size();
  if (has_names && has_numbers && options.columns.empty())
    throw DataError(fmt::format("the first line mixes numbers ('{}' in column {}) and names ('{}' in column {}): "
                                "a header line has only names, a data row only numbers",
                                shown(head[first_number]), first_number + 1, shown(head[first_name]), first_name + 1),
                    source, lines.front().number, first_name + 1);
  if (has_names && !has_numbers) {
    if (!options.columns.empty())
      throw DataError("the file has a header line; choose its columns by name (--input/--output) instead of "
                      "naming them with --columns",
                      source, lines.front().number);
    std::set<std::string_view> seen;
    for (std::size_t i = 0; i < head.size(); ++i) {
      const std::string_view name = head[i];
      if (name.empty()) throw DataError("empty column name in the header", source, lines.front().number, i + 1);
      if (!seen.insert(name).second)
        throw DataError(fmt::format("column name '{}' appears twice in the header", shown(name)), source,
                        lines.front().number, i + 1);
      table.names.emplace_back(name);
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
    for (const auto& n : options.columns) {
      if (n.empty()) throw DataError("--columns has an empty name", source);
      if (!seen.insert(n).second) throw DataError(fmt::format("--columns names '{}' twice", n), source);
    }
    table.names = options.columns;
  }

  const std::size_t ncols = table.names.size();
  const std::size_t nrows = lines.size() - first_data;
  if (nrows == 0) throw DataError("the file has a header but no data rows", source, lines.front().number);
  table.values.resize(static_cast<Eigen::Index>(nrows), static_cast<Eigen::Index>(ncols));
  for (std::size_t r = 0; r < nrows; ++r) {
    const Line& line = lines[first_data + r];
    const auto row = cells(line.text, comma);
    check_cells(row, line.number);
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
          throw DataError(fmt::format("non-numeric cell '{}' in column '{}'", shown(row[c]), table.names[c]), source,
                          line.number, c + 1);
        case CellStatus::non_finite:
          throw DataError(fmt::format("non-finite value '{}' in column '{}' (NaN and Inf are not data)", shown(row[c]),
                                      table.names[c]),
                          source, line.number, c + 1);
        case CellStatus::out_of_range:
          throw DataError(fmt::format("value '{}' in column '{}' is out of the range of a double", shown(row[c]),
                                      table.names[c]),
                          source, line.number, c + 1);
      }
      table.values(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = x;
    }
  }
  return table;
}

Table read_table(const fs::path& file, const ReadOptions& options) {
  return parse_table(read_input_file(file, options.max_bytes), file.string(), options);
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
  // Every name must read back as itself (read_table's header rules).
  std::set<std::string_view> seen;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const std::string& name = names[i];
    const bool readable = !name.empty() && name == text::trim(name) && name.find_first_of(",\"") == name.npos &&
                          std::none_of(name.begin(), name.end(),
                                       [](char c) { return static_cast<unsigned char>(c) < 0x20 || c == 0x7f; }) &&
                          !(i == 0 && name.front() == '#') && !is_number(name);
    if (!readable)
      throw DataError(fmt::format("column name '{}' cannot be written as a CSV header name (it must be non-empty, "
                                  "not a number, without commas, quotes, control characters or surrounding blanks)",
                                  shown(name)),
                      file.string());
    if (!seen.insert(name).second)
      throw DataError(fmt::format("column name '{}' appears twice", shown(name)), file.string());
  }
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
