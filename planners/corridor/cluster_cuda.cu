// Alg. 8 (PARA_CHECK_CONVEXITY, thesis §7.3.3) as two CUDA kernels, one
// thread block per candidate of the round. In the first, the block's
// threads cast the candidate's rays to the cluster's targets, striding
// over them, and stop casting new ones once any ray is blocked (the
// verdict is then False whatever the rest say). In the second, a
// candidate that passed casts its rays to every earlier candidate that
// passed, and a blocked one sets bit j of its row: the Pending list of
// Alg. 8. The rays are cluster::RayFree, the code the CPU
// rounds run (cluster_rays.h), so both backends give the same verdicts;
// Alg. 9 resolves them on the host (convex_cluster.cc).
//
// The ray counts are what the threads cast, which with the early stop
// depends on their scheduling: statistics, not part of the result.
#include <cuda_runtime.h>

#include <algorithm>
#include <climits>
#include <string>

#include "planners/corridor/cluster_cuda.h"

namespace aloft::cluster::cuda {

namespace {

std::string Failed(const char* call, cudaError_t error) {
  return std::string(call) + ": " + cudaGetErrorName(error) + " (" + cudaGetErrorString(error) + ")";
}

// Returns what failed from the enclosing function when a CUDA call fails.
#define ALOFT_CUDA_TRY(call)                                                     \
  do {                                                                           \
    const cudaError_t aloft_cuda_error = (call);                                 \
    if (aloft_cuda_error != cudaSuccess) return Failed(#call, aloft_cuda_error); \
  } while (false)

// A device array that grows to the largest round seen and keeps that size.
template <typename T>
class Buffer {
 public:
  Buffer() = default;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer() {
    if (data_ != nullptr) cudaFree(data_);
  }
  std::string Reserve(std::size_t n) {
    if (n <= capacity_) return {};
    const std::size_t want = std::max(n, 2 * capacity_);
    if (data_ != nullptr) cudaFree(data_);
    data_ = nullptr;
    capacity_ = 0;
    ALOFT_CUDA_TRY(cudaMalloc(reinterpret_cast<void**>(&data_), want * sizeof(T)));
    capacity_ = want;
    return {};
  }
  T* data() const { return data_; }

 private:
  T* data_ = nullptr;
  std::size_t capacity_ = 0;
};

// Adds each thread's ray counts to the round's: through the block's, then
// one global atomic per block and counter. Every thread of the block calls
// it.
__device__ void AddToRound(const RayCount& count, unsigned long long* round) {
  __shared__ unsigned long long block[2];
  if (threadIdx.x == 0) block[0] = block[1] = 0;
  __syncthreads();
  atomicAdd(&block[0], static_cast<unsigned long long>(count.rays));
  atomicAdd(&block[1], static_cast<unsigned long long>(count.ray_voxels));
  __syncthreads();
  if (threadIdx.x == 0) {
    atomicAdd(round, block[0]);
    atomicAdd(round + 1, block[1]);
  }
}

// Phase 1, block i: candidate i's rays to the targets.
__global__ void CastToCluster(RegionView region, const int* candidates, int m, const int* targets, int n, bool early,
                              std::uint8_t* passed, unsigned long long* counts) {
  __shared__ int blocked;
  const int i = static_cast<int>(blockIdx.x);
  if (i >= m) return;  // uniform per block
  if (threadIdx.x == 0) blocked = 0;
  __syncthreads();
  RayCount count;
  volatile int* stop = &blocked;  // read afresh: another thread may have set it
  CastToTargets(region, candidates + 3 * i, targets, n, early, static_cast<int>(threadIdx.x),
                static_cast<int>(blockDim.x), stop, &count);
  __syncthreads();
  if (threadIdx.x == 0) passed[i] = blocked == 0 ? 1 : 0;
  AddToRound(count, counts);
}

// Phase 2, block i, once phase 1 has ended for every candidate: a passed
// candidate's rays to the earlier ones that passed, a bit of its row per
// blocked one.
__global__ void CastAmongPassed(RegionView region, const int* candidates, int m, const std::uint8_t* passed,
                                std::uint32_t* conflicts, std::size_t words_per_row, unsigned long long* counts) {
  const int i = static_cast<int>(blockIdx.x);
  if (i >= m || passed[i] == 0) return;  // uniform per block
  RayCount count;
  std::uint32_t* row = conflicts + static_cast<std::size_t>(i) * words_per_row;
  CastToEarlier(region, candidates, passed, i, static_cast<int>(threadIdx.x), static_cast<int>(blockDim.x),
                [row](int j) { atomicOr(row + j / 32, 1u << (j % 32)); }, &count);
  AddToRound(count, counts);
}

}  // namespace

struct Device {
  cudaStream_t stream = nullptr;
  RegionView region{};  // free and label in device memory
  std::size_t cells = 0;
  Buffer<std::uint8_t> free, labels, passed;
  Buffer<int> candidates, targets;
  Buffer<std::uint32_t> conflicts;
  Buffer<unsigned long long> counts;

