// Wall-clock seconds for the timings every stage reports.
#pragma once

#include <chrono>

namespace aloft {

inline double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace aloft
