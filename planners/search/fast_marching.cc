#include "planners/search/fast_marching.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Index arithmetic of a dense n.x() x n.y() x n.z() grid, x fastest.
struct GridIndex {
  Index3 n = Index3::Zero();
  std::size_t stride[3] = {0, 0, 0};  // of the linear index along x, y, z

  void SetDims(const Index3& dims) {
    n = dims;
    stride[0] = 1;
    stride[1] = static_cast<std::size_t>(n.x());
    stride[2] = static_cast<std::size_t>(n.x()) * static_cast<std::size_t>(n.y());
  }
  std::size_t size() const { return stride[2] * static_cast<std::size_t>(n.z()); }
  std::size_t Linear(const Index3& l) const {
    return static_cast<std::size_t>(l.x()) +
           static_cast<std::size_t>(n.x()) * (static_cast<std::size_t>(l.y()) + static_cast<std::size_t>(n.y()) * l.z());
  }
  Index3 Local(std::size_t i) const {
    const auto nx = static_cast<std::size_t>(n.x()), ny = static_cast<std::size_t>(n.y());
    return Index3(static_cast<int>(i % nx), static_cast<int>((i / nx) % ny), static_cast<int>(i / (nx * ny)));
  }
  bool Inside(const Index3& l) const { return (l.array() >= 0).all() && (l.array() < n.array()).all(); }
};

// The window as a dense grid: speeds, traversability and index arithmetic.
// Speeds are computed on first use: a heuristic-driven search touches a
// small part of the window.
struct Grid : GridIndex {
  Grid(const EsdfMap& map, const GridSearchOptions& o, double res, double margin)
      : esdf(map), options(o), h(res), margin_m(margin) {
    SetDims(map.dims());
  }
  const EsdfMap& esdf;
  const GridSearchOptions& options;
  double h;
  double margin_m;
  mutable std::vector<float> speed;  // < 0: not computed yet; 0: not traversable; empty: no cache
  // Speed by the ESDF's squared voxel distance (the only thing it depends
  // on), filled on first use: eq. 4.2 costs a tanh, a table lookup does not.
  mutable std::vector<float> speed_by_squared;

  Vec3 Center(const Index3& l) const { return esdf.CenterOf(esdf.window_min() + l); }
  bool InBounds(const Index3& l) const { return !options.bounds || options.bounds->Contains(Center(l)); }
  double Speed(std::size_t i, const Index3& l) const {
    if (!InBounds(l)) return 0.0;
    if (speed.empty()) return Measure(l);  // no per-voxel cache (the coarse waves)
    if (speed[i] < 0.0f) speed[i] = Measure(l);
    return speed[i];
  }
  float Measure(const Index3& l) const {
    const std::int32_t sq = esdf.SignedSquaredDistanceVoxels(esdf.window_min() + l);
    if (sq <= 0) return 0.0f;  // an obstacle
    const std::size_t key = std::min<std::size_t>(static_cast<std::size_t>(sq), speed_by_squared.size() - 1);
    if (speed_by_squared[key] < 0.0f) {
      // Traversable's test, in the same form (the squared thresholds of the
      // coarse wave and the cube corridor reproduce it exactly).
      const double distance_m = esdf.DistanceAt(esdf.window_min() + l);
      speed_by_squared[key] = distance_m >= options.robot_radius_m + margin_m
                                  ? static_cast<float>(GridSpeed(options, distance_m - options.robot_radius_m))
                                  : 0.0f;
    }
    return speed_by_squared[key];
  }
  // The per-voxel cache, for the full-resolution wave (which meets each
  // voxel up to six times).
  void CacheSpeeds() { speed.assign(esdf.voxel_count(), -1.0f); }
};

struct Endpoints {
  Index3 start, goal;  // window coordinates
};

