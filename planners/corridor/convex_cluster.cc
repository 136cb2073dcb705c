#include "planners/corridor/convex_cluster.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <thread>

extern "C" {
#include "libqhull_r/qhull_ra.h"
}

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/search/fast_marching.h"

namespace aloft {

namespace {

using cluster::kInner;
using cluster::kOut;
using cluster::kOuter;

// Index3 is three packed ints, so a vector of them is the xyz triples the
// shared ray code and the GPU take.
static_assert(sizeof(Index3) == 3 * sizeof(int), "Index3 must be three packed ints");
const int* Triples(const std::vector<Index3>& v) { return v.empty() ? nullptr : v.front().data(); }

// The voxels the cluster may use: a box of the window around the seed,
// with its traversability, membership and count of face neighbours in the
// cluster per voxel.
class ClusterGrid {
 public:
  ClusterGrid(const EsdfMap& esdf, const Index3& seed, int half_extent, const ConvexClusterOptions& o) {
    const Index3 window_hi = esdf.window_min() + esdf.dims() - Index3::Ones();
    lo_ = (seed - Index3::Constant(half_extent)).cwiseMax(esdf.window_min());
    hi_ = (seed + Index3::Constant(half_extent)).cwiseMin(window_hi);
    size_ = hi_ - lo_ + Index3::Ones();
    const std::size_t n = static_cast<std::size_t>(size_.x()) * size_.y() * size_.z();
    free_.assign(n, 0);
    label_.assign(n, kOut);
    face_neighbours_.assign(n, 0);
    seen_.assign(n, -1);
    view_ = {{lo_.x(), lo_.y(), lo_.z()}, {size_.x(), size_.y(), size_.z()}, free_.data(), label_.data()};
    const std::int32_t min_squared = esdf.SquaredThreshold(o.robot_radius_m + EffectiveMargin(esdf, o.margin_m));
    Index3 g;
    for (g.z() = lo_.z(); g.z() <= hi_.z(); ++g.z()) {
      for (g.y() = lo_.y(); g.y() <= hi_.y(); ++g.y()) {
        for (g.x() = lo_.x(); g.x() <= hi_.x(); ++g.x()) {
          free_[Slot(g)] = esdf.SignedSquaredDistanceVoxels(g) >= min_squared ? 1 : 0;
        }
      }
    }
  }

  // It points into its own arrays.
  ClusterGrid(const ClusterGrid&) = delete;
  ClusterGrid& operator=(const ClusterGrid&) = delete;

  bool Inside(const Index3& g) const { return view_.Inside(g.data()); }
  std::size_t Slot(const Index3& g) const { return static_cast<std::size_t>(view_.Slot(g.data())); }
  bool Free(const Index3& g) const { return view_.Free(g.data()); }
  std::uint8_t Label(const Index3& g) const { return view_.Label(g.data()); }
  // The region as the shared ray code reads it (Add changes the labels it
  // points to, never their place).
  const cluster::RegionView& View() const { return view_; }
  // Marks g for round `round`; false when it already was.
  bool MarkSeen(const Index3& g, int round) {
    int& s = seen_[Slot(g)];
    if (s == round) return false;
    s = round;
    return true;
  }

  // Adds g to the cluster and keeps the outer / inner labels: a voxel is
  // inner once its six face neighbours are all in.
  void Add(const Index3& g) {
    label_[Slot(g)] = kOuter;
    for (int axis = 0; axis < 3; ++axis) {
      for (const int side : {-1, 1}) {
        Index3 q = g;
        q[axis] += side;
        if (!Inside(q) || label_[Slot(q)] == kOut) continue;
        Count(q);
        Count(g);
      }
    }
  }
  const Index3& lo() const { return lo_; }
  const Index3& hi() const { return hi_; }

