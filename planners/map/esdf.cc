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

// 1-d squared distances along a line, by one sweep each way: out_pos[i] to
// the nearest obstacle, out_neg[i] to the nearest non-obstacle, at most
// cap_pos and cap_neg (the cap where the line has none).
void LineDistanceToSites(const std::uint8_t* obstacle, int n, std::int32_t cap_pos, std::int32_t cap_neg,
                         std::int32_t* out_pos, std::int32_t* out_neg) {
  constexpr std::int32_t kFar = std::numeric_limits<std::int32_t>::max() / 4;
  std::int32_t last_pos = -kFar, last_neg = -kFar;
  for (int i = 0; i < n; ++i) {
    if (obstacle[i]) {
      last_pos = i;
    } else {
      last_neg = i;
    }
    out_pos[i] = i - last_pos;  // to the nearest site at or before i
    out_neg[i] = i - last_neg;
  }
  last_pos = last_neg = kFar;
  for (int i = n - 1; i >= 0; --i) {
    if (obstacle[i]) {
      last_pos = i;
    } else {
      last_neg = i;
    }
    const std::int32_t dp = std::min(out_pos[i], last_pos - i);
    const std::int32_t dn = std::min(out_neg[i], last_neg - i);
    out_pos[i] = dp >= kFar / 2 ? cap_pos : std::min(dp * dp, cap_pos);
    out_neg[i] = dn >= kFar / 2 ? cap_neg : std::min(dn * dn, cap_neg);
  }
}

// The lower envelope of the parabolas (q - p)² + f(p) (Felzenszwalb and
// Huttenlocher, "Distance transforms of sampled functions", Alg. 1):
// out[q] = min(cap, min_p (q - p)² + f[p]). Entries of f at or above cap
// cannot lower the result and are left out. The
// intersection abscissae are compared as fractions in exact integer
// arithmetic (no division), with F(p) = f(p) + p² below 2^27 and the cross
// products below 2^40. v is scratch of n entries.
void LowerEnvelope(const std::int32_t* f, int n, std::int32_t cap, std::int32_t* out, int* v, std::int64_t* F) {
  // Lines of sites only (0 everywhere) are their own transform; they are
  // common (free space in the interior transform).
  bool all_zero = true;
  for (int q = 0; q < n && all_zero; ++q) all_zero = f[q] == 0;
  if (all_zero) {
    std::fill(out, out + n, 0);
    return;
  }
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (f[q] >= cap) continue;
    const std::int64_t Fq = static_cast<std::int64_t>(f[q]) + static_cast<std::int64_t>(q) * q;
    // Pop while the envelope's last parabola v[k] is hidden: its
    // intersection with q lies at or before its intersection with v[k-1].
    while (k > 0) {
      const int p = v[k], r = v[k - 1];
      if ((Fq - F[k]) * (p - r) > (F[k] - F[k - 1]) * (q - p)) break;
      --k;
    }
    ++k;
    v[k] = q;
    F[k] = Fq;
  }
  if (k < 0) {
    std::fill(out, out + n, cap);
    return;
  }
  int j = 0;
  for (int q = 0; q < n; ++q) {
    // Advance while the next parabola's intersection lies before q.
    while (j < k && F[j + 1] - F[j] < 2 * static_cast<std::int64_t>(q) * (v[j + 1] - v[j])) ++j;
    const std::int32_t dq = q - v[j];
    const std::int64_t value = static_cast<std::int64_t>(dq) * dq + F[j] - static_cast<std::int64_t>(v[j]) * v[j];
    out[q] = static_cast<std::int32_t>(std::min<std::int64_t>(value, cap));
  }
}