absl::StatusOr<Grid> MakeGrid(const EsdfMap& esdf, const GridSearchOptions& o) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("max_speed_mps", o.max_speed_mps));
  ALOFT_RETURN_IF_ERROR(CheckFinite("robot_radius_m", o.robot_radius_m));
  if (!(o.max_speed_mps > 0.0)) return absl::InvalidArgumentError("max_speed_mps must be > 0");
  if (!(std::isfinite(o.heuristic_weight) && o.heuristic_weight >= 1.0)) {
    return absl::InvalidArgumentError(absl::StrFormat("heuristic_weight must be >= 1, got %g", o.heuristic_weight));
  }
  const double h = esdf.resolution_m();
  Grid g(esdf, o, h, EffectiveMargin(esdf, o.margin_m));
  // Squared distances beyond the window's diagonal (or the cap) all mean
  // "as far as the field reports": one shared last entry.
  const std::int64_t diag2 = static_cast<std::int64_t>(g.n.x()) * g.n.x() +
                             static_cast<std::int64_t>(g.n.y()) * g.n.y() + static_cast<std::int64_t>(g.n.z()) * g.n.z();
  const std::int64_t entries = std::min<std::int64_t>(diag2, esdf.squared_cap_voxels(false)) + 1;
  g.speed_by_squared.assign(static_cast<std::size_t>(entries), -1.0f);
  return g;
}

absl::StatusOr<Endpoints> Locate(const Grid& g, const Vec3& start_m, const Vec3& goal_m, const GridSearchOptions& o) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal_m));
  Endpoints e;
  for (const auto& [what, p, out] : {std::tuple<const char*, Vec3, Index3*>{"start", start_m, &e.start},
                                     {"goal", goal_m, &e.goal}}) {
    const Index3 global = g.esdf.IndexOf(p);
    if (!g.esdf.InWindow(global)) {
      const Box b = g.esdf.WindowBounds();
      return absl::OutOfRangeError(absl::StrFormat(
          "%s (%g, %g, %g) lies outside the ESDF [%g, %g] x [%g, %g] x [%g, %g]", what, p.x(), p.y(), p.z(),
          b.min_m.x(), b.max_m.x(), b.min_m.y(), b.max_m.y(), b.min_m.z(), b.max_m.z()));
    }
    *out = global - g.esdf.window_min();
    if (!g.InBounds(*out)) {
      const Box& b = *o.bounds;
      return absl::OutOfRangeError(absl::StrFormat(
          "%s (%g, %g, %g): its voxel's centre lies outside the search bounds [%g, %g] x [%g, %g] x [%g, %g]", what,
          p.x(), p.y(), p.z(), b.min_m.x(), b.max_m.x(), b.min_m.y(), b.max_m.y(), b.min_m.z(), b.max_m.z()));
    }
    if (g.Speed(g.Linear(*out), *out) <= 0.0) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s (%g, %g, %g) is in collision or too close to an obstacle: ESDF %.3f m at its voxel, robot radius "
          "%.3f m, margin %.3f m",
          what, p.x(), p.y(), p.z(), g.esdf.DistanceAt(global), o.robot_radius_m,
          g.margin_m));
    }
  }
  return e;
}

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The first-order upwind update of the Eikonal equation 4.1 at a voxel,
// from the accepted values a[0..k) of its face neighbours (one per axis) and
// tau = h / f, the time to cross the voxel: the largest T with
// sum_i max(0, T - a_i)^2 = tau^2, using more axes while T exceeds them.
double EikonalFromSorted(double* a, int k, double tau) {
  for (int i = 1; i < k; ++i) {  // sort the (at most three) values
    for (int j = i; j > 0 && a[j] < a[j - 1]; --j) std::swap(a[j], a[j - 1]);
  }
  double t = a[0] + tau;
  for (int used = 2; used <= k && t > a[used - 1]; ++used) {
    double sum = 0.0, sum2 = 0.0;
    for (int i = 0; i < used; ++i) {
      sum += a[i];
      sum2 += a[i] * a[i];
    }
    const double disc = sum * sum - used * (sum2 - tau * tau);
    if (disc < 0.0) break;
    t = (sum + std::sqrt(disc)) / used;
  }
  return t;
}

