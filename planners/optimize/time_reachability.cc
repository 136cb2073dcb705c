// Time-optimal re-timing by reachability analysis (time-optimal path
// parameterization, TOPP-RA's scheme), for rho = 0 and no lambda_a bound:
// the SOCP's feasible set on the same grid, without a general solver.
//
// The grid's cells are stages n = 0..N-1 (N = m K, pieces in order). Stage
// n's unknowns are x = b_k (sdot^2 at the cell's start, in its piece's s
// units) and a = a_k (the cell's constant sddot), and b at the next grid
// point is x + 2 ds a (eq. 6.27), times (T_i / T_i+1)^2 across a joint
// (eq. 6.44). The cell's limits are time_grid.h's CellBounds, certified
// over the whole cell, for each end of the cell:
//   |g_a a + g_b x| + (alpha |a| + beta x) / 8 <= a_max
// as a Euclidean norm (a second-order cone in (a, x): |R (a, x)| with R the
// 2x2 triangle of [g_a g_b]) or per axis (linear), and the speed bound at
// each grid point, linear in x. |a| = max(a, -a), so each end is the pair
// of constraints with +alpha a and -alpha a: every constraint is convex in
// (a, x) without branches, and the stage's feasible set is convex.
//
// Backward pass: the controllable set K_N = {b_goal} (or [0, cap]), and
// K_n = {x : some a keeps (a, x) feasible with the next b in K_n+1}, an
// interval, since it is a projection of a convex set. Its ends are found
// on the concave function w(x) = width of {a : (a, x) feasible, next b in
// K_n+1} (w >= 0 exactly on K_n) by Illinois regula falsi from a feasible
// point, each evaluation a closed form (roots of one quadratic per cone).
// Forward pass: from b_start, each stage takes the largest a that keeps the
// next b in its controllable set. Where a higher b at a grid point never
// leaves the next stage less room (the highest next b grows with b), that
// greedy profile is the largest b at every grid point among all feasible
// ones, so its time, the sum of 2 ds / (sqrt(b_k) + sqrt(b_k+1)), is the
// program's minimum. On coarse grids that fails near rest ends (the tangent
// vanishes and the curvature term f'' b dominates) and at sharp turns:
// there the pass chooses by a one-stage lookahead (Sweep::Choose), flags
// the grid point, and a barrier method finishes windows around the flagged
// points (Polish) when the lookahead's gains say the greedy choice was far
// from optimal.
//
// No solver residuals: the limits hold to rounding, checked on the answer
// (limit_excess), 2e-6 inside them (kVerifierRoom); an answer over them by
// rounding is computed once more with the limits tightened by the excess.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/optimize/time_grid.h"

