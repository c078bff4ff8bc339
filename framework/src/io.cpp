// Safe input and output (bayesid/io.hpp): inputs are recorded by device and inode, and the
// writers refuse to replace them, write only regular files or new names, and write whole
// or not at all (a temporary sibling, fsync, rename).
#include "bayesid/io.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <utility>

#include "bayesid/error.hpp"

namespace bayesid {

namespace fs = std::filesystem;

namespace {

// The inputs of this process: (device, inode) → the name it was read under.
std::mutex inputs_mutex;
std::map<std::pair<dev_t, ino_t>, std::string>& inputs() {
  static std::map<std::pair<dev_t, ino_t>, std::string> m;
  return m;
}

void remember(const struct stat& st, const std::string& name) {
  const std::lock_guard lock(inputs_mutex);
  inputs().emplace(std::make_pair(st.st_dev, st.st_ino), name);
}

std::string recorded(const struct stat& st) {
  const std::lock_guard lock(inputs_mutex);
  const auto it = inputs().find({st.st_dev, st.st_ino});
  return it == inputs().end() ? std::string() : it->second;
}

std::string errno_text(int error) { return std::strerror(error); }

const char* file_type(mode_t mode) {
  if (S_ISDIR(mode)) return "a folder";
  if (S_ISFIFO(mode)) return "a FIFO (named pipe)";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISLNK(mode)) return "a symbolic link";
  if (S_ISREG(mode)) return "a regular file";
  return "not a regular file";
}

// A temporary name next to `target`, unique within this process.
fs::path temp_sibling(const fs::path& target, const char* what) {
  static std::atomic<unsigned> counter{0};
  // At most 64 bytes of the name, so that the temporary stays within NAME_MAX.
  const std::string name = target.filename().string().substr(0, 64);
  return target.parent_path() / fmt::format(".{}.{}.{}.{}", name, what, ::getpid(), counter.fetch_add(1));
}

// Refuse to replace `target` unless it is missing or a writable regular file that is no
// input of this run. Returns the mode bits to keep (or -1 for a new file).
int check_target(const fs::path& target, const std::string& shown) {
  struct stat st {};
  if (::lstat(target.c_str(), &st) != 0) {
    if (errno == ENOENT) return -1;
    throw OutputError(fmt::format("cannot inspect the target: {}", errno_text(errno)), shown);
  }
  if (S_ISLNK(st.st_mode))
    throw OutputError("is a symbolic link: bayesid writes results only to regular files or new names (name the "
                      "link's target, or remove the link)",
                      shown);
  if (!S_ISREG(st.st_mode))
    throw OutputError(fmt::format("is {}: bayesid writes results only to regular files or new names", file_type(st.st_mode)),
                      shown);
  if (const std::string input = recorded(st); !input.empty())
    throw OutputError(input == shown ? "is an input of this run: refusing to replace it (choose another name)"
                                     : fmt::format("is the same file as the input '{}' of this run: refusing to "
                                                   "replace it (choose another name)",
                                                   input),
                      shown);
  if (::access(target.c_str(), W_OK) != 0)
    throw OutputError(fmt::format("is not writable ({}): not replaced", errno_text(errno)), shown);
  return static_cast<int>(st.st_mode & 07777);
}

void write_all(int fd, const std::string& text, const fs::path& temp, const std::string& shown) {
  const char* p = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int error = n < 0 ? errno : EIO;
      ::close(fd);
      ::unlink(temp.c_str());
      throw OutputError(fmt::format("cannot write the file: {}", errno_text(error)), shown);
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0 && errno != EINVAL && errno != EROFS) {
    const int error = errno;
    ::close(fd);
    ::unlink(temp.c_str());
    throw OutputError(fmt::format("cannot write the file: {}", errno_text(error)), shown);
  }
  if (::close(fd) != 0) {
    const int error = errno;
    ::unlink(temp.c_str());
    throw OutputError(fmt::format("cannot write the file: {}", errno_text(error)), shown);
  }
}

// Every entry under `dir` that is an input of this run (the first found), or "".
std::string input_inside(const fs::path& dir) {
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::none, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    struct stat st {};
    if (::lstat(it->path().c_str(), &st) == 0)
      if (std::string input = recorded(st); !input.empty()) return input;
  }
  return {};
}

}  // namespace