// Queue entries: (key, cell index).
struct QueueEntry {
  double key;
  std::uint32_t index;
};

// The admissible heuristic of §4.2.2, h(x) = |x - goal| / v, with v the
// fastest speed anywhere in the window rather than v_m: no path is faster,
// and in clutter (where eq. 4.2 stays well below v_m) it prunes far more.
// Needs the speed to be non-decreasing in clearance (eq. 4.2 is).
double HeuristicSpeed(const Grid& g) {
  const double max_clearance_m = g.esdf.MaxDistance() - g.options.robot_radius_m;
  const double v = GridSpeed(g.options, max_clearance_m);
  return v > 0.0 ? std::min(v, g.options.max_speed_mps) : g.options.max_speed_mps;
}

// A 4-ary min-heap (shallower than a binary one, and a node's children
// share a cache line) with one entry per cell: a cell's key only decreases
// (tentative times and costs), so an improvement sifts its entry up instead
// of pushing another. Against lazy deletion (up to six entries a cell and
// stale pops) the coarse fast-marching wave took 4.8 -> 3.7 ms p50.
class MinQueue {
 public:
  explicit MinQueue(std::size_t cells) : position_(cells, kAbsent) {}
  bool empty() const { return heap_.empty(); }
  const QueueEntry& top() const { return heap_.front(); }
  // Inserts `index` with `key`, or lowers its key to `key`.
  void PushOrDecrease(std::uint32_t index, double key) {
    std::size_t i = position_[index];
    if (i == kAbsent) {
      i = heap_.size();
      heap_.push_back({key, index});
    }
    while (i > 0) {
      const std::size_t parent = (i - 1) / 4;
      if (!(heap_[parent].key > key)) break;
      Place(i, heap_[parent]);
      i = parent;
    }
    Place(i, {key, index});
  }
  void pop() {
    position_[heap_.front().index] = kAbsent;
    const QueueEntry last = heap_.back();
    heap_.pop_back();
    if (heap_.empty()) return;
    std::size_t i = 0;
    const std::size_t n = heap_.size();
    while (true) {
      const std::size_t first = 4 * i + 1;
      if (first >= n) break;
      std::size_t best = first;
      const std::size_t end = std::min(first + 4, n);
      for (std::size_t c = first + 1; c < end; ++c) {
        if (heap_[c].key < heap_[best].key) best = c;
      }
      if (!(heap_[best].key < last.key)) break;
      Place(i, heap_[best]);
      i = best;
    }
    Place(i, last);
  }

 private:
  static constexpr std::uint32_t kAbsent = std::numeric_limits<std::uint32_t>::max();
  void Place(std::size_t i, const QueueEntry& e) {
    heap_[i] = e;
    position_[e.index] = static_cast<std::uint32_t>(i);
  }
  std::vector<QueueEntry> heap_;
  std::vector<std::uint32_t> position_;
};

}  // namespace

const char* ToString(GridSearchStatus status) {
  switch (status) {
    case GridSearchStatus::kReached: return "REACHED";
    case GridSearchStatus::kUnreachable: return "UNREACHABLE";
    case GridSearchStatus::kStopped: return "STOPPED";
  }
  return "UNKNOWN";
}

double EffectiveMargin(const EsdfMap& esdf, double margin_m) {
  return margin_m >= 0.0 ? margin_m : std::sqrt(3.0) * esdf.resolution_m();
}

bool Traversable(const EsdfMap& esdf, const Index3& voxel, double robot_radius_m, double margin_m) {
  // Distance against radius plus margin: EsdfMap::SquaredThreshold of that
  // sum is the same test on squared voxel distances.
  return esdf.InWindow(voxel) && esdf.DistanceAt(voxel) >= robot_radius_m + EffectiveMargin(esdf, margin_m);
}

double GridSpeed(const GridSearchOptions& o, double clearance_m) {
  if (clearance_m < 0.0) return 0.0;
  if (o.speed_of_clearance) return o.speed_of_clearance(clearance_m);
  // Eq. 4.2.
  return o.max_speed_mps * (std::tanh(clearance_m - o.tanh_shift_m) + 1.0) / 2.0;
}

