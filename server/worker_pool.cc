#include "server/worker_pool.h"

namespace aloft::server {

WorkerPool::WorkerPool(int threads, std::size_t queue_capacity) : capacity_(queue_capacity) {
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Run(); });
}

WorkerPool::~WorkerPool() { Shutdown(); }

bool WorkerPool::TryReserve() {
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_ || reserved_ >= capacity_) return false;
  ++reserved_;
  return true;
}

void WorkerPool::Release() {
  std::lock_guard<std::mutex> lock(mu_);
  if (reserved_ > 0) --reserved_;
}

void WorkerPool::Submit(std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    queue_.push_back(std::move(job));
  }
  cv_.notify_one();
}

void WorkerPool::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

std::size_t WorkerPool::waiting() const {
  std::lock_guard<std::mutex> lock(mu_);
  return reserved_;
}

std::uint64_t WorkerPool::failed_jobs() const {
  std::lock_guard<std::mutex> lock(mu_);
  return failed_jobs_;
}

void WorkerPool::Run() {
  for (;;) {
    std::function<void()> job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping and drained
      job = std::move(queue_.front());
      queue_.pop_front();
    }
    try {
      job();
    } catch (...) {
      // A job answers its own call (Session and the service catch first);
      // what still escapes must not end the process and every session.
      std::lock_guard<std::mutex> lock(mu_);
      ++failed_jobs_;
    }
  }
}

}  // namespace aloft::server