std::string read_input_file(const fs::path& file, std::uintmax_t max_bytes) {
  const std::string shown = file.string();
  struct stat st {};
  // stat() before open(): opening a FIFO would block until a writer appears.
  if (::stat(file.c_str(), &st) != 0) {
    const int error = errno;
    throw DataError(error == ENOENT ? std::string("cannot open the file (does it exist?)")
                                    : fmt::format("cannot open the file: {}", errno_text(error)),
                    shown);
  }
  if (S_ISDIR(st.st_mode)) throw DataError("is a folder, not a data file", shown);
  if (!S_ISREG(st.st_mode))
    throw DataError(fmt::format("is {}, not a regular file: bayesid reads data only from regular files (whose "
                                "size is known); save the stream to a file first",
                                file_type(st.st_mode)),
                    shown);
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) throw DataError(fmt::format("cannot open the file: {}", errno_text(errno)), shown);
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw DataError("changed while being opened (not a regular file any more)", shown);
  }
  if (static_cast<std::uintmax_t>(st.st_size) > max_bytes) {
    ::close(fd);
    throw DataError(fmt::format("is {} bytes, more than the {} bytes a data file may have", st.st_size, max_bytes),
                    shown);
  }
  remember(st, shown);
  std::string text;
  text.resize(static_cast<std::size_t>(st.st_size));
  std::size_t got = 0;
  while (true) {
    if (got == text.size()) {
      // The file may have grown since fstat: read on, within the bound.
      if (text.size() >= max_bytes) {
        char probe;
        const ssize_t n = ::read(fd, &probe, 1);
        if (n > 0) {
          ::close(fd);
          throw DataError(fmt::format("grew beyond the {} bytes a data file may have while being read", max_bytes),
                          shown);
        }
        break;
      }
      text.resize(std::min<std::uintmax_t>(max_bytes, text.size() + 65536));
    }
    const ssize_t n = ::read(fd, text.data() + got, text.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int error = errno;
      ::close(fd);
      throw DataError(fmt::format("cannot read the file: {}", errno_text(error)), shown);
    }
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  ::close(fd);
  text.resize(got);
  return text;
}

void note_input(const fs::path& file) {
  struct stat st {};
  if (::stat(file.c_str(), &st) == 0) remember(st, file.string());
}

std::string input_named_by(const fs::path& file) {
  struct stat st {};
  if (::stat(file.c_str(), &st) != 0) return {};
  return recorded(st);
}

void write_file_atomically(const fs::path& file, const std::string& text) {
  const std::string shown = file.string();
  if (file.empty()) throw OutputError("the output file name is empty");
  const fs::path target = fs::absolute(file);
  if (target.filename().empty() || target.filename() == "." || target.filename() == "..")
    throw OutputError("names a folder, not a file", shown);
  const int mode = check_target(target, shown);
  const fs::path temp = temp_sibling(target, "tmp");
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode < 0 ? 0666 : mode);
  if (fd < 0) {
    const int error = errno;
    throw OutputError(fmt::format("cannot create the file: {}{}", errno_text(error),
                                  error == ENOENT ? " (does its folder exist?)" : ""),
                      shown);
  }
  // The umask may have cut the bits of the file being replaced: restore them exactly.
  if (mode >= 0) (void)::fchmod(fd, static_cast<mode_t>(mode));
  write_all(fd, text, temp, shown);
  // Check again just before the rename: the target may have been swapped meanwhile.
  try {
    (void)check_target(target, shown);
  } catch (...) {
    ::unlink(temp.c_str());
    throw;
  }
  if (::rename(temp.c_str(), target.c_str()) != 0) {
    const int error = errno;
    ::unlink(temp.c_str());
    throw OutputError(fmt::format("cannot move the finished file into place: {}", errno_text(error)), shown);
  }
}