 private:
  void Count(const Index3& g) {
    const std::size_t s = Slot(g);
    if (++face_neighbours_[s] == 6) label_[s] = kInner;
  }
  Index3 lo_, hi_, size_;
  cluster::RegionView view_;
  std::vector<std::uint8_t> free_, label_, face_neighbours_;
  std::vector<int> seen_;
};

// The largest cube of free voxels around the seed: each face in turn grows
// by one layer while the whole layer is free (§4.2.3's inflation), until
// none can.
void GrowCube(const ClusterGrid& region, const Index3& seed, Index3* lo, Index3* hi) {
  *lo = *hi = seed;
  const auto layer_free = [&](const Index3& a, const Index3& b) {
    Index3 g;
    for (g.z() = a.z(); g.z() <= b.z(); ++g.z()) {
      for (g.y() = a.y(); g.y() <= b.y(); ++g.y()) {
        for (g.x() = a.x(); g.x() <= b.x(); ++g.x()) {
          if (!region.Free(g)) return false;
        }
      }
    }
    return true;
  };
  bool open[6] = {true, true, true, true, true, true};
  for (bool grew = true; grew;) {
    grew = false;
    for (int face = 0; face < 6; ++face) {
      if (!open[face]) continue;
      const int axis = face / 2;
      Index3 a = *lo, b = *hi;
      if (face % 2 == 0) {
        a[axis] = b[axis] = hi->coeff(axis) + 1;
      } else {
        a[axis] = b[axis] = lo->coeff(axis) - 1;
      }
      if (!layer_free(a, b)) {
        open[face] = false;
        continue;
      }
      if (face % 2 == 0) {
        (*hi)[axis] += 1;
      } else {
        (*lo)[axis] -= 1;
      }
      grew = true;
    }
  }
}

// The hull of cubes of half-width `extent` voxels around the cluster
// voxels' centres, as { n . p <= k } with unit normals, from the corners
// of its outer voxels' cubes: a corner of an inner voxel g's cube is never
// a vertex, since the cubes of g's face neighbours (all in the cluster)
// reach past it on the three sides it faces and g's opposite corner lies
// on the other three, so no direction separates it from the rest.
absl::StatusOr<Polytope> HullOfVoxels(const EsdfMap& esdf, const ClusterGrid& region, const std::vector<Index3>& voxels,
                                      double extent) {
  std::vector<double> points;
  for (const Index3& g : voxels) {
    if (region.Label(g) == kInner) continue;
    const Vec3 centre = esdf.CenterOf(g);
    for (int c = 0; c < 8; ++c) {
      const Vec3 sign(c & 1 ? 1.0 : -1.0, c & 2 ? 1.0 : -1.0, c & 4 ? 1.0 : -1.0);
      const Vec3 p = centre + extent * esdf.resolution_m() * sign;
      points.insert(points.end(), {p.x(), p.y(), p.z()});
    }
  }
  qhT qh_storage;
  qhT* qh = &qh_storage;
  char* message = nullptr;
  std::size_t message_size = 0;
  FILE* errors = open_memstream(&message, &message_size);
  qh_zero(qh, errors);
  char command[] = "qhull";
  const int exit_code = qh_new_qhull(qh, 3, static_cast<int>(points.size() / 3), points.data(), False, command,
                                     nullptr, errors);
  Polytope poly;
  if (exit_code == 0) {
    std::vector<std::array<double, 4>> rows;
    facetT* facet;
    FORALLfacets {
      // Qhull's facet: normal . p + offset <= 0 inside.
      rows.push_back({facet->normal[0], facet->normal[1], facet->normal[2], -facet->offset});
    }
    poly.normals.resize(static_cast<Eigen::Index>(rows.size()), 3);
    poly.offsets_m.resize(static_cast<Eigen::Index>(rows.size()));
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const auto i = static_cast<Eigen::Index>(r);
      poly.normals.row(i) << rows[r][0], rows[r][1], rows[r][2];
      poly.offsets_m(i) = rows[r][3];
    }
  }
  qh_freeqhull(qh, !qh_ALL);
  int current_long = 0, total_long = 0;
  qh_memfreeshort(qh, &current_long, &total_long);
  std::fclose(errors);
  const std::string why(message != nullptr ? message : "", message_size);
  std::free(message);
  if (exit_code != 0) return absl::InternalError(absl::StrFormat("qhull failed (%d): %s", exit_code, why));
  return poly;
}

}  // namespace

