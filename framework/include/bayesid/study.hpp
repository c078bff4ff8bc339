// bayesid — Monte Carlo studies (docs/studies.md): every record of every data source
// estimated by every estimator, every run scored by metrics, streamed to a folder.
//
// The runner is library code so that the CLI (`bayesid study`), benchmarks and other
// front ends share it. Outputs of a study folder OUT:
//   OUT/study.json    the canonical study (every spec canonical, every default filled in)
//   OUT/runs.jsonl    one JSON object per finished run, appended and fsync'd line by line
//   OUT/summary.json  per (data, estimator): runs, failed, metric statistics
//   OUT/summary.txt   the same as aligned tables (estimators as columns, sources as rows)
//   OUT/METRIC.png|svg  boxplots (gnuplot), and OUT/METRIC.gp, the script that drew them
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bayesid/dataset.hpp"
#include "bayesid/error.hpp"

namespace bayesid {

class Registry;

/// Exit codes of `bayesid study` beyond the error kinds of bayesid::ExitCode.
inline constexpr int study_exit_failed_runs = static_cast<int>(ExitCode::study_failed_runs);  ///< the study completed; some runs failed
inline constexpr int study_exit_incomplete = static_cast<int>(ExitCode::study_incomplete);   ///< interrupted (SIGINT/SIGTERM) or runs missing (merge)

/// A data source: a dataset generator spec, or a folder of records as `bayesid
/// simulate` writes them (NNN.csv with columns u, y; optional NNN.truth.csv with g).
struct StudySource {
  std::string label;   ///< empty: chosen by StudyPlan::prepare from what differs between sources
  std::string spec;    ///< generator spec (canonical after prepare), or
  std::string folder;  ///< a folder of records (absolute after prepare)
};

struct StudyEstimator {
  std::string name;
  std::string spec;  ///< a pipeline spec (canonical after prepare)
};

/// What a study is: sources × estimators, scored by metrics.
struct Study {
  std::vector<StudySource> data;
  std::vector<StudyEstimator> estimators;
  /// Metric specs by name; empty: every metric (of the registry) that a run's result supports.
  std::vector<std::string> metrics;
  std::uint64_t seed = 0;
  /// 0: no hold-out; else the chain sees the first floor(split·N) rows and the rest
  /// is the record's validation part (as `bayesid fit --split`).
  double split = 0.0;
  /// Subtract the estimation rows' means first (as `bayesid fit --detrend`).
  bool detrend = false;
  /// Shard "i/K" (1 ≤ i ≤ K): this folder holds every K-th run, starting at run i−1. Empty: all.
  std::string shard;
};

/// "NAME=REST" → {NAME, REST} when NAME is a plain name (letters, digits, '_', '-',
/// '.', no spaces) before the first '=' and no '(' precedes it; otherwise {"", text}.
[[nodiscard]] std::pair<std::string, std::string> split_label(std::string_view text);

/// The study in study.json form, and back (throws UsageError naming the bad field).
[[nodiscard]] nlohmann::json study_to_json(const Study& study);
[[nodiscard]] Study study_from_json(const nlohmann::json& json, const std::string& source);

/// The seed of run (label, record, estimator): a pure function of the study seed and
/// the three — splitmix64(seed ⊕ fnv1a64(label ␀ record ␀ estimator)).
[[nodiscard]] std::uint64_t study_run_seed(std::uint64_t study_seed, std::string_view label, std::size_t record,
                                           std::string_view estimator);

/// One record of a source: the data, its truth (may be empty) and where it came from.
struct StudyRecord {
  Dataset data;
  Eigen::MatrixXd truth;  ///< the truth in force at the record's end (when there is one)
  std::vector<TimedTruth> truths;  ///< a time-varying truth's regimes (GeneratedData::truths); else empty
  std::string source;  ///< file path, or "SPEC #index"
};

/// Read a truth file as `bayesid simulate` writes it: a header, column g (one input)
/// or one column per input. Throws DataError, also for a time-varying truth file
/// (columns g@K: read_timed_truth, bayesid/pipeline.hpp).
[[nodiscard]] Eigen::MatrixXd read_truth(const std::filesystem::path& file);

/// A truth file of either kind for a record of `samples` rows (`bayesid fit --truth`,
/// study record folders): an ordinary one as read_truth reads it (in `truth`), or one
/// with columns g@K, whose regimes go in `truths` and whose regime in force at the last
/// sample goes in `truth` (empty when none is). Throws DataError.
struct RecordTruth {
  Eigen::MatrixXd truth;
  std::vector<TimedTruth> truths;
};
[[nodiscard]] RecordTruth read_record_truth(const std::filesystem::path& file, Eigen::Index samples);

/// A validated study: every spec bound and canonical, labels chosen, record counts
/// known, every metric found — all before the first run (spec, data and plugin errors
/// surface here, exit 2/3/4).
class StudyPlan {
 public:
  [[nodiscard]] static StudyPlan prepare(Study study, Registry& registry);