namespace {

// The wave of eq. 4.1 on any grid with the interface of Grid (n, h, stride,
// Linear, Local, Inside, Speed): arrival times from `start` until `goal` is
// accepted, and the backtracked path of local indices. `scale` is the
// heuristic's seconds per local unit of distance to the goal.
struct Wave {
  GridSearchStatus status = GridSearchStatus::kUnreachable;
  std::size_t expanded = 0;
  std::vector<Index3> path;         // local indices, start to goal
  std::vector<double> path_time_s;  // their arrival times
  // Per cell: arrival time and key (key < 0: accepted).
  struct Cell {
    double t = kInf;
    double key = kInf;
  };
  std::vector<Cell> cells;
  bool accepted(std::size_t i) const { return cells[i].key < 0.0; }
};

template <typename G>
Wave March(const G& g, const Index3& start, const Index3& goal, double scale, const StopCondition& stop) {
  Wave w;
  // One record per voxel, so that a neighbour's time and state share a
  // cache line: key < 0 marks an accepted voxel.
  constexpr double kAccepted = -1.0;
  auto& cells = w.cells;
  cells.assign(g.size(), {});
  const Eigen::Vector3d goal_l = goal.cast<double>();
  auto heuristic = [&](const Index3& l) { return (l.cast<double>() - goal_l).norm() * scale; };
  MinQueue queue(g.size());
  const std::size_t start_i = g.Linear(start), goal_i = g.Linear(goal);
  cells[start_i] = {0.0, heuristic(start)};
  queue.PushOrDecrease(static_cast<std::uint32_t>(start_i), cells[start_i].key);
  std::uint64_t pops = 0;
  const double tau_h = g.h;
  while (!queue.empty()) {
    const QueueEntry top = queue.top();
    queue.pop();
    Wave::Cell& c = cells[top.index];
    if ((++pops & 1023) == 0 && stop.ShouldStop(pops)) {
      w.status = GridSearchStatus::kStopped;
      break;
    }
    c.key = kAccepted;
    ++w.expanded;
    if (top.index == goal_i) {
      w.status = GridSearchStatus::kReached;
      break;
    }
    const Index3 l = g.Local(top.index);
    for (int axis = 0; axis < 3; ++axis) {
      for (const int step : {-1, 1}) {
        if ((step < 0 && l[axis] == 0) || (step > 0 && l[axis] + 1 == g.n[axis])) continue;
        Index3 m = l;
        m[axis] += step;
        const std::size_t j = step < 0 ? top.index - g.stride[axis] : top.index + g.stride[axis];
        Wave::Cell& nj = cells[j];
        if (nj.key == kAccepted) continue;
        const double f = g.Speed(j, m);
        if (f <= 0.0) continue;
        // First-order upwind solution of |grad T| = 1 / f (eq. 4.1) from the
        // accepted face neighbours of j, fewest axes first.
        double a[3];
        int k = 0;
        for (int b = 0; b < 3; ++b) {
          const std::size_t sb = g.stride[b];
          double best = kInf;
          if (m[b] > 0 && cells[j - sb].key == kAccepted) best = cells[j - sb].t;
          if (m[b] + 1 < g.n[b] && cells[j + sb].key == kAccepted) best = std::min(best, cells[j + sb].t);
          if (best < kInf) a[k++] = best;
        }
        const double t = EikonalFromSorted(a, k, tau_h / f);
        if (t < nj.t) {
          nj.t = t;
          nj.key = t + heuristic(m);
          queue.PushOrDecrease(static_cast<std::uint32_t>(j), nj.key);
        }
      }
    }
  }
  if (w.status == GridSearchStatus::kReached) {
    // Backtracking: discrete gradient descent on the arrival time. Each
    // accepted voxel's time was solved from an accepted face neighbour with
    // a smaller time, so the descent to the smallest face neighbour always
    // goes down and ends at the start.
    std::size_t i = goal_i;
    while (true) {
      const Index3 l = g.Local(i);
      w.path.push_back(l);
      w.path_time_s.push_back(cells[i].t);
      if (i == start_i) break;
      std::size_t next = i;
      for (int axis = 0; axis < 3; ++axis) {
        for (const int step : {-1, 1}) {
          Index3 m = l;
          m[axis] += step;
          if (!g.Inside(m)) continue;
          const std::size_t j = g.Linear(m);
          if (w.accepted(j) && cells[j].t < cells[next].t) next = j;
        }
      }
      if (next == i) break;  // cannot happen (see above); never loop
      i = next;
    }
    std::reverse(w.path.begin(), w.path.end());
    std::reverse(w.path_time_s.begin(), w.path_time_s.end());
  }
  return w;
}

// Blocks of c x c x c window voxels as one cell, for a first wave at a c
// times coarser resolution. Each block stands for its representative voxel
// (its middle) and the three axis lines through it across the block; the
// block is passable when those voxels are traversable, so a walk through
// face-adjacent blocks replays voxel by voxel along the lines between
// representatives. Its speed is the representative's (the slowest voxel's
// made a block that grazes an obstacle look impassably slow, and the time
// allocation lopsided). Blocks are measured on first use.
struct CoarseGrid : GridIndex {
  CoarseGrid(const Grid& f, int block, const Index3& start, const Index3& goal)
      : fine(f), c(block), h(f.h * block) {
    SetDims((f.n + Index3::Constant(block - 1)) / block);
    speed.assign(size(), -1.0f);
    start_block = Linear(start / c);
    goal_block = Linear(goal / c);
    start_speed = fine.Speed(fine.Linear(start), start);
    goal_speed = fine.Speed(fine.Linear(goal), goal);
    // Eq. 4.2's speed is positive at every clearance; a custom speed must
    // be positive from the margin up (it is non-decreasing) for LinesPass.
    lipschitz_pass = GridSpeed(fine.options, fine.margin_m) > 0.0;
    for (int k = 0; k <= c / 2; ++k) {
      reach_sq.push_back(fine.esdf.SquaredThreshold(fine.options.robot_radius_m + fine.margin_m + fine.h * k));
    }
  }
  const Grid& fine;
  int c;
  double h;
  mutable std::vector<float> speed;  // < 0: not measured yet
  // The blocks of the start and goal voxels, passable whatever their lines
  // (at their end voxel's speed): the replay checks the walks there.
  std::size_t start_block = 0, goal_block = 0;
  double start_speed = 0.0, goal_speed = 0.0;
  // reach_sq[k]: the squared voxel distance at which a voxel has k voxels
  // of clearance to spare, k = 0..c/2 (0: traversable).
  std::vector<std::int32_t> reach_sq;
  bool lipschitz_pass = false;