absl::StatusOr<ConvexCluster> InflateConvexCluster(const EsdfMap& esdf, const Vec3& seed_m,
                                                   const ConvexClusterOptions& o) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("seed_m", seed_m));
  if (!(o.max_half_extent_m > 0.0) || !std::isfinite(o.max_half_extent_m) || o.max_voxels < 1 ||
      !std::isfinite(o.robot_radius_m) || o.robot_radius_m < 0.0 || !std::isfinite(o.margin_m) || o.threads < 1 ||
      o.threads > 64 || !(o.hull_half_width_voxels > 0.0 && o.hull_half_width_voxels <= 0.5)) {
    return absl::InvalidArgumentError(
        "convex cluster: need max_half_extent_m > 0, max_voxels >= 1, a finite robot_radius_m >= 0 and margin_m, "
        "threads in [1, 64], hull_half_width_voxels in (0, 0.5]");
  }
  // The traversal's integers hold for segments under 2^20 voxels an axis.
  if (o.max_half_extent_m / esdf.resolution_m() > double{1 << 18}) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "convex cluster: max_half_extent_m %g is over 2^18 voxels of %g m", o.max_half_extent_m, esdf.resolution_m()));
  }
  const Index3 seed = esdf.IndexOf(seed_m);
  const int half_extent = std::max(1, static_cast<int>(std::lround(o.max_half_extent_m / esdf.resolution_m())));
  if (!esdf.InWindow(seed)) {
    return absl::FailedPreconditionError(
        absl::StrFormat("seed (%g, %g, %g) is outside the map's window", seed_m.x(), seed_m.y(), seed_m.z()));
  }
  ClusterGrid region(esdf, seed, half_extent, o);
  if (!region.Free(seed)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "seed (%g, %g, %g) is not traversable (clearance under the robot radius plus margin)", seed_m.x(),
        seed_m.y(), seed_m.z()));
  }
  ConvexCluster out;
  ConvexClusterStats& stats = out.stats;
  std::vector<Index3>& cluster = out.voxels;
  std::vector<Index3> active;  // C*: joined in the last round
  // The outer voxels, for outer-voxel selection: every voxel that joined,
  // those that became inner since skipped, and dropped between rounds.
  std::vector<Index3> outer;
  const auto join = [&](const Index3& g) {
    region.Add(g);
    cluster.push_back(g);
    active.push_back(g);
    outer.push_back(g);
  };
  if (o.cube_initialization) {
    Index3 lo, hi, g;
    GrowCube(region, seed, &lo, &hi);
    for (g.z() = lo.z(); g.z() <= hi.z(); ++g.z()) {
      for (g.y() = lo.y(); g.y() <= hi.y(); ++g.y()) {
        for (g.x() = lo.x(); g.x() <= hi.x(); ++g.x()) join(g);
      }
    }
  } else {
    join(seed);
  }
  stats.initial_voxels = static_cast<int>(cluster.size());
  const cluster::RegionView view = region.View();
  cluster::RayCount count;
  // Whether the segment from a to b crosses free voxels only; with
  // `early`, a ray that reaches an inner voxel passes (Theorem 1). Reads
  // the region only, so threads may call it between rounds' writes.
  const auto ray_free = [&view](const Index3& a, const Index3& b, bool early, cluster::RayCount* c) {
    return cluster::RayFree(view, a.data(), b.data(), early, c);
  };
  // CHECK_CONVEXITY (Alg. 6): a ray from the candidate to each voxel of
  // the cluster (or each outer one) crosses free voxels only. The voxel
  // whose ray blocked the last candidate is tried first: neighbouring
  // candidates tend to be blocked by the same obstacle, and the verdict
  // does not depend on the order. When it passes, the loop traverses it
  // once more: skipping it costs a comparison per target, which on the
  // racing benchmark took the 0.2 m corridor from 48.6 to 50.4 ms (with
  // the traversal of then, before its one-denominator rewrite).
  Index3 last_blocker = seed;
  const auto convex = [&](const Index3& candidate, cluster::RayCount* c, Index3* blocker) {
    if (blocker != nullptr && region.Label(*blocker) != kOut &&
        !(o.outer_selection && region.Label(*blocker) == kInner) &&
        !ray_free(candidate, *blocker, o.early_termination, c)) {
      return false;
    }
    for (const Index3& q : o.outer_selection ? outer : cluster) {
      if (o.outer_selection && region.Label(q) == kInner) continue;
      if (!ray_free(candidate, q, o.early_termination, c)) {
        if (blocker != nullptr) *blocker = q;
        return false;
      }
    }
    return true;
  };
  // Alg. 8 (PARA_CHECK_CONVEXITY) on CPU threads: every candidate of a
  // round against the cluster as the round found it and, where that
  // passes, against the candidates before it. The GPU's kernel
  // (cluster_cuda.cu) computes the same verdicts.
  // In two passes, as CastToEarlier (cluster_rays.h) explains: the second
  // casts only between candidates that both passed.
  const auto check_on_threads = [&](const std::vector<Index3>& candidates, cluster::RoundVerdicts* v) {
    const std::size_t m = candidates.size();
    std::vector<cluster::RayCount> counts(static_cast<std::size_t>(o.threads));
    const auto on_threads = [&](const auto& check) {  // check(i, count) for every i, shared out
      std::atomic<std::size_t> next{0};
      const auto work = [&](std::size_t t) {
        for (std::size_t i = next++; i < m; i = next++) check(i, &counts[t]);
      };
      std::vector<std::thread> pool;
      for (std::size_t t = 1; t < counts.size(); ++t) pool.emplace_back(work, t);
      work(0);
      for (std::thread& th : pool) th.join();
    };
    on_threads([&](std::size_t i, cluster::RayCount* c) { v->passed[i] = convex(candidates[i], c, nullptr) ? 1 : 0; });
    on_threads([&](std::size_t i, cluster::RayCount* c) {
      if (!v->passed[i]) return;
      for (std::size_t j = 0; j < i; ++j) {
        // Row i is this thread's alone.
        if (v->passed[j] && !ray_free(candidates[i], candidates[j], false, c)) v->SetConflict(i, j);
      }
    });
    for (const cluster::RayCount& c : counts) {
      v->count.rays += c.rays;
      v->count.ray_voxels += c.ray_voxels;
    }
  };
  std::unique_ptr<cluster::RoundChecker> device;
  if (o.device != nullptr) {
    ALOFT_ASSIGN_OR_RETURN(device, o.device->Open(view));
  }
  const bool parallel = device != nullptr || o.threads > 1;
  // The parallel rounds of Alg. 7-9: the verdicts of Alg. 8, then Alg. 9
  // (CHECK_RESULTS) in order: a candidate joins when it passed the cluster
  // and no candidate that joined before it blocks it. Without the
  // techniques that is exactly the serial round: the serial check of
  // candidate i sees the round's cluster plus the candidates before i that
  // joined. (With them, the serial round also skips voxels that turn inner
  // during the round.) A ray to another candidate runs to its end: that
  // one is not in the cluster yet, so Theorem 1 does not apply.
  cluster::RoundVerdicts verdicts;
  const auto parallel_round = [&](const std::vector<Index3>& candidates) -> absl::Status {
    const std::size_t m = candidates.size();
    verdicts.Reset(m);
    if (device != nullptr) {
      const std::vector<Index3>& targets = o.outer_selection ? outer : cluster;  // outer: no inner voxel left
      ALOFT_RETURN_IF_ERROR(device->Check(view.label, Triples(candidates), m, Triples(targets), targets.size(),
                                          o.early_termination, &verdicts));
    } else {
      check_on_threads(candidates, &verdicts);
    }
    count.rays += verdicts.count.rays;
    count.ray_voxels += verdicts.count.ray_voxels;
    stats.candidates += static_cast<std::int64_t>(m);
    std::vector<std::uint32_t> joined(verdicts.words_per_row, 0);  // a bit per candidate, as the rows
    for (std::size_t i = 0; i < m && static_cast<int>(cluster.size()) < o.max_voxels; ++i) {
      if (!verdicts.passed[i] || verdicts.BlockedBy(i, joined)) continue;
      joined[i / 32] |= std::uint32_t{1} << (i % 32);
      join(candidates[i]);
    }
    return absl::OkStatus();
  };
  for (int round = 0; !active.empty() && static_cast<int>(cluster.size()) < o.max_voxels; ++round) {
    ++stats.rounds;
    outer.erase(std::remove_if(outer.begin(), outer.end(), [&](const Index3& g) { return region.Label(g) == kInner; }),
                outer.end());
    // C+: the 26-neighbours of C*, free, not in C, in discovery order.
    std::vector<Index3> candidates;
    for (const Index3& a : active) {
      for (int dz = -1; dz <= 1; ++dz) {
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            const Index3 g = a + Index3(dx, dy, dz);
            if ((dx == 0 && dy == 0 && dz == 0) || !region.Free(g) || region.Label(g) != kOut) continue;
            if (region.MarkSeen(g, round)) candidates.push_back(g);
          }
        }
      }
    }
    active.clear();
    if (parallel) {
      ALOFT_RETURN_IF_ERROR(parallel_round(candidates));
      continue;
    }
    for (const Index3& c : candidates) {
      if (static_cast<int>(cluster.size()) >= o.max_voxels) break;
      ++stats.candidates;
      if (convex(c, &count, &last_blocker)) join(c);
    }
  }
  stats.rays = count.rays;
  stats.ray_voxels = count.ray_voxels;
  ALOFT_ASSIGN_OR_RETURN(out.polytope, HullOfVoxels(esdf, region, cluster, o.hull_half_width_voxels));
  return out;
}

}  // namespace aloft