  [[nodiscard]] const Study& study() const noexcept { return study_; }
  [[nodiscard]] Registry& registry() const noexcept { return *registry_; }
  /// study_to_json(study()): what study.json holds.
  [[nodiscard]] nlohmann::json canonical() const { return study_to_json(study_); }
  /// Records of each source.
  [[nodiscard]] const std::vector<std::size_t>& records() const noexcept { return records_; }
  /// Every run of the whole study (shards aside): Σ records × estimators.
  [[nodiscard]] std::size_t total_runs() const noexcept;
  /// Run `index` in the study's order (source, record, estimator) as (s, r, e).
  struct RunKey {
    std::size_t source = 0, record = 0, estimator = 0;
  };
  [[nodiscard]] RunKey key(std::size_t index) const;
  [[nodiscard]] std::size_t index(const RunKey& key) const;
  /// "LABEL/RECORD/ESTIMATOR" (record 0-based).
  [[nodiscard]] std::string id(const RunKey& key) const;
  /// Parse an id; throws UsageError naming what is unknown.
  [[nodiscard]] RunKey parse_id(std::string_view id) const;
  /// Whether this plan's shard holds run `index`.
  [[nodiscard]] bool in_shard(std::size_t index) const noexcept;
  /// The record files of a folder source, in order (empty for a generator).
  [[nodiscard]] const std::vector<std::filesystem::path>& files(std::size_t source) const { return files_[source]; }

