// Distributed studies: `mpirun -np R bayesid study ...` (docs/studies.md).
//
// Rank 0 owns the folder (study.json, runs.jsonl, summary, plots) and hands out work
// units (a record and its pending estimators) one at a time, on request: runs differ
// a lot in cost, so a static split would leave ranks idle. Every rank — rank 0
// included — runs `jobs` worker threads; on ranks > 0 the main thread is the only one
// that calls MPI (MPI_THREAD_FUNNELED): it requests units for idle workers, and ships
// each finished run to rank 0 as its runs.jsonl line. Seeds are pure functions of the
// run, so the lines are those of a single-process study (timings aside), in another
// order. Only rank 0 needs the output folder (ranks need not share a file system).
#include <fmt/format.h>

#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <iostream>
#include <mutex>
#include <thread>

#include "bayesid/error.hpp"
#include "study_internal.hpp"

#ifdef BAYESID_HAVE_MPI
#include <mpi.h>
#endif

namespace bayesid {

bool study_mpi_available() noexcept {
#ifdef BAYESID_HAVE_MPI
  return true;
#else
  return false;
#endif
}

bool study_mpi_launched() noexcept {
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"})
    if (std::getenv(var)) return true;
  return false;
}

namespace study_detail {

#ifndef BAYESID_HAVE_MPI

StudyOutcome run_study_mpi(const StudyPlan&, const StudyOptions&) {
  throw UsageError("this bayesid was built without MPI (configure with libopenmpi-dev installed and BAYESID_MPI=ON)");
}

#else

namespace {

enum Tag : int { tag_request = 1, tag_assign = 2, tag_result = 3, tag_finished = 4, tag_setup = 5 };

void pause_briefly() { std::this_thread::sleep_for(std::chrono::microseconds(200)); }

// A unit queue fed by the main thread and drained by the worker threads.
struct LocalQueue {
  std::mutex mutex;
  std::condition_variable ready;
  std::deque<Unit> units;
  bool closed = false;
  int waiting = 0;  // workers blocked in take()