namespace aloft::time_grid {

namespace {

// x (= sdot^2, per-piece units) where nothing else bounds it: a piece of
// zero length has no limit at all.
constexpr double kUnbounded = 1e12;

// The barrier method runs where the greedy forward pass's own lookahead
// gained more than this share of the time (Sweep::flagged_gain_s): there
// the greedy choice is far from optimal. On the bench's curves the
// lookahead gains 6e-4 to 2.4e-3 at K = 10, where the greedy profile is up
// to 7e-3 longer than the optimum, and 1.1e-4 to 3.3e-4 at K = 30, where
// it is within 5e-5 of it (docs/benchmarks.md).
constexpr double kPolishGain = 5e-4;

// The barrier method's window around a grid point where the greedy choice
// was not certainly optimal: the correction it makes fades within a few
// stages either side.
constexpr int kWindowBefore = 8, kWindowAfter = 16;

// The profile keeps this far (relative) inside the caller's limits. Where
// minimum time puts it at a limit, the independent verifier's certified
// maxima, upper bounds within its tolerance (1e-6, verify.h) of the true
// ones, would read up to 1e-6 over it; at 2e-6 inside they read at most the
// limit. It costs 1e-6 of the time.
constexpr double kVerifierRoom = 2e-6;

// Relative width of the bracket at which a controllable set's end is
// taken: the time it changes is half that, relatively.
constexpr double kBoundaryTolerance = 1e-11;

// Stage n's data.
struct Stage {
  PlaneTriangle r[2];                  // norm: per end of the cell
  Eigen::Matrix<double, 3, 2> ga, gb;  // per axis: per end
  double alpha = 0.0, beta = 0.0;      // norm
  Vec3 alpha_axis = Vec3::Zero(), beta_axis = Vec3::Zero();
  double x_cap = kUnbounded;  // the speed bound at the cell's start, and the acceleration's own bounds on x
  double ratio = 1.0;         // b at the cell's end, in its units = ratio * b of the next grid point
};

// A stage's time from b = x at its start to b = y at the next grid point
// (in that point's units): twice the cell over the sum of its end speeds,
// exact for a constant sddot.
double StageTime(const Stage& st, double ds, double x, double y) {
  return 2 * ds / (std::sqrt(std::max(0.0, x)) + std::sqrt(std::max(0.0, y * st.ratio)));
}

// The a of (a, x) in a stage's set, for one x: [lo, hi]. Empty when
// lo > hi, by a width that shrinks continuously to zero at the set's edge
// (so that the root finder can interpolate), or, where no width measures
// it, `none`.
struct Slice {
  double lo = -kInf, hi = kInf;
  bool none = false;
};

// |R (a, x)| + w a <= c (one end of the cell, one sign of its alpha |a|
// term), c >= 0: squared, A a^2 + 2 B a + C <= 0 where c - w a >= 0.
void CutCone(const PlaneTriangle& r, double w, double c, double x, Slice& s) {
  const double A = r.r11 * r.r11 - w * w;
  const double B = r.r11 * r.r12 * x + w * c;
  const double C = (r.r12 * r.r12 + r.r22 * r.r22) * x * x - c * c;
  const double scale = r.r11 * r.r11 + w * w;
  if (A > 1e-12 * scale) {
    // A bounded interval around -B / A, of half-width sqrt(B^2 - A C) / A;
    // past the edge of the set the discriminant turns negative, and its
    // root, negated, keeps measuring the distance.
    const double disc = B * B - A * C;
    const double center = -B / A;
    const double half = std::copysign(std::sqrt(std::abs(disc)), disc) / A;
    if (disc >= 0 && c - w * center < 0) {
      s.none = true;  // the mirror of the cone (c - w a < 0): not the set
      return;
    }
    s.lo = std::max(s.lo, center - half);
    s.hi = std::min(s.hi, center + half);
    return;
  }
  // Where the tangent is short against the alpha term (A <= 0), the set is
  // a half-line: with w > 0 it is unbounded below, up to the smaller root of
  // the (concave) quadratic and to c / w; with w < 0, mirrored.
  if (w == 0) {
    // r11 = 0 too: the acceleration does not depend on a; the stage's x cap
    // keeps (r12, r22) x within the limit.
    return;
  }
  double edge = c / w;
  if (std::abs(A) > 1e-12 * scale) {
    const double disc = std::max(0.0, B * B - A * C);
    const double r1 = (-B + std::sqrt(disc)) / A, r2 = (-B - std::sqrt(disc)) / A;  // A < 0: r1 <= r2
    edge = w > 0 ? std::min(edge, r1) : std::max(edge, r2);
  } else if (B != 0) {
    edge = w > 0 ? std::min(edge, -C / (2 * B)) : std::max(edge, -C / (2 * B));
  }
  if (w > 0) {
    s.hi = std::min(s.hi, edge);
  } else {
    s.lo = std::max(s.lo, edge);
  }
}

// coef a <= rhs.
void CutLinear(double coef, double rhs, Slice& s) {
  if (coef > 0) {
    s.hi = std::min(s.hi, rhs / coef);
  } else if (coef < 0) {
    s.lo = std::max(s.lo, rhs / coef);
  } else if (rhs < 0) {
    s.none = true;
  }
}

Slice StageSlice(const Stage& st, bool norm, double amax, double x) {
  Slice s;
  for (int end = 0; end < 2; ++end) {
    if (norm) {
      const double c = amax - st.beta * x / 8;
      CutCone(st.r[end], st.alpha / 8, c, x, s);
      CutCone(st.r[end], -st.alpha / 8, c, x, s);
    } else {
      for (int axis = 0; axis < 3; ++axis) {
        const double c = amax - st.beta_axis[axis] * x / 8, h = st.gb(axis, end) * x, g = st.ga(axis, end);
        const double w = st.alpha_axis[axis] / 8;
        CutLinear(g + w, c - h, s);
        CutLinear(g - w, c - h, s);
        CutLinear(-g + w, c + h, s);
        CutLinear(-g - w, c + h, s);
      }
    }
    if (s.none) return s;
  }
  return s;
}

// The stage's x bound from the acceleration limit alone: where the alpha
// and beta terms use up a_max (x <= 8 a_max / beta), and where a has no
// say in the acceleration (r11 = alpha = 0: |g_b| x + beta x / 8 <= a_max).
double AccelerationCap(const Stage& st, bool norm, double amax) {
  double cap = kUnbounded;
  const auto bound = [&](double coef) {
    if (coef > 0) cap = std::min(cap, amax / coef);
  };
  for (int end = 0; end < 2; ++end) {
    if (norm) {
      bound(st.beta / 8);
      if (st.r[end].r11 == 0 && st.alpha == 0) bound(std::hypot(st.r[end].r12, st.r[end].r22) + st.beta / 8);
    } else {
      for (int axis = 0; axis < 3; ++axis) {
        bound(st.beta_axis[axis] / 8);
        if (st.ga(axis, end) == 0 && st.alpha_axis[axis] == 0) {
          bound(std::abs(st.gb(axis, end)) + st.beta_axis[axis] / 8);
        }
      }
    }
  }
  return cap;
}

struct Interval {
  double lo = 0.0, hi = 0.0;
};

// The one pass of both sweeps, on limits amax and vmax2 (the caller's, or
// tightened).
class Sweep {
 public:
  Sweep(const std::vector<Stage>& stages, bool norm, double ds, double amax) :
      stages_(stages), norm_(norm), ds_(ds), amax_(amax) {}

  // Width of the a that keep stage n feasible at x with the next b in
  // `next` (in the stage's units); negative outside, -inf where no width
  // measures it.
  double Width(int n, double x, const Interval& next) {
    ++evaluations_;
    const Slice s = StageSlice(stages_[n], norm_, amax_, x);
    if (s.none) return -kInf;
    const double lo = std::max(s.lo, (next.lo - x) / (2 * ds_));
    const double hi = std::min(s.hi, (next.hi - x) / (2 * ds_));
    return hi - lo;
  }

