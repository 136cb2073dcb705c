// The CUDA GPU as a RoundDevice (cluster_rounds.h): Alg. 8 as the kernel
// of cluster_cuda.cu, one thread block per candidate. Library
// aloft::corridor_cuda, built where nvcc was found at configure time
// (CMake option ALOFT_CUDA, which then defines ALOFT_HAVE_CUDA for the
// programs that link it). Only those programs carry the CUDA runtime: it
// takes static TLS from every thread's stack, which threads with small
// stacks (the metrics server's) cannot spare.
#pragma once

#include <memory>

#include "absl/status/statusor.h"
#include "planners/corridor/cluster_rounds.h"

namespace aloft::cluster {

// The current CUDA device; UNAVAILABLE, saying why, where none answers
// (no driver, no device).
absl::StatusOr<std::shared_ptr<const RoundDevice>> CudaRoundDevice();

}  // namespace aloft::cluster
