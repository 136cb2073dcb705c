#include "server/worker_pool.h"

#include <algorithm>

namespace aloft::server {

WorkerPool::WorkerPool(int threads, std::size_t queue_capacity) : capacity_(queue_capacity) {
  thread_count_ = static_cast<std::size_t>(std::max(threads, 1));
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Run(); });
}

WorkerPool::~WorkerPool() { Shutdown(); }

bool WorkerPool::TryReserve() {
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_ || reserved_ >= capacity_) return false;
  ++reserved_;
  return true;
}

WorkerPool::Admission WorkerPool::TryReserve(std::chrono::nanoseconds budget, std::size_t ahead_in_strand,
                                             std::chrono::nanoseconds* estimated_wait) {
  std::lock_guard<std::mutex> lock(mu_);
  const std::chrono::nanoseconds wait = EstimatedWaitLocked(ahead_in_strand);
  if (estimated_wait != nullptr) *estimated_wait = wait;
  if (stopping_ || reserved_ >= capacity_) return Admission::kFull;
  if (wait > budget) return Admission::kTooLate;
  ++reserved_;
  return Admission::kReserved;
}

std::chrono::nanoseconds WorkerPool::EstimatedWait(std::size_t ahead_in_strand) const {
  std::lock_guard<std::mutex> lock(mu_);
  return EstimatedWaitLocked(ahead_in_strand);
}

std::chrono::nanoseconds WorkerPool::EstimatedWaitLocked(std::size_t ahead_in_strand) const {
  const double shared_s = static_cast<double>(reserved_) * mean_job_s_ / static_cast<double>(thread_count_);
  const double strand_s = static_cast<double>(ahead_in_strand) * mean_job_s_;
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(std::max(shared_s, strand_s)));
}

std::chrono::nanoseconds WorkerPool::mean_job_time() const {
  std::lock_guard<std::mutex> lock(mu_);
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(mean_job_s_));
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
    const auto start = std::chrono::steady_clock::now();
    bool failed = false;
    try {
      job();
    } catch (...) {
      // A job answers its own call (Session and the service catch first);
      // what still escapes must not end the process and every session.
      failed = true;
    }
    const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::lock_guard<std::mutex> lock(mu_);
    if (failed) ++failed_jobs_;
    mean_job_s_ = mean_job_s_ == 0.0 ? run_s : 0.8 * mean_job_s_ + 0.2 * run_s;
  }
}

}  // namespace aloft::server