  // The controllable set of stage n from the next one's (in the next grid
  // point's units); nullopt when it is empty.
  std::optional<Interval> Controllable(int n, const Interval& next_set) {
    const Stage& st = stages_[n];
    const Interval next{next_set.lo * st.ratio, next_set.hi * st.ratio};
    const auto f = [&](double x) { return Width(n, x, next); };
    const double top = st.x_cap;
    const double f_top = f(top);
    double inside = -1.0, f_inside = -kInf, out = top, f_out = f_top;
    if (f_top >= 0) {
      inside = top;
      f_inside = f_top;
    }
    if (inside < 0) {
      // A feasible x: at rest (a = 0 is feasible at x = 0), or coasting
      // into the next set's lowest speed; else the widest point.
      for (const double x : {0.0, std::min(next.lo, top)}) {
        const double fx = f(x);
        if (fx >= 0) {
          inside = x;
          f_inside = fx;
          break;
        }
      }
      if (inside < 0) {
        const auto [x, fx] = Widest(f, 0.0, top);
        if (fx < 0) return std::nullopt;
        inside = x;
        f_inside = fx;
      }
    }
    Interval k;
    k.hi = inside == top ? top : Boundary(f, inside, f_inside, out, f_out);
    const double f_zero = inside == 0.0 ? f_inside : f(0.0);
    k.lo = f_zero >= 0 ? 0.0 : Boundary(f, inside, f_inside, 0.0, f_zero);
    return k;
  }

  // The next b (in the next grid point's units) that stage n reaches from
  // x within `next_set`: [lowest, highest].
  Interval Reach(int n, double x, const Interval& next_set) {
    ++evaluations_;
    const Stage& st = stages_[n];
    const Slice s = StageSlice(st, norm_, amax_, x);
    const double lo = std::max(s.lo, (next_set.lo * st.ratio - x) / (2 * ds_));
    const double hi = std::min(s.hi, (next_set.hi * st.ratio - x) / (2 * ds_));
    const double y_lo = std::clamp((x + 2 * ds_ * lo) / st.ratio, next_set.lo, next_set.hi);
    return {y_lo, std::clamp((x + 2 * ds_ * hi) / st.ratio, y_lo, next_set.hi)};
  }

  // Stage n's time from b = x to the next grid point's y.
  double Time(int n, double x, double y) const { return StageTime(stages_[n], ds_, x, y); }

  // The forward pass's choice of the next b after x at stage n (sets: the
  // controllable sets): the highest reachable, which is optimal wherever a
  // higher b lets the next stage reach at least as high. Near a rest end
  // (the tangent vanishing, the curvature term f'' b dominating) a higher
  // b can leave the next stage less room: there the choice is the best of
  // the two stages' time, over the reachable range (golden section).
  double Next(int n, double x, const std::vector<Interval>& sets) {
    const Interval y = Reach(n, x, sets[n + 1]);
    return Choose(n + 1, y, sets, [&](double v) { return Time(n, x, v); });
  }

  // The free b at a rest start, as Next chooses.
  double First(const std::vector<Interval>& sets) {
    return Choose(0, sets[0], sets, [](double) { return 0.0; });
  }

  int evaluations() const { return evaluations_; }
  // Grid points where a higher b left the next stage less room.
  const std::vector<int>& flagged() const { return flagged_; }
  // The time those choices saved over the highest b, in their lookahead:
  // how far from optimal the greedy choice was there.
  double flagged_gain_s() const { return flagged_gain_s_; }

 private:
  // The end of {f >= 0} between `in` (f >= 0) and `out` (f < 0): the last
  // point found on the inside, within kBoundaryTolerance. f is concave, so
  // the crossing is unique. Illinois regula falsi; bisection while f(out)
  // is -inf.
  template <typename F>
  double Boundary(F& f, double in, double f_in, double out, double f_out) {
    bool kept_in = false, kept_out = false;
    for (int it = 0; it < 200; ++it) {
      if (std::abs(out - in) <= kBoundaryTolerance * std::max(std::abs(in), std::abs(out)) + 1e-300) break;
      double x = 0.5 * (in + out);
      if (std::isfinite(f_out)) {
        const double secant = in + (out - in) * f_in / (f_in - f_out);
        if ((secant - in) * (secant - out) < 0) x = secant;
      }
      const double fx = f(x);
      if (fx >= 0) {
        in = x;
        f_in = fx;
        if (kept_out) f_out *= 0.5;
        kept_out = true;
        kept_in = false;
      } else {
        out = x;
        f_out = fx;
        if (kept_in) f_in *= 0.5;
        kept_in = true;
        kept_out = false;
      }
    }
    return in;
  }

  // b at grid point g out of `range`: its top, unless stage g reaches less
  // high from there than from a little lower; then the b of least time
  // over the stage to g (`before`) and stage g flown greedily. (Looking
  // further ahead gained less than it cost on the bench's curves: the
  // barrier method handles what this misses.)
  template <typename F>
  double Choose(int g, const Interval& range, const std::vector<Interval>& sets, F&& before) {
    const int last = static_cast<int>(sets.size()) - 1;
    if (g >= last) return range.hi;
    if (!(range.hi - range.lo > 1e-9 * range.hi)) {
      // Forced, below the controllable set's top: the choice before was
      // too high for this stage (it left one speed, a low one).
      if (range.hi < sets[g].hi * (1 - 1e-9)) flagged_.push_back(g);
      return range.hi;
    }
    const auto after = [&](double v) { return Reach(g, v, sets[g + 1]).hi; };
    const double probe = range.hi - 1e-6 * (range.hi - range.lo);
    if (after(probe) <= after(range.hi)) return range.hi;
    flagged_.push_back(g);
    const auto cost = [&](double v) {
      const double next = after(v);
      return before(v) + Time(g, v, next);
    };
    const double best = BestOf(range.lo, range.hi, cost);
    flagged_gain_s_ += std::max(0.0, cost(range.hi) - cost(best));
    return best;
  }

