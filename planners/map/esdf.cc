#include "planners/map/esdf.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

namespace {

constexpr int kMaxDim = 4096;
constexpr std::uint8_t kScanMiss = 1;
constexpr std::uint8_t kScanHit = 2;

int PositiveModulo(int a, int n) {
  const int r = a % n;
  return r < 0 ? r + n : r;
}

// 1-d squared distance to the nearest site along a line, by one sweep each
// way. out[i] = min_j (i - j)² over sites j, kNoSite if there are none.
void LineDistanceToSites(const std::uint8_t* site, int n, std::int32_t* out) {
  constexpr std::int32_t kFar = std::numeric_limits<std::int32_t>::max() / 4;
  std::int32_t last = -kFar;
  for (int i = 0; i < n; ++i) {
    if (site[i]) last = i;
    out[i] = i - last;  // distance to the nearest site at or before i
  }
  last = kFar;
  for (int i = n - 1; i >= 0; --i) {
    if (site[i]) last = i;
    const std::int32_t d = std::min(out[i], last - i);
    out[i] = d >= kFar / 2 ? EsdfMap::kNoSite : d * d;
  }
}

// The lower envelope of the parabolas (q - p)² + f(p) (Felzenszwalb and
// Huttenlocher, "Distance transforms of sampled functions", Alg. 1):
// out[q] = min_p (q - p)² + f[p]. Entries of f at kNoSite are absent.
// v and z are scratch of n and n + 1 entries.
void LowerEnvelope(const std::int32_t* f, int n, std::int32_t* out, int* v, double* z) {
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (f[q] >= EsdfMap::kNoSite) continue;
    if (k < 0) {
      k = 0;
      v[0] = q;
      z[0] = -std::numeric_limits<double>::infinity();
      continue;
    }
    // Abscissa where parabola q overtakes the envelope's last one. Exact in
    // double: every operand is an integer below 2^40.
    const double fq = static_cast<double>(f[q]) + static_cast<double>(q) * q;
    double s;
    while (true) {  // z[0] = -inf ends the loop at k = 0 at the latest
      const int p = v[k];
      s = (fq - (static_cast<double>(f[p]) + static_cast<double>(p) * p)) / (2.0 * (q - p));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = s;
  }
  if (k < 0) {
    std::fill(out, out + n, EsdfMap::kNoSite);
    return;
  }
  z[k + 1] = std::numeric_limits<double>::infinity();
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (z[j + 1] < q) ++j;
    const std::int32_t dq = q - v[j];
    out[q] = dq * dq + f[v[j]];
  }
}

}  // namespace

absl::StatusOr<EsdfMap> EsdfMap::Create(const EsdfOptions& options, const Vec3& window_min_m) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("resolution_m", options.resolution_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("anchor_m", options.anchor_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("window_min_m", window_min_m));
  if (options.resolution_m <= 0.0) {
    return absl::InvalidArgumentError(absl::StrFormat("resolution_m must be > 0, got %g", options.resolution_m));
  }
  for (int a = 0; a < 3; ++a) {
    if (options.dims[a] < 1 || options.dims[a] > kMaxDim) {
      return absl::InvalidArgumentError(
          absl::StrFormat("dims[%d] must be in [1, %d], got %d", a, kMaxDim, options.dims[a]));
    }
  }
  const OccupancyModel& m = options.occupancy;
  if (!(m.hit_log_odds > 0.0f) || !(m.miss_log_odds < 0.0f) || !(m.min_log_odds < m.occupied_above_log_odds) ||
      !(m.occupied_above_log_odds < m.max_log_odds)) {
    return absl::InvalidArgumentError(
        "occupancy model needs hit > 0 > miss and min < occupied threshold < max log-odds");
  }
  EsdfMap map;
  map.options_ = options;
  const std::size_t n = static_cast<std::size_t>(options.dims.x()) * options.dims.y() * options.dims.z();
  map.state_.assign(n, VoxelState::kUnknown);
  map.log_odds_.assign(n, 0.0f);
  for (Transform* t : {&map.positive_, &map.negative_}) {
    t->pass1.assign(n, kNoSite);
    t->pass2.assign(n, kNoSite);
    t->pass3.assign(n, kNoSite);
  }
  map.changed_mark_.assign(n, 0);
  map.scan_mark_.assign(n, 0);
  map.window_min_ = map.IndexOf(window_min_m);
  for (int a = 0; a < 3; ++a) map.ring_offset_[a] = PositiveModulo(map.window_min_[a], options.dims[a]);
  map.diagonal_m_ = options.dims.cast<double>().norm() * options.resolution_m;
  return map;
}

