// Bounded pool of worker threads. Planning work runs here, never on a gRPC
// reactor thread. The bound is on requests waiting for a worker
// (queue_capacity, server-wide): a request reserves a slot before it is
// queued and frees it when it starts, and a full queue refuses the request
// instead of growing without bound. Jobs themselves (one per session with
// work, see Session) are not bounded here: there is at most one per session.
//
// Admission by deadline: the pool keeps a moving average of how long a job
// runs, and estimates a new request's wait from the work ahead of it; a
// request that would not start before its deadline is refused at once
// instead of taking a slot it would only give back as DEADLINE_EXCEEDED.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace aloft::server {

class WorkerPool {
 public:
  WorkerPool(int threads, std::size_t queue_capacity);
  ~WorkerPool();  // drains the queue, then joins
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  // Reserves a waiting slot for one request: false when queue_capacity
  // requests already wait or the pool is shutting down.
  bool TryReserve();
  enum class Admission { kReserved, kFull, kTooLate };
  // The same for a request that must start within `budget` and has
  // `ahead_in_strand` requests of its own session before it (they run one
  // after another): kTooLate, reserving nothing, when the estimated wait
  // exceeds the budget. *estimated_wait, when given, receives the estimate.
  Admission TryReserve(std::chrono::nanoseconds budget, std::size_t ahead_in_strand,
                       std::chrono::nanoseconds* estimated_wait = nullptr);
  // The wait of a request queued now: the longer of the requests waiting
  // server-wide shared over the threads, and its strand's requests in a
  // row, each at the average job time (0 until a job has run, and with
  // nothing ahead).
  std::chrono::nanoseconds EstimatedWait(std::size_t ahead_in_strand) const;
  // The moving average of job run times (exponential, weight 0.2 on the
  // newest), 0 before the first job.
  std::chrono::nanoseconds mean_job_time() const;
  // Frees a slot reserved by TryReserve (the request started, or was not
  // queued after all).
  void Release();
  // Queues a job. Always accepted, also while shutting down: jobs carry
  // requests that were admitted and must be answered.
  void Submit(std::function<void()> job);
  // Runs what is queued, refuses new requests, joins the threads. Idempotent.
  void Shutdown();

  std::size_t waiting() const;  // reserved slots
  // Jobs that ended in an exception (each job must answer its own call;
  // this is the last line of defence, which keeps the worker alive).
  std::uint64_t failed_jobs() const;

 private:
  void Run();
  std::chrono::nanoseconds EstimatedWaitLocked(std::size_t ahead_in_strand) const;

  const std::size_t capacity_;
  std::size_t thread_count_ = 0;
  double mean_job_s_ = 0.0;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  std::size_t reserved_ = 0;
  std::uint64_t failed_jobs_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace aloft::server