  // The minimizer of f on [lo, hi] (golden section; f unimodal), with its
  // value, or the first point found whose value is `enough`.
  template <typename F, typename Enough>
  std::pair<double, double> Minimize(double lo, double hi, F&& f, Enough&& enough) {
    const double g = 0.5 * (std::sqrt(5.0) - 1);
    double a = hi - g * (hi - lo), b = lo + g * (hi - lo);
    double fa = f(a), fb = f(b);
    for (int it = 0; it < 200 && hi - lo > kBoundaryTolerance * 10 * hi; ++it) {
      if (enough(fa)) return {a, fa};
      if (enough(fb)) return {b, fb};
      if (fa > fb) {
        lo = a;
        a = b;
        fa = fb;
        b = lo + g * (hi - lo);
        fb = f(b);
      } else {
        hi = b;
        b = a;
        fb = fa;
        a = hi - g * (hi - lo);
        fa = f(a);
      }
    }
    return fa < fb ? std::pair{a, fa} : std::pair{b, fb};
  }

  template <typename F>
  double BestOf(double lo, double hi, F&& f) {
    return Minimize(lo, hi, f, [](double) { return false; }).first;
  }

  // The maximum of the concave f on [lo, hi], or a point where f >= 0:
  // where a stage has no obvious feasible point.
  template <typename F>
  std::pair<double, double> Widest(F& f, double lo, double hi) {
    const auto [x, least] = Minimize(lo, hi, [&](double w) { return -f(w); }, [](double v) { return v <= 0; });
    return {x, -least};
  }

  const std::vector<Stage>& stages_;
  bool norm_;
  double ds_, amax_;
  int evaluations_ = 0;
  std::vector<int> flagged_;
  double flagged_gain_s_ = 0;
};


// The program's exact optimum over a window of grid points near a
// profile, by a barrier method: Newton steps on
//   sum_n time_n(x_n, x_n+1) - mu sum log(slack)
// over the window's free b's, the rest of the profile fixed. Each stage's
// terms couple two neighbours, so the Hessian is tridiagonal; mu falls
// tenfold until the duality gap bound (mu times the barrier parameter) is
// 1e-10 of the window's time. The greedy forward pass is optimal where a
// higher b never leaves the next stage less room; near rest ends and sharp
// turns on coarse grids it does (Sweep::Choose), and there the barrier
// finds what the greedy choice misses. It starts from a strictly feasible
// profile and stays strictly feasible: its answer is inside every limit.
class Polish {
 public:
  Polish(const std::vector<Stage>& stages, const std::vector<double>& caps, const std::vector<char>& fixed, bool norm,
         double ds, double amax)
      : stages_(stages), caps_(caps), fixed_(fixed), norm_(norm), ds_(ds), amax_(amax) {}

  // Improves x (strictly feasible) over grid points [lo, hi] in place.
  // Returns false, leaving x as it was, when no step could be taken.
  bool Run(std::vector<double>& x, int lo, int hi, int* newton_steps) {
    SetWindow(lo, hi);
    double barrier_parameter = 0;
    for (int n = s0_; n <= s1_; ++n) barrier_parameter += norm_ ? 8.0 : 24.0;
    for (int g = lo; g <= hi; ++g) barrier_parameter += fixed_[g] ? 0.0 : 2.0;
    double phi0 = 0;
    if (!Value(x, 0.0, &phi0)) return false;
    const int n = hi - lo + 1;
    std::vector<double> d(n), e(n), grad(n), step(n), c(n), trial(x);
    bool moved = false;
    double mu = 1e-2 * phi0 / barrier_parameter;
    for (int round = 0; round < 16 && mu * barrier_parameter > 1e-10 * phi0; ++round, mu *= 0.05) {
      for (int it = 0; it < 30; ++it) {
        ++*newton_steps;
        if (!Derivatives(x, mu, grad, d, e)) return moved;
        // Tridiagonal solve (Thomas) of H step = -grad.
        for (int k = 0; k < n; ++k) {
          const double denom = d[k] - (k > 0 ? e[k - 1] * c[k - 1] : 0.0);
          if (!(denom > 0)) return moved;
          c[k] = e[k] / denom;
          step[k] = (-grad[k] - (k > 0 ? e[k - 1] * step[k - 1] : 0.0)) / denom;
        }
        for (int k = n - 2; k >= 0; --k) step[k] -= c[k] * step[k + 1];
        double decrement = 0;
        for (int k = 0; k < n; ++k) decrement -= grad[k] * step[k];
        if (decrement <= 1e-14 * phi0) break;
        double phi = 0, phi_t = 0;
        if (!Value(x, mu, &phi)) return moved;
        double t = 1.0;
        for (; t > 1e-12; t *= 0.5) {
          for (int k = 0; k < n; ++k) trial[lo + k] = x[lo + k] + t * step[k];
          if (Value(trial, mu, &phi_t) && phi_t <= phi - 0.25 * t * decrement) break;
        }
        if (t <= 1e-12) break;
        for (int k = lo; k <= hi; ++k) x[k] = trial[k];
        moved = true;
      }
    }
    return moved;
  }

