// The map RPCs: UploadPointCloud (a client stream), LoadOccupancy,
// QueryDistance, GetMapInfo.
#include <future>
#include <optional>
#include <vector>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "server/convert/convert.h"
#include "server/convert/points.h"
#include "server/convert/session.h"
#include "server/rpc/call.h"
#include "server/rpc/session_planning.h"
#include "server/service.h"
#include "server/store/records.h"
#include "server/validate.h"

namespace aloft::server {

using rpc::Guarded;
using rpc::HandOff;
using rpc::MaxQueued;
using rpc::SerializeMessage;
using rpc::TakeOver;
using rpc::UnaryOnSession;

namespace {

// UploadPointCloud commits a stream only when it ended with the client's
// half-close and the server's answer reached the client:
// - A stream ends, for the reader, in OnReadDone(false) whether the client
//   half-closed it or it broke (a cancel, a closed connection); gRPC does not
//   tell the two apart there. Sending the initial metadata does: on a stream
//   the transport has closed it fails, and a broken stream is closed before
//   its read fails.
// - A client may still cancel after its half-close. So the answer is sent
//   first, from the session's strand, and the points are committed on the
//   same strand task only once OnDone reports that the answer went out
//   (not cancelled); the session's next request runs after that. The count
//   the answer reports is published before it is sent, and taken back if the
//   answer did not go out.
class UploadReactor final : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  UploadReactor(PlannerService* service, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* raw_response)
      : service_(service), ctx_(ctx), raw_response_(raw_response),
        call_(service->BeginCall(ctx, "UploadPointCloud", "-")) {
    if (absl::Status admitted = service_->Admit(call_); !admitted.ok()) {
      Done(admitted);
      return;
    }
    HandOff(this);
    StartRead(&raw_chunk_);
  }

  void OnReadDone(bool ok) override {
    TakeOver(this);
    if (!ok) {
      EndOfStream();
      return;
    }
    if (absl::Status s = Consume(); !s.ok()) {
      Done(s);
      return;
    }
    HandOff(this);
    StartRead(&raw_chunk_);
  }

  void OnSendInitialMetadataDone(bool ok) override {
    TakeOver(this);
    if (!ok) {
      Done(absl::CancelledError(
          "the upload stream broke (cancelled or disconnected) before the client half-closed it; the map is unchanged"));
      return;
    }
    Commit();
  }

  void OnDone() override {
    TakeOver(this);
    if (awaiting_delivery_) {
      // The strand task waits for this, then commits or not, logs and
      // deletes the reactor; the context is gone once OnDone returns.
      delivered_.set_value(PlannerService::ClientView(ctx_, answered_));
      return;
    }
    service_->EndCall(ctx_, call_, answered_, detail_);
    delete this;
  }

 private:
  // While the stream arrives: one upload holds at most a session's quota
  // (the exact check, after merging, is Prepare's).
  absl::Status CheckUploadSize() const {
    const auto quota = static_cast<std::uint64_t>(service_->sessions().config().max_points);
    if (points_.size() <= quota) return absl::OkStatus();
    return absl::ResourceExhaustedError(absl::StrFormat(
        "the upload holds more than %d points, the quota per session (sessions.max_points); the map is unchanged",
        quota));
  }

