// The parallel rounds' convexity checks (thesis §7.3.3, Alg. 8) on a CUDA
// GPU, for InflateConvexCluster (convex_cluster.cc) with
// ClusterBackend::kCuda, and the round verdicts both parallel backends
// hand to Alg. 9. The kernel is compiled where nvcc was found at configure
// time (CMake option ALOFT_CUDA); elsewhere, or without a CUDA device,
// CudaAvailable() and GpuRounds::Open() are UNAVAILABLE and say why.
// Internal to planners/corridor; no CUDA header here.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "planners/corridor/cluster_rays.h"

namespace aloft::cluster {

namespace cuda {
struct Device;  // cluster_cuda.h
}  // namespace cuda

// One round's verdicts (Alg. 8's r), as Alg. 9 (CHECK_RESULTS) takes them.
struct RoundVerdicts {
  // Candidate i: its rays to the cluster cross free voxels only.
  std::vector<std::uint8_t> passed;
  // Row i (words_per_row words), kept for passed candidates: bit j set
  // when the ray from candidate i to earlier candidate j is blocked
  // (Alg. 8's Pending list).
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

// OK where the CUDA backend can run: aloft was built with it and a CUDA
// device answers; otherwise UNAVAILABLE with the reason (built without
// CUDA, no driver, no device).
absl::Status CudaAvailable();

// One inflation's state on the GPU: the region's traversability, uploaded
// once, and buffers for the rounds, on a stream of its own (sessions on
// other threads have theirs). Not thread-safe itself.
class GpuRounds {
 public:
  // UNAVAILABLE as CudaAvailable(); INTERNAL for a CUDA error.
  static absl::StatusOr<std::unique_ptr<GpuRounds>> Open(const RegionView& region);
  ~GpuRounds();
  GpuRounds(const GpuRounds&) = delete;
  GpuRounds& operator=(const GpuRounds&) = delete;

  // Alg. 8 for m candidates against n targets (xyz triples of global voxel
  // indices), with the region's labels as they are now (for early
  // termination, one byte per region voxel as RegionView::label); fills
  // *out as Reset(m) and the checks would. INTERNAL for a CUDA error.
  absl::Status Check(const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                     std::size_t n, bool early, RoundVerdicts* out);

 private:
  explicit GpuRounds(cuda::Device* device) : device_(device) {}
  cuda::Device* device_;
};

}  // namespace aloft::cluster