  // The free grid points [lo, hi] and the stages they touch.
  void SetWindow(int lo, int hi) {
    const int N = static_cast<int>(stages_.size());
    lo_ = lo;
    hi_ = hi;
    s0_ = std::max(0, lo - 1);
    s1_ = std::min(N - 1, hi);
  }

 private:
  // An affine function of (p, q) = (x_n, x_n+1): v + gp p + gq q.
  struct Lin {
    double v, gp, gq;
  };
  // The stage's constraint rows at (p, q), with a = (ratio q - p) / (2 ds):
  // cone(t, u1, u2) for t >= |(u1, u2)|, linear(l) for l >= 0.
  template <typename Cone, typename Linear>
  void Rows(const Stage& st, double p, double q, Cone&& cone, Linear&& linear) const {
    const double ap = -1 / (2 * ds_), aq = st.ratio / (2 * ds_);
    const Lin a{ap * p + aq * q, ap, aq};
    const auto lin = [](const Lin& l, double s) { return Lin{l.v * s, l.gp * s, l.gq * s}; };
    const auto add = [](Lin l, const Lin& m) { return Lin{l.v + m.v, l.gp + m.gp, l.gq + m.gq}; };
    const Lin xp{p, 1, 0};
    for (int end = 0; end < 2; ++end) {
      if (norm_) {
        const PlaneTriangle& r = st.r[end];
        const Lin u1 = add(lin(a, r.r11), lin(xp, r.r12)), u2 = lin(xp, r.r22);
        for (const double sign : {1.0, -1.0}) {
          cone(add(Lin{amax_, 0, 0}, add(lin(a, -sign * st.alpha / 8), lin(xp, -st.beta / 8))), u1, u2);
        }
      } else {
        for (int axis = 0; axis < 3; ++axis) {
          const Lin acc = add(lin(a, st.ga(axis, end)), lin(xp, st.gb(axis, end)));
          const Lin rest = add(Lin{amax_, 0, 0}, lin(xp, -st.beta_axis[axis] / 8));
          for (const double s1 : {1.0, -1.0}) {
            for (const double s2 : {1.0, -1.0}) {
              linear(add(rest, add(lin(acc, -s1), lin(a, -s2 * st.alpha_axis[axis] / 8))));
            }
          }
        }
      }
    }
  }

 public:
  // Time plus mu times the barrier of the window's stages at x; false
  // outside the interior.
  bool Value(const std::vector<double>& x, double mu, double* out) const {
    double v = 0, barrier = 0;
    bool inside = true;
    for (int g = lo_; g <= hi_ && inside; ++g) {
      if (fixed_[g]) continue;
      if (!(x[g] > 0) || !(x[g] < caps_[g])) inside = false;
      barrier -= std::log(x[g]) + std::log(caps_[g] - x[g]);
    }
    for (int n = s0_; n <= s1_ && inside; ++n) {
      const Stage& st = stages_[n];
      v += StageTime(st, ds_, x[n], x[n + 1]);
      Rows(
          st, x[n], x[n + 1],
          [&](const Lin& t, const Lin& u1, const Lin& u2) {
            const double h = t.v * t.v - u1.v * u1.v - u2.v * u2.v;
            if (!(t.v > 0 && h > 0)) inside = false;
            barrier -= std::log(h);
          },
          [&](const Lin& l) {
            if (!(l.v > 0)) inside = false;
            barrier -= std::log(l.v);
          });
    }
    *out = v + mu * barrier;
    return inside;
  }

  // Gradient and tridiagonal Hessian (diagonal d, super-diagonal e) over
  // the window's grid points; a fixed b's row is the identity, gradient 0.
  bool Derivatives(const std::vector<double>& x, double mu, std::vector<double>& grad, std::vector<double>& d,
                   std::vector<double>& e) const {
    std::fill(grad.begin(), grad.end(), 0.0);
    std::fill(d.begin(), d.end(), 0.0);
    std::fill(e.begin(), e.end(), 0.0);
    const auto at = [&](int g) { return g - lo_; };
    const auto inside = [&](int g) { return g >= lo_ && g <= hi_; };
    for (int g = lo_; g <= hi_; ++g) {
      if (fixed_[g]) continue;
      const double below = x[g], above = caps_[g] - x[g];
      grad[at(g)] += mu * (-1 / below + 1 / above);
      d[at(g)] += mu * (1 / (below * below) + 1 / (above * above));
    }
    for (int n = s0_; n <= s1_; ++n) {
      const Stage& st = stages_[n];
      const double p = x[n], q = x[n + 1];
      // time = 2 ds / S, S = sqrt(p) + sqrt(ratio q).
      const double sp = std::sqrt(p), sq = std::sqrt(st.ratio * q), S = sp + sq;
      const double Sp = 0.5 / sp, Sq = 0.5 * st.ratio / sq;
      const double Spp = -0.25 / (p * sp), Sqq = -0.25 * st.ratio * st.ratio / (sq * sq * sq);
      const double k1 = -2 * ds_ / (S * S), k2 = 4 * ds_ / (S * S * S);
      double gp = k1 * Sp, gq = k1 * Sq;
      double hpp = k2 * Sp * Sp + k1 * Spp, hqq = k2 * Sq * Sq + k1 * Sqq, hpq = k2 * Sp * Sq;
      Rows(
          st, p, q,
          [&](const Lin& t, const Lin& u1, const Lin& u2) {
            const double h = t.v * t.v - u1.v * u1.v - u2.v * u2.v;
            const double hp = 2 * (t.v * t.gp - u1.v * u1.gp - u2.v * u2.gp);
            const double hq = 2 * (t.v * t.gq - u1.v * u1.gq - u2.v * u2.gq);
            const double Hpp = 2 * (t.gp * t.gp - u1.gp * u1.gp - u2.gp * u2.gp);
            const double Hqq = 2 * (t.gq * t.gq - u1.gq * u1.gq - u2.gq * u2.gq);
            const double Hpq = 2 * (t.gp * t.gq - u1.gp * u1.gq - u2.gp * u2.gq);
            gp -= mu * hp / h;
            gq -= mu * hq / h;
            hpp += mu * (hp * hp / (h * h) - Hpp / h);
            hqq += mu * (hq * hq / (h * h) - Hqq / h);
            hpq += mu * (hp * hq / (h * h) - Hpq / h);
          },
          [&](const Lin& l) {
            const double w = 1 / l.v;
            gp -= mu * l.gp * w;
            gq -= mu * l.gq * w;
            hpp += mu * l.gp * l.gp * w * w;
            hqq += mu * l.gq * l.gq * w * w;
            hpq += mu * l.gp * l.gq * w * w;
          });
      if (inside(n) && !fixed_[n]) {
        grad[at(n)] += gp;
        d[at(n)] += hpp;
      }
      if (inside(n + 1) && !fixed_[n + 1]) {
        grad[at(n + 1)] += gq;
        d[at(n + 1)] += hqq;
      }
      if (inside(n) && inside(n + 1) && !fixed_[n] && !fixed_[n + 1]) e[at(n)] += hpq;
    }
    for (int g = lo_; g <= hi_; ++g) {
      if (fixed_[g]) d[at(g)] = 1;
      if (!std::isfinite(grad[at(g)]) || !std::isfinite(d[at(g)])) return false;
    }
    return true;
  }