  // How many voxels beyond one of squared distance sq the bound vouches for.
  int Reach(std::int32_t sq) const {
    int k = 0;
    while (k + 1 < static_cast<int>(reach_sq.size()) && sq >= reach_sq[static_cast<std::size_t>(k) + 1]) ++k;
    return k;
  }
  // Whether every voxel of the traversable representative r's three axis
  // lines across the block [lo, hi] is traversable. The ESDF is 1-Lipschitz
  // over voxel centres, so a voxel with k voxels of clearance to spare
  // vouches for the next k along a line: walking out from r, only the
  // voxels nothing vouches for are looked up (none when r itself has c/2 to
  // spare, as in open space). The same verdict as looking up every voxel,
  // since their speed is positive at any clearance >= the margin.
  bool LinesPass(const Index3& r, const Index3& lo, const Index3& hi) const {
    const Index3 origin = fine.esdf.window_min();
    const int reach_r = Reach(fine.esdf.SignedSquaredDistanceVoxels(origin + r));
    for (int axis = 0; axis < 3; ++axis) {
      for (const int dir : {-1, 1}) {
        int vouched = reach_r;
        Index3 v = r;
        for (v[axis] = r[axis] + dir; v[axis] >= lo[axis] && v[axis] <= hi[axis]; v[axis] += dir) {
          if (vouched > 0) {
            --vouched;
            continue;
          }
          const std::int32_t sq = fine.esdf.SignedSquaredDistanceVoxels(origin + v);
          if (sq < reach_sq[0]) return false;
          vouched = Reach(sq);
        }
      }
    }
    return true;
  }