  bool take(Unit& unit) {
    std::unique_lock<std::mutex> lock(mutex);
    ++waiting;
    ready.wait(lock, [&] { return !units.empty() || closed; });
    --waiting;
    if (units.empty()) return false;
    unit = std::move(units.front());
    units.pop_front();
    return true;
  }
};

StudyOutcome serve(const StudyPlan& plan, const StudyOptions& options, int size, int jobs) {
  // The folder first: a refusal is broadcast, so every rank stops with it.
  std::unique_ptr<Folder> folder;
  std::string refusal;
  int code = 0;
  try {
    folder = std::make_unique<Folder>(plan, options);
  } catch (const Error& e) {
    refusal = e.report();
    code = static_cast<int>(e.exit_code());
  }
  int setup[1] = {code};
  MPI_Bcast(setup, 1, MPI_INT, 0, MPI_COMM_WORLD);
  if (code != 0) {
    StudyOutcome o;
    o.error_code = code;
    o.error = refusal;
    return o;
  }
  const std::vector<Unit> units = folder->pending();
  std::size_t next = 0;
  std::mutex next_mutex;
  bool stopped = false;
  const auto take = [&](Unit& unit) {
    const std::lock_guard<std::mutex> lock(next_mutex);
    if (options.stop && options.stop->load()) stopped = true;
    if (stopped || next >= units.size()) return false;
    unit = units[next++];
    return true;
  };
  std::exception_ptr local_failure;
  std::atomic<bool> local_done{false};
  std::thread local([&] {
    try {
      run_workers(plan, jobs, take, [&](const nlohmann::json& run) { folder->append(run); });
    } catch (...) {
      local_failure = std::current_exception();
    }
    local_done = true;
  });
  int active = size - 1;
  std::vector<char> buffer;
  while (active > 0 || !local_done) {
    int flag = 0;
    MPI_Status status;
    MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &status);
    if (!flag) {
      pause_briefly();
      continue;
    }
    int count = 0;
    MPI_Get_count(&status, MPI_CHAR, &count);
    buffer.resize(static_cast<std::size_t>(std::max(count, 1)));
    MPI_Recv(buffer.data(), count, MPI_CHAR, status.MPI_SOURCE, status.MPI_TAG, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    if (status.MPI_TAG == tag_request) {
      std::vector<std::int64_t> message;
      Unit unit;
      if (take(unit)) encode(unit, message);
      MPI_Send(message.data(), static_cast<int>(message.size()), MPI_INT64_T, status.MPI_SOURCE, tag_assign,
               MPI_COMM_WORLD);
    } else if (status.MPI_TAG == tag_result) {
      folder->append_line(std::string(buffer.data(), static_cast<std::size_t>(count)));
    } else if (status.MPI_TAG == tag_finished) {
      --active;
    }
  }
  local.join();
  if (local_failure) std::rethrow_exception(local_failure);
  folder->sync();
  StudyOutcome outcome = folder->outcome();
  outcome.interrupted = stopped && outcome.done < outcome.total;
  return outcome;
}

StudyOutcome work(const StudyPlan& plan, const StudyOptions& options, int jobs) {
  int setup[1] = {0};
  MPI_Bcast(setup, 1, MPI_INT, 0, MPI_COMM_WORLD);
  if (setup[0] != 0) {
    StudyOutcome o;
    o.writer = false;
    o.error_code = setup[0];
    return o;
  }
  LocalQueue queue;
  std::mutex outbox_mutex;
  std::vector<std::string> outbox;
  std::atomic<bool> workers_done{false};
  std::exception_ptr failure;
  std::thread workers([&] {
    try {
      run_workers(
          plan, jobs, [&](Unit& unit) { return queue.take(unit); },
          [&](const nlohmann::json& run) {
            const std::lock_guard<std::mutex> lock(outbox_mutex);
            outbox.push_back(run.dump());
          });
    } catch (...) {
      failure = std::current_exception();
    }
    workers_done = true;
  });
  int outstanding = 0;
  bool exhausted = false;
  StudyOutcome outcome;
  outcome.writer = false;
  std::vector<std::int64_t> buffer;
  for (;;) {
    bool busy = false;
    // Ask for a unit for each idle worker (one request in flight each).
    {
      std::unique_lock<std::mutex> lock(queue.mutex);
      const bool stop = options.stop && options.stop->load();
      if (stop) outcome.interrupted = true;
      const int wanted = queue.waiting - static_cast<int>(queue.units.size()) - outstanding;
      lock.unlock();
      for (int i = 0; i < wanted && !exhausted && !stop; ++i) {
        MPI_Send(nullptr, 0, MPI_CHAR, 0, tag_request, MPI_COMM_WORLD);
        ++outstanding;
        busy = true;
      }
    }
    int flag = 0;
    MPI_Status status;
    MPI_Iprobe(0, tag_assign, MPI_COMM_WORLD, &flag, &status);
    if (flag) {
      int count = 0;
      MPI_Get_count(&status, MPI_INT64_T, &count);
      buffer.resize(static_cast<std::size_t>(std::max(count, 1)));
      MPI_Recv(buffer.data(), count, MPI_INT64_T, 0, tag_assign, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      --outstanding;
      busy = true;
      if (count == 0) {
        exhausted = true;
      } else {
        buffer.resize(static_cast<std::size_t>(count));
        const std::lock_guard<std::mutex> lock(queue.mutex);
        for (auto& u : decode(buffer)) queue.units.push_back(std::move(u));
        queue.ready.notify_one();
      }
    }
    std::vector<std::string> lines;
    {
      const std::lock_guard<std::mutex> lock(outbox_mutex);
      lines.swap(outbox);
    }
    for (const auto& line : lines) {
      MPI_Send(line.data(), static_cast<int>(line.size()), MPI_CHAR, 0, tag_result, MPI_COMM_WORLD);
      ++outcome.done;
      busy = true;
    }
    const bool stop = options.stop && options.stop->load();
    if ((exhausted || stop) && outstanding == 0) {
      const std::lock_guard<std::mutex> lock(queue.mutex);
      if (!queue.closed && queue.units.empty()) {
        queue.closed = true;
        queue.ready.notify_all();
      }
    }
    if (workers_done) {
      const std::lock_guard<std::mutex> lock(outbox_mutex);
      if (outbox.empty() && outstanding == 0) break;
    }
    if (!busy) pause_briefly();
  }
  workers.join();
  MPI_Send(nullptr, 0, MPI_CHAR, 0, tag_finished, MPI_COMM_WORLD);
  if (failure) std::rethrow_exception(failure);
  return outcome;
}

}  // namespace

StudyOutcome run_study_mpi(const StudyPlan& plan, const StudyOptions& options) {
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (!initialized) {
    int provided = 0;
    MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    if (provided < MPI_THREAD_FUNNELED) throw UsageError("the MPI library does not support threads (MPI_THREAD_FUNNELED)");
  }
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const int jobs = options.jobs > 0 ? options.jobs : default_jobs(true);
  StudyOutcome outcome;
  try {
    outcome = rank == 0 ? serve(plan, options, size, jobs) : work(plan, options, jobs);
  } catch (const Error& e) {
    // One rank cannot finish: the others would wait for it forever.
    std::cerr << e.report() << " (rank " << rank << ")\n";
    MPI_Abort(MPI_COMM_WORLD, static_cast<int>(e.exit_code()));
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << e.what() << " (rank " << rank << ")\n";
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  MPI_Finalize();
  if (rank == 0 && outcome.error_code == 0) write_summary(plan, options.out, options.plot);
  return outcome;
}

#endif

}  // namespace study_detail
}  // namespace bayesid
