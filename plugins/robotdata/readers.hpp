// Readers of measured robot data (thesis ch. 6): MATLAB .mat variables through libmatio, and
// the Franka Panda's text files (one number a line, 7 lines a sample). Every error is a
// DataError naming the file, the variable, and the row.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace bayesid::robotdata {

/// "VAR" or "VAR[a:b]" (1-based, inclusive columns of VAR).
struct Selection {
  std::string variable;
  Eigen::Index first = 0, count = -1;  ///< 0-based first column; -1: all
  std::string text;                    ///< as written
};
/// Parse a selection; throws UsageError.
[[nodiscard]] Selection parse_selection(const std::string& text);

/// The columns `selection` picks of a real 2-D numeric variable of a .mat file (rows are
/// samples). DataError for a missing file or variable (naming the variables it has), a
/// variable that is not a real numeric matrix, columns out of range, a non-finite value (its
/// row and column).
[[nodiscard]] Eigen::MatrixXd read_mat(const std::filesystem::path& file, const Selection& selection);

/// A Panda text file: `columns` numbers a sample, one a line. DataError naming the file and
/// line for a non-number, a non-finite value or a count not a multiple of `columns`.
[[nodiscard]] Eigen::MatrixXd read_panda(const std::filesystem::path& file, Eigen::Index columns);

}  // namespace bayesid::robotdata