  // The window voxels of block l: [lo, hi] inclusive.
  void Voxels(const Index3& l, Index3* lo, Index3* hi) const {
    *lo = l * c;
    *hi = (*lo + Index3::Constant(c - 1)).cwiseMin(fine.n - Index3::Ones());
  }
  // The voxel that stands for block l: its middle, within the window.
  Index3 Representative(const Index3& l) const {
    Index3 lo, hi;
    Voxels(l, &lo, &hi);
    return (lo + Index3::Constant(c / 2)).cwiseMin(hi);
  }
  double Speed(std::size_t i, const Index3& l) const {
    if (speed[i] < 0.0f) {
      Index3 lo, hi;
      Voxels(l, &lo, &hi);
      const Index3 r = Representative(l);
      const double speed_r = fine.Speed(fine.Linear(r), r);
      // A box holds a block when it holds its two corner voxels.
      bool passable = speed_r > 0.0 && fine.InBounds(lo) && fine.InBounds(hi);
      if (passable && lipschitz_pass) {
        passable = LinesPass(r, lo, hi);
      } else if (passable) {
        for (int axis = 0; axis < 3 && passable; ++axis) {
          Index3 v = r;
          for (v[axis] = lo[axis]; v[axis] <= hi[axis] && passable; ++v[axis]) {
            passable = fine.Speed(fine.Linear(v), v) > 0.0;
          }
        }
      }
      speed[i] = passable ? static_cast<float>(speed_r) : 0.0f;
      if (speed[i] <= 0.0f && (i == start_block || i == goal_block)) {
        speed[i] = static_cast<float>(i == start_block ? start_speed : goal_speed);
      }
    }
    return speed[i];
  }
};

// Appends an axis-parallel walk from the path's last voxel to `to`, one
// face step at a time, with arrival times interpolated from t0 to t1: the
// first of the six axis orders whose voxels are all traversable. False (and
// nothing appended) when none is.
constexpr int kAxisOrders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

bool WalkTo(const Grid& fine, const Index3& to, double t0, double t1, std::vector<Index3>* voxels,
            std::vector<double>* times) {
  const Index3 from = voxels->back();
  const int steps = (to - from).cwiseAbs().sum();
  for (const auto& order : kAxisOrders) {
    std::vector<Index3> walk;
    Index3 at = from;
    bool ok = true;
    for (const int axis : order) {
      while (ok && at[axis] != to[axis]) {
        at[axis] += to[axis] > at[axis] ? 1 : -1;
        ok = fine.Speed(fine.Linear(at), at) > 0.0;
        walk.push_back(at);
      }
    }
    if (!ok) continue;
    for (std::size_t s = 0; s < walk.size(); ++s) {
      voxels->push_back(walk[s]);
      times->push_back(t0 + (t1 - t0) * static_cast<double>(s + 1) / steps);
    }
    return true;
  }
  return false;
}

// The coarse wave's block path replayed on voxels: start, the blocks'
// representatives, goal. Consecutive representatives of face-adjacent
// blocks differ along the adjacency axis only, so the walk between them
// runs along the two blocks' lines (traversable: the blocks are passable).
// The end blocks are passable by decree (see CoarseGrid), so their
// representatives are skipped when not traversable, and the walks from the
// start and to the goal are checked voxel by voxel. False when no walk
// reaches the next target.
bool Replay(const CoarseGrid& g, const Wave& coarse, const Index3& start, const Index3& goal,
            std::vector<Index3>* voxels, std::vector<double>* times) {
  voxels->assign(1, start);
  times->assign(1, 0.0);
  const auto traversable = [&](const Index3& v) { return g.fine.Speed(g.fine.Linear(v), v) > 0.0; };
  for (std::size_t k = 0; k < coarse.path.size(); ++k) {
    const Index3 r = g.Representative(coarse.path[k]);
    if ((k == 0 || k + 1 == coarse.path.size()) && !traversable(r)) continue;
    const double t = coarse.path_time_s[k];
    if (!WalkTo(g.fine, r, times->back(), std::max(t, times->back()), voxels, times)) return false;
  }
  if (!WalkTo(g.fine, goal, times->back(), times->back() + g.fine.h / g.fine.Speed(g.fine.Linear(goal), goal),
              voxels, times)) {
    return false;
  }
  // The walks into and out of a block can turn back over themselves (an
  // end off the block's middle): cut every loop, so no voxel repeats; the
  // cut keeps neighbours face-adjacent.
  std::vector<Index3> simple;
  std::vector<double> simple_t;
  std::unordered_map<std::size_t, std::size_t> at;  // voxel -> position in `simple`
  for (std::size_t k = 0; k < voxels->size(); ++k) {
    const std::size_t key = g.fine.Linear((*voxels)[k]);
    if (const auto it = at.find(key); it != at.end()) {
      for (std::size_t r = it->second + 1; r < simple.size(); ++r) at.erase(g.fine.Linear(simple[r]));
      simple.resize(it->second + 1);
      simple_t.resize(it->second + 1);
      continue;
    }
    at[key] = simple.size();
    simple.push_back((*voxels)[k]);
    simple_t.push_back((*times)[k]);
  }
  // Strictly increasing times along the walk (a representative reached at
  // the start's own time, or a zero-length walk).
  for (std::size_t k = 1; k < simple_t.size(); ++k) simple_t[k] = std::max(simple_t[k], simple_t[k - 1] + 1e-9);
  *voxels = std::move(simple);
  *times = std::move(simple_t);
  return true;
}

}  // namespace

