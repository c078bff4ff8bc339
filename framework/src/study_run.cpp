// The study runner: the folder (study.json, resuming, runs.jsonl), worker threads,
// and the single-process scheduler. See study_mpi.cpp for ranks.
//
// Durability: each finished run is one line, written by a single write(2) on an
// O_APPEND descriptor as soon as the run ends, so a SIGKILL at any moment leaves every
// earlier line whole; at worst the last line is torn (no newline, or not JSON), and
// read_runs drops it (and cuts it off the file before appending more). A syncer
// thread fdatasync's the file after every append (coalescing appends that arrive
// during one fdatasync: group commit), so a machine crash loses at most the runs of
// the last fdatasync; the study syncs once more before its summary.
#include <fcntl.h>
#include <fmt/format.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <iostream>
#include <optional>
#include <thread>

#include "bayesid/error.hpp"
#include "bayesid/interfaces.hpp"
#include "bayesid/pipeline.hpp"
#include "study_internal.hpp"

namespace bayesid {

namespace fs = std::filesystem;
using nlohmann::json;

namespace study_detail {

void encode(const Unit& unit, std::vector<std::int64_t>& out) {
  out.push_back(static_cast<std::int64_t>(unit.source));
  out.push_back(static_cast<std::int64_t>(unit.record));
  out.push_back(static_cast<std::int64_t>(unit.estimators.size()));
  for (auto e : unit.estimators) out.push_back(static_cast<std::int64_t>(e));
}

std::vector<Unit> decode(const std::vector<std::int64_t>& data) {
  std::vector<Unit> units;
  std::size_t i = 0;
  while (i + 3 <= data.size()) {
    Unit u;
    u.source = static_cast<std::size_t>(data[i]);
    u.record = static_cast<std::size_t>(data[i + 1]);
    const auto n = static_cast<std::size_t>(data[i + 2]);
    i += 3;
    for (std::size_t k = 0; k < n && i < data.size(); ++k) u.estimators.push_back(static_cast<std::size_t>(data[i++]));
    units.push_back(std::move(u));
  }
  return units;
}

std::vector<Unit> units_of(const StudyPlan& plan, const std::set<std::size_t>& skip) {
  std::vector<Unit> units;
  const std::size_t E = plan.study().estimators.size();
  const std::size_t total = plan.total_runs();
  for (std::size_t first = 0; first < total; first += E) {
    Unit u;
    const auto key = plan.key(first);
    u.source = key.source;
    u.record = key.record;
    for (std::size_t e = 0; e < E; ++e)
      if (plan.in_shard(first + e) && !skip.count(first + e)) u.estimators.push_back(e);
    if (!u.estimators.empty()) units.push_back(std::move(u));
  }
  return units;
}

int default_jobs(bool mpi) noexcept {
  int cores = static_cast<int>(std::thread::hardware_concurrency());
  if (cores < 1) cores = 1;
  if (mpi) {
    // Ranks on this node (OpenMPI, then PMI-style launchers).
    for (const char* var : {"OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "PMI_LOCAL_SIZE"}) {
      if (const char* v = std::getenv(var)) {
        const int local = std::atoi(v);
        if (local > 0) return std::max(1, cores / local);
      }
    }
  }
  return cores;
}

void run_unit(const StudyKit& kit, const Unit& unit, const std::function<void(const json&)>& done) {
  const auto start = std::chrono::steady_clock::now();
  StudyRecord record;
  bool load_failed = false;
  try {
    record = kit.load(unit.source, unit.record);
  } catch (const Error&) {
    load_failed = true;  // each run records the error itself (below)
  }
  // The record is generated or read once for all its runs; each run is charged its share.
  const double load_seconds = seconds_since(start) / static_cast<double>(unit.estimators.size());
  for (auto e : unit.estimators) {
    const StudyPlan::RunKey key{unit.source, unit.record, e};
    json line;
    if (load_failed) {
      line = kit.run(key);  // loads again and records the load error in the run
    } else {
      line = kit.run(key, record);
      line["timing"]["load"] = load_seconds;
      line["timing"]["run"] = line["timing"]["run"].get<double>() + load_seconds;
    }
    done(line);
  }
}

void run_workers(const StudyPlan& plan, int jobs, const std::function<bool(Unit&)>& next,
                 const std::function<void(const json&)>& done) {
  // Kits are built here, one per worker, before any thread starts (binding reads the registry).
  std::vector<std::unique_ptr<StudyKit>> kits;
  for (int j = 0; j < jobs; ++j) kits.push_back(std::make_unique<StudyKit>(plan));
  std::exception_ptr failure;
  std::mutex failure_mutex;
  const auto work = [&](const StudyKit& kit) {
    try {
      Unit unit;
      while (next(unit)) run_unit(kit, unit, done);
    } catch (...) {
      const std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
    }
  };
  if (jobs == 1) {
    work(*kits[0]);
  } else {
    std::vector<std::thread> threads;
    for (int j = 0; j < jobs; ++j) threads.emplace_back(work, std::cref(*kits[static_cast<std::size_t>(j)]));
    for (auto& t : threads) t.join();
  }
  if (failure) std::rethrow_exception(failure);
}

// ------------------------------------------------------------------ folder

namespace {

// The first field where two canonical studies differ, for the refusal message.
std::string first_difference(const json& here, const json& there, const std::string& path = "") {
  if (here.type() != there.type() || !here.is_structured()) {
    return fmt::format("{}: {} in the folder, {} now", path.empty() ? "study" : path, there.dump(), here.dump());
  }
  if (here.is_object()) {
    std::set<std::string> keys;
    for (const auto& [k, v] : here.items()) keys.insert(k);
    for (const auto& [k, v] : there.items()) keys.insert(k);
    for (const auto& k : keys) {
      const std::string p = path.empty() ? k : path + "." + k;
      if (!here.contains(k)) return fmt::format("{}: {} in the folder, absent now", p, there[k].dump());
      if (!there.contains(k)) return fmt::format("{}: absent in the folder, {} now", p, here[k].dump());
      if (here[k] != there[k]) return first_difference(here[k], there[k], p);
    }
  } else {
    if (here.size() != there.size())
      return fmt::format("{}: {} entries in the folder, {} now", path, there.size(), here.size());
    for (std::size_t i = 0; i < here.size(); ++i)
      if (here[i] != there[i]) return first_difference(here[i], there[i], fmt::format("{}[{}]", path, i));
  }
  return "no difference";
}

}  // namespace

Folder::Folder(const StudyPlan& plan, const StudyOptions& options)
    : plan_(plan), options_(options), start_(std::chrono::steady_clock::now()) {
  const fs::path& out = options.out;
  const fs::path study_file = out / "study.json";
  const json canonical = plan.canonical();
  std::error_code ec;
  if (fs::exists(study_file, ec)) {
    const Study there = read_study_folder(out);
    const json there_json = study_to_json(there);
    if (there_json != canonical)
      throw UsageError(fmt::format("'{}' holds a different study ({}); give another --out, or remove the folder to "
                                   "start over",
                                   out.string(), first_difference(canonical, there_json)));
  } else {
    if (options.resume)
      throw UsageError(fmt::format("--resume: '{}' holds no study (no study.json)", out.string()));
    // Hidden files (a temporary a killed writer left behind) do not make a folder "used".
    bool used = false;
    if (fs::is_directory(out, ec))
      for (const auto& entry : fs::directory_iterator(out, ec))
        if (entry.path().filename().string().front() != '.') used = true;
    if (used || (fs::exists(out, ec) && !fs::is_directory(out, ec)))
      throw OutputError("exists and is not a study folder (no study.json): its files would be mixed with the "
                        "study's; give an empty or new folder",
                        out.string());
    fs::create_directories(out, ec);
    if (ec) throw OutputError(fmt::format("cannot create the folder: {}", ec.message()), out.string());
    json file = canonical;
    file["runs"] = plan.total_runs();
    write_json_atomically(study_file, file);
  }
  const fs::path runs_file = out / "runs.jsonl";
  for (const auto& run : read_runs(runs_file, /*repair=*/true)) {
    const auto key = plan.parse_id(run.at("id").get<std::string>());
    const std::size_t index = plan.index(key);
    if (!plan.in_shard(index))
      throw DataError(fmt::format("run '{}' does not belong to shard {}", run["id"].get<std::string>(),
                                  plan.study().shard),
                      runs_file.string());
    if (done_.insert(index).second) {
      ++progress_.resumed;
      ++progress_.done;
      if (run.value("status", "") != "ok") ++progress_.failed;
    }
  }
  for (std::size_t i = 0; i < plan.total_runs(); ++i)
    if (plan.in_shard(i)) ++progress_.total;
  fd_ = ::open(runs_file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw DataError(fmt::format("cannot open for appending: {}", std::strerror(errno)), runs_file.string());
  next_report_ = progress_.done;
  // The syncer starts here and is waited for, not at the first append: the study forks
  // worker processes (and replaces a dead one mid-study), and a fork while another thread is
  // inside the allocator leaves the child a held lock. glibc's malloc resets its own at fork;
  // AddressSanitizer's does not, and a replacement worker forked while the syncer thread was
  // starting (its start-up frees its state) hung in the allocator. Once in its loop the syncer
  // only waits and calls fdatasync.
  syncer_ = std::thread([this] { syncer(); });
  std::unique_lock<std::mutex> lock(mutex_);
  wake_.wait(lock, [&] { return syncer_ready_; });
}

Folder::~Folder() {
  try {
    sync();
  } catch (const std::exception&) {
    // a destructor cannot report; sync() is called explicitly on every normal path
  }
  if (fd_ >= 0) ::close(fd_);
}

void Folder::syncer() {
  std::unique_lock<std::mutex> lock(mutex_);
  syncer_ready_ = true;
  wake_.notify_all();
  for (;;) {
    wake_.wait(lock, [&] { return written_ > synced_ || closing_; });
    if (written_ == synced_ && closing_) return;
    const std::size_t target = written_;
    lock.unlock();
    const bool ok = ::fdatasync(fd_) == 0 || errno == EINVAL;
    const int error = errno;
    lock.lock();
    if (!ok && sync_error_.empty()) sync_error_ = std::strerror(error);
    synced_ = target;
    wake_.notify_all();
  }
}

void Folder::sync() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    closing_ = true;
  }
  wake_.notify_all();
  if (syncer_.joinable()) syncer_.join();
  const std::lock_guard<std::mutex> lock(mutex_);
  if (!sync_error_.empty())
    throw DataError(fmt::format("cannot sync: {}", sync_error_), (options_.out / "runs.jsonl").string());
}

std::vector<Unit> Folder::pending() const { return units_of(plan_, done_); }

void Folder::append(const json& run) { append_line(run.dump()); }

void Folder::append_line(const std::string& text) {
  const json run = json::parse(text);
  const std::string line = text + "\n";
  const std::lock_guard<std::mutex> lock(mutex_);
  const char* p = line.data();
  std::size_t left = line.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw DataError(fmt::format("cannot append a run: {}", std::strerror(errno)),
                                (options_.out / "runs.jsonl").string());
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  // The line is in the file now (a SIGKILL cannot lose it: the page cache outlives the
  // process); the syncer makes it durable against a machine crash, without holding up
  // the workers for the fdatasync (5 ms on the build machine).
  ++written_;
  wake_.notify_all();
  done_.insert(plan_.index(plan_.parse_id(run["id"].get<std::string>())));
  ++progress_.done;
  if (run["status"] != "ok") ++progress_.failed;
  progress_.seconds = seconds_since(start_);
  if (options_.progress) options_.progress(progress_);
}

StudyOutcome Folder::outcome() const {
  StudyOutcome o;
  o.total = progress_.total;
  o.done = progress_.done;
  o.failed = progress_.failed;
  o.resumed = progress_.resumed;
  o.seconds = seconds_since(start_);
  return o;
}

}  // namespace study_detail

// ------------------------------------------------------------------ reading

Study read_study_folder(const fs::path& out) {
  const fs::path file = out / "study.json";
  std::ifstream in(file);
  if (!in) throw UsageError(fmt::format("'{}' holds no study (no readable study.json)", out.string()));
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(fmt::format("not JSON: {}", e.what()), file.string());
  }
  if (!j.is_object() || !j.contains("bayesid_study"))
    throw UsageError(fmt::format("'{}' is not a bayesid study file", file.string()));
  return study_from_json(j, file.string());
}