 private:
  Study study_;
  Registry* registry_ = nullptr;
  std::vector<std::size_t> records_;
  std::vector<std::vector<std::filesystem::path>> files_;
  std::size_t shard_index_ = 0, shard_count_ = 1;
};

/// What one worker needs to run any run of a plan: its own pipelines, generators and
/// metrics (nothing shared between workers but the registry and the plugins' code).
class StudyKit {
 public:
  explicit StudyKit(const StudyPlan& plan);
  ~StudyKit();
  StudyKit(const StudyKit&) = delete;
  StudyKit& operator=(const StudyKit&) = delete;
  /// Record `record` of source `source`.
  [[nodiscard]] StudyRecord load(std::size_t source, std::size_t record) const;
  /// Run one estimator on a loaded record: the runs.jsonl object (never throws for a
  /// failing run: status and error say why). `full`, when given, receives the
  /// pipeline's whole result (empty for a failed run).
  [[nodiscard]] nlohmann::json run(const StudyPlan::RunKey& key, const StudyRecord& record,
                                   nlohmann::json* full = nullptr) const;
  /// Load and run, with the record's loading failure recorded in the run.
  [[nodiscard]] nlohmann::json run(const StudyPlan::RunKey& key, nlohmann::json* full = nullptr) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  const StudyPlan* plan_;
};

/// Progress after each finished run.
struct StudyProgress {
  std::size_t total = 0;    ///< runs of this study folder (its shard)
  std::size_t done = 0;     ///< finished, this invocation and before
  std::size_t failed = 0;   ///< of done
  std::size_t resumed = 0;  ///< of done: found in runs.jsonl at the start
  double seconds = 0.0;     ///< since this invocation started
};

struct StudyOptions {
  std::filesystem::path out;
  /// Worker threads (per MPI rank); 0: the number of cores (divided among the ranks of one node).
  int jobs = 0;
  /// "processes" (default): with jobs > 1 each worker is a forked process with its own
  /// plugin state, so components that are not thread-safe (Ipopt's MUMPS) run in
  /// parallel too; "threads": worker threads in this process.
  std::string workers = "processes";
  /// Boxplots: "png", "svg" or "none".
  std::string plot = "png";
  /// Require OUT to hold this study already (--resume).
  bool resume = false;
  /// Spread the runs over MPI ranks (the program was started by mpirun). Needs a
  /// build with MPI (BAYESID_MPI); only rank 0 touches OUT.
  bool mpi = false;
  /// Set (by a signal handler) to stop taking new runs; the runs in flight finish.
  const std::atomic<bool>* stop = nullptr;
  std::function<void(const StudyProgress&)> progress;
};

struct StudyOutcome {
  std::size_t total = 0, done = 0, failed = 0, resumed = 0;
  bool interrupted = false;
  /// Whether this process wrote the folder (false on MPI ranks other than 0).
  bool writer = true;
  double seconds = 0.0;
  /// MPI: rank 0 refused the folder with this exit code (and report, on rank 0 only);
  /// every rank stops with it.
  int error_code = 0;
  std::string error;
  /// error_code, else 0, study_exit_failed_runs or study_exit_incomplete.
  [[nodiscard]] int exit_code() const noexcept;
};

/// Run (or resume) a study into options.out. A folder holding another study is
/// refused (UsageError); completed runs found in OUT/runs.jsonl are skipped (a torn
/// last line is dropped). Writes the summary and plots when done or stopped.
StudyOutcome run_study(const StudyPlan& plan, const StudyOptions& options);

/// Read OUT/study.json (UsageError when missing or not a study).
[[nodiscard]] Study read_study_folder(const std::filesystem::path& out);

/// The runs of OUT/runs.jsonl, in file order. A torn last line (a run cut off by a
/// crash) is dropped — and, with `repair`, cut from the file; a damaged line
/// elsewhere is a DataError. Later duplicates of an id are ignored.
[[nodiscard]] std::vector<nlohmann::json> read_runs(const std::filesystem::path& runs_file, bool repair = false);

/// summary.json from the runs of a plan (groups in the plan's order).
[[nodiscard]] nlohmann::json summarize(const StudyPlan& plan, const std::vector<nlohmann::json>& runs);
/// summary.txt: one aligned table per metric (mean ± std), estimators as columns.
[[nodiscard]] std::string summary_table(const nlohmann::json& summary);
/// Write summary.json, summary.txt and (format png/svg) one boxplot per metric into
/// `out`, from the runs in `out`/runs.jsonl. Returns the summary.
nlohmann::json write_summary(const StudyPlan& plan, const std::filesystem::path& out, const std::string& plot);

/// Quartiles and friends of a sample (linear interpolation between order statistics,
/// as NumPy's default and R's type 7); std is the sample standard deviation (n − 1).
struct SampleStats {
  double mean = 0, std = 0, median = 0, q1 = 0, q3 = 0, min = 0, max = 0;
  std::size_t n = 0;
};
[[nodiscard]] SampleStats sample_stats(std::vector<double> values);

/// Join shard folders (same study, any shards) into `out`: study.json without the
/// shard, the union of their runs, summary and plots. Returns what the merged folder
/// holds; outcome.interrupted is set when runs are missing.
StudyOutcome merge_studies(const std::vector<std::filesystem::path>& shards, const std::filesystem::path& out,
                           const std::string& plot, Registry& registry);

/// Run gnuplot on `script` and return what it wrote to stdout (the image). Throws
/// DataError when gnuplot is missing or fails (with its first error line).
[[nodiscard]] std::string run_gnuplot(const std::string& script);

/// Whether this build can distribute studies with MPI, and whether this process was
/// started by an MPI launcher (mpirun sets OMPI_COMM_WORLD_SIZE / PMI_SIZE).
[[nodiscard]] bool study_mpi_available() noexcept;
[[nodiscard]] bool study_mpi_launched() noexcept;

}  // namespace bayesid