absl::StatusOr<GridSearchResult> FastMarch(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                           const GridSearchOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (options.coarsening < 1 || options.coarsening > 16) {
    return absl::InvalidArgumentError(absl::StrFormat("coarsening must be in [1, 16], got %d", options.coarsening));
  }
  ALOFT_ASSIGN_OR_RETURN(Grid g, MakeGrid(esdf, options));
  ALOFT_ASSIGN_OR_RETURN(const Endpoints e, Locate(g, start_m, goal_m, options));
  GridSearchResult result;
  // Coarse waves first, halving the block size after each that finds no
  // way (a gap narrower than its blocks, or an end in a blocked block).
  // Their heuristic takes v_m itself (eq. 4.2's bound, as the thesis):
  // the window's fastest speed needs a scan of the whole ESDF (~1.6 ms on
  // the forest-btraj maps), worth it only for the wave on voxels.
  const double coarse_scale = options.use_heuristic ? options.heuristic_weight / options.max_speed_mps : 0.0;
  for (int c = options.keep_arrival_field ? 1 : options.coarsening; c > 1; c /= 2) {
    const CoarseGrid coarse(g, c, e.start, e.goal);
    const Index3 cs = e.start / c, cg = e.goal / c;
    const Wave w = March(coarse, cs, cg, coarse_scale * coarse.h, options.stop);
    result.expanded += w.expanded;
    result.coarse_expanded += w.expanded;
    if (w.status == GridSearchStatus::kStopped) {
      result.status = GridSearchStatus::kStopped;
      result.seconds = Seconds(t0);
      return result;
    }
    std::vector<Index3> voxels;
    std::vector<double> times;
    if (w.status == GridSearchStatus::kReached && Replay(coarse, w, e.start, e.goal, &voxels, &times)) {
      result.status = GridSearchStatus::kReached;
      result.coarsening = c;
      for (std::size_t k = 0; k < voxels.size(); ++k) {
        result.path.push_back({esdf.window_min() + voxels[k], g.Center(voxels[k]), times[k]});
      }
      result.seconds = Seconds(t0);
      return result;
    }
  }
  g.CacheSpeeds();
  const double scale = options.use_heuristic ? options.heuristic_weight / HeuristicSpeed(g) : 0.0;
  const Wave w = March(g, e.start, e.goal, scale * g.h, options.stop);
  result.status = w.status;
  result.expanded += w.expanded;
  for (std::size_t k = 0; k < w.path.size(); ++k) {
    result.path.push_back({esdf.window_min() + w.path[k], g.Center(w.path[k]), w.path_time_s[k]});
  }
  if (options.keep_arrival_field) {
    result.arrival_s.resize(w.cells.size());
    result.accepted_mask.resize(w.cells.size());
    for (std::size_t i = 0; i < w.cells.size(); ++i) {
      result.arrival_s[i] = w.accepted(i) ? w.cells[i].t : kInf;
      result.accepted_mask[i] = w.accepted(i) ? 1 : 0;
    }
  }
  result.seconds = Seconds(t0);
  return result;
}

