// Seeded random number generator. Every randomized algorithm takes one by
// reference; nothing in aloft draws from a global or static generator, so
// runs are reproducible and sessions on different threads never share state.
#pragma once

#include <cstdint>
#include <random>

#include "planners/common/types.h"

namespace aloft {

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}

  double Uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(engine_); }
  double Normal(double mean = 0.0, double stddev = 1.0) {
    return std::normal_distribution<double>(mean, stddev)(engine_);
  }
  // Uniform integer in [lo, hi].
  std::int64_t UniformInt(std::int64_t lo, std::int64_t hi) {
    return std::uniform_int_distribution<std::int64_t>(lo, hi)(engine_);
  }
  Vec3 UniformInBox(const Box& box) {
    return {Uniform(box.min_m.x(), box.max_m.x()), Uniform(box.min_m.y(), box.max_m.y()),
            Uniform(box.min_m.z(), box.max_m.z())};
  }

  std::mt19937_64& engine() { return engine_; }

 private:
  std::mt19937_64 engine_;
};

}  // namespace aloft
