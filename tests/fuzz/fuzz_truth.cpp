// libFuzzer harness for the truth-file readers (framework/src/truth.cpp): read_truth
// (`fit --truth`, study folders) and read_timed_truth (`online --truth`, columns g@K).
//
// Any input either reads or throws a DataError naming the file; anything else, a crash
// or a sanitizer report is a bug. What reads must hold what the readers promise: at
// least one row and one column, every value finite; time-varying truths start at K ≥ 1
// in strictly increasing K, all of one length; a file without g@K columns reads the same
// through both readers.
//
// The readers take a path, so the input goes through one memfd (a regular file, as the
// readers demand), rewritten for every input: one inode for the whole campaign.
#include <sys/mman.h>
#include <unistd.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/study.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace {

[[noreturn]] void bug(const char* what) {
  std::fprintf(stderr, "fuzz_truth: invariant broken: %s\n", what);
  std::abort();
}

const std::string& path() {
  static const std::string p = [] {
    const int fd = memfd_create("fuzz-truth.csv", 0);
    if (fd < 0) bug("memfd_create failed");
    return "/proc/self/fd/" + std::to_string(fd);
  }();
  return p;
}

void write_input(const std::uint8_t* data, std::size_t size) {
  const int fd = std::stoi(path().substr(14));
  if (ftruncate(fd, 0) != 0) bug("ftruncate failed");
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = pwrite(fd, data + done, size - done, static_cast<off_t>(done));
    if (n <= 0) bug("pwrite failed");
    done += static_cast<std::size_t>(n);
  }
}

void check_error(const bayesid::DataError& e) {
  if (e.file() != path()) bug("a DataError names another file");
  if (std::string_view(e.what()).empty()) bug("an empty error message");
}

void check_matrix(const Eigen::MatrixXd& g) {
  if (g.rows() < 1 || g.cols() < 1) bug("an empty truth was read");
  if (!g.allFinite()) bug("a non-finite truth value was read");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  write_input(data, size);
  Eigen::MatrixXd plain;
  bool plain_read = false;
  try {
    plain = bayesid::read_truth(path());
    check_matrix(plain);
    plain_read = true;
  } catch (const bayesid::DataError& e) {
    check_error(e);
  }
  try {
    const auto truths = bayesid::read_timed_truth(path());
    if (truths.empty()) bug("no truth and no error");
    for (std::size_t i = 0; i < truths.size(); ++i) {
      check_matrix(truths[i].g);
      if (truths[i].from < 1) bug("a truth valid from before sample 1");
      if (i > 0 && truths[i].from <= truths[i - 1].from) bug("truths not in increasing K");
      if (truths[i].g.rows() != truths[0].g.rows()) bug("truths of different lengths");
    }
    const bool timed = truths.size() > 1 || truths[0].from != 1 || !plain_read;
    if (!timed && (plain.rows() != truths[0].g.rows() || plain.cols() != truths[0].g.cols() || plain != truths[0].g))
      bug("read_truth and read_timed_truth read one untimed file differently");
  } catch (const bayesid::DataError& e) {
    check_error(e);
  }
  return 0;
}