  ~Device() {
    if (stream != nullptr) cudaStreamDestroy(stream);
  }
};

std::string Probe() {
  int devices = 0;
  ALOFT_CUDA_TRY(cudaGetDeviceCount(&devices));
  if (devices == 0) return "cudaGetDeviceCount: no CUDA device";
  return {};
}

std::string Open(const RegionView& region, Device** out) {
  *out = nullptr;
  Device* d = new Device;
  const auto fail = [d](std::string why) {
    delete d;
    return why;
  };
  d->cells = static_cast<std::size_t>(region.size[0]) * region.size[1] * region.size[2];
  for (const std::string& why : {d->free.Reserve(d->cells), d->labels.Reserve(d->cells), d->counts.Reserve(2)}) {
    if (!why.empty()) return fail(why);
  }
  if (const cudaError_t e = cudaStreamCreateWithFlags(&d->stream, cudaStreamNonBlocking); e != cudaSuccess) {
    d->stream = nullptr;
    return fail(Failed("cudaStreamCreateWithFlags", e));
  }
  if (const cudaError_t e = cudaMemcpy(d->free.data(), region.free, d->cells, cudaMemcpyHostToDevice);
      e != cudaSuccess) {
    return fail(Failed("cudaMemcpy(free)", e));
  }
  d->region = region;
  d->region.free = d->free.data();
  d->region.label = d->labels.data();
  *out = d;
  return {};
}

std::string Check(Device* d, const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                  std::size_t n, bool early, std::uint8_t* passed, std::uint32_t* conflicts, std::size_t words_per_row,
                  RayCount* count) {
  *count = RayCount{};
  if (m == 0) return {};
  if (m > static_cast<std::size_t>(INT_MAX) || n > static_cast<std::size_t>(INT_MAX)) {
    return "a round of more than INT_MAX candidates or targets";
  }
  for (const std::string& why : {d->candidates.Reserve(3 * m), d->targets.Reserve(3 * std::max<std::size_t>(n, 1)),
                                 d->passed.Reserve(m), d->conflicts.Reserve(m * words_per_row)}) {
    if (!why.empty()) return why;
  }
  cudaStream_t s = d->stream;
  ALOFT_CUDA_TRY(cudaMemcpyAsync(d->labels.data(), labels, d->cells, cudaMemcpyHostToDevice, s));
  ALOFT_CUDA_TRY(cudaMemcpyAsync(d->candidates.data(), candidates, 3 * m * sizeof(int), cudaMemcpyHostToDevice, s));
  if (n > 0) {
    ALOFT_CUDA_TRY(cudaMemcpyAsync(d->targets.data(), targets, 3 * n * sizeof(int), cudaMemcpyHostToDevice, s));
  }
  ALOFT_CUDA_TRY(cudaMemsetAsync(d->conflicts.data(), 0, m * words_per_row * sizeof(std::uint32_t), s));
  ALOFT_CUDA_TRY(cudaMemsetAsync(d->counts.data(), 0, 2 * sizeof(unsigned long long), s));
  // The stream orders the kernels: phase 2 sees every verdict of phase 1.
  const unsigned blocks = static_cast<unsigned>(m);
  CastToCluster<<<blocks, kThreadsPerBlock, 0, s>>>(d->region, d->candidates.data(), static_cast<int>(m),
                                                      d->targets.data(), static_cast<int>(n), early, d->passed.data(),
                                                      d->counts.data());
  ALOFT_CUDA_TRY(cudaGetLastError());
  CastAmongPassed<<<blocks, kThreadsPerBlock, 0, s>>>(d->region, d->candidates.data(), static_cast<int>(m),
                                                        d->passed.data(), d->conflicts.data(), words_per_row,
                                                        d->counts.data());
  ALOFT_CUDA_TRY(cudaGetLastError());
  unsigned long long counts[2] = {0, 0};
  ALOFT_CUDA_TRY(cudaMemcpyAsync(passed, d->passed.data(), m, cudaMemcpyDeviceToHost, s));
  ALOFT_CUDA_TRY(cudaMemcpyAsync(conflicts, d->conflicts.data(), m * words_per_row * sizeof(std::uint32_t),
                                 cudaMemcpyDeviceToHost, s));
  ALOFT_CUDA_TRY(cudaMemcpyAsync(counts, d->counts.data(), sizeof(counts), cudaMemcpyDeviceToHost, s));
  ALOFT_CUDA_TRY(cudaStreamSynchronize(s));
  count->rays = static_cast<std::int64_t>(counts[0]);
  count->ray_voxels = static_cast<std::int64_t>(counts[1]);
  return {};
}

void Close(Device* device) { delete device; }

}  // namespace aloft::cluster::cuda
