// The truth-file readers, one home for the format: read_truth (bayesid/study.hpp; `fit
// --truth`, study record folders) reads a column `g`, or one column per input;
// read_timed_truth (bayesid/pipeline.hpp; `online --truth`) also reads time-varying
// columns g@K. Their own translation unit, so that the fuzz harness
// (tests/fuzz/fuzz_truth.cpp) links the readers without the pipeline.
#include <fmt/format.h>

#include <algorithm>
#include <charconv>

#include "bayesid/dataset.hpp"
#include "bayesid/error.hpp"
#include "bayesid/pipeline.hpp"
#include "bayesid/study.hpp"

namespace bayesid {

namespace {

bool timed(const Table& t) {
  return std::any_of(t.names.begin(), t.names.end(), [](const std::string& n) { return n.rfind("g@", 0) == 0; });
}

// One column per input: 'g' for a single input, or every column in order.
Eigen::MatrixXd untimed(const Table& t) {
  if (t.names.size() == 1 || std::find(t.names.begin(), t.names.end(), "g") == t.names.end()) return t.values;
  return t.values.col(t.column("g"));
}

}  // namespace

Eigen::MatrixXd read_truth(const std::filesystem::path& file) {
  const Table t = read_table(file);
  if (!t.had_header) throw DataError("the truth file needs a header line (a column 'g')", file.string());
  // Columns g@1,g@1001 are regimes, not inputs: read as one column per input, a two-regime
  // truth of one input would be scored as the truth of two.
  if (timed(t))
    throw DataError("this truth is time-varying (columns g@K); it is read by bayesid online, fit and study, not here",
                    file.string());
  return untimed(t);
}

std::vector<TimedTruth> read_timed_truth(const std::filesystem::path& file) {
  const Table t = read_table(file);
  if (!t.had_header) throw DataError("the truth file needs a header line (a column 'g' or columns 'g@K')", file.string());
  std::vector<TimedTruth> out;
  if (!timed(t)) {
    out.push_back({1, untimed(t)});
    return out;
  }
  for (std::size_t c = 0; c < t.names.size(); ++c) {
    const std::string& n = t.names[c];
    Eigen::Index from = 0;
    const char* b = n.data() + 2;
    const char* e = n.data() + n.size();
    const auto [p, ec] = std::from_chars(b, e, from);
    if (n.rfind("g@", 0) != 0 || ec != std::errc() || p != e || from < 1)
      throw DataError(fmt::format("truth column '{}': a time-varying truth has columns g@K (K ≥ 1, the first sample "
                                  "it is valid from), e.g. g@1,g@1001",
                                  n),
                      file.string());
    if (!out.empty() && from <= out.back().from)
      throw DataError(fmt::format("truth column '{}': the columns g@K must be in increasing K", n), file.string());
    out.push_back({from, t.values.col(static_cast<Eigen::Index>(c))});
  }
  return out;
}

RecordTruth read_record_truth(const std::filesystem::path& file, Eigen::Index samples) {
  RecordTruth out;
  std::vector<TimedTruth> regimes = read_timed_truth(file);
  if (regimes.size() == 1 && regimes.front().from == 1) {
    out.truth = std::move(regimes.front().g);
    return out;
  }
  for (const TimedTruth& t : regimes)
    if (t.from <= samples) out.truth = t.g;
  out.truths = std::move(regimes);
  return out;
}

}  // namespace bayesid
