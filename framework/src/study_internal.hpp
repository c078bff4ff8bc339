// Internal to the study runner (study_run.cpp, study_mpi.cpp): the pieces both the
// threaded and the MPI schedulers use.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "bayesid/study.hpp"

namespace bayesid::study_detail {

/// A unit of work: one record and the estimators still to run on it (so a record is
/// generated or read once for all its pending runs).
struct Unit {
  std::size_t source = 0;
  std::size_t record = 0;
  std::vector<std::size_t> estimators;
};

/// Encode/decode units as integers (MPI messages): source, record, count, estimators...
void encode(const Unit& unit, std::vector<std::int64_t>& out);
[[nodiscard]] std::vector<Unit> decode(const std::vector<std::int64_t>& data);

/// The folder side of a study: checks or creates OUT/study.json, reads the runs done,
/// and appends finished runs to runs.jsonl (one write and one fdatasync per run).
class Folder {
 public:
  Folder(const StudyPlan& plan, const StudyOptions& options);
  ~Folder();
  Folder(const Folder&) = delete;
  Folder& operator=(const Folder&) = delete;

  /// The units still to run (this shard's runs not in runs.jsonl), in study order.
  [[nodiscard]] std::vector<Unit> pending() const;
  /// Append one run (a runs.jsonl object), durably; thread-safe. Calls the progress callback.
  void append(const nlohmann::json& run);
  void append_line(const std::string& line);
  [[nodiscard]] StudyOutcome outcome() const;
  /// Wait until every appended line is on disk (fdatasync); stops the syncer.
  void sync();

 private:
  void syncer();  // fdatasync's every appended line, off the workers' path (group commit)
  const StudyPlan& plan_;
  StudyOptions options_;
  std::set<std::size_t> done_;  // run indexes in runs.jsonl
  std::mutex mutex_;
  std::condition_variable wake_;
  std::thread syncer_;
  std::size_t written_ = 0, synced_ = 0;
  bool closing_ = false;
  bool syncer_ready_ = false;  // the syncer is in its loop (started with the folder, before any fork)
  std::string sync_error_;
  int fd_ = -1;
  StudyProgress progress_;
  std::size_t next_report_ = 0;
  std::chrono::steady_clock::time_point start_;
};

/// The runs of this shard, grouped by record.
[[nodiscard]] std::vector<Unit> units_of(const StudyPlan& plan, const std::set<std::size_t>& skip);

/// Run the pending estimators of one unit (the record loaded once), handing each run to `done`.
void run_unit(const StudyKit& kit, const Unit& unit, const std::function<void(const nlohmann::json&)>& done);

/// Worker threads, each with its own StudyKit, taking units from `next` (which returns
/// false when there is nothing more) and handing each finished run to `done`.
void run_workers(const StudyPlan& plan, int jobs, const std::function<bool(Unit&)>& next,
                 const std::function<void(const nlohmann::json&)>& done);

/// The default number of worker threads: the cores, divided among the ranks of a node.
[[nodiscard]] int default_jobs(bool mpi) noexcept;

/// The MPI scheduler (study_mpi.cpp); throws PluginError when built without MPI.
StudyOutcome run_study_mpi(const StudyPlan& plan, const StudyOptions& options);

}  // namespace bayesid::study_detail
