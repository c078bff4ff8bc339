// bayesid — safe file input and output (DESIGN.md §7, docs/architecture.md "Nothing lost").
//
// The guarantee lives here, not in the commands, so every writer gets it for free:
//  * every file the process reads through read_input_file() (data, truth, validation,
//    and the readers built on it) is recorded by device and inode;
//  * write_file_atomically() / write_json_atomically() / write_csv() write a temporary
//    sibling and rename it into place, and refuse a target that is one of those inputs
//    (compared by device and inode, so another name or a hard link is caught too), a
//    symbolic link, a folder, a FIFO, a device node or socket, or a read-only file; an
//    existing file that is replaced keeps its permission bits;
//  * AtomicFolder builds a whole folder of results in a hidden sibling and renames it into
//    place at commit(), refusing a non-empty target unless asked to replace it.
// A failure leaves every existing file as it was. Errors are OutputError (exit code 6)
// for writing and DataError for reading.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace bayesid {

/// The largest input file read_input_file() accepts by default (4 GiB).
inline constexpr std::uintmax_t default_max_input_bytes = std::uintmax_t{4} << 30;

/// Read a whole regular file (following symbolic links) and record it as an input of
/// this process. Throws DataError naming the file when it is missing, a folder, not a
/// regular file (a FIFO, a device such as /dev/zero, a socket: these could be endless),
/// larger than `max_bytes`, or unreadable.
[[nodiscard]] std::string read_input_file(const std::filesystem::path& file,
                                          std::uintmax_t max_bytes = default_max_input_bytes);

/// Record `file` (an existing file, by device and inode) as an input of this process, for
/// a reader that does not go through read_input_file(). Missing files are ignored.
void note_input(const std::filesystem::path& file);
/// The input recorded with the same device and inode as `file`, or "" when `file` is none
/// of them (or does not exist).
[[nodiscard]] std::string input_named_by(const std::filesystem::path& file);

/// Write `text` to `file` whole or not at all (temporary sibling, fsync, rename), with the
/// refusals listed at the top of this header. Throws OutputError.
void write_file_atomically(const std::filesystem::path& file, const std::string& text);
/// Write JSON the same way (two-space indentation, a final newline).
void write_json_atomically(const std::filesystem::path& file, const nlohmann::json& json);

/// The refusals of write_file_atomically(), checked now (before a long run): throws
/// OutputError when `file` could not or would not be replaced. A missing file is fine.
void check_output_file(const std::filesystem::path& file);

/// A folder of results that appears whole or not at all.
///
///     AtomicFolder out(dir, force);            // checks dir; creates a hidden sibling
///     write_csv(out.path() / "001.csv", ...);  // write everything into out.path()
///     out.commit();                            // rename into place (replacing dir if force)
///
/// `target` must be missing or an empty folder; with `replace` it may hold anything except
/// an input of this run, and commit() replaces its whole content. A symbolic link or a
/// non-folder is refused. Without commit() (an exception, a failed run) the destructor
/// removes the temporary folder and `target` is untouched.
class AtomicFolder {
 public:
  AtomicFolder(const std::filesystem::path& target, bool replace);
  ~AtomicFolder();
  AtomicFolder(const AtomicFolder&) = delete;
  AtomicFolder& operator=(const AtomicFolder&) = delete;

  /// Where to write the folder's files.
  [[nodiscard]] const std::filesystem::path& path() const noexcept { return temp_; }
  /// Move the finished folder into place. Throws OutputError (then `target` is as it was).
  void commit();

 private:
  std::filesystem::path target_;
  std::filesystem::path temp_;
  bool committed_ = false;
};

/// Flush standard output and throw OutputError when anything written to it failed
/// (`bayesid plugins > /dev/full`). The CLI calls it after every command.
void check_stdout();

}  // namespace bayesid
