// bayesid — the one exception hierarchy (DESIGN.md §7).
//
// Every error the library raises derives from bayesid::Error and carries the exit
// code the CLI maps it to. The classes have out-of-line key functions in
// libbayesid.so, so a plugin can throw them and the host can catch them by type.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

namespace bayesid {

/// Exit codes of the `bayesid` command; one per error kind.
enum class ExitCode : int {
  ok = 0,
  internal = 1,   ///< a bug: an exception that is not a bayesid::Error
  usage = 2,      ///< bad command line or spec string
  data = 3,       ///< unreadable or invalid data file
  plugin = 4,     ///< a plugin could not be loaded or registered
  numerical = 5,  ///< a numerical failure that could not be recovered
  output = 6,     ///< a result could not be written (or would not be written safely), or stdout failed
  resources = 7,  ///< out of memory
  study_failed_runs = 8,  ///< `bayesid study` completed, but some runs failed (recorded in runs.jsonl)
  study_incomplete = 9,   ///< `bayesid study` interrupted (SIGINT/SIGTERM) or incomplete (merge with runs missing)
};

/// `text` with every control character (and DEL) written as an escape (\n, \t, \x1b, ...),
/// so that a file name or message fits on one line of a report.
[[nodiscard]] std::string escape_control(const std::string& text);

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message);
  ~Error() override;
  /// The exit code the CLI returns for this error.
  [[nodiscard]] virtual ExitCode exit_code() const noexcept;
  /// A short word for the kind ("spec", "data", ...), used as the message prefix.
  [[nodiscard]] virtual const char* kind() const noexcept;
  /// The full human-readable report; one line except for SpecError (caret block).
  [[nodiscard]] virtual std::string report() const;
};

/// Bad command-line usage (unknown command, missing option, conflicting options).
class UsageError : public Error {
 public:
  using Error::Error;
  ~UsageError() override;
  [[nodiscard]] ExitCode exit_code() const noexcept override;
  [[nodiscard]] const char* kind() const noexcept override;
};

/// An error in a spec string: carries the spec and the byte range of the offending text.
class SpecError : public Error {
 public:
  SpecError(std::string message, std::string spec, std::size_t position, std::size_t length = 1);
  ~SpecError() override;
  [[nodiscard]] ExitCode exit_code() const noexcept override;
  [[nodiscard]] const char* kind() const noexcept override;
  /// "spec error: MESSAGE\n  SPEC\n  ^^^" — the message, the spec and a caret line.
  [[nodiscard]] std::string report() const override;

  [[nodiscard]] const std::string& spec() const noexcept { return spec_; }
  [[nodiscard]] std::size_t position() const noexcept { return position_; }
  [[nodiscard]] std::size_t length() const noexcept { return length_; }
  /// The message without the caret block.
  [[nodiscard]] const std::string& message() const noexcept { return message_; }

 private:
  std::string message_;
  std::string spec_;
  std::size_t position_;
  std::size_t length_;
};

/// Invalid data: a file, a 1-based row (line) and column; 0 means "not applicable".
class DataError : public Error {
 public:
  DataError(std::string message, std::string file = {}, std::size_t row = 0, std::size_t column = 0);
  ~DataError() override;
  [[nodiscard]] ExitCode exit_code() const noexcept override;
  [[nodiscard]] const char* kind() const noexcept override;
  [[nodiscard]] std::string report() const override;

  [[nodiscard]] const std::string& file() const noexcept { return file_; }
  [[nodiscard]] std::size_t row() const noexcept { return row_; }
  [[nodiscard]] std::size_t column() const noexcept { return column_; }
  [[nodiscard]] const std::string& message() const noexcept { return message_; }

 private:
  std::string message_;
  std::string file_;
  std::size_t row_;
  std::size_t column_;
};

/// A plugin that cannot be loaded or registered; names the file.
class PluginError : public Error {
 public:
  PluginError(std::string message, std::string file = {});
  ~PluginError() override;
  [[nodiscard]] ExitCode exit_code() const noexcept override;
  [[nodiscard]] const char* kind() const noexcept override;
  [[nodiscard]] const std::string& file() const noexcept { return file_; }

 private:
  std::string file_;
};

/// A numerical failure the code could not recover from (after jitter, rank-revealing
/// fallbacks, ...). `context` says where ("evidence", "ls stage", ...).
class NumericalError : public Error {
 public:
  NumericalError(std::string message, std::string context = {});
  ~NumericalError() override;
  [[nodiscard]] ExitCode exit_code() const noexcept override;
  [[nodiscard]] const char* kind() const noexcept override;
  [[nodiscard]] const std::string& context() const noexcept { return context_; }

 private:
  std::string context_;
};

/// A result that could not be written, or that bayesid refuses to write because it would
/// destroy something (an input of the run, a symbolic link, a device, a non-empty folder);
/// also a failed write to standard output. Names the file.
class OutputError : public Error {
 public:
  OutputError(std::string message, std::string file = {});
  ~OutputError() override;
  [[nodiscard]] ExitCode exit_code() const noexcept override;
  [[nodiscard]] const char* kind() const noexcept override;
  [[nodiscard]] const std::string& file() const noexcept { return file_; }

 private:
  std::string file_;
};

}  // namespace bayesid