absl::StatusOr<GridSearchResult> AStar(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                       const GridSearchOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  ALOFT_ASSIGN_OR_RETURN(Grid g, MakeGrid(esdf, options));
  g.CacheSpeeds();
  ALOFT_ASSIGN_OR_RETURN(const Endpoints e, Locate(g, start_m, goal_m, options));
  GridSearchResult result;
  std::vector<double> cost(g.speed.size(), kInf);
  std::vector<std::uint32_t> parent(g.speed.size(), 0);
  result.accepted_mask.assign(g.speed.size(), 0);
  const Vec3 goal_c = g.Center(e.goal);
  const double inv_speed = options.use_heuristic ? options.heuristic_weight / HeuristicSpeed(g) : 0.0;
  auto heuristic = [&](const Index3& l) { return (g.Center(l) - goal_c).norm() * inv_speed; };
  const std::size_t start_i = g.Linear(e.start), goal_i = g.Linear(e.goal);
  MinQueue queue(g.speed.size());
  cost[start_i] = 0.0;
  queue.PushOrDecrease(static_cast<std::uint32_t>(start_i), heuristic(e.start));
  std::uint64_t pops = 0;
  result.status = GridSearchStatus::kUnreachable;
  while (!queue.empty()) {
    const QueueEntry top = queue.top();
    queue.pop();
    if ((++pops & 1023) == 0 && options.stop.ShouldStop(pops)) {
      result.status = GridSearchStatus::kStopped;
      break;
    }
    result.accepted_mask[top.index] = 1;
    ++result.expanded;
    if (top.index == goal_i) {
      result.status = GridSearchStatus::kReached;
      break;
    }
    const Index3 l = g.Local(top.index);
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const Index3 m = l + Index3(dx, dy, dz);
          if (!g.Inside(m)) continue;
          const std::size_t j = g.Linear(m);
          if (result.accepted_mask[j]) continue;
          const double f = g.Speed(j, m);
          if (f <= 0.0) continue;
          const double length_m = g.h * std::sqrt(static_cast<double>(dx * dx + dy * dy + dz * dz));
          const double c = cost[top.index] + length_m / (0.5 * (g.Speed(top.index, l) + f));
          if (c < cost[j]) {
            cost[j] = c;
            parent[j] = static_cast<std::uint32_t>(top.index);
            queue.PushOrDecrease(static_cast<std::uint32_t>(j), c + heuristic(m));
          }
        }
      }
    }
  }
  if (result.status == GridSearchStatus::kReached) {
    std::vector<GridPathNode> reversed;
    for (std::size_t i = goal_i;; i = parent[i]) {
      const Index3 l = g.Local(i);
      reversed.push_back({esdf.window_min() + l, g.Center(l), cost[i]});
      if (i == start_i) break;
    }
    result.path.assign(reversed.rbegin(), reversed.rend());
  }
  result.arrival_s = std::move(cost);
  result.seconds = Seconds(t0);
  return result;
}

}  // namespace aloft
