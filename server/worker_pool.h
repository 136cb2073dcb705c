// Bounded pool of worker threads. Planning work runs here, never on a gRPC
// reactor thread. The bound is on requests waiting for a worker
// (queue_capacity, server-wide): a request reserves a slot before it is
// queued and frees it when it starts, and a full queue refuses the request
// instead of growing without bound. Jobs themselves (one per session with
// work, see Session) are not bounded here: there is at most one per session.
#pragma once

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

  const std::size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  std::size_t reserved_ = 0;
  std::uint64_t failed_jobs_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace aloft::server