// The same transform for a small cap by direct minimization over the window
// |q - p| <= r, r = floor(sqrt(cap - 1)): no farther parabola can come
// below the cap. Branch-free and vectorizable; for a cap of a few voxels it
// is several times faster than the envelope (whose branches follow the data).
void WindowedTransform(const std::int32_t* f, int n, std::int32_t cap, std::int32_t* out) {
  const int r = static_cast<int>(std::sqrt(static_cast<double>(cap - 1)));
  for (int q = 0; q < n; ++q) out[q] = std::min(f[q], cap);
  for (int d = 1; d <= r && d < n; ++d) {
    const std::int32_t d2 = d * d;
    for (int q = 0; q + d < n; ++q) out[q] = std::min(out[q], f[q + d] + d2);
    for (int q = d; q < n; ++q) out[q] = std::min(out[q], f[q - d] + d2);
  }
}

// Caps up to 17² use the window (at most 33 taps), larger ones the envelope.
void CappedTransform(const std::int32_t* f, int n, std::int32_t cap, std::int32_t* out, int* v, std::int64_t* F) {
  constexpr std::int32_t kWindowedCapMax = 17 * 17;
  if (cap <= kWindowedCapMax) {
    WindowedTransform(f, n, cap, out);
  } else {
    LowerEnvelope(f, n, cap, out, v, F);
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
  for (const auto& [name, value] : {std::pair<const char*, double>{"max_distance_m", options.max_distance_m},
                                    {"max_inside_distance_m", options.max_inside_distance_m}}) {
    if (!std::isfinite(value) || value < 0.0) {
      return absl::InvalidArgumentError(absl::StrFormat("%s must be finite and >= 0, got %g", name, value));
    }
  }
  EsdfMap map;
  map.options_ = options;
  map.diagonal_m_ = options.dims.cast<double>().norm() * options.resolution_m;
  // A truncation distance in metres as a squared voxel count, and the value
  // DistanceAt reports at it.
  auto cap_of = [&](double max_m, std::int32_t* cap, double* reported_m) {
    *cap = kNoSite;
    *reported_m = map.diagonal_m_;
    if (max_m > 0.0 && max_m < map.diagonal_m_) {
      const double cap_voxels = max_m / options.resolution_m;
      *cap = static_cast<std::int32_t>(std::ceil(cap_voxels * cap_voxels));
      *reported_m = max_m;
    }
  };
  cap_of(options.max_distance_m, &map.cap_, &map.max_reported_m_);
  cap_of(options.max_inside_distance_m > 0.0 ? options.max_inside_distance_m : options.max_distance_m,
         &map.cap_inside_, &map.max_inside_reported_m_);
  const std::size_t n = static_cast<std::size_t>(options.dims.x()) * options.dims.y() * options.dims.z();
  map.state_.assign(n, VoxelState::kUnknown);
  map.log_odds_.assign(n, 0.0f);
  const PassValue far{map.cap_, map.cap_inside_};
  map.pass1_.assign(n, far);
  map.pass2_.assign(n, far);
  map.pass3_.assign(n, far);
  map.obstacle_.assign(n, options.unknown_as == UnknownAs::kOccupied ? 1 : 0);
  map.changed_mark_.assign(n, 0);
  map.scan_mark_.assign(n, 0);
  map.window_min_ = map.IndexOf(window_min_m);
  for (int a = 0; a < 3; ++a) map.ring_offset_[a] = PositiveModulo(map.window_min_[a], options.dims[a]);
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

void EsdfMap::Assign(std::size_t slot, VoxelState state, float log_odds) {
  state_[slot] = state;
  log_odds_[slot] = log_odds;
  const std::uint8_t obstacle =
      state == VoxelState::kOccupied || (state == VoxelState::kUnknown && options_.unknown_as == UnknownAs::kOccupied);
  if (obstacle == obstacle_[slot]) return;
  obstacle_[slot] = obstacle;
  if (changed_mark_[slot]) return;
  changed_mark_[slot] = 1;
  changed_.push_back(static_cast<std::uint32_t>(slot));
}

VoxelState EsdfMap::State(const Index3& g) const { return InWindow(g) ? state_[Slot(g)] : VoxelState::kUnknown; }

bool EsdfMap::IsObstacle(const Index3& g) const { return InWindow(g) && obstacle_[Slot(g)] != 0; }

void EsdfMap::SetState(const Index3& g, VoxelState state) {
  if (!InWindow(g)) return;
  const OccupancyModel& m = options_.occupancy;
  Assign(Slot(g), state,
         state == VoxelState::kOccupied ? m.max_log_odds : state == VoxelState::kFree ? m.min_log_odds : 0.0f);
}

void EsdfMap::Integrate(std::size_t slot, float delta_log_odds) {
  const OccupancyModel& m = options_.occupancy;
  const float prior = state_[slot] == VoxelState::kUnknown ? 0.0f : log_odds_[slot];
  const float l = std::clamp(prior + delta_log_odds, m.min_log_odds, m.max_log_odds);
  Assign(slot, l > m.occupied_above_log_odds ? VoxelState::kOccupied : VoxelState::kFree, l);
}

std::size_t EsdfMap::InsertScan(const Vec3& origin_m, const std::vector<Point3f>& points, double max_range_m) {
  if (!origin_m.allFinite() || !(max_range_m > 0.0)) return points.size();
  std::size_t skipped = 0;
  const double res = options_.resolution_m;
  const Index3& n = options_.dims;
  const std::int64_t stride[3] = {1, n.x(), static_cast<std::int64_t>(n.x()) * n.y()};
  auto mark = [this](std::size_t slot, std::uint8_t how) {
    if (scan_mark_[slot] == 0) scan_touched_.push_back(static_cast<std::uint32_t>(slot));
    scan_mark_[slot] |= how;
  };
  const Index3 start = IndexOf(origin_m);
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
    // boundary the ray crosses first. The walk tracks the window coordinate
    // and the storage slot incrementally; the window is convex, so a ray
    // that leaves it is done.
    Index3 cur = start;
    const Index3 end = IndexOf(end_m);
    Index3 step, local = cur - window_min_, ring = local + ring_offset_;
    Vec3 t_max, t_delta;
    for (int a = 0; a < 3; ++a) {
      if (ring[a] >= n[a]) ring[a] -= n[a];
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
    auto inside = [&]() { return (local.array() >= 0).all() && (local.array() < n.array()).all(); };
    bool in = inside();
    bool was_in = in;
    std::int64_t slot = in ? static_cast<std::int64_t>(Slot(cur)) : 0;
    // Rounding can make the walk miss `end` by one voxel; bound it by the
    // Manhattan length and stop there.
    int budget = (end - cur).cwiseAbs().sum();
    while (cur != end && budget-- > 0) {
      if (in) mark(static_cast<std::size_t>(slot), kScanMiss);
      const int axis = t_max.x() < t_max.y() ? (t_max.x() < t_max.z() ? 0 : 2) : (t_max.y() < t_max.z() ? 1 : 2);
      cur[axis] += step[axis];
      local[axis] += step[axis];
      t_max[axis] += t_delta[axis];
      ring[axis] += step[axis];
      slot += step[axis] * stride[axis];
      if (ring[axis] == n[axis]) {
        ring[axis] = 0;
        slot -= static_cast<std::int64_t>(n[axis]) * stride[axis];
      } else if (ring[axis] < 0) {
        ring[axis] = n[axis] - 1;
        slot += static_cast<std::int64_t>(n[axis]) * stride[axis];
      }
      in = inside();
      if (in && !was_in) {  // entering from outside: re-derive the ring state
        ring = local + ring_offset_;
        for (int a = 0; a < 3; ++a) {
          if (ring[a] >= n[a]) ring[a] -= n[a];
        }
        slot = static_cast<std::int64_t>(Slot(cur));
        was_in = true;
      } else if (!in && was_in) {
        break;
      }
    }
    if (cur == end && in) mark(static_cast<std::size_t>(slot), hit ? kScanHit : kScanMiss);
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

bool EsdfMap::Recentre(const Vec3& centre_m, double hysteresis_m) {
  if (!centre_m.allFinite()) return false;
  const Box b = WindowBounds();
  const Vec3 offset = centre_m - 0.5 * (b.min_m + b.max_m);
  if (offset.cwiseAbs().maxCoeff() <= hysteresis_m) return false;
  const Index3 new_min = IndexOf(centre_m) - options_.dims / 2;
  if (new_min == window_min_) return false;
  SlideToIndex(new_min);
  return true;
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
    std::fill(obstacle_.begin(), obstacle_.end(), options_.unknown_as == UnknownAs::kOccupied ? 1 : 0);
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
          Assign(Slot(g), VoxelState::kUnknown, 0.0f);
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
  const std::size_t sy = static_cast<std::size_t>(nx), sz = static_cast<std::size_t>(nx) * ny;
  // Dirty lines per pass: pass 1 runs along x (lines keyed by y + ny z),
  // pass 2 along y (x + nx z), pass 3 along z (x + nx y); keys are storage
  // coordinates. A pass whose axis slid has every line rotated: all dirty.
  std::vector<std::uint8_t> dirty1(static_cast<std::size_t>(ny) * nz, (everything || slid_[0]) ? 1 : 0);
  std::vector<std::uint8_t> dirty2(static_cast<std::size_t>(nx) * nz, (everything || slid_[1]) ? 1 : 0);
  std::vector<std::uint8_t> dirty3(static_cast<std::size_t>(nx) * ny, (everything || slid_[2]) ? 1 : 0);
  for (const std::uint32_t slot : changed_) {
    dirty1[slot / sy] = 1;  // = y + ny z
    changed_mark_[slot] = 0;
  }
  changed_.clear();

  const auto max_n = static_cast<std::size_t>(std::max({nx, ny, nz}));
  std::vector<std::uint8_t> site(max_n);
  std::vector<std::int32_t> out_pos(max_n), out_neg(max_n);
  std::vector<int> v(max_n);
  std::vector<std::int64_t> F(max_n);
  std::vector<std::size_t> slots(max_n);

  // Storage slots of one line in window order: the ring wraps once.
  auto line_slots = [&](int axis, std::size_t base, std::size_t stride) {
    const int n = options_.dims[axis];
    const int r = ring_offset_[axis];
    std::size_t l = 0;
    for (int p = r; p < n; ++p) slots[l++] = base + static_cast<std::size_t>(p) * stride;
    for (int p = 0; p < r; ++p) slots[l++] = base + static_cast<std::size_t>(p) * stride;
  };

  // Pass 1 along x: distance to the nearest site on the line.
  for (std::size_t key = 0; key < dirty1.size(); ++key) {
    if (!dirty1[key]) continue;
    ++stats.lines_per_pass[0];
    const std::size_t z = key / ny;
    line_slots(0, key * sy, 1);
    for (int l = 0; l < nx; ++l) site[l] = obstacle_[slots[l]];
    LineDistanceToSites(site.data(), nx, cap_, cap_inside_, out_pos.data(), out_neg.data());
    for (int l = 0; l < nx; ++l) {
      const std::size_t slot = slots[l];
      const PassValue value{out_pos[l], out_neg[l]};
      if (pass1_[slot] == value) continue;
      pass1_[slot] = value;
      dirty2[(slot - key * sy) + static_cast<std::size_t>(nx) * z] = 1;
    }
  }
  // Pass 2 along y from pass 1, and pass 3 along z from pass 2. Lines are
  // taken in blocks of kBlock neighbours in x, so that gathering and
  // scattering read and write whole cache lines instead of one word per
  // line per cache line.
  constexpr int kBlock = 16;
  std::vector<std::int32_t> block_pos(static_cast<std::size_t>(kBlock) * max_n);
  std::vector<std::int32_t> block_neg(static_cast<std::size_t>(kBlock) * max_n);
  std::vector<std::size_t> rows(max_n);
  auto envelope_pass = [&](int axis, const std::vector<std::uint8_t>& dirty, std::vector<std::uint8_t>* next_dirty) {
    const int n = options_.dims[axis];
    const std::size_t stride = axis == 1 ? sy : sz;
    const std::size_t outer_stride = axis == 1 ? sz : sy;
    const int outer_n = axis == 1 ? nz : ny;
    const PassValue* src = (axis == 1 ? pass1_ : pass2_).data();
    PassValue* dst = (axis == 1 ? pass2_ : pass3_).data();
    const int r = ring_offset_[axis];
    for (int o = 0; o < outer_n; ++o) {
      // Offsets of the line's elements in window order (the ring wraps once).
      for (int l = 0; l < n; ++l) {
        const int p = l + r < n ? l + r : l + r - n;
        rows[l] = static_cast<std::size_t>(o) * outer_stride + static_cast<std::size_t>(p) * stride;
      }
      const std::uint8_t* dirty_row = dirty.data() + static_cast<std::size_t>(o) * nx;
      for (int x0 = 0; x0 < nx; x0 += kBlock) {
        const int width = std::min(kBlock, nx - x0);
        int count = 0;
        for (int b = 0; b < width; ++b) count += dirty_row[x0 + b] != 0 ? 1 : 0;
        if (count == 0) continue;
        if (count * 4 >= width) {  // dense: gather the whole block
          for (int l = 0; l < n; ++l) {
            const std::size_t row = rows[l] + static_cast<std::size_t>(x0);
            for (int b = 0; b < width; ++b) {
              block_pos[static_cast<std::size_t>(b) * n + l] = src[row + b].pos;
              block_neg[static_cast<std::size_t>(b) * n + l] = src[row + b].neg;
            }
          }
        } else {  // sparse (incremental updates): only the dirty lines
          for (int b = 0; b < width; ++b) {
            if (!dirty_row[x0 + b]) continue;
            for (int l = 0; l < n; ++l) {
              const std::size_t slot = rows[l] + static_cast<std::size_t>(x0 + b);
              block_pos[static_cast<std::size_t>(b) * n + l] = src[slot].pos;
              block_neg[static_cast<std::size_t>(b) * n + l] = src[slot].neg;
            }
          }
        }
        for (int b = 0; b < width; ++b) {
          if (!dirty_row[x0 + b]) continue;
          ++stats.lines_per_pass[axis];
          std::int32_t* line_pos = block_pos.data() + static_cast<std::size_t>(b) * n;
          std::int32_t* line_neg = block_neg.data() + static_cast<std::size_t>(b) * n;
          CappedTransform(line_pos, n, cap_, out_pos.data(), v.data(), F.data());
          CappedTransform(line_neg, n, cap_inside_, out_neg.data(), v.data(), F.data());
          std::copy(out_pos.begin(), out_pos.begin() + n, line_pos);
          std::copy(out_neg.begin(), out_neg.begin() + n, line_neg);
        }
        for (int l = 0; l < n; ++l) {
          const std::size_t row = rows[l] + static_cast<std::size_t>(x0);
          for (int b = 0; b < width; ++b) {
            if (!dirty_row[x0 + b]) continue;
            const std::size_t slot = row + b;
            const PassValue value{block_pos[static_cast<std::size_t>(b) * n + l],
                                  block_neg[static_cast<std::size_t>(b) * n + l]};
            if (dst[slot] == value) continue;
            dst[slot] = value;
            if (next_dirty != nullptr) {
              (*next_dirty)[slot % sz] = 1;  // = x + nx y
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

  stats.lines_recomputed = stats.lines_per_pass[0] + stats.lines_per_pass[1] + stats.lines_per_pass[2];
  slid_[0] = slid_[1] = slid_[2] = false;
  slid_any_ = false;
  never_built_ = false;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return stats;
}

double EsdfMap::DistanceAt(const Index3& g) const { return Metres(SignedSquaredDistanceVoxels(g)); }

double EsdfMap::ClearanceLowerBound(const Vec3& p) const {
  if (!WindowBounds().Contains(p)) return -std::numeric_limits<double>::infinity();
  const double h = 0.5 * std::sqrt(3.0) * options_.resolution_m;
  // The centres around p: those of the dual cell holding it.
  const Index3 base = ((p - options_.anchor_m) / options_.resolution_m - Vec3::Constant(0.5))
                          .array()
                          .floor()
                          .cast<int>();
  double best = -std::numeric_limits<double>::infinity();
  for (int corner = 0; corner < 8; ++corner) {
    const Index3 g = base + Index3(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
    if (!InWindow(g)) continue;
    best = std::max(best, DistanceAt(g) - (p - CenterOf(g)).norm() - h);
  }
  return best;
}

double EsdfMap::Metres(std::int32_t signed_squared) const {
  const bool inside = signed_squared < 0;
  const std::int32_t a = inside ? -signed_squared : signed_squared;
  const std::int32_t cap = inside ? cap_inside_ : cap_;
  const double max_m = inside ? max_inside_reported_m_ : max_reported_m_;
  const double magnitude = a >= cap ? max_m : std::min(max_m, std::sqrt(static_cast<double>(a)) * options_.resolution_m);
  return inside ? -magnitude : magnitude;
}

std::int32_t EsdfMap::SquaredThreshold(double distance_m) const {
  // Binary search over the signed values Metres can see, on its monotone
  // step function.
  std::int64_t lo = -static_cast<std::int64_t>(cap_inside_), hi = cap_;
  if (!(Metres(static_cast<std::int32_t>(hi)) >= distance_m)) return std::numeric_limits<std::int32_t>::max();
  while (lo < hi) {
    const std::int64_t mid = lo + (hi - lo) / 2;
    if (Metres(static_cast<std::int32_t>(mid)) >= distance_m) {
      hi = mid;
    } else {
      lo = mid + 1;
    }
  }
  return static_cast<std::int32_t>(lo);
}

double EsdfMap::MaxDistance() const {
  // Over squared values; one square root at the end.
  std::int32_t best = std::numeric_limits<std::int32_t>::min();
  for (std::size_t slot = 0; slot < state_.size(); ++slot) {
    best = std::max(best, obstacle_[slot] ? -pass3_[slot].neg : pass3_[slot].pos);
  }
  return Metres(best);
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
        sample.hessian(0, 1) += dwx * dwy * wz * c;
        sample.hessian(0, 2) += dwx * wy * dwz * c;
        sample.hessian(1, 2) += wx * dwy * dwz * c;
      }
    }
  }
  sample.hessian(1, 0) = sample.hessian(0, 1);
  sample.hessian(2, 0) = sample.hessian(0, 2);
  sample.hessian(2, 1) = sample.hessian(1, 2);
  for (int a = 0; a < 3; ++a) {
    if (clamped[a] || options_.dims[a] == 1) {
      sample.gradient[a] = 0.0;
      sample.hessian.row(a).setZero();
      sample.hessian.col(a).setZero();
    }
  }
  sample.gradient /= options_.resolution_m;
  sample.hessian /= options_.resolution_m * options_.resolution_m;
  return sample;
}

std::size_t EsdfMap::ObstacleCount() const {
  std::size_t count = 0;
  for (const std::uint8_t o : obstacle_) count += o;
  return count;
}

std::size_t EsdfMap::MemoryBytes() const {
  const std::size_t per_voxel = sizeof(VoxelState) + sizeof(float) + 6 * sizeof(std::int32_t) + 3;
  return state_.size() * per_voxel + changed_.capacity() * sizeof(std::uint32_t) +
         scan_touched_.capacity() * sizeof(std::uint32_t);
}

}  // namespace aloft
