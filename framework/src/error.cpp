#include "bayesid/error.hpp"

#include <fmt/format.h>

#include <algorithm>

namespace bayesid {

std::string escape_control(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    const auto uc = static_cast<unsigned char>(c);
    if (uc >= 0x20 && uc != 0x7f) {
      out += c;
      continue;
    }
    switch (c) {
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default: out += fmt::format("\\x{:02x}", static_cast<unsigned>(uc));
    }
  }
  return out;
}

Error::Error(const std::string& message) : std::runtime_error(message) {}
Error::~Error() = default;
ExitCode Error::exit_code() const noexcept { return ExitCode::internal; }
const char* Error::kind() const noexcept { return "error"; }
std::string Error::report() const { return fmt::format("{} error: {}", kind(), escape_control(what())); }

UsageError::~UsageError() = default;
ExitCode UsageError::exit_code() const noexcept { return ExitCode::usage; }
const char* UsageError::kind() const noexcept { return "usage"; }

namespace {
std::string spec_what(const std::string& message, const std::string& spec, std::size_t position) {
  return fmt::format("{} (at offset {} of '{}')", message, position, spec);
}
}  // namespace

SpecError::SpecError(std::string message, std::string spec, std::size_t position, std::size_t length)
    : Error(spec_what(message, spec, position)),
      message_(std::move(message)),
      spec_(std::move(spec)),
      position_(std::min(position, spec_.size())),
      length_(std::max<std::size_t>(length, 1)) {}
SpecError::~SpecError() = default;
ExitCode SpecError::exit_code() const noexcept { return ExitCode::usage; }
const char* SpecError::kind() const noexcept { return "spec"; }

std::string SpecError::report() const {
  // A spec is one line; tabs and newlines in it are shown as spaces so the caret lines up.
  std::string shown = spec_;
  std::replace_if(shown.begin(), shown.end(), [](char c) { return c == '\n' || c == '\t' || c == '\r'; }, ' ');
  // Columns, not bytes: a UTF-8 character (in a string value) takes one column.
  const auto columns = [&](std::size_t from, std::size_t to) {
    std::size_t n = 0;
    for (std::size_t i = from; i < to && i < shown.size(); ++i)
      if ((static_cast<unsigned char>(shown[i]) & 0xC0) != 0x80) ++n;
    return n;
  };
  const std::size_t width = std::max<std::size_t>(1, columns(position_, position_ + length_));
  return fmt::format("spec error: {}\n  {}\n  {}{}", escape_control(message_), shown, std::string(columns(0, position_), ' '),
                     std::string(width, '^'));
}

namespace {
std::string data_what(const std::string& message, const std::string& file, std::size_t row, std::size_t column) {
  std::string where = file.empty() ? std::string("<data>") : file;
  if (row > 0) where += fmt::format(":{}", row);
  if (row > 0 && column > 0) where += fmt::format(":{}", column);
  return fmt::format("{}: {}", where, message);
}
}  // namespace

DataError::DataError(std::string message, std::string file, std::size_t row, std::size_t column)
    : Error(data_what(message, file, row, column)),
      message_(std::move(message)),
      file_(std::move(file)),
      row_(row),
      column_(column) {}
DataError::~DataError() = default;
ExitCode DataError::exit_code() const noexcept { return ExitCode::data; }
const char* DataError::kind() const noexcept { return "data"; }
std::string DataError::report() const { return fmt::format("data error: {}", escape_control(what())); }

PluginError::PluginError(std::string message, std::string file)
    : Error(file.empty() ? message : fmt::format("{}: {}", file, message)), file_(std::move(file)) {}
PluginError::~PluginError() = default;
ExitCode PluginError::exit_code() const noexcept { return ExitCode::plugin; }
const char* PluginError::kind() const noexcept { return "plugin"; }

NumericalError::NumericalError(std::string message, std::string context)
    : Error(context.empty() ? message : fmt::format("{}: {}", context, message)), context_(std::move(context)) {}
NumericalError::~NumericalError() = default;
ExitCode NumericalError::exit_code() const noexcept { return ExitCode::numerical; }
const char* NumericalError::kind() const noexcept { return "numerical"; }

OutputError::OutputError(std::string message, std::string file)
    : Error(file.empty() ? message : fmt::format("{}: {}", file, message)), file_(std::move(file)) {}
OutputError::~OutputError() = default;
ExitCode OutputError::exit_code() const noexcept { return ExitCode::output; }
const char* OutputError::kind() const noexcept { return "output"; }

}  // namespace bayesid