std::vector<json> read_runs(const fs::path& runs_file, bool repair) {
  std::vector<json> runs;
  std::error_code ec;
  if (!fs::exists(runs_file, ec)) return runs;
  std::ifstream in(runs_file, std::ios::binary);
  if (!in) throw DataError("cannot read the file", runs_file.string());
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::set<std::string> ids;
  std::size_t pos = 0, line_no = 0, good_end = 0;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    ++line_no;
    const bool last = nl == std::string::npos || nl + 1 == text.size();
    const std::string line = text.substr(pos, nl == std::string::npos ? std::string::npos : nl - pos);
    json j;
    bool ok = nl != std::string::npos;  // a line without its newline was cut off
    if (ok) {
      try {
        j = json::parse(line);
        ok = j.is_object() && j.contains("id") && j["id"].is_string() && j.contains("status");
      } catch (const json::exception&) {
        ok = false;
      }
    }
    if (!ok) {
      if (!last) throw DataError("a damaged run line (not the last one: the file was edited?)", runs_file.string(), line_no);
      break;  // torn last line: dropped
    }
    if (ids.insert(j["id"].get<std::string>()).second) runs.push_back(std::move(j));
    pos = nl + 1;
    good_end = pos;
  }
  if (repair && good_end < text.size()) {
    fs::resize_file(runs_file, good_end, ec);
    if (ec) throw DataError(fmt::format("cannot cut the torn last line: {}", ec.message()), runs_file.string());
  }
  return runs;
}

