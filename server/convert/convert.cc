#include "server/convert/convert.h"

#include "absl/strings/str_format.h"

namespace aloft::convert {

Vec3 FromProto(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

void ToProto(const Vec3& v, v1::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

State FromProto(const v1::State& s) {
  State out;
  out.position_m = FromProto(s.position_m());
  out.velocity_mps = FromProto(s.velocity_mps());
  out.acceleration_mps2 = FromProto(s.acceleration_mps2());
  out.jerk_mps3 = FromProto(s.jerk_mps3());
  return out;
}

void ToProto(const State& s, v1::State* out) {
  ToProto(s.position_m, out->mutable_position_m());
  ToProto(s.velocity_mps, out->mutable_velocity_mps());
  ToProto(s.acceleration_mps2, out->mutable_acceleration_mps2());
  ToProto(s.jerk_mps3, out->mutable_jerk_mps3());
}

Limits FromProto(const v1::Limits& l) {
  return {l.max_speed_mps(), l.max_acceleration_mps2(), l.max_jerk_mps3()};
}

void ToProto(const Limits& l, v1::Limits* out) {
  out->set_max_speed_mps(l.max_speed_mps);
  out->set_max_acceleration_mps2(l.max_acceleration_mps2);
  out->set_max_jerk_mps3(l.max_jerk_mps3);
}

Box FromProto(const v1::Box& b) { return {FromProto(b.min_m()), FromProto(b.max_m())}; }

void ToProto(const Box& b, v1::Box* out) {
  ToProto(b.min_m, out->mutable_min_m());
  ToProto(b.max_m, out->mutable_max_m());
}

absl::StatusOr<PiecewisePolynomial> FromProto(const v1::Trajectory& t) {
  std::vector<PolynomialPiece> pieces;
  pieces.reserve(static_cast<std::size_t>(t.pieces_size()));
  for (int i = 0; i < t.pieces_size(); ++i) {
    const v1::PolynomialPiece& p = t.pieces(i);
    if (p.x_size() != p.y_size() || p.x_size() != p.z_size()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "trajectory piece %d: x, y, z have %d, %d, %d coefficients; they must match", i,
          p.x_size(), p.y_size(), p.z_size()));
    }
    PolynomialPiece piece;
    piece.duration_s = p.duration_s();
    piece.coeffs.resize(3, p.x_size());
    for (int k = 0; k < p.x_size(); ++k) piece.coeffs.col(k) = Vec3(p.x(k), p.y(k), p.z(k));
    pieces.push_back(std::move(piece));
  }
  PiecewisePolynomial out(std::move(pieces));
  if (absl::Status s = out.Validate(); !s.ok()) return s;
  return out;
}

void ToProto(const PiecewisePolynomial& t, v1::Trajectory* out) {
  out->clear_pieces();
  for (const auto& piece : t.pieces()) {
    v1::PolynomialPiece* p = out->add_pieces();
    p->set_duration_s(piece.duration_s);
    for (Eigen::Index k = 0; k < piece.coeffs.cols(); ++k) {
      p->add_x(piece.coeffs(0, k));
      p->add_y(piece.coeffs(1, k));
      p->add_z(piece.coeffs(2, k));
    }
  }
}

void ToProto(const std::vector<BezierPiece>& bezier, v1::Trajectory* out) {
  out->clear_bezier();
  for (const auto& b : bezier) {
    v1::BezierPiece* p = out->add_bezier();
    for (Eigen::Index i = 0; i < b.control_points_m.cols(); ++i) {
      ToProto(Vec3(b.control_points_m.col(i)), p->add_control_points_m());
    }
  }
}

void ToProto(const VerificationReport& r, v1::VerificationReport* out) {
  out->set_passed(r.passed);
  out->clear_violations();
  for (const auto& v : r.violations) out->add_violations(v);
  out->set_duration_s(r.duration_s);
  out->set_length_m(r.length_m);
  out->set_jerk_energy(r.jerk_energy);
  out->set_max_speed_mps(r.max_speed_mps);
  out->set_max_acceleration_mps2(r.max_acceleration_mps2);
  out->set_max_jerk_mps3(r.max_jerk_mps3);
  ToProto(r.max_abs_velocity_mps, out->mutable_max_abs_velocity_mps());
  ToProto(r.max_abs_acceleration_mps2, out->mutable_max_abs_acceleration_mps2());
  out->clear_continuity_error();
  for (double e : r.continuity_error) out->add_continuity_error(e);
  out->set_clearance_checked(r.clearance_checked);
  out->set_min_clearance_m(r.min_clearance_m);
  out->set_corridor_checked(r.corridor_checked);
  out->set_max_corridor_violation_m(r.max_corridor_violation_m);
  out->set_tolerance(r.tolerance);
  out->set_bounds_checked(r.bounds_checked);
  out->set_max_bounds_violation_m(r.max_bounds_violation_m);
  out->set_loose_bounds(static_cast<std::uint32_t>(r.loose_bounds));
}

v1::Outcome ToProto(Outcome o) {
  switch (o) {
    case Outcome::kSuccess: return v1::SUCCESS;
    case Outcome::kNoPath: return v1::NO_PATH;
    case Outcome::kInfeasible: return v1::INFEASIBLE;
    case Outcome::kBestEffortTimeout: return v1::BEST_EFFORT_TIMEOUT;
    case Outcome::kVerificationFailed: return v1::VERIFICATION_FAILED;
  }
  return v1::OUTCOME_UNSPECIFIED;
}

void ToProto(const PlanResult& r, v1::PlanResponseEnvelope* out) {
  out->set_outcome(ToProto(r.outcome));
  out->set_reason(r.reason);
  for (const auto& t : r.timings) {
    v1::StageTiming* st = out->add_timings();
    st->set_stage(t.stage);
    st->set_seconds(t.seconds);
  }
  for (const auto& s : r.solver) {
    v1::SolverSummary* ss = out->add_solver();
    ss->set_solver(s.solver);
    ss->set_status(s.status);
    ss->set_iterations(static_cast<std::uint32_t>(s.iterations));
    ss->set_objective(s.objective);
    ss->set_seconds(s.seconds);
  }
  ToProto(r.verification, out->mutable_verification());
}

}  // namespace aloft::convert