Box EsdfMap::WindowBounds() const {
  Box b;
  b.min_m = options_.anchor_m + window_min_.cast<double>() * options_.resolution_m;
  b.max_m = b.min_m + options_.dims.cast<double>() * options_.resolution_m;
  return b;
}

Index3 EsdfMap::IndexOf(const Vec3& p) const {
  const Vec3 u = ((p - options_.anchor_m) / options_.resolution_m).array().floor();
  return u.cast<int>();
}

Vec3 EsdfMap::CenterOf(const Index3& g) const {
  return options_.anchor_m + (g.cast<double>().array() + 0.5).matrix() * options_.resolution_m;
}

std::size_t EsdfMap::Slot(const Index3& g) const {
  const Index3& n = options_.dims;
  const int x = PositiveModulo(g.x(), n.x());
  const int y = PositiveModulo(g.y(), n.y());
  const int z = PositiveModulo(g.z(), n.z());
  return static_cast<std::size_t>(x) + static_cast<std::size_t>(n.x()) * (static_cast<std::size_t>(y) + static_cast<std::size_t>(n.y()) * z);
}

bool EsdfMap::SiteFor(std::size_t slot, bool negative) const {
  const VoxelState s = state_[slot];
  const bool obstacle =
      s == VoxelState::kOccupied || (s == VoxelState::kUnknown && options_.unknown_as == UnknownAs::kOccupied);
  return obstacle != negative;
}

VoxelState EsdfMap::State(const Index3& g) const { return InWindow(g) ? state_[Slot(g)] : VoxelState::kUnknown; }

bool EsdfMap::IsObstacle(const Index3& g) const { return InWindow(g) && SiteFor(Slot(g), false); }

void EsdfMap::NoteChange(std::size_t slot) {
  if (changed_mark_[slot]) return;
  changed_mark_[slot] = 1;
  changed_.push_back(static_cast<std::uint32_t>(slot));
}

void EsdfMap::SetState(const Index3& g, VoxelState state) {
  if (!InWindow(g)) return;
  const std::size_t slot = Slot(g);
  const bool was = SiteFor(slot, false);
  state_[slot] = state;
  const OccupancyModel& m = options_.occupancy;
  log_odds_[slot] = state == VoxelState::kOccupied ? m.max_log_odds
                    : state == VoxelState::kFree   ? m.min_log_odds
                                                   : 0.0f;
  if (SiteFor(slot, false) != was) NoteChange(slot);
}

void EsdfMap::Integrate(std::size_t slot, float delta_log_odds) {
  const OccupancyModel& m = options_.occupancy;
  const bool was = SiteFor(slot, false);
  const float prior = state_[slot] == VoxelState::kUnknown ? 0.0f : log_odds_[slot];
  const float l = std::clamp(prior + delta_log_odds, m.min_log_odds, m.max_log_odds);
  log_odds_[slot] = l;
  state_[slot] = l > m.occupied_above_log_odds ? VoxelState::kOccupied : VoxelState::kFree;
  if (SiteFor(slot, false) != was) NoteChange(slot);
}

