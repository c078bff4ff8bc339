// Atomic file writing: a result is written whole or not at all.
#include <fmt/format.h>
#include <unistd.h>

#include <fstream>

#include "bayesid/error.hpp"
#include "bayesid/pipeline.hpp"

namespace bayesid {

void write_file_atomically(const std::filesystem::path& file, const std::string& text) {
  namespace fs = std::filesystem;
  const fs::path target = fs::absolute(file);
  const fs::path temp = target.parent_path() / fmt::format(".{}.tmp.{}", target.filename().string(), ::getpid());
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw DataError("cannot write the file (does its folder exist and is it writable?)", file.string());
    out << text;
    out.flush();
    if (!out) {
      std::error_code ec;
      fs::remove(temp, ec);
      throw DataError("cannot write the file (disk full?)", file.string());
    }
  }
  std::error_code ec;
  fs::rename(temp, target, ec);
  if (ec) {
    const std::string reason = ec.message();  // before remove() reuses ec
    fs::remove(temp, ec);
    throw DataError(fmt::format("cannot move the finished file into place: {}", reason), file.string());
  }
}

void write_json_atomically(const std::filesystem::path& file, const nlohmann::json& json) {
  write_file_atomically(file, json.dump(2) + "\n");
}

}  // namespace bayesid
