// Conversion between the v1 proto messages and planner types. The only code
// that includes both protobuf and planner headers (DESIGN §1).
#pragma once

#include "absl/status/statusor.h"
#include "aloft/v1/planner.pb.h"
#include "planners/common/regions.h"
#include "planners/common/types.h"
#include "planners/pipeline/planner.h"
#include "planners/trajectory/bezier.h"
#include "planners/trajectory/polynomial.h"
#include "planners/trajectory/verify.h"

namespace aloft::convert {

Vec3 FromProto(const v1::Vec3& v);
void ToProto(const Vec3& v, v1::Vec3* out);
State FromProto(const v1::State& s);
void ToProto(const State& s, v1::State* out);
Limits FromProto(const v1::Limits& l);
void ToProto(const Limits& l, v1::Limits* out);
Box FromProto(const v1::Box& b);
void ToProto(const Box& b, v1::Box* out);

// INVALID_ARGUMENT when a piece has axes of different lengths (the other
// checks are PiecewisePolynomial::Validate's).
absl::StatusOr<PiecewisePolynomial> FromProto(const v1::Trajectory& t);
void ToProto(const PiecewisePolynomial& t, v1::Trajectory* out);
void ToProto(const std::vector<BezierPiece>& bezier, v1::Trajectory* out);

void ToProto(const VerificationReport& r, v1::VerificationReport* out);
v1::Outcome ToProto(Outcome o);
// Envelope of a planner result (outcome, reason, timings, solver, report).
void ToProto(const PlanResult& r, v1::PlanResponseEnvelope* out);

}  // namespace aloft::convert
