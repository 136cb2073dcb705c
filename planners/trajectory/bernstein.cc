#include "planners/trajectory/bernstein.h"

#include <algorithm>
#include <queue>
#include <vector>

namespace aloft {

double Binomial(int n, int k) {
  if (k < 0 || k > n || n < 0) return 0.0;
  k = std::min(k, n - k);
  // r_i = C(n - k + i, i) is an integer at every step, so the product stays
  // exact while it is below 2^53 (every n this project uses).
  double r = 1.0;
  for (int i = 1; i <= k; ++i) r = r * (n - k + i) / i;
  return r;
}

Eigen::MatrixXd MonomialToBernsteinMatrix(int n) {
  // b_i = sum_{k<=i} C(i,k)/C(n,k) a_k
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n + 1, n + 1);
  for (int i = 0; i <= n; ++i) {
    for (int k = 0; k <= i; ++k) m(i, k) = Binomial(i, k) / Binomial(n, k);
  }
  return m;
}

Eigen::MatrixXd MonomialToBernstein(const Eigen::MatrixXd& monomial) {
  const int n = static_cast<int>(monomial.cols()) - 1;
  return monomial * MonomialToBernsteinMatrix(n).transpose();
}

Eigen::MatrixXd BernsteinToMonomial(const Eigen::MatrixXd& control_points) {
  const int n = static_cast<int>(control_points.cols()) - 1;
  // a_k = C(n,k) sum_{i<=k} (-1)^(k-i) C(k,i) b_i
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(control_points.rows(), n + 1);
  for (int k = 0; k <= n; ++k) {
    for (int i = 0; i <= k; ++i) {
      const double sign = ((k - i) % 2 == 0) ? 1.0 : -1.0;
      a.col(k) += sign * Binomial(n, k) * Binomial(k, i) * control_points.col(i);
    }
  }
  return a;
}

void DeCasteljauSplit(const Eigen::MatrixXd& control_points, double at, Eigen::MatrixXd* left,
                      Eigen::MatrixXd* right) {
  const int n = static_cast<int>(control_points.cols()) - 1;
  Eigen::MatrixXd work = control_points;
  left->resize(control_points.rows(), n + 1);
  right->resize(control_points.rows(), n + 1);
  left->col(0) = work.col(0);
  right->col(n) = work.col(n);
  for (int level = 1; level <= n; ++level) {
    for (int i = 0; i <= n - level; ++i) work.col(i) = (1 - at) * work.col(i) + at * work.col(i + 1);
    left->col(level) = work.col(0);
    right->col(n - level) = work.col(n - level);
  }
}

Eigen::MatrixXd SubdivisionMatrix(int n, int pieces) {
  Eigen::MatrixXd out(pieces * n + 1, n + 1);
  // The curve's points as the unit vectors of R^(n+1); what is left of the
  // curve after q parts covers the last pieces - q of them.
  Eigen::MatrixXd rest = Eigen::MatrixXd::Identity(n + 1, n + 1), left, right;
  for (int q = 0; q < pieces; ++q) {
    if (q + 1 < pieces) {
      DeCasteljauSplit(rest, 1.0 / (pieces - q), &left, &right);
      rest = right;
    } else {
      left = rest;
    }
    out.middleRows(q * n, n + 1) = left.transpose();
  }
  return out;
}

namespace {

struct Span {
  double upper;
  double s0;
  double s1;
  Eigen::MatrixXd points;
  bool operator<(const Span& other) const { return upper < other.upper; }
};

double UpperOf(const Eigen::MatrixXd& points,
               const std::function<double(const Eigen::VectorXd&)>& f) {
  double upper = f(points.col(0));
  for (Eigen::Index i = 1; i < points.cols(); ++i) upper = std::max(upper, f(points.col(i)));
  return upper;
}

}  // namespace

CertifiedMax MaxOfConvexOnCurve(const Eigen::MatrixXd& control_points,
                                const std::function<double(const Eigen::VectorXd&)>& f,
                                double tolerance, int max_splits) {
  const Eigen::Index n = control_points.cols() - 1;
  CertifiedMax result;
  // End points lie on the curve: they give the first lower bound.
  const double f0 = f(control_points.col(0));
  const double f1 = f(control_points.col(n));
  result.lower = std::max(f0, f1);
  result.s_at_lower = f0 >= f1 ? 0.0 : 1.0;

  std::priority_queue<Span> open;
  open.push({UpperOf(control_points, f), 0.0, 1.0, control_points});
  int splits = 0;
  while (!open.empty()) {
    const Span& top = open.top();
    if (top.upper - result.lower <= tolerance || splits >= max_splits) {
      result.upper = std::max(result.lower, top.upper);
      result.capped = top.upper - result.lower > tolerance;
      return result;
    }
    Span span = top;
    open.pop();
    ++splits;
    Eigen::MatrixXd left, right;
    DeCasteljauSplit(span.points, 0.5, &left, &right);
    const double mid_s = 0.5 * (span.s0 + span.s1);
    const double f_mid = f(left.col(n));  // the split point lies on the curve
    if (f_mid > result.lower) {
      result.lower = f_mid;
      result.s_at_lower = mid_s;
    }
    open.push({UpperOf(left, f), span.s0, mid_s, std::move(left)});
    open.push({UpperOf(right, f), mid_s, span.s1, std::move(right)});
  }
  result.upper = result.lower;
  return result;
}

}  // namespace aloft
