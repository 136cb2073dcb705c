// Bounded pool of worker threads. Planning work runs here, never on a gRPC
// reactor thread. A full queue refuses work instead of growing without bound.
#pragma once

#include <condition_variable>
#include <cstddef>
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

  // false when the queue is full or the pool is shutting down.
  bool TrySubmit(std::function<void()> task);
  // Runs what is queued, refuses new work, joins the threads. Idempotent.
  void Shutdown();

  std::size_t queued() const;

 private:
  void Run();

  const std::size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace aloft::server
