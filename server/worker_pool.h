// Bounded pool of worker threads. Planning work runs here, never on a gRPC
// reactor thread. The bound is on requests waiting for a worker
// (queue_capacity, server-wide): a request reserves a slot before it is
// queued and frees it when it starts, and a full queue refuses the request
// instead of growing without bound. Jobs themselves (one per session with
// work, see Session) are not bounded here: there is at most one per session.
//
// Admission by deadline: the pool keeps a moving average of how long a job
// of each kind (the RPC it serves) runs, and estimates a new request's wait
// from the work ahead of it; a request that would not start before its
// deadline is refused at once instead of taking a slot it would only give
// back as DEADLINE_EXCEEDED.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace aloft::server {

class WorkerPool {
 public:
  WorkerPool(int threads, std::size_t queue_capacity);
  ~WorkerPool();  // drains the queue, then joins
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  enum class Admission { kReserved, kFull, kTooLate };
  // Reserves a waiting slot for one request that must start within `budget`
  // (kFull when queue_capacity requests already wait or the pool is
  // shutting down), behind
  // `strand_ahead_s` seconds of its own session's work (which runs before
  // it, one task after another), and itself estimated at `own_estimate_s`
  // (JobEstimate of its kind). The wait is the longer of that strand work
  // and the estimates of every request waiting server-wide shared over the
  // threads; kTooLate, reserving nothing, when it exceeds the budget.
  // *estimated_wait, when given, receives it.
  Admission TryReserve(std::chrono::nanoseconds budget, double strand_ahead_s, double own_estimate_s,
                       std::chrono::nanoseconds* estimated_wait = nullptr);
  // Frees a slot reserved with TryReserve(budget, ..., own_estimate_s, ...)
  // (the request started, or was not queued after all).
  void Release(double own_estimate_s);
  // The moving average (exponential, weight 0.2 on the newest) of the run
  // times of the jobs of `kind` RecordJob saw; 0 before the first.
  double JobEstimate(const std::string& kind) const;
  void RecordJob(const std::string& kind, double seconds);
  std::map<std::string, double> job_estimates() const;
  // Queues a job. Always accepted, also while shutting down: jobs carry
  // requests that were admitted and must be answered.
  void Submit(std::function<void()> job);
  // Runs what is queued, refuses new requests, joins the threads. Idempotent.
  void Shutdown();

  std::size_t waiting() const;  // reserved slots
  struct Usage {
    std::size_t threads = 0;
    std::size_t waiting = 0;  // reserved slots
    std::size_t busy = 0;     // threads running a job now
    double busy_s = 0.0;      // seconds spent running jobs, all threads, finished jobs
  };
  Usage usage() const;
  // Jobs that ended in an exception (each job must answer its own call;
  // this is the last line of defence, which keeps the worker alive).
  std::uint64_t failed_jobs() const;

 private:
  void Run();

  const std::size_t capacity_;
  std::size_t thread_count_ = 0;
  std::map<std::string, double> job_estimates_s_;
  double reserved_work_s_ = 0.0;  // the estimates of the reserved requests
  std::size_t busy_ = 0;
  double busy_s_ = 0.0;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  std::size_t reserved_ = 0;
  std::uint64_t failed_jobs_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace aloft::server
