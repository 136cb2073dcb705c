#include "server/store/restore.h"

#include <chrono>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "server/convert/session.h"
#include "server/rpc/session_planning.h"
#include "server/store/records.h"
#include "server/validate.h"

namespace aloft::server {

absl::Status ApplyRecord(const SessionParams& params, const StoredRecord& record, SessionMaps& maps) {
  switch (record.kind) {
    case RecordKind::kPoints: {
      ALOFT_ASSIGN_OR_RETURN(const DecodedBatch decoded, DecodePointBatch(record.payload));
      PointBatch batch;
      batch.points = &decoded.points;
      batch.sensor_origin_m = decoded.sensor_origin_m;
      batch.replace = decoded.replace;
      CommitPoints(params, batch, AdmitPoints(maps, batch), maps);
      return absl::OkStatus();
    }
    case RecordKind::kOctomap: {
      if (!maps.occupancy) return absl::DataLossError("stored OctoMap for a session without an OCCUPANCY layer");
      ALOFT_ASSIGN_OR_RETURN(const std::string bt, DecodeOctomap(record.payload));
      ALOFT_ASSIGN_OR_RETURN(OccupancyMap loaded, OccupancyMap::FromBinary(bt));
      ReplaceOccupancy(params, std::move(loaded), maps);
      return absl::OkStatus();
    }
    case RecordKind::kTeach: {
      if (!maps.esdf) return absl::DataLossError("stored Teach chunk for a session without an ESDF layer");
      ALOFT_ASSIGN_OR_RETURN(const DecodedTeach teach, DecodeTeach(record.payload));
      TeachPoses(params, teach.poses, teach.first, maps);  // stops where the live stream stopped
      return absl::OkStatus();
    }
    case RecordKind::kRepeat: {
      ALOFT_ASSIGN_OR_RETURN(maps.repeat_trajectory, DecodeTrajectory(record.payload));
      maps.repeat_mission.reset();
      return absl::OkStatus();
    }
    case RecordKind::kMission: {
      ALOFT_ASSIGN_OR_RETURN(const DecodedMission mission, DecodeMission(record.payload));
      return rpc::SetMission(params, mission.source, mission.spec, record.seq, maps);
    }
  }
  return absl::DataLossError(absl::StrFormat("stored record of unknown kind %d", static_cast<int>(record.kind)));
}

absl::StatusOr<std::shared_ptr<Session>> RestoreSession(const StoredSession& stored, SessionManager& sessions) {
  v1::CreateSessionRequest request;
  if (!request.mutable_params()->ParseFromString(stored.params)) {
    return absl::DataLossError("its stored parameters do not parse");
  }
  ALOFT_RETURN_IF_ERROR(Validate(request));
  SessionParams params = convert::FromProto(request.params());
  ALOFT_RETURN_IF_ERROR(ValidateSessionParams(params, sessions.config()));
  ALOFT_ASSIGN_OR_RETURN(SessionMaps maps, MakeSessionMaps(params));
  for (const StoredRecord& record : stored.records) {
    if (absl::Status s = ApplyRecord(params, record, maps); !s.ok()) {
      return absl::Status(s.code(), absl::StrFormat("record %d: %s", record.seq, s.message()));
    }
  }
  return sessions.Adopt(stored.id, std::move(params), stored.tenant, stored.created_unix_s, std::move(maps));
}

absl::StatusOr<RestoreReport> RestoreSessions(SessionStore& store, SessionManager& sessions, spdlog::logger& log) {
  const auto t0 = std::chrono::steady_clock::now();
  ALOFT_ASSIGN_OR_RETURN(const std::vector<StoredSession> stored, store.LoadAll());
  RestoreReport report;
  for (const StoredSession& s : stored) {
    absl::StatusOr<std::shared_ptr<Session>> restored;
    try {
      restored = RestoreSession(s, sessions);
    } catch (const std::exception& e) {
      restored = absl::InternalError(e.what());
    }
    if (!restored.ok()) {
      ++report.failed;
      log.error("session {} not restored ({}); its stored copy is kept in {}", s.id,
                std::string(restored.status().message()), store.Describe());
      continue;
    }
    ++report.sessions;
    report.records += s.records.size();
    report.points += (*restored)->point_count();
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace aloft::server