std::size_t EsdfMap::InsertScan(const Vec3& origin_m, const std::vector<Point3f>& points, double max_range_m) {
  std::size_t skipped = 0;
  if (!origin_m.allFinite() || !(max_range_m > 0.0)) return points.size();
  const double res = options_.resolution_m;
  auto touch = [this](const Index3& g, std::uint8_t how) {
    if (!InWindow(g)) return;
    const std::size_t slot = Slot(g);
    if (scan_mark_[slot] == 0) scan_touched_.push_back(static_cast<std::uint32_t>(slot));
    scan_mark_[slot] |= how;
  };
  for (const Point3f& pf : points) {
    if (!pf.allFinite()) {
      ++skipped;
      continue;
    }
    const Vec3 p = pf.cast<double>();
    Vec3 dir = p - origin_m;
    const double range = dir.norm();
    const bool hit = range <= max_range_m;
    const Vec3 end_m = hit ? p : Vec3(origin_m + dir * (max_range_m / range));
    dir = end_m - origin_m;
    // Voxel traversal (Amanatides and Woo): step into the neighbour whose
    // boundary the ray crosses first.
    Index3 cur = IndexOf(origin_m);
    const Index3 end = IndexOf(end_m);
    Index3 step;
    Vec3 t_max, t_delta;
    for (int a = 0; a < 3; ++a) {
      if (dir[a] > 0.0) {
        step[a] = 1;
        t_max[a] = (options_.anchor_m[a] + (cur[a] + 1) * res - origin_m[a]) / dir[a];
        t_delta[a] = res / dir[a];
      } else if (dir[a] < 0.0) {
        step[a] = -1;
        t_max[a] = (options_.anchor_m[a] + cur[a] * res - origin_m[a]) / dir[a];
        t_delta[a] = -res / dir[a];
      } else {
        step[a] = 0;
        t_max[a] = std::numeric_limits<double>::infinity();
        t_delta[a] = std::numeric_limits<double>::infinity();
      }
    }
    // Rounding can make the walk miss `end` by one voxel; bound it by the
    // Manhattan length and stop there.
    int budget = (end - cur).cwiseAbs().sum();
    while (cur != end && budget-- > 0) {
      touch(cur, kScanMiss);
      Eigen::Index axis;
      t_max.minCoeff(&axis);
      cur[axis] += step[axis];
      t_max[axis] += t_delta[axis];
    }
    if (hit) {
      touch(end, kScanHit);
    } else {
      touch(end, kScanMiss);
    }
  }
  const OccupancyModel& m = options_.occupancy;
  for (const std::uint32_t slot : scan_touched_) {
    Integrate(slot, (scan_mark_[slot] & kScanHit) ? m.hit_log_odds : m.miss_log_odds);
    scan_mark_[slot] = 0;
  }
  scan_touched_.clear();
  return skipped;
}

std::size_t EsdfMap::InsertHits(const std::vector<Point3f>& points) {
  std::size_t inside = 0;
  for (const Point3f& pf : points) {
    if (!pf.allFinite()) continue;
    const Index3 g = IndexOf(pf.cast<double>());
    if (!InWindow(g)) continue;
    ++inside;
    const std::size_t slot = Slot(g);
    if (scan_mark_[slot] == 0) scan_touched_.push_back(static_cast<std::uint32_t>(slot));
    scan_mark_[slot] = kScanHit;
  }
  for (const std::uint32_t slot : scan_touched_) {
    Integrate(slot, options_.occupancy.hit_log_odds);
    scan_mark_[slot] = 0;
  }
  scan_touched_.clear();
  return inside;
}

void EsdfMap::SlideTo(const Vec3& new_min_m) {
  if (new_min_m.allFinite()) SlideToIndex(IndexOf(new_min_m));
}

void EsdfMap::SlideToIndex(const Index3& new_min) {
  const Index3 shift = new_min - window_min_;
  if (shift.isZero()) return;
  const Index3& n = options_.dims;
  const bool disjoint = (shift.cwiseAbs().array() >= n.array()).any();
  const Index3 old_min = window_min_;
  window_min_ = new_min;
  for (int a = 0; a < 3; ++a) ring_offset_[a] = PositiveModulo(window_min_[a], n[a]);
  if (disjoint) {
    // Nothing survives: start over.
    std::fill(state_.begin(), state_.end(), VoxelState::kUnknown);
    std::fill(log_odds_.begin(), log_odds_.end(), 0.0f);
    for (const std::uint32_t slot : changed_) changed_mark_[slot] = 0;
    changed_.clear();
    never_built_ = true;
    return;
  }
  // Voxels entering the window reuse the slots of those leaving it; reset
  // them, slab by slab along each axis that moved.
  for (int a = 0; a < 3; ++a) {
    if (shift[a] == 0) continue;
    slid_[a] = true;
    slid_any_ = true;
    const int lo = shift[a] > 0 ? old_min[a] + n[a] : new_min[a];
    const int hi = shift[a] > 0 ? new_min[a] + n[a] : old_min[a];  // exclusive
    Index3 g;
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    for (g[a] = lo; g[a] < hi; ++g[a]) {
      for (g[b] = new_min[b]; g[b] < new_min[b] + n[b]; ++g[b]) {
        for (g[c] = new_min[c]; g[c] < new_min[c] + n[c]; ++g[c]) {
          const std::size_t slot = Slot(g);
          const bool was = SiteFor(slot, false);
          state_[slot] = VoxelState::kUnknown;
          log_odds_[slot] = 0.0f;
          if (SiteFor(slot, false) != was) NoteChange(slot);
        }
      }
    }
  }
}

EsdfUpdateStats EsdfMap::Rebuild() { return Run(true); }

