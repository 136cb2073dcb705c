// aloftd's CPU time and memory during a run, read from /proc/<pid>.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <sys/types.h>
#include <thread>

#include "load_tests/workload.h"

namespace aloft::load {

struct ServerUsage {
  bool sampled = false;
  double cpu_s = 0.0;      // user + system over the window
  double cpu_cores = 0.0;  // cpu_s / window
  std::int64_t rss_start_bytes = 0, rss_end_bytes = 0, rss_max_bytes = 0;
};

// Start() opens the window, Stop() closes it; between them a thread of its
// own tracks the RSS's maximum every 100 ms. pid <= 0 samples nothing.
class ProcessSampler {
 public:
  explicit ProcessSampler(pid_t pid) : pid_(pid) {}
  ~ProcessSampler();
  ProcessSampler(const ProcessSampler&) = delete;
  ProcessSampler& operator=(const ProcessSampler&) = delete;
  void Start();
  ServerUsage Stop();

 private:
  double CpuSeconds() const;
  std::int64_t Rss() const;

  const pid_t pid_;
  std::thread thread_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  double cpu0_ = 0.0;
  Clock::time_point t0_;
  ServerUsage usage_;
};

}  // namespace aloft::load
