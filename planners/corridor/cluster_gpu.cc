#include "planners/corridor/cluster_gpu.h"

#include <string>

#if ALOFT_HAVE_CUDA
#include "planners/corridor/cluster_cuda.h"
#endif

namespace aloft::cluster {

#if ALOFT_HAVE_CUDA

absl::Status CudaAvailable() {
  const std::string why = cuda::Probe();
  if (!why.empty()) return absl::UnavailableError("no CUDA device for the convex cluster kernel: " + why);
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<GpuRounds>> GpuRounds::Open(const RegionView& region) {
  if (absl::Status available = CudaAvailable(); !available.ok()) return available;
  cuda::Device* device = nullptr;
  if (const std::string why = cuda::Open(region, &device); !why.empty()) {
    return absl::InternalError("convex cluster on the GPU: " + why);
  }
  return std::unique_ptr<GpuRounds>(new GpuRounds(device));
}

GpuRounds::~GpuRounds() { cuda::Close(device_); }

absl::Status GpuRounds::Check(const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                              std::size_t n, bool early, RoundVerdicts* out) {
  out->Reset(m);
  if (const std::string why = cuda::Check(device_, labels, candidates, m, targets, n, early, out->passed.data(),
                                          out->conflicts.data(), out->words_per_row, &out->count);
      !why.empty()) {
    return absl::InternalError("convex cluster on the GPU: " + why);
  }
  return absl::OkStatus();
}

#else  // built without CUDA: nothing can open

absl::Status CudaAvailable() {
  return absl::UnavailableError(
      "aloft was built without CUDA: nvcc was not found at configure time (CMake option ALOFT_CUDA)");
}

absl::StatusOr<std::unique_ptr<GpuRounds>> GpuRounds::Open(const RegionView&) { return CudaAvailable(); }

GpuRounds::~GpuRounds() = default;

absl::Status GpuRounds::Check(const std::uint8_t*, const int*, std::size_t, const int*, std::size_t, bool,
                              RoundVerdicts*) {
  return CudaAvailable();
}

#endif

}  // namespace aloft::cluster