  absl::Status Consume() {
    ++chunks_;
    if (absl::Status s = ParseMessage(raw_chunk_, &chunk_); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("chunk %d: %s; the map is unchanged", chunks_, s.message()));
    }
    if (!session_) {
      if (!chunk_.has_header()) {
        return absl::InvalidArgumentError(
            "the first PointCloudChunk must carry a header with the session_id");
      }
      header_ = chunk_.header();
      call_.session_id = header_.session_id();
      ALOFT_ASSIGN_OR_RETURN(session_, service_->FindSession(header_.session_id(), call_.caller));
      ALOFT_RETURN_IF_ERROR(Validate(chunk_, chunks_));
      to_world_ = convert::SensorToWorld(header_);
      session_->Touch();
    } else if (chunk_.has_header()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("chunk %d carries a header; only the first chunk may", chunks_));
    } else {
      ALOFT_RETURN_IF_ERROR(Validate(chunk_, chunks_));
    }
    convert::DecodePoints(chunk_.xyz_f32(), to_world_, session_->params().bounds, &points_, &counts_);
    return CheckUploadSize();
  }

  void EndOfStream() {
    if (!session_) {
      Done(absl::InvalidArgumentError("empty upload: the stream carried no header chunk"));
      return;
    }
    if (counts_.received == 0) {
      Done(absl::InvalidArgumentError("empty upload: the stream carried no points"));
      return;
    }
    if (header_.expected_points() != 0 && header_.expected_points() != counts_.received) {
      Done(absl::InvalidArgumentError(absl::StrFormat(
          "truncated upload: the header promised %d points but the stream carried %d; the map "
          "is unchanged",
          header_.expected_points(), counts_.received)));
      return;
    }
    HandOff(this);
    StartSendInitialMetadata();  // OnSendInitialMetadataDone tells a half-close from a break
  }

  void Commit() {
    const auto t0 = std::chrono::steady_clock::now();
    const absl::Status queued = session_->Schedule(
        service_->pool(), MaxQueued(*service_),
        [this, t0](SessionMaps& maps, Rng&) {
          const absl::Status ready = Guarded([&] { return Prepare(maps, t0); });
          if (!ready.ok()) {
            Done(ready);
            return;
          }
          const std::uint64_t count_before = maps.raw.size();
          const std::uint64_t count_after = resp_.session_point_count();
          session_->PublishPointCount(count_after);
          std::future<absl::Status> delivered = delivered_.get_future();
          awaiting_delivery_ = true;
          Done(absl::OkStatus());
          const absl::Status seen = delivered.get();  // OnDone: the answer went out, or not
          std::string detail = absl::StrFormat("seq=%d points=%d accepted=%d", header_.sequence(), counts_.received,
                                               points_.size());
          if (seen.ok()) {
            bool raw_committed = false;
            const absl::Status applied = Guarded([&] {
              CommitRawPoints(Batch(), std::move(admission_), maps);  // all or nothing
              raw_committed = true;
              UpdateDerivedLayers(session_->params(), Batch(), maps);
              return absl::OkStatus();
            });
            if (!raw_committed) session_->PublishPointCount(count_before);
            if (raw_committed && header_.replace()) {
              // The stored log before this batch is moot (its replay clears the map).
              if (absl::Status s = service_->CompactRecords(*session_, record_seq_); !s.ok()) {
                detail += absl::StrCat(" (the store kept the replaced records: ", s.message(), ")");
              }
            }
            detail += absl::StrFormat(" merged=%d", resp_.points_merged());
            detail += applied.ok()      ? " committed"
                      : raw_committed ? absl::StrCat(" committed to the raw points; a derived layer failed to update: ",
                                                     applied.message())
                                      : absl::StrCat(" not committed after the answer: the raw layer could not grow (",
                                                     applied.message(), "); the map is unchanged");
          } else {
            session_->PublishPointCount(count_before);
            detail += "; not committed: the map is unchanged";
            if (absl::Status s = service_->Unrecord(*session_, record_seq_); !s.ok()) {
              detail += absl::StrCat(", but its stored copy could not be taken back (", s.message(),
                                     "): a restart restores it");
            }
          }
          service_->LogCall(call_, seen, detail);
          delete this;
        },
        Session::Clock::time_point::max(), "UploadPointCloud");
    if (!queued.ok()) Done(queued);
  }

  // On the strand, before the answer: every check, the answer itself, and
  // the raw layer's room for the points, so that what can be refused is
  // refused before anything is promised.
  absl::Status Prepare(SessionMaps& maps, std::chrono::steady_clock::time_point t0) {
    if (ctx_->IsCancelled()) return absl::CancelledError("the client cancelled the upload; the map is unchanged");
    admission_ = AdmitPoints(maps, Batch());
    const std::uint64_t count_before = maps.raw.size();
    const std::uint64_t count_after = (header_.replace() ? 0 : count_before) + admission_.fresh.size();
    ALOFT_RETURN_IF_ERROR(service_->sessions().CheckPointQuota(*session_, count_after));
    resp_.set_points_received(counts_.received);
    resp_.set_points_accepted(points_.size());
    resp_.set_points_dropped_non_finite(counts_.non_finite);
    resp_.set_points_dropped_out_of_bounds(counts_.out_of_bounds);
    resp_.set_points_merged(admission_.dropped);
    resp_.set_session_point_count(count_after);
    maps.raw.Reserve(admission_.fresh.size());
    // Durable before the answer promises it (taken back if the answer
    // does not reach the client).
    const PointBatch batch = Batch();
    ALOFT_ASSIGN_OR_RETURN(record_seq_, service_->Record(*session_, RecordKind::kPoints,
                                                         EncodePointBatch(points_, batch.sensor_origin_m, batch.replace)));
    resp_.set_ingest_s(SecondsSince(t0));
    if (absl::Status s = SerializeMessage(resp_, raw_response_); !s.ok()) {
      service_->Unrecord(*session_, record_seq_).IgnoreError();  // answered with the error instead
      return s;
    }
    return absl::OkStatus();
  }

  PointBatch Batch() const { return convert::BatchOf(header_, points_); }

  void Done(const absl::Status& status, std::string detail = "") {
    answered_ = status;
    detail_ = std::move(detail);
    HandOff(this);
    Finish(ToGrpc(status));
  }

  PlannerService* service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* raw_response_;
  PlannerService::CallLog call_;
  grpc::ByteBuffer raw_chunk_;
  v1::PointCloudChunk chunk_;
  v1::UploadPointCloudResponse resp_;
  v1::PointCloudChunk::Header header_;
  std::optional<Eigen::Isometry3d> to_world_;  // sensor frame -> world, when the points are in it
  std::shared_ptr<Session> session_;
  std::vector<Point3f> points_;
  RawAdmission admission_;  // what points_ add to the raw layer, set by Prepare
  std::int64_t record_seq_ = 0;  // its stored record (0: none), set by Prepare
  int chunks_ = 0;
  convert::PointCounts counts_;
  absl::Status answered_;
  std::string detail_;
  // Set, before the answer, by the strand task that waits for its delivery.
  std::atomic<bool> awaiting_delivery_{false};
  std::promise<absl::Status> delivered_;
};

}  // namespace