// ------------------------------------------------------------------ run

namespace study_detail {
namespace {

// ------------------------------------------------------------------ worker processes
//
// --workers processes: each worker is a forked process with its own copy of every
// plugin's global state, so a component that is not thread-safe (Ipopt with Debian's
// sequential MUMPS, which its maintainers say is not: coin-or/Ipopt#733) cannot
// serialise or corrupt the study. The parent forks before it starts any thread; it
// sends a worker a unit (a count, then the encoded unit) on a pipe, the worker answers
// with one runs.jsonl line per run and a line "." when the unit is done. A worker that
// dies (a crash in a plugin) has the run it died in recorded as failed and is
// replaced; the unit's other runs go to another worker.

struct Child {
  pid_t pid = -1;
  int to = -1;    // unit indexes, parent → child
  int from = -1;  // lines, child → parent
  std::string pending;
  std::optional<Unit> unit;  // in flight
};

bool write_all(int fd, const char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

[[noreturn]] void child_main(const StudyPlan& plan, int in, int out) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive a killed parent
  std::signal(SIGINT, SIG_IGN);        // the parent decides when to stop; the unit in flight finishes
  std::signal(SIGTERM, SIG_IGN);
  std::signal(SIGPIPE, SIG_DFL);
  int code = 0;
  try {
    const StudyKit kit(plan);
    const auto read_exactly = [&](char* p, std::size_t n) {
      std::size_t got = 0;
      while (got < n) {
        const ssize_t r = ::read(in, p + got, n - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) ::_exit(0);  // the parent closed the pipe: no more work
        got += static_cast<std::size_t>(r);
      }
    };
    for (;;) {
      std::uint64_t count = 0;
      read_exactly(reinterpret_cast<char*>(&count), sizeof count);
      std::vector<std::int64_t> message(count);
      read_exactly(reinterpret_cast<char*>(message.data()), count * sizeof(std::int64_t));
      const std::vector<Unit> decoded = decode(message);
      if (decoded.size() != 1) ::_exit(4);
      const Unit& unit = decoded.front();
      std::string text;
      run_unit(kit, unit, [&](const json& run) { text += run.dump() + "\n"; });
      text += ".\n";
      if (!write_all(out, text.data(), text.size())) ::_exit(3);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "study worker: %s\n", e.what());
    code = 1;
  }
  ::_exit(code);
}

Child spawn(const StudyPlan& plan, const std::vector<Child>& others) {
  int to[2], from[2];
  if (::pipe2(to, O_CLOEXEC) != 0 || ::pipe2(from, O_CLOEXEC) != 0)
    throw DataError(fmt::format("cannot create a pipe for a worker: {}", std::strerror(errno)));
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw DataError(fmt::format("cannot start a worker process: {}", std::strerror(errno)));
  if (pid == 0) {
    ::close(to[1]);
    ::close(from[0]);
    for (const auto& c : others) {
      ::close(c.to);
      ::close(c.from);
    }
    child_main(plan, to[0], from[1]);
  }
  ::close(to[0]);
  ::close(from[1]);
  Child c;
  c.pid = pid;
  c.to = to[1];
  c.from = from[0];
  return c;
}

// A worker died in `unit`: the first of its runs not written is the one that killed
// it (runs go in estimator order) and is recorded as failed; the rest are returned to
// be run again by another worker.
std::optional<Unit> record_lost(const StudyPlan& plan, const Unit& unit, const std::set<std::string>& written,
                                int status, Folder& folder) {
  const std::string why = WIFSIGNALED(status) ? fmt::format("the worker process died (signal {})", WTERMSIG(status))
                                              : fmt::format("the worker process exited ({})", WEXITSTATUS(status));
  Unit rest{unit.source, unit.record, {}};
  bool blamed = false;
  for (auto e : unit.estimators) {
    const StudyPlan::RunKey key{unit.source, unit.record, e};
    const std::string id = plan.id(key);
    if (written.count(id)) continue;
    if (blamed) {
      rest.estimators.push_back(e);
      continue;
    }
    blamed = true;
    const Study& s = plan.study();
    folder.append({{"id", id},
                   {"data", s.data[key.source].label},
                   {"record", key.record},
                   {"estimator", s.estimators[e].name},
                   {"seed", study_run_seed(s.seed, s.data[key.source].label, key.record, s.estimators[e].name)},
                   {"status", "internal"},
                   {"error", why},
                   {"metrics", json::object()},
                   {"timing", json::object()}});
  }
  if (rest.estimators.empty()) return std::nullopt;
  return rest;
}

bool run_processes(const StudyPlan& plan, int jobs, const std::vector<Unit>& units, Folder& folder,
                   const std::atomic<bool>* stop) {
  std::vector<Child> children;
  std::size_t next = 0;
  std::deque<Unit> retry;  // the remaining runs of units whose worker died
  bool stopped = false;
  const auto stopping = [&] {
    if (stop && stop->load()) stopped = true;
    return stopped;
  };
  const auto give = [&](Child& c) {
    if (stopping() || (next >= units.size() && retry.empty())) {
      if (c.to >= 0) ::close(c.to);  // EOF: the worker exits
      c.to = -1;
      return;
    }
    if (!retry.empty()) {
      c.unit = retry.front();
      retry.pop_front();
    } else {
      c.unit = units[next++];
    }
    std::vector<std::int64_t> message;
    encode(*c.unit, message);
    const std::uint64_t count = message.size();
    if (!write_all(c.to, reinterpret_cast<const char*>(&count), sizeof count) ||
        !write_all(c.to, reinterpret_cast<const char*>(message.data()), message.size() * sizeof(std::int64_t))) {
      ::close(c.to);
      c.to = -1;
    }
  };
  std::signal(SIGPIPE, SIG_IGN);  // a dead worker's pipe: handled by its EOF
  for (int j = 0; j < jobs; ++j) children.push_back(spawn(plan, children));
  for (auto& c : children) give(c);
  std::vector<std::set<std::string>> written(children.size());  // ids of the unit in flight already written
  std::vector<pollfd> fds;
  char buf[65536];
  for (;;) {
    fds.clear();
    for (const auto& c : children) fds.push_back({c.from, POLLIN, 0});
    bool any = false;
    for (const auto& c : children) any = any || c.from >= 0;
    if (!any) break;
    const int ready = ::poll(fds.data(), fds.size(), 200);
    if (ready < 0 && errno != EINTR) throw DataError(fmt::format("poll: {}", std::strerror(errno)));
    for (std::size_t k = 0; k < children.size(); ++k) {
      Child& c = children[k];
      if (c.from < 0) continue;
      if (!(fds[k].revents & (POLLIN | POLLHUP | POLLERR))) {
        if (stopping() && !c.unit && c.to >= 0) give(c);  // idle worker, stop: let it go
        continue;
      }
      const ssize_t n = ::read(c.from, buf, sizeof buf);
      if (n < 0 && errno == EINTR) continue;
      if (n > 0) {
        c.pending.append(buf, static_cast<std::size_t>(n));
        std::size_t nl = 0;
        while ((nl = c.pending.find('\n')) != std::string::npos) {
          const std::string line = c.pending.substr(0, nl);
          c.pending.erase(0, nl + 1);
          if (line == ".") {
            c.unit.reset();
            written[k].clear();
            give(c);
          } else {
            folder.append_line(line);
            written[k].insert(json::parse(line)["id"].get<std::string>());
          }
        }
        continue;
      }
      // EOF: the worker is gone.
      ::close(c.from);
      c.from = -1;
      int status = 0;
      ::waitpid(c.pid, &status, 0);
      if (c.unit) {
        if (auto rest = record_lost(plan, *c.unit, written[k], status, folder)) retry.push_back(std::move(*rest));
        c.unit.reset();
        written[k].clear();
        if (c.to >= 0) ::close(c.to);
        c.to = -1;
        if (!stopping() && (next < units.size() || !retry.empty())) {  // replace it
          Child fresh = spawn(plan, children);
          c = fresh;
          give(c);
        }
      } else if (c.to >= 0) {
        ::close(c.to);
        c.to = -1;
      }
    }
  }
  for (auto& c : children) {
    if (c.to >= 0) ::close(c.to);
  }
  std::signal(SIGPIPE, SIG_DFL);
  return stopped;
}

}  // namespace
}  // namespace study_detail

