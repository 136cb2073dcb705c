#include "load_tests/process_usage.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

namespace aloft::load {

ProcessSampler::~ProcessSampler() { Stop(); }

void ProcessSampler::Start() {
  if (pid_ <= 0 || thread_.joinable()) return;
  cpu0_ = CpuSeconds();
  t0_ = Clock::now();
  usage_.rss_start_bytes = usage_.rss_max_bytes = Rss();
  thread_ = std::thread([this] {
    std::unique_lock<std::mutex> lock(mu_);
    while (!cv_.wait_for(lock, std::chrono::milliseconds(100), [this] { return stop_; })) {
      usage_.rss_max_bytes = std::max(usage_.rss_max_bytes, Rss());
    }
  });
}

ServerUsage ProcessSampler::Stop() {
  if (!thread_.joinable()) return usage_;
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
  const double window = std::chrono::duration<double>(Clock::now() - t0_).count();
  usage_.cpu_s = CpuSeconds() - cpu0_;
  usage_.cpu_cores = window > 0 ? usage_.cpu_s / window : 0.0;
  usage_.rss_end_bytes = Rss();
  usage_.rss_max_bytes = std::max(usage_.rss_max_bytes, usage_.rss_end_bytes);
  usage_.sampled = usage_.rss_end_bytes > 0;
  return usage_;
}

double ProcessSampler::CpuSeconds() const {
  std::ifstream in("/proc/" + std::to_string(pid_) + "/stat");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // Fields after the command's closing parenthesis: the state is field 3,
  // utime and stime fields 14 and 15, in clock ticks (proc(5)).
  const auto paren = text.rfind(')');
  if (paren == std::string::npos || paren + 2 > text.size()) return 0.0;
  std::istringstream rest(text.substr(paren + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

std::int64_t ProcessSampler::Rss() const {
  std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  }
  return 0;
}

}  // namespace aloft::load
