// The per-ray work of convex cluster inflation (thesis Alg. 6 and 8) on
// plain arrays: the exact voxel traversal, the region a cluster may use and
// the ray test of CHECK_CONVEXITY. Written once for both backends: the CPU
// rounds in convex_cluster.cc and the CUDA kernel in cluster_cuda.cu
// compile this same code, so what the CPU tests establish about a ray's
// verdict holds for the GPU's. No Eigen, no allocation, no exceptions.
#pragma once

#include <cstdint>

#if defined(__CUDACC__)
#define ALOFT_HOST_DEVICE __host__ __device__
#else
#define ALOFT_HOST_DEVICE
#endif

namespace aloft::cluster {

// Cluster membership of a region voxel.
enum : std::uint8_t { kOut = 0, kOuter = 1, kInner = 2 };

// A box of global voxel indices [lo, lo + size) with, per voxel (x fastest),
// whether it is traversable and its cluster membership.
struct RegionView {
  int lo[3];
  int size[3];
  const std::uint8_t* free;
  const std::uint8_t* label;

  ALOFT_HOST_DEVICE bool Inside(const int g[3]) const {
    for (int i = 0; i < 3; ++i) {
      if (g[i] < lo[i] || g[i] >= lo[i] + size[i]) return false;
    }
    return true;
  }
  ALOFT_HOST_DEVICE std::int64_t Slot(const int g[3]) const {
    return (std::int64_t{g[2] - lo[2]} * size[1] + (g[1] - lo[1])) * size[0] + (g[0] - lo[0]);
  }
  ALOFT_HOST_DEVICE bool Free(const int g[3]) const { return Inside(g) && free[Slot(g)] != 0; }
  ALOFT_HOST_DEVICE std::uint8_t Label(const int g[3]) const { return Inside(g) ? label[Slot(g)] : std::uint8_t{kOut}; }
};

// The voxels whose interior the segment between the centres of voxels a and
// b crosses, in order from a to b (both included): an exact traversal with
// integer arithmetic, for |b - a| under 2^20 voxels on every axis. Where
// the segment passes exactly through an edge or a corner shared with
// voxels it does not enter, it steps across at once: the point on the edge
// also belongs to the voxels before and after it. visit(const int g[3])
// returns false to stop; returns whether the traversal ran to b.
template <typename Visit>
ALOFT_HOST_DEVICE bool Traverse(const int a[3], const int b[3], Visit&& visit) {
  int g[3] = {a[0], a[1], a[2]};
  if (!visit(g)) return false;
  int left[3];
  std::int64_t length[3];
  int remaining = 0;
  for (int i = 0; i < 3; ++i) {
    left[i] = b[i] > a[i] ? b[i] - a[i] : a[i] - b[i];
    length[i] = left[i] > 0 ? left[i] : 1;
    remaining += left[i];
  }
  // Along t in [0, 1] the segment crosses axis i's k-th voxel face at
  // t = (2k + 1) / (2 |d_i|). Scaled by 2 |d_x| |d_y| |d_z| (zero lengths
  // taken as 1) every crossing is an integer, (2k + 1) times the other
  // two lengths' product, and the next one is the smallest (under 2^61).
  constexpr std::int64_t kNever = 0x7fffffffffffffff;
  std::int64_t next[3], increment[3];
  for (int i = 0; i < 3; ++i) {
    const std::int64_t others = length[(i + 1) % 3] * length[(i + 2) % 3];
    next[i] = left[i] > 0 ? others : kNever;
    increment[i] = 2 * others;
  }
  while (remaining > 0) {
    const std::int64_t t = next[0] < next[1] ? (next[0] < next[2] ? next[0] : next[2])
                                             : (next[1] < next[2] ? next[1] : next[2]);
    for (int i = 0; i < 3; ++i) {
      if (next[i] != t) continue;
      g[i] += b[i] > a[i] ? 1 : -1;
      --remaining;
      next[i] = --left[i] > 0 ? next[i] + increment[i] : kNever;
    }
    if (!visit(g)) return false;
  }
  return true;
}

struct RayCount {
  std::int64_t rays = 0;        // segments traversed
  std::int64_t ray_voxels = 0;  // voxels those traversals visited
};

// Whether the segment from a to b crosses free voxels only (CAST_RAY and
// PASS_OBS of Alg. 6 and 8). With `early`, a ray that reaches an inner
// voxel passes there (Theorem 1): every segment beyond it towards b lies in
// the cluster's convex hull. Reads the region only.
ALOFT_HOST_DEVICE inline bool RayFree(const RegionView& region, const int a[3], const int b[3], bool early,
                                      RayCount* count) {
  ++count->rays;
  // The region is a box: a segment between two of its voxels' centres
  // crosses its voxels only.
  if (!region.Inside(a) || !region.Inside(b)) return false;
  bool blocked = false;
  Traverse(a, b, [&](const int g[3]) {
    ++count->ray_voxels;
    const std::int64_t slot = region.Slot(g);
    if (region.free[slot] == 0) {
      blocked = true;
      return false;
    }
    return !(early && region.label[slot] == kInner);
  });
  return !blocked;
}

// Threads in a block of the CUDA kernel: the block that checks one candidate.
constexpr int kThreadsPerBlock = 128;

// Alg. 8 for one candidate, as thread `thread` of `threads` casts its
// share: the CUDA kernels run it on a block's threads, the tests on an
// emulated block. Phase 2 starts when phase 1 has ended for every
// candidate of the round (on the GPU, a second kernel).
//
// Phase 1: the rays to targets thread, thread + threads, ...; the first
// blocked one sets *stop, and no thread starts a ray once it is set (the
// verdict is False whatever the others say). Stop is a pointer to a flag
// the other threads write (volatile on the GPU, so that it is re-read).
template <typename Flag>
ALOFT_HOST_DEVICE void CastToTargets(const RegionView& region, const int* a, const int* targets, int n, bool early,
                                     int thread, int threads, Flag* stop, RayCount* count) {
  for (int t = thread; t < n && *stop == 0; t += threads) {
    if (!RayFree(region, a, targets + 3 * t, early, count)) *stop = 1;
  }
}

// Phase 2, for a candidate i that passed phase 1 (passed[i], a byte per
// candidate): the rays to the earlier candidates j = thread, thread +
// threads, ... < i that passed too, each blocked one reported as
// conflict(j). One that failed cannot join, so it keeps nothing out (Alg.
// 9 looks only at those that joined) and needs no ray. A ray to a
// candidate runs to its end: Theorem 1 needs a cluster voxel at the far
// end, and a candidate is not one yet.
template <typename Conflict>
ALOFT_HOST_DEVICE void CastToEarlier(const RegionView& region, const int* candidates, const std::uint8_t* passed,
                                     int i, int thread, int threads, Conflict&& conflict, RayCount* count) {
  const int* a = candidates + 3 * i;
  for (int j = thread; j < i; j += threads) {
    if (passed[j] != 0 && !RayFree(region, a, candidates + 3 * j, false, count)) conflict(j);
  }
}

}  // namespace aloft::cluster