grpc::ServerReadReactor<grpc::ByteBuffer>* PlannerService::UploadPointCloud(grpc::CallbackServerContext* ctx,
                                                                            grpc::ByteBuffer* raw_resp) {
  return new UploadReactor(this, ctx, raw_resp);
}

grpc::ServerUnaryReactor* PlannerService::LoadOccupancy(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                        grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::LoadOccupancyRequest, v1::LoadOccupancyResponse>(
      *this, ctx, raw_req, raw_resp, "LoadOccupancy",
      [&service = *this](const v1::LoadOccupancyRequest& req, Session& session, SessionMaps& maps, Rng&, const StopCondition&,
         v1::LoadOccupancyResponse* resp) -> absl::Status {
        if (!maps.occupancy) {
          return absl::FailedPreconditionError(
              "session has no OCCUPANCY layer; create it with params.layers including OCCUPANCY");
        }
        const auto t0 = std::chrono::steady_clock::now();
        // Parsed in full before anything is replaced: a refused file leaves
        // the session's maps as they were.
        absl::StatusOr<OccupancyMap> loaded = OccupancyMap::FromBinary(req.octomap_bt());
        if (!loaded.ok()) {
          return absl::InvalidArgumentError(
              absl::StrCat(std::string(loaded.status().message()), "; the map is unchanged"));
        }
        const double parse_s = SecondsSince(t0);
        // Stored before it is applied: what is answered OK is durable.
        ALOFT_RETURN_IF_ERROR(
            service.Record(session, RecordKind::kOctomap, EncodeOctomap(req.octomap_bt())).status());
        ReplaceOccupancy(session.params(), *std::move(loaded), maps);
        maps.last_occupancy_s = parse_s;
        resp->set_occupied_leaf_count(maps.occupancy->OccupiedLeafCount());
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* PlannerService::QueryDistance(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                        grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::QueryDistanceRequest, v1::QueryDistanceResponse>(
      *this, ctx, raw_req, raw_resp, "QueryDistance",
      [](const v1::QueryDistanceRequest& req, Session& session, SessionMaps& maps, Rng&, const StopCondition&,
         v1::QueryDistanceResponse* resp) -> absl::Status {
        if (!maps.esdf) {
          return absl::FailedPreconditionError(
              "session has no ESDF layer; create it with params.layers including ESDF");
        }
        const double radius_m = session.params().robot_radius_m;
        for (int i = 0; i < req.points_m_size(); ++i) {
          const std::optional<DistanceSample> d = maps.esdf->Query(convert::FromProto(req.points_m(i)));
          if (!d) {
            return absl::InternalError(
                absl::StrFormat("points_m[%d] is inside the bounds but outside the ESDF grid", i));
          }
          // Robot-radius inflation is an offset on the one field.
          resp->add_distance_m(d->distance_m - radius_m);
          convert::ToProto(d->gradient, resp->add_gradient());
        }
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* PlannerService::GetMapInfo(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::GetMapInfoRequest, v1::GetMapInfoResponse>(
      *this, ctx, raw_req, raw_resp, "GetMapInfo",
      [](const v1::GetMapInfoRequest&, Session& session, SessionMaps& maps, Rng&, const StopCondition&,
         v1::GetMapInfoResponse* resp) {
        convert::AddLayerInfo(v1::MAP_LAYER_RAW_POINTS, maps.raw.size(), maps.raw.MemoryBytes(),
                     maps.last_upload_s, maps.raw.ContentBounds(), resp);
        resp->mutable_layers(0)->set_merge_offset_m(maps.raw.max_offset_m());
        if (maps.point_map) {
          convert::AddLayerInfo(v1::MAP_LAYER_POINT_CLOUD, maps.point_map->size(),
                       maps.point_map->MemoryBytes(), maps.last_point_map_s,
                       maps.point_map->ContentBounds(), resp);
        }
        if (maps.occupancy) {
          convert::AddLayerInfo(v1::MAP_LAYER_OCCUPANCY, maps.occupancy->LeafCount(),
                       maps.occupancy->MemoryBytes(), maps.last_occupancy_s,
                       maps.occupancy->ContentBounds(), resp);
        }
        if (maps.esdf) {
          // The grid covers the session bounds (rounded up to
          // whole voxels); its content is reported within them.
          convert::AddLayerInfo(v1::MAP_LAYER_ESDF, maps.esdf->ObstacleCount(), maps.esdf->MemoryBytes(),
                       maps.last_esdf_s, session.params().bounds, resp);
        }
        return absl::OkStatus();
      });
}

}  // namespace aloft::server
