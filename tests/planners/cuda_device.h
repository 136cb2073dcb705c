// The CUDA device for ConvexClusterOptions::device in the programs built
// with aloft::corridor_cuda (ALOFT_HAVE_CUDA), or why there is none.
#pragma once

#include <memory>

#include "absl/status/statusor.h"
#include "planners/corridor/cluster_rounds.h"
#if ALOFT_HAVE_CUDA
#include "planners/corridor/cluster_cuda_device.h"
#endif

namespace aloft::testing {

inline absl::StatusOr<std::shared_ptr<const cluster::RoundDevice>> CudaDeviceOrWhyNot() {
#if ALOFT_HAVE_CUDA
  return cluster::CudaRoundDevice();
#else
  return absl::UnavailableError(
      "built without CUDA: nvcc was not found at configure time (CMake option ALOFT_CUDA)");
#endif
}

}  // namespace aloft::testing
