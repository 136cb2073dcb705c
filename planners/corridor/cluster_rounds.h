// The parallel rounds of convex cluster inflation (thesis §7.3.3, Alg.
// 7-9) on a device other than the CPU: the interface InflateConvexCluster
// (convex_cluster.cc) calls for Alg. 8's verdicts, and the verdicts that
// it resolves by Alg. 9 whichever computed them. The CUDA device
// (cluster_cuda_device.h, library aloft::corridor_cuda) implements it; the
// CPU threads fill the same verdicts.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "planners/corridor/cluster_rays.h"

namespace aloft::cluster {

// One round's verdicts (Alg. 8's r), as Alg. 9 (CHECK_RESULTS) takes them.
struct RoundVerdicts {
  // Candidate i: its rays to the cluster cross free voxels only.
  std::vector<std::uint8_t> passed;
  // Row i (words_per_row words), kept for passed candidates: bit j set
  // when the ray from candidate i to earlier candidate j, which passed
  // too, is blocked (Alg. 8's Pending list; one that failed cannot join,
  // so Alg. 9 never asks about it).
  std::vector<std::uint32_t> conflicts;
  std::size_t words_per_row = 0;
  RayCount count;

  void Reset(std::size_t candidates) {
    words_per_row = (candidates + 31) / 32;
    passed.assign(candidates, 0);
    conflicts.assign(candidates * words_per_row, 0);
    count = RayCount{};
  }
  void SetConflict(std::size_t i, std::size_t j) {
    conflicts[i * words_per_row + j / 32] |= std::uint32_t{1} << (j % 32);
  }
  bool Conflict(std::size_t i, std::size_t j) const {
    return ((conflicts[i * words_per_row + j / 32] >> (j % 32)) & 1u) != 0;
  }
  // Whether a candidate set in `joined` (a bit per candidate, as a row)
  // blocks candidate i.
  bool BlockedBy(std::size_t i, const std::vector<std::uint32_t>& joined) const {
    const std::uint32_t* row = conflicts.data() + i * words_per_row;
    for (std::size_t w = 0; w < words_per_row; ++w) {
      if ((row[w] & joined[w]) != 0) return true;
    }
    return false;
  }
};

// One inflation's state on a device: the region's traversability, given
// once, and the rounds' buffers. Used by one thread at a time.
class RoundChecker {
 public:
  virtual ~RoundChecker() = default;
  // Alg. 8 for m candidates against n targets (xyz triples of global voxel
  // indices), with the region's labels as they are now (for early
  // termination, one byte per region voxel as RegionView::label); fills
  // *out as Reset(m) and the checks would. INTERNAL for a device error.
  virtual absl::Status Check(const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                             std::size_t n, bool early, RoundVerdicts* out) = 0;
};

// A device that checks rounds; shared by the sessions of a server, each
// inflation opening a checker of its own. Thread-safe.
class RoundDevice {
 public:
  virtual ~RoundDevice() = default;
  virtual std::string name() const = 0;
  // INTERNAL for a device error (out of memory, say).
  virtual absl::StatusOr<std::unique_ptr<RoundChecker>> Open(const RegionView& region) const = 0;
};

}  // namespace aloft::cluster
