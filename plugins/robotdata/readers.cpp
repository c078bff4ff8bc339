#include "readers.hpp"

#include <fmt/format.h>
#include <matio.h>

#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <algorithm>
#include <bit>
#include <charconv>
#include <climits>
#include <cstdint>
#include <cmath>
#include <memory>

namespace bayesid::robotdata {

namespace {

long parse_index(const std::string& s, const std::string& text) {
  long v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc{} || r.ptr != s.data() + s.size() || v < 1)
    throw UsageError(fmt::format("'{}': columns are 1-based integers, VAR[first:last]", text));
  return v;
}

struct MatCloser {
  void operator()(mat_t* m) const { Mat_Close(m); }
};
struct VarFreer {
  void operator()(matvar_t* v) const { Mat_VarFree(v); }
};

}  // namespace

Selection parse_selection(const std::string& text) {
  Selection s;
  s.text = text;
  const auto open = text.find('[');
  s.variable = text.substr(0, open);
  if (s.variable.empty()) throw UsageError(fmt::format("'{}': name a variable (VAR or VAR[first:last])", text));
  if (open == std::string::npos) return s;
  const auto colon = text.find(':', open);
  if (text.back() != ']' || colon == std::string::npos)
    throw UsageError(fmt::format("'{}': write a column range as VAR[first:last]", text));
  const long a = parse_index(text.substr(open + 1, colon - open - 1), text);
  const long b = parse_index(text.substr(colon + 1, text.size() - colon - 2), text);
  if (b < a) throw UsageError(fmt::format("'{}': the last column comes before the first", text));
  s.first = a - 1;
  s.count = b - a + 1;
  return s;
}

Eigen::MatrixXd read_mat(const std::filesystem::path& file, const Selection& selection) {
  // matio opens the file itself: check it is a regular file first (read_input_file's rules,
  // without reading a possibly large file twice) and record it as an input.
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw DataError(std::filesystem::exists(file, ec) ? "not a regular file" : "no such file", file.string());
  note_input(file);
  std::unique_ptr<mat_t, MatCloser> mat(Mat_Open(file.c_str(), MAT_ACC_RDONLY));
  if (!mat) throw DataError("not a MATLAB .mat file libmatio can read", file.string());
  // The variable's header first, then its values into a buffer of our own: a file whose
  // header declares more values than it stores would otherwise leave the rest of matio's
  // allocation (uninitialised memory) in the record.
  std::unique_ptr<matvar_t, VarFreer> var(Mat_VarReadInfo(mat.get(), selection.variable.c_str()));
  if (!var) {
    std::vector<std::string> names;
    Mat_Rewind(mat.get());
    while (matvar_t* info = Mat_VarReadNextInfo(mat.get())) {
      if (info->name) names.emplace_back(info->name);
      Mat_VarFree(info);
    }
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    throw DataError(fmt::format("no variable '{}' can be read (the file has: {}; a truncated or damaged file reads so "
                                "too)",
                                selection.variable, list.empty() ? "none" : list),
                    file.string());
  }
  if (var->rank != 2 || var->isComplex || var->class_type != MAT_C_DOUBLE)
    throw DataError(fmt::format("variable '{}' is not a real double matrix (rank {}, {}class {})", selection.variable,
                                var->rank, var->isComplex ? "complex, " : "", static_cast<int>(var->class_type)),
                    file.string());
  // At most 2^29 values (4 GiB) and dimensions that matio's int arguments hold.
  constexpr std::size_t max_values = std::size_t{1} << 29;
  if (var->dims[0] > static_cast<std::size_t>(INT_MAX) || var->dims[1] > static_cast<std::size_t>(INT_MAX) ||
      (var->dims[1] > 0 && var->dims[0] > max_values / var->dims[1]))
    throw DataError(fmt::format("variable '{}' declares {}×{} values, beyond what bayesid reads (2^29)", selection.variable,
                                var->dims[0], var->dims[1]),
                    file.string());
  const auto rows = static_cast<Eigen::Index>(var->dims[0]), cols = static_cast<Eigen::Index>(var->dims[1]);
  if (rows < 1 || cols < 1)
    throw DataError(fmt::format("variable '{}' is empty ({}×{})", selection.variable, rows, cols), file.string());
  // A NaN with a payload no computation makes marks the values the file did not supply.
  const double unset = std::bit_cast<double>(std::uint64_t{0x7ff4'0bad'0bad'0badULL});
  Eigen::MatrixXd values = Eigen::MatrixXd::Constant(rows, cols, unset);
  int start[2] = {0, 0}, stride[2] = {1, 1}, edge[2] = {static_cast<int>(rows), static_cast<int>(cols)};
  const bool read = Mat_VarReadData(mat.get(), var.get(), values.data(), start, stride, edge) == 0;
  const auto missing = [&](double x) { return std::bit_cast<std::uint64_t>(x) == std::bit_cast<std::uint64_t>(unset); };
  if (!read || std::any_of(values.data(), values.data() + values.size(), missing))
    throw DataError(fmt::format("variable '{}' declares {}×{} values, more than the file holds (a truncated or "
                                "damaged file)",
                                selection.variable, rows, cols),
                    file.string());
  const Eigen::Index first = selection.first, count = selection.count < 0 ? cols : selection.count;
  if (first + count > cols)
    throw DataError(fmt::format("'{}' asks for columns {}..{}, variable '{}' is {}×{}", selection.text, first + 1,
                                first + count, selection.variable, rows, cols),
                    file.string());
  Eigen::MatrixXd out = values.middleCols(first, count);  // column-major, as the file
  for (Eigen::Index r = 0; r < rows; ++r)
    for (Eigen::Index c = 0; c < count; ++c)
      if (!std::isfinite(out(r, c)))
        throw DataError(fmt::format("variable '{}' has a non-finite value ({}) in row {}, column {}", selection.variable,
                                    out(r, c), r + 1, first + c + 1),
                        file.string(), static_cast<std::size_t>(r + 1), static_cast<std::size_t>(first + c + 1));
  return out;
}

Eigen::MatrixXd read_panda(const std::filesystem::path& file, Eigen::Index columns) {
  const std::string text = read_input_file(file);
  std::vector<double> values;
  std::size_t line = 0, pos = 0;
  while (pos < text.size()) {
    const std::size_t end = std::min(text.find('\n', pos), text.size());
    ++line;
    std::string cell = text.substr(pos, end - pos);
    pos = end + 1;
    while (!cell.empty() && (cell.back() == '\r' || cell.back() == ' ' || cell.back() == '\t')) cell.pop_back();
    const auto start = cell.find_first_not_of(" \t");
    if (start == std::string::npos) continue;
    cell = cell.substr(start);
    double v = 0.0;
    const auto r = std::from_chars(cell.data(), cell.data() + cell.size(), v);
    if (r.ec != std::errc{} || r.ptr != cell.data() + cell.size())
      throw DataError(fmt::format("'{}' is not a number", escape_control(cell.substr(0, 40))), file.string(), line, 1);
    if (!std::isfinite(v)) throw DataError("non-finite value", file.string(), line, 1);
    values.push_back(v);
  }
  const auto n = static_cast<Eigen::Index>(values.size());
  if (n == 0) throw DataError("no numbers", file.string());
  if (n % columns != 0)
    throw DataError(fmt::format("{} numbers, not a whole number of {}-value samples (one number a line, {} lines a "
                                "sample)",
                                n, columns, columns),
                    file.string());
  // row-major: `columns` consecutive lines are one sample
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(values.data(), n / columns, columns);
}

}  // namespace bayesid::robotdata
