// bayesid — input/output records and their readers.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "bayesid/io.hpp"

namespace bayesid {

/// A (MIMO) input/output record sampled at a constant rate: N rows, nu inputs, ny outputs.
struct Dataset {
  std::string source;  ///< file path or generator spec, for messages and results
  std::vector<std::string> input_names;
  std::vector<std::string> output_names;
  Eigen::MatrixXd u;  ///< N × nu
  Eigen::MatrixXd y;  ///< N × ny
  double ts = 1.0;    ///< sampling period (informational)

  /// A record from matrices in memory: u is N × nu, y N × ny (any Eigen expression or
  /// mapped storage; copied). Unnamed columns are named as name_columns() does; the record
  /// is checked as validate() does, so a mismatch, a name count or a NaN/Inf is a DataError
  /// naming the row and column. `source` names the record in messages and results.
  [[nodiscard]] static Dataset from(const Eigen::Ref<const Eigen::MatrixXd>& u_columns,
                                    const Eigen::Ref<const Eigen::MatrixXd>& y_columns,
                                    std::vector<std::string> inputs_named = {},
                                    std::vector<std::string> outputs_named = {}, std::string record_source = "memory");
  /// One input and one output, as two sequences of equal length.
  [[nodiscard]] static Dataset from(std::span<const double> u_values, std::span<const double> y_values,
                                    std::string record_source = "memory");

  [[nodiscard]] Eigen::Index samples() const noexcept { return u.rows(); }
  [[nodiscard]] Eigen::Index inputs() const noexcept { return u.cols(); }
  [[nodiscard]] Eigen::Index outputs() const noexcept { return y.cols(); }
  /// Rows [first, first + count) as a new record.
  [[nodiscard]] Dataset slice(Eigen::Index first, Eigen::Index count) const;
  /// The record restricted to one output column.
  [[nodiscard]] Dataset output(Eigen::Index index) const;
  /// Name unnamed columns: with no input (output) names at all, the inputs are called
  /// "u" (one input) or "u1", "u2", ... and the outputs "y" or "y1", ... alike.
  void name_columns();
  /// Throw DataError unless this is a usable record: as many input as output rows, at
  /// least one output column, one name per column (distinct), every cell finite (the
  /// error names the row, 1-based, and the column, like the CSV reader's).
  void validate() const;
};

/// One regime of a time-varying truth (a truth file with columns g@K): the impulse response
/// valid from the 1-based sample `from` on.
struct TimedTruth {
  Eigen::Index from = 1;
  Eigen::MatrixXd g;  ///< length × nu
};

/// A numeric table read from a file: named columns, every cell finite.
struct Table {
  std::string source;
  std::vector<std::string> names;
  Eigen::MatrixXd values;  ///< rows × columns
  bool had_header = false;
  /// The index of column `name`; throws DataError naming the file and the columns it has.
  [[nodiscard]] Eigen::Index column(const std::string& name) const;
};

struct ReadOptions {
  /// Names for the columns of a file without a header (`--columns t,u,y`). Empty:
  /// the file must have a header line.
  std::vector<std::string> columns;
  /// Bounds on what a reader accepts (DataError with file:row:col beyond them): the whole
  /// file, one line, one cell. A number needs a few dozen bytes; these leave ample room
  /// while keeping a runaway input (a binary file, an endless line) from using all memory.
  std::uintmax_t max_bytes = default_max_input_bytes;
  std::size_t max_line_bytes = std::size_t{1} << 20;
  std::size_t max_cell_bytes = 256;
};

/// Read a numeric table. Accepts a CSV file with a header line (comma-separated) or a
/// whitespace/comma-separated file without one (then `options.columns` names the
/// columns). Lines starting with '#' and blank lines are skipped. Throws DataError
/// (file, line, column) for an empty file, ragged rows, non-numeric cells, NaN/Inf,
/// duplicate or missing column names, a line or cell beyond the bounds of `options`, and
/// a file that is not a regular file (a FIFO, /dev/zero: see read_input_file). The file
/// is recorded as an input of the run, so no writer of this process replaces it.
[[nodiscard]] Table read_table(const std::filesystem::path& file, const ReadOptions& options = {});
/// The same, for text already in memory (`source` names it in messages).
[[nodiscard]] Table parse_table(std::string_view text, const std::string& source, const ReadOptions& options = {});

/// Pick input and output columns by name (defaults: "u" and "y").
[[nodiscard]] Dataset select(const Table& table, const std::vector<std::string>& inputs = {"u"},
                             const std::vector<std::string>& outputs = {"y"});

/// Write a table as CSV with a header, atomically (temporary file, then rename).
void write_csv(const std::filesystem::path& file, const std::vector<std::string>& names,
               const Eigen::MatrixXd& values);

/// Split "a,b,c" into names; empty items are an error (UsageError).
[[nodiscard]] std::vector<std::string> split_names(const std::string& text);

}  // namespace bayesid