StudyOutcome run_study(const StudyPlan& plan, const StudyOptions& options) {
  if (options.mpi) return study_detail::run_study_mpi(plan, options);
  if (options.workers != "threads" && options.workers != "processes")
    throw UsageError(fmt::format("--workers must be threads or processes, got '{}'", options.workers));
  study_detail::Folder folder(plan, options);
  const std::vector<study_detail::Unit> units = folder.pending();
  const int jobs = std::max(1, std::min(options.jobs > 0 ? options.jobs : study_detail::default_jobs(false),
                                        static_cast<int>(std::max<std::size_t>(1, units.size()))));
  bool stopped = false;
  if (options.workers == "processes" && jobs > 1) {
    stopped = study_detail::run_processes(plan, jobs, units, folder, options.stop);
  } else {
    std::atomic<std::size_t> next{0};
    std::mutex stop_mutex;
    study_detail::run_workers(
        plan, jobs,
        [&](study_detail::Unit& unit) {
          if (options.stop && options.stop->load()) {
            const std::lock_guard<std::mutex> lock(stop_mutex);
            stopped = true;
            return false;
          }
          const std::size_t i = next.fetch_add(1);
          if (i >= units.size()) return false;
          unit = units[i];
          return true;
        },
        [&](const json& run) { folder.append(run); });
  }
  folder.sync();
  StudyOutcome outcome = folder.outcome();
  outcome.interrupted = stopped && outcome.done < outcome.total;
  write_summary(plan, options.out, options.plot);
  return outcome;
}

}  // namespace bayesid
