// The CUDA side of cluster_cuda_device.h in terms nvcc compiles without
// Abseil: each call returns an empty string on success, otherwise what
// failed, in CUDA's words. Only cluster_cuda_device.cc calls these.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "planners/corridor/cluster_rays.h"

namespace aloft::cluster::cuda {

// A region's traversability and labels, the round's buffers and a stream,
// on the current CUDA device.
struct Device;

// Empty when a CUDA device answers.
std::string Probe();
// Uploads the region's traversability (its labels come with each Check).
std::string Open(const RegionView& region, Device** out);
// Alg. 8: passed (m bytes) and conflicts (m rows of words_per_row words,
// zero where a candidate failed) as RoundVerdicts holds them: two kernels,
// the second once the first has given every candidate its verdict.
std::string Check(Device* device, const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                  std::size_t n, bool early, std::uint8_t* passed, std::uint32_t* conflicts, std::size_t words_per_row,
                  RayCount* count);
void Close(Device* device);

}  // namespace aloft::cluster::cuda