 private:
  const std::vector<Stage>& stages_;
  const std::vector<double>& caps_;
  const std::vector<char>& fixed_;
  bool norm_;
  double ds_, amax_;
  int lo_ = 0, hi_ = 0, s0_ = 0, s1_ = 0;  // free grid points, stages they touch
};

// The stages of a curve's grid, and the speed bound of each grid point (in
// the units of the cell that starts there; the last in the last piece's):
// the largest |f'|^2 of the cells on either side (time_grid.h), both sides
// of a joint (its b is the same speed in either piece's units). False when
// `stop` fired first.
bool BuildStages(const PiecewisePolynomial& curve, const Grid& grid, const StopCondition& stop,
                 std::vector<Stage>* stages_out, std::vector<double>* speed2_out) {
  const auto& pieces = curve.pieces();
  const int m = static_cast<int>(pieces.size()), K = grid.cells_per_piece, N = m * K;
  const double ds = grid.ds;
  std::vector<Stage>& stages = *stages_out;
  std::vector<double>& speed2_at = *speed2_out;
  stages.assign(static_cast<std::size_t>(N), Stage());
  speed2_at.assign(static_cast<std::size_t>(N) + 1, 0.0);
  for (int i = 0; i < m; ++i) {
    if (stop.ShouldStop()) return false;
    CellBounder bounder(pieces[i]);
    const double ratio_out = i + 1 < m ? std::pow(pieces[i + 1].duration_s / pieces[i].duration_s, 2) : 1.0;
    for (int k = 0; k < K; ++k) {
      const int n = i * K + k;
      const CellBounds c = bounder.Of(k * ds, ds);
      Stage& st = stages[n];
      for (int end = 0; end < 2; ++end) st.r[end] = Triangle(c.a_ends.col(end), c.b_ends.col(end));
      st.ga = c.a_ends;
      st.gb = c.b_ends;
      st.alpha = c.alpha_norm;
      st.beta = c.beta_norm;
      st.alpha_axis = c.alpha_axis;
      st.beta_axis = c.beta_axis;
      st.ratio = k + 1 == K ? ratio_out : 1.0;
      const double cell_speed2 = grid.norm ? c.speed2_norm : c.speed2_axis.maxCoeff();
      speed2_at[n] = std::max(speed2_at[n], cell_speed2);
      // The cell's end, in the next grid point's units.
      speed2_at[n + 1] = std::max(speed2_at[n + 1], cell_speed2 * st.ratio);
    }
  }
  return true;
}

}  // namespace

BarrierProbe ProbeReachabilityBarrier(const PiecewisePolynomial& curve, const Grid& grid, const TimeOptimalOptions& o,
                                      const std::vector<double>& x, int lo, int hi, double mu) {
  std::vector<Stage> stages;
  std::vector<double> speed2_at;
  BuildStages(curve, grid, StopCondition(), &stages, &speed2_at);
  const double vmax2 = o.limits.max_speed_mps * o.limits.max_speed_mps;
  std::vector<double> caps(speed2_at.size());
  for (std::size_t g = 0; g < caps.size(); ++g) caps[g] = speed2_at[g] > 0 ? vmax2 / speed2_at[g] : kUnbounded;
  std::vector<char> fixed(caps.size(), 0);
  fixed.front() = grid.b_start >= 0;
  fixed.back() = grid.b_goal >= 0;
  Polish polish(stages, caps, fixed, grid.norm, grid.ds, o.limits.max_acceleration_mps2);
  polish.SetWindow(lo, hi);
  BarrierProbe out;
  const int n = hi - lo + 1;
  out.gradient.resize(n);
  out.diagonal.resize(n);
  out.super_diagonal.resize(n);
  out.inside = polish.Value(x, mu, &out.value) &&
               polish.Derivatives(x, mu, out.gradient, out.diagonal, out.super_diagonal);
  return out;
}

namespace {

}  // namespace

absl::StatusOr<TimeOptimalResult> SolveByReachability(const PiecewisePolynomial& curve, const Grid& grid,
                                                      const TimeOptimalOptions& o) {
  if (o.rho != 0) return absl::InvalidArgumentError("REACHABILITY re-times for minimum time only: rho must be 0");
  if (std::isfinite(o.lambda_a_mps2)) {
    return absl::InvalidArgumentError("REACHABILITY does not bound acceleration changes: lambda_a must be unset");
  }
  const auto t0 = std::chrono::steady_clock::now();
  const StopCondition& stop = o.solver.stop;
  const auto& pieces = curve.pieces();
  const int m = static_cast<int>(pieces.size()), K = grid.cells_per_piece, N = m * K;
  const double ds = grid.ds, vmax2 = o.limits.max_speed_mps * o.limits.max_speed_mps;
  TimeOptimalResult result;
  result.method = TimeOptimalMethod::kReachability;
  const auto stopped = [&](const char* where) {
    result.solver.status = solver::ConicStatus::kStopped;
    result.solver.message = absl::StrFormat("stopped by %s %s", aloft::ToString(stop.Check()), where);
    return result;
  };

  std::vector<Stage> stages;
  std::vector<double> speed2_at;  // |f'|^2 bound, stage units
  if (!BuildStages(curve, grid, stop, &stages, &speed2_at)) return stopped("while the cells were bounded");
  const auto speed_cap = [&](int g) { return speed2_at[g] > 0 ? vmax2 / speed2_at[g] : kUnbounded; };

  // b fixed by the boundary velocities (the caller's, within the limit:
  // MakeGrid checked it against the true tangent; the cell's Bernstein
  // bound of |f'|^2 may lie above it, and the fixed b then stands).
  const double b_start = grid.b_start, b_goal = grid.b_goal;

  // One profile by the two passes, on the limits tightened by `tighten`
  // (relative): its b at every grid point, or why there is none.
  struct Greedy {
    std::vector<double> x;
    std::vector<int> flagged;  // Sweep::flagged
    double flagged_gain_s = 0;
    solver::ConicStatus failed = solver::ConicStatus::kSolved;
    std::string why;
  };
  const auto greedy = [&](double tighten) {
    Greedy out;
    const double amax = o.limits.max_acceleration_mps2 * (1 - tighten);
    const double speed_scale = 1 - tighten;
    Sweep sweep(stages, grid.norm, ds, amax);
    // A boundary b that a velocity fixes is the caller's: only its own
    // bound holds there (MakeGrid checked the velocity against the limit).
    for (int n = 0; n < N; ++n) {
      const double speed = speed_cap(n) * (n == 0 && b_start >= 0 ? 1.0 : speed_scale);
      stages[n].x_cap = std::min(speed, AccelerationCap(stages[n], grid.norm, amax));
    }
    std::vector<Interval> controllable(static_cast<std::size_t>(N) + 1);
    const double cap_goal = speed_cap(N) * (b_goal >= 0 ? 1.0 : speed_scale);
    const auto fail = [&](solver::ConicStatus status, std::string why) {
      out.failed = status;
      out.why = std::move(why);
      result.reach_evaluations += sweep.evaluations();
      return out;
    };
    if (b_goal > cap_goal * (1 + 1e-9) + 1e-300) {
      return fail(solver::ConicStatus::kPrimalInfeasible,
                  "the goal speed exceeds the speed limit's certified bound over the last cell");
    }
    controllable[N] = b_goal >= 0 ? Interval{b_goal, b_goal} : Interval{0.0, cap_goal};
    for (int n = N - 1; n >= 0; --n) {
      if ((n & 63) == 0 && stop.ShouldStop()) {
        return fail(solver::ConicStatus::kStopped,
                    absl::StrFormat("stopped by %s during the backward pass", aloft::ToString(stop.Check())));
      }
      const std::optional<Interval> k = sweep.Controllable(n, controllable[n + 1]);
      if (!k) {
        return fail(solver::ConicStatus::kPrimalInfeasible,
                    absl::StrFormat("no speed at piece %d cell %d reaches the goal's speed within the limits", n / K,
                                    n % K));
      }
      controllable[n] = *k;
    }
    out.x.resize(static_cast<std::size_t>(N) + 1);
    if (b_start >= 0) {
      const Interval& k0 = controllable[0];
      const double tol = 1e-9 * std::max(1.0, k0.hi);
      if (b_start < k0.lo - tol || b_start > k0.hi + tol) {
        return fail(solver::ConicStatus::kPrimalInfeasible,
                    absl::StrFormat("the start speed cannot reach the goal's within the limits (start b %.6g, "
                                    "controllable [%.6g, %.6g])",
                                    b_start, k0.lo, k0.hi));
      }
      out.x[0] = b_start;
    } else {
      out.x[0] = sweep.First(controllable);
    }
    for (int n = 0; n < N; ++n) out.x[n + 1] = sweep.Next(n, out.x[n], controllable);
    out.flagged = sweep.flagged();
    out.flagged_gain_s = sweep.flagged_gain_s();
    result.reach_evaluations += sweep.evaluations();
    return out;
  };

  // A profile against the caller's limits: each cell's ends in the cell's
  // constraints at (a, x), and b at each grid point against its speed
  // bound; the largest relative excess.
  const double amax_user = o.limits.max_acceleration_mps2;
  std::vector<char> fixed(static_cast<std::size_t>(N) + 1, 0);
  fixed[0] = b_start >= 0;
  fixed[N] = b_goal >= 0;
  const auto excess_of = [&](const std::vector<double>& x) {
    double excess = -kInf;
    for (int n = 0; n < N; ++n) {
      const Stage& st = stages[n];
      const double xn = x[n], a = (x[n + 1] * st.ratio - xn) / (2 * ds);
      for (int end = 0; end < 2; ++end) {
        if (grid.norm) {
          const PlaneTriangle& r = st.r[end];
          const double acc = std::hypot(r.r11 * a + r.r12 * xn, r.r22 * xn) + (st.alpha * std::abs(a) + st.beta * xn) / 8;
          excess = std::max(excess, acc / amax_user - 1);
        } else {
          for (int axis = 0; axis < 3; ++axis) {
            const double acc = std::abs(st.ga(axis, end) * a + st.gb(axis, end) * xn) +
                               (st.alpha_axis[axis] * std::abs(a) + st.beta_axis[axis] * xn) / 8;
            excess = std::max(excess, acc / amax_user - 1);
          }
        }
      }
    }
    for (int g = 0; g <= N; ++g) {
      if (!fixed[g]) excess = std::max(excess, x[g] * speed2_at[g] / vmax2 - 1);
    }
    return excess;
  };

  // The limits are tightened by kVerifierRoom, and rounding may leave the
  // answer a few ulps over them; then the passes run again on limits
  // tightened by the excess.
  double tighten = kVerifierRoom;
  Greedy best;
  for (int pass = 1; pass <= 3; ++pass) {
    best = greedy(tighten);
    result.solver.iterations = pass;
    if (best.failed != solver::ConicStatus::kSolved) {
      result.solver.status = best.failed;
      result.solver.message = best.why;
      return result;
    }
    result.limit_excess = excess_of(best.x);
    if (result.limit_excess <= 0) break;
    tighten = std::max(2 * tighten, 4 * result.limit_excess);
  }
  std::vector<double>& x = best.x;
  const auto time_of = [&](const std::vector<double>& v) {
    double t = 0;
    for (int n = 0; n < N; ++n) t += StageTime(stages[n], ds, v[n], v[n + 1]);
    return t;
  };
  if (best.flagged_gain_s > kPolishGain * time_of(x)) {
    // The greedy choice was not certainly optimal at these grid points:
    // the barrier method on windows around them, from the profile scaled
    // by 1 - 1e-9 (strictly inside every limit, since b = 0 is: the time
    // outside the windows grows by 5e-10), kept when faster and inside
    // the limits.
    std::vector<double> caps(static_cast<std::size_t>(N) + 1);
    for (int g = 0; g <= N; ++g) caps[g] = speed_cap(g) * (1 - tighten);
    std::vector<double> inner(x);
    for (int g = 0; g <= N; ++g) {
      if (!fixed[g]) inner[g] *= 1 - 1e-9;
    }
    Polish polish(stages, caps, fixed, grid.norm, ds, amax_user * (1 - tighten));
    int steps = 0;
    std::vector<int> points = best.flagged;
    std::sort(points.begin(), points.end());
    for (std::size_t w = 0; w < points.size();) {
      int lo = std::max(0, points[w] - kWindowBefore), hi = std::min(N, points[w] + kWindowAfter);
      for (++w; w < points.size() && points[w] - kWindowBefore <= hi + 1; ++w) hi = std::min(N, points[w] + kWindowAfter);
      // More room inside the window, where the barrier starts: its first
      // steps only get it away from the limits. Tried from 1e-3 down, as the
      // window's ends allow (a neighbour outside it stays put), and last
      // the whole profile's 1e-9, which every stage allows.
      const std::vector<double> kept(inner.begin() + lo, inner.begin() + hi + 1);
      for (const double room : {1e-3, 1e-5, 1e-7, 1e-9}) {
        for (int g = lo; g <= hi; ++g) {
          if (!fixed[g]) inner[g] = kept[g - lo] * (1 - room) / (1 - 1e-9);
        }
        if (polish.Run(inner, lo, hi, &steps)) break;
        std::copy(kept.begin(), kept.end(), inner.begin() + lo);
      }
    }
    const double excess = excess_of(inner);
    if (time_of(inner) < time_of(x) && excess <= 0) {
      x.swap(inner);
      result.limit_excess = excess;
    }
    result.solver.message = absl::StrFormat("%d grid points polished by %d barrier Newton steps", points.size(), steps);
  }

  // b per piece and grid point, for the composition.
  std::vector<Eigen::VectorXd> b(static_cast<std::size_t>(m), Eigen::VectorXd(K + 1));
  for (int i = 0; i < m; ++i) {
    for (int k = 0; k <= K; ++k) {
      const int g = i * K + k;
      b[i][k] = k == K ? x[g] * stages[g - 1].ratio : x[g];
    }
  }
  ComposeProfile(curve, grid, stop, b, &result);
  if (result.solved) {
    result.solver.status = solver::ConicStatus::kSolved;
    result.solver.primal_objective = result.total_time_s;
  }
  result.solver.solve_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace aloft::time_grid