EsdfUpdateStats EsdfMap::Update() { return Run(never_built_); }

EsdfUpdateStats EsdfMap::Run(bool everything) {
  const auto t0 = std::chrono::steady_clock::now();
  EsdfUpdateStats stats;
  stats.changed_voxels = changed_.size();
  const int nx = options_.dims.x(), ny = options_.dims.y(), nz = options_.dims.z();
  const std::size_t sx = 1, sy = static_cast<std::size_t>(nx), sz = static_cast<std::size_t>(nx) * ny;
  // Dirty lines per pass: pass 1 runs along x (lines keyed by y, z), pass 2
  // along y (x, z), pass 3 along z (x, y); keys are storage coordinates.
  std::vector<std::uint8_t> dirty1(static_cast<std::size_t>(ny) * nz, (everything || slid_[0]) ? 1 : 0);
  std::vector<std::uint8_t> dirty2(static_cast<std::size_t>(nx) * nz, (everything || slid_[1]) ? 1 : 0);
  std::vector<std::uint8_t> dirty3(static_cast<std::size_t>(nx) * ny, (everything || slid_[2]) ? 1 : 0);
  for (const std::uint32_t slot : changed_) {
    const std::size_t y = (slot / sy) % ny, z = slot / sz;
    dirty1[y + static_cast<std::size_t>(ny) * z] = 1;
    changed_mark_[slot] = 0;
  }
  changed_.clear();

  const int max_n = std::max({nx, ny, nz});
  std::vector<std::uint8_t> site(static_cast<std::size_t>(max_n));
  std::vector<std::int32_t> in(static_cast<std::size_t>(max_n)), out(static_cast<std::size_t>(max_n));
  std::vector<int> v(static_cast<std::size_t>(max_n));
  std::vector<double> z_scratch(static_cast<std::size_t>(max_n) + 1);
  std::vector<std::size_t> slots(static_cast<std::size_t>(max_n));

  // Storage slots of one line in window (logical) order.
  auto line_slots = [&](int axis, std::size_t base) {
    const int n = options_.dims[axis];
    const std::size_t stride = axis == 0 ? sx : axis == 1 ? sy : sz;
    for (int l = 0; l < n; ++l) {
      slots[static_cast<std::size_t>(l)] = base + static_cast<std::size_t>((l + ring_offset_[axis]) % n) * stride;
    }
  };

  // Pass 1 along x.
  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      if (!dirty1[static_cast<std::size_t>(y) + static_cast<std::size_t>(ny) * z]) continue;
      ++stats.lines_recomputed;
      line_slots(0, static_cast<std::size_t>(y) * sy + static_cast<std::size_t>(z) * sz);
      for (const bool negative : {false, true}) {
        std::vector<std::int32_t>& pass1 = negative ? negative_.pass1 : positive_.pass1;
        for (int l = 0; l < nx; ++l) site[static_cast<std::size_t>(l)] = SiteFor(slots[static_cast<std::size_t>(l)], negative);
        LineDistanceToSites(site.data(), nx, out.data());
        for (int l = 0; l < nx; ++l) {
          const std::size_t slot = slots[static_cast<std::size_t>(l)];
          if (pass1[slot] == out[static_cast<std::size_t>(l)]) continue;
          pass1[slot] = out[static_cast<std::size_t>(l)];
          dirty2[slot % sy + static_cast<std::size_t>(nx) * z] = 1;
        }
      }
    }
  }
  // Passes 2 (along y, from pass 1) and 3 (along z, from pass 2).
  auto envelope_pass = [&](int axis, std::vector<std::uint8_t>& dirty, std::vector<std::uint8_t>* next_dirty) {
    const int n = options_.dims[axis];
    const int outer_n = axis == 1 ? nz : ny;  // the key is (x, outer)
    for (int o = 0; o < outer_n; ++o) {
      for (int x = 0; x < nx; ++x) {
        if (!dirty[static_cast<std::size_t>(x) + static_cast<std::size_t>(nx) * o]) continue;
        ++stats.lines_recomputed;
        line_slots(axis, static_cast<std::size_t>(x) + static_cast<std::size_t>(o) * (axis == 1 ? sz : sy));
        for (const bool negative : {false, true}) {
          Transform& t = negative ? negative_ : positive_;
          const std::vector<std::int32_t>& src = axis == 1 ? t.pass1 : t.pass2;
          std::vector<std::int32_t>& dst = axis == 1 ? t.pass2 : t.pass3;
          for (int l = 0; l < n; ++l) in[static_cast<std::size_t>(l)] = src[slots[static_cast<std::size_t>(l)]];
          LowerEnvelope(in.data(), n, out.data(), v.data(), z_scratch.data());
          for (int l = 0; l < n; ++l) {
            const std::size_t slot = slots[static_cast<std::size_t>(l)];
            if (dst[slot] == out[static_cast<std::size_t>(l)]) continue;
            dst[slot] = out[static_cast<std::size_t>(l)];
            if (next_dirty != nullptr) {
              const std::size_t y = (slot / sy) % ny;
              (*next_dirty)[slot % sy + static_cast<std::size_t>(nx) * y] = 1;
            } else {
              ++stats.distances_changed;
            }
          }
        }
      }
    }
  };
  envelope_pass(1, dirty2, &dirty3);
  envelope_pass(2, dirty3, nullptr);

  slid_[0] = slid_[1] = slid_[2] = false;
  slid_any_ = false;
  never_built_ = false;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return stats;
}