void check_output_file(const fs::path& file) {
  const std::string shown = file.string();
  if (file.empty()) throw OutputError("the output file name is empty");
  const fs::path target = fs::absolute(file);
  if (target.filename().empty() || target.filename() == "." || target.filename() == "..")
    throw OutputError("names a folder, not a file", shown);
  (void)check_target(target, shown);
  std::error_code ec;
  if (!fs::is_directory(target.parent_path(), ec))
    throw OutputError("cannot create the file: its folder does not exist", shown);
}

void write_json_atomically(const fs::path& file, const nlohmann::json& json) {
  write_file_atomically(file, json.dump(2) + "\n");
}

AtomicFolder::AtomicFolder(const fs::path& target, bool replace) : target_(fs::absolute(target)) {
  const std::string shown = target.string();
  if (target.empty()) throw OutputError("the output folder name is empty");
  while (!target_.empty() && target_.filename().empty()) target_ = target_.parent_path();  // "dir/" → "dir"
  struct stat st {};
  if (::lstat(target_.c_str(), &st) == 0) {
    if (S_ISLNK(st.st_mode))
      throw OutputError("is a symbolic link: bayesid writes result folders only to real folders or new names", shown);
    if (!S_ISDIR(st.st_mode)) throw OutputError(fmt::format("is {}, not a folder", file_type(st.st_mode)), shown);
    std::error_code ec;
    auto it = fs::directory_iterator(target_, ec);
    if (ec) throw OutputError(fmt::format("cannot list the folder: {}", ec.message()), shown);
    if (it != fs::directory_iterator()) {
      if (!replace)
        throw OutputError(fmt::format("the folder is not empty (it holds '{}'...): use --force to replace its whole "
                                      "content, or choose a new folder",
                                      it->path().filename().string()),
                          shown);
      if (const std::string input = input_inside(target_); !input.empty())
        throw OutputError(fmt::format("the folder holds '{}', an input of this run: refusing to replace it", input),
                          shown);
    }
    if (::access(target_.c_str(), W_OK) != 0)
      throw OutputError(fmt::format("is not writable ({}): not replaced", errno_text(errno)), shown);
  } else if (errno != ENOENT) {
    throw OutputError(fmt::format("cannot inspect the target: {}", errno_text(errno)), shown);
  }
  std::error_code ec;
  fs::create_directories(target_.parent_path(), ec);
  if (ec) throw OutputError(fmt::format("cannot create the parent folder: {}", ec.message()), shown);
  temp_ = temp_sibling(target_, "tmp");
  if (::mkdir(temp_.c_str(), 0777) != 0)
    throw OutputError(fmt::format("cannot create a folder next to it: {}", errno_text(errno)), shown);
}

AtomicFolder::~AtomicFolder() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(temp_, ec);
}

void AtomicFolder::commit() {
  const std::string shown = target_.string();
  if (committed_) return;
  struct stat st {};
  const bool exists = ::lstat(target_.c_str(), &st) == 0;
  if (exists && !S_ISDIR(st.st_mode))
    throw OutputError(fmt::format("became {} while the results were written: not replaced", file_type(st.st_mode)),
                      shown);
  fs::path old;
  if (exists) {
    old = temp_sibling(target_, "old");
    if (::rename(target_.c_str(), old.c_str()) != 0)
      throw OutputError(fmt::format("cannot move the old folder aside: {}", errno_text(errno)), shown);
  }
  if (::rename(temp_.c_str(), target_.c_str()) != 0) {
    const int error = errno;
    if (exists) (void)::rename(old.c_str(), target_.c_str());
    throw OutputError(fmt::format("cannot move the finished folder into place: {}", errno_text(error)), shown);
  }
  committed_ = true;
  if (exists) {
    std::error_code ec;
    fs::remove_all(old, ec);
  }
}

void check_stdout() {
  std::cout.flush();
  const bool stream_failed = !std::cout;
  errno = 0;
  const bool flush_failed = std::fflush(stdout) != 0;
  const int error = errno;
  if (stream_failed || flush_failed || std::ferror(stdout)) {
    std::cout.clear();
    std::clearerr(stdout);
    throw OutputError(fmt::format("cannot write to standard output{}",
                                  error != 0 ? ": " + errno_text(error) : " (is it full, or closed?)"));
  }
}

}  // namespace bayesid
