#include "server/worker_pool.h"

#include <algorithm>

namespace aloft::server {

WorkerPool::WorkerPool(int threads, std::size_t queue_capacity) : capacity_(queue_capacity) {
  thread_count_ = static_cast<std::size_t>(std::max(threads, 1));
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Run(); });
}

WorkerPool::~WorkerPool() { Shutdown(); }

WorkerPool::Admission WorkerPool::TryReserve(std::chrono::nanoseconds budget, double strand_ahead_s,
                                             double own_estimate_s, std::chrono::nanoseconds* estimated_wait) {
  std::lock_guard<std::mutex> lock(mu_);
  const double wait_s = std::max(reserved_work_s_ / static_cast<double>(thread_count_), strand_ahead_s);
  const auto wait = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(wait_s));
  if (estimated_wait != nullptr) *estimated_wait = wait;
  if (stopping_ || reserved_ >= capacity_) return Admission::kFull;
  if (wait > budget) return Admission::kTooLate;
  ++reserved_;
  reserved_work_s_ += own_estimate_s;
  return Admission::kReserved;
}

void WorkerPool::Release(double own_estimate_s) {
  std::lock_guard<std::mutex> lock(mu_);
  if (reserved_ > 0) --reserved_;
  reserved_work_s_ = reserved_ == 0 ? 0.0 : std::max(0.0, reserved_work_s_ - own_estimate_s);
}

double WorkerPool::JobEstimate(const std::string& kind) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = job_estimates_s_.find(kind);
  return it == job_estimates_s_.end() ? 0.0 : it->second;
}

void WorkerPool::RecordJob(const std::string& kind, double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  const auto [it, fresh] = job_estimates_s_.emplace(kind, seconds);
  if (!fresh) it->second = 0.8 * it->second + 0.2 * seconds;
}

std::map<std::string, double> WorkerPool::job_estimates() const {
  std::lock_guard<std::mutex> lock(mu_);
  return job_estimates_s_;
}

WorkerPool::Usage WorkerPool::usage() const {
  std::lock_guard<std::mutex> lock(mu_);
  return {thread_count_, reserved_, busy_, busy_s_};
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
      ++busy_;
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
    --busy_;
    busy_s_ += run_s;
  }
}

}  // namespace aloft::server