std::int32_t EsdfMap::SignedSquaredDistanceVoxels(const Index3& g) const {
  const std::size_t slot = Slot(g);
  return SiteFor(slot, false) ? -negative_.pass3[slot] : positive_.pass3[slot];
}

double EsdfMap::DistanceAt(const Index3& g) const {
  const std::int32_t s = SignedSquaredDistanceVoxels(g);
  const double magnitude = std::abs(s) >= kNoSite
                               ? diagonal_m_
                               : std::min(diagonal_m_, std::sqrt(static_cast<double>(std::abs(s))) * options_.resolution_m);
  return s < 0 ? -magnitude : magnitude;
}

std::optional<DistanceSample> EsdfMap::Query(const Vec3& p) const {
  if (!p.allFinite() || !WindowBounds().Contains(p)) return std::nullopt;
  // Continuous window coordinate of p with voxel centres at integers.
  const Vec3 u = (p - options_.anchor_m) / options_.resolution_m - window_min_.cast<double>() - Vec3::Constant(0.5);
  Index3 base;
  Vec3 t;
  bool clamped[3];
  for (int a = 0; a < 3; ++a) {
    const double hi = options_.dims[a] - 1;
    const double ua = std::clamp(u[a], 0.0, hi);
    clamped[a] = u[a] != ua;
    base[a] = std::min(static_cast<int>(std::floor(ua)), std::max(options_.dims[a] - 2, 0));
    t[a] = ua - base[a];
  }
  double corner[2][2][2];
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      for (int k = 0; k < 2; ++k) {
        const Index3 off(std::min(i, options_.dims.x() - 1), std::min(j, options_.dims.y() - 1),
                         std::min(k, options_.dims.z() - 1));
        corner[i][j][k] = DistanceAt(window_min_ + base + off);
      }
    }
  }
  DistanceSample sample;
  for (int i = 0; i < 2; ++i) {
    const double wx = i ? t.x() : 1.0 - t.x(), dwx = i ? 1.0 : -1.0;
    for (int j = 0; j < 2; ++j) {
      const double wy = j ? t.y() : 1.0 - t.y(), dwy = j ? 1.0 : -1.0;
      for (int k = 0; k < 2; ++k) {
        const double wz = k ? t.z() : 1.0 - t.z(), dwz = k ? 1.0 : -1.0;
        const double c = corner[i][j][k];
        sample.distance_m += wx * wy * wz * c;
        sample.gradient.x() += dwx * wy * wz * c;
        sample.gradient.y() += wx * dwy * wz * c;
        sample.gradient.z() += wx * wy * dwz * c;
      }
    }
  }
  for (int a = 0; a < 3; ++a) {
    if (clamped[a] || options_.dims[a] == 1) sample.gradient[a] = 0.0;
  }
  sample.gradient /= options_.resolution_m;
  return sample;
}

std::size_t EsdfMap::ObstacleCount() const {
  std::size_t count = 0;
  for (std::size_t slot = 0; slot < state_.size(); ++slot) count += SiteFor(slot, false) ? 1 : 0;
  return count;
}

std::size_t EsdfMap::MemoryBytes() const {
  const std::size_t per_voxel = sizeof(VoxelState) + sizeof(float) + 6 * sizeof(std::int32_t) + 2;
  return state_.size() * per_voxel + changed_.capacity() * sizeof(std::uint32_t) +
         scan_touched_.capacity() * sizeof(std::uint32_t);
}

}  // namespace aloft
