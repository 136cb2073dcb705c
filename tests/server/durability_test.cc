// Restart recovery, by fault injection on the aloftd binary: SIGKILL
// between calls, during an upload stream, during uploads at random
// moments, and during planning; then a restart on the same SQLite file.
// Every acknowledged session is back with its id, tenant, point count and
// plans; an upload that was not acknowledged is fully there or absent; the
// file passes PRAGMA integrity_check; expiry and deletion delete the
// stored copy.
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>

#include <atomic>
#include <random>

#include "server/store/records.h"
#include "server/store/session_store.h"
#include "tests/server/aloftd_process.h"
#include "tests/server/contract_fixture.h"

namespace aloft {
namespace {

using testing_process::RunCommand;

class DurabilityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing_process::MakeTempDir("durability");
    db_ = dir_ + "/sessions.db";
  }
  void TearDown() override {
    Kill(SIGKILL);
    testing_process::RemoveTempDir(dir_);
  }

  // aloftd on the test's store; `extra` flags appended.
  void Start(std::vector<std::string> extra = {}) {
    extra.push_back("--store.sqlite_path=" + db_);
    const auto [pid, port] = testing_process::StartAloftd(ALOFTD_PATH, dir_ + "/port", extra);
    ASSERT_GT(port, 0) << "aloftd did not start";
    pid_ = pid;
    address_ = "127.0.0.1:" + std::to_string(port);
    client::ClientOptions options;
    options.timeout = std::chrono::seconds(30);
    client_ = std::make_unique<client::Client>(client::Client::Connect(address_, options));
    stub_ = v1::Planner::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
  }
  void Kill(int signal) {
    if (pid_ <= 0) return;
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = 0;
  }

  std::string IntegrityCheck() const {
    int code = 0;
    const std::string out = RunCommand("sqlite3 " + db_ + " 'PRAGMA integrity_check'", &code);
    return code == 0 ? out : "sqlite3 failed: " + out;
  }

  std::uint64_t Points(const std::string& id) {
    auto info = client_->GetSession(id);
    EXPECT_TRUE(info.ok()) << id << ": " << info.status();
    return info.ok() ? info->point_count() : 0;
  }

  // n points 0.1 m apart in rows of 100 from row `first_row` (none merged
  // at 0.2 m resolution: the raw layer keeps points 0.05 m apart).
  static std::vector<Point3f> Rows(int first_row, int n) {
    std::vector<Point3f> out;
    for (int i = 0; i < n; ++i) {
      const int row = first_row + i / 100;
      out.emplace_back(0.05f + 0.1f * static_cast<float>(i % 100), 0.05f + 0.1f * static_cast<float>(row % 190),
                       0.5f + 0.2f * static_cast<float>(row / 190));
    }
    return out;
  }

  std::string dir_, db_, address_;
  pid_t pid_ = 0;
  std::unique_ptr<client::Client> client_;
  std::unique_ptr<v1::Planner::Stub> stub_;
};

TEST_F(DurabilityTest, KilledBetweenCallsEverySessionComesBackAndPlansTheSame) {
  Start();
  const std::string forest = ForestSession(*client_, 21);
  auto plan = client_->PlanTrajectory(LaneRequest(forest, v1::FMM_BEZIER));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->envelope().outcome(), v1::SUCCESS) << plan->envelope().reason();
  auto other = client_->CreateSession(BaseParams());
  ASSERT_TRUE(other.ok());
  ASSERT_TRUE(client_->UploadPoints(other->session_id(), Rows(0, 500)).ok());
  auto deleted = client_->CreateSession(BaseParams());
  ASSERT_TRUE(deleted.ok());
  ASSERT_TRUE(client_->DeleteSession(deleted->session_id()).ok());
  const std::uint64_t forest_points = Points(forest);
  const auto before = client_->GetSession(forest);
  ASSERT_TRUE(before.ok());

  Kill(SIGKILL);
  EXPECT_EQ(IntegrityCheck(), "ok\n");
  Start();
  auto list = client_->ListSessions();
  ASSERT_TRUE(list.ok()) << list.status();
  ASSERT_EQ(list->size(), 2u);  // the deleted one stays deleted
  EXPECT_EQ(Points(forest), forest_points);
  EXPECT_EQ(Points(other->session_id()), 500u);
  const auto after = client_->GetSession(forest);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->params().DebugString(), before->params().DebugString());
  EXPECT_DOUBLE_EQ(after->created_unix_s(), before->created_unix_s());
  auto replanned = client_->PlanTrajectory(LaneRequest(forest, v1::FMM_BEZIER));
  ASSERT_TRUE(replanned.ok()) << replanned.status();
  EXPECT_EQ(replanned->envelope().outcome(), v1::SUCCESS);
  EXPECT_TRUE(replanned->envelope().verification().passed());
  // The same map, the same deterministic planner: the same trajectory.
  EXPECT_EQ(replanned->trajectory().SerializeAsString(), plan->trajectory().SerializeAsString());
}

// A stream killed before its half-close was never acknowledged: absent.
TEST_F(DurabilityTest, KilledDuringAnUploadStreamTheUploadIsAbsent) {
  Start();
  auto info = client_->CreateSession(BaseParams());
  ASSERT_TRUE(info.ok());
  const std::string id = info->session_id();
  ASSERT_TRUE(client_->UploadPoints(id, Rows(0, 1000)).ok());
  {
    grpc::ClientContext ctx;
    v1::UploadPointCloudResponse resp;
    auto writer = stub_->UploadPointCloud(&ctx, &resp);
    for (const auto& chunk : client::UploadChunks(id, Rows(10, 5000), {}, 12 * 500)) ASSERT_TRUE(writer->Write(chunk));
    Kill(SIGKILL);  // before WritesDone
  }
  EXPECT_EQ(IntegrityCheck(), "ok\n");
  Start();
  EXPECT_EQ(Points(id), 1000u);
}

// Uploads back to back, killed at a random moment (seeded): after the
// restart the session holds every acknowledged upload, and at most the one
// in flight besides, whole.
TEST_F(DurabilityTest, KilledAtRandomDuringUploadsEachIsWholeOrAbsent) {
  std::mt19937 rng(20261222);
  for (int trial = 0; trial < 3; ++trial) {
    if (trial > 0) SetUp();  // a fresh store each time
    Start();
    auto info = client_->CreateSession(BaseParams());
    ASSERT_TRUE(info.ok());
    const std::string id = info->session_id();
    constexpr int kBatch = 2000;
    std::atomic<int> acknowledged{0};
    std::thread uploader([&] {
      client::ClientOptions options;
      options.timeout = std::chrono::seconds(5);
      client::Client c = client::Client::Connect(address_, options);
      for (int i = 0; i < 40; ++i) {
        if (!c.UploadPoints(id, Rows(20 * i, kBatch)).ok()) return;
        ++acknowledged;
      }
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(50, 400)(rng)));
    Kill(SIGKILL);
    uploader.join();
    EXPECT_EQ(IntegrityCheck(), "ok\n");
    Start();
    const std::uint64_t points = Points(id);
    EXPECT_EQ(points % kBatch, 0u) << "a partial upload: " << points;
    EXPECT_GE(points, static_cast<std::uint64_t>(acknowledged) * kBatch) << "an acknowledged upload was lost";
    EXPECT_LE(points, static_cast<std::uint64_t>(acknowledged + 1) * kBatch);
    Kill(SIGKILL);
    TearDown();
  }
}

TEST_F(DurabilityTest, KilledDuringPlanningTheSessionIsIntact) {
  Start();
  const std::string forest = ForestSession(*client_, 22);
  const std::uint64_t points = Points(forest);
  {
    LongJob job(*stub_, *client_, forest, "", /*server_killed=*/true);  // a re-timing of seconds on the strand
    Kill(SIGKILL);
  }
  EXPECT_EQ(IntegrityCheck(), "ok\n");
  Start();
  EXPECT_EQ(Points(forest), points);
  auto plan = client_->PlanTrajectory(LaneRequest(forest, v1::FMM_BEZIER));
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->envelope().outcome(), v1::SUCCESS);
  EXPECT_TRUE(plan->envelope().verification().passed());
}

TEST_F(DurabilityTest, ReplacingUploadsCompactTheLogAndIdleExpiryDeletesTheStoredCopy) {
  Start({"--sessions.idle_ttl_s=1"});
  auto kept = client_->CreateSession(BaseParams());
  ASSERT_TRUE(kept.ok());
  const std::string id = kept->session_id();
  ASSERT_TRUE(client_->UploadPoints(id, Rows(0, 300)).ok());
  client::UploadOptions replace;
  replace.replace = true;
  ASSERT_TRUE(client_->UploadPoints(id, Rows(50, 200), replace).ok());
  EXPECT_EQ(Points(id), 200u);
  int code = 0;
  EXPECT_EQ(RunCommand("sqlite3 " + db_ + " 'SELECT count(*) FROM records'", &code), "1\n");  // compacted
  Kill(SIGKILL);
  Start({"--sessions.idle_ttl_s=1"});
  EXPECT_EQ(Points(id), 200u);
  // Idle past its TTL: expired, and its stored copy with it.
  for (int i = 0; i < 60 && client_->GetSession(id).ok(); ++i) std::this_thread::sleep_for(100ms);
  EXPECT_EQ(client_->GetSession(id).status().code(), absl::StatusCode::kNotFound);
  Kill(SIGKILL);
  Start();
  auto list = client_->ListSessions();
  ASSERT_TRUE(list.ok());
  EXPECT_TRUE(list->empty());
  EXPECT_EQ(RunCommand("sqlite3 " + db_ + " 'SELECT count(*) FROM records'", &code), "0\n");
}

// A taught corridor and its repeat trajectory come back, so a repeat
// flight goes on after a restart; a Teach stream killed midway keeps the
// chunks it had sent.
TEST_F(DurabilityTest, TaughtCorridorsAndRepeatTrajectoriesSurviveARestart) {
  Start();
  const std::string id = ForestSession(*client_, 24);
  std::vector<Vec3> lane;
  for (double x = 1.0; x <= 19.0 + 1e-9; x += 0.05) lane.push_back(Vec3(x, 10, 1.5));
  auto taught = client_->Teach(id, lane, 50);
  ASSERT_TRUE(taught.ok()) << taught.status();
  v1::PlanRepeatRequest repeat;
  repeat.set_session_id(id);
  convert::ToProto(lane.front(), repeat.mutable_start()->mutable_position_m());
  auto planned = client_->PlanRepeat(repeat);
  ASSERT_TRUE(planned.ok()) << planned.status();
  ASSERT_EQ(planned->envelope().outcome(), v1::SUCCESS) << planned->envelope().reason();

  Kill(SIGKILL);
  Start();
  v1::FindCorridorRequest corridor;
  corridor.set_session_id(id);
  corridor.set_method(v1::POLYTOPES);  // no endpoints: the taught corridor
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  v1::FindCorridorResponse found;
  ASSERT_TRUE(stub_->FindCorridor(&ctx, corridor, &found).ok());
  EXPECT_EQ(found.corridor().SerializeAsString(), taught->corridor().SerializeAsString());
  v1::ReplanRequest replan;  // the repeat flight's window, from the stored trajectory
  replan.set_session_id(id);
  replan.set_planner(v1::TEACH_REPEAT);
  convert::ToProto(lane.front(), replan.mutable_current()->mutable_position_m());
  replan.set_repeat_time_s(0.0);
  grpc::ClientContext replan_ctx;
  replan_ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  v1::ReplanResponse window;
  const grpc::Status replanned = stub_->Replan(&replan_ctx, replan, &window);
  ASSERT_TRUE(replanned.ok()) << replanned.error_message();
  EXPECT_EQ(window.envelope().outcome(), v1::SUCCESS) << window.envelope().reason();
  EXPECT_TRUE(window.envelope().verification().passed());  // the window of the restored repeat trajectory

  // A new stream that dies after two chunks: those two are taught, and the
  // old repeat trajectory is gone, after the restart as before it.
  {
    grpc::ClientContext teach_ctx;
    v1::TeachResponse resp;
    auto writer = stub_->Teach(&teach_ctx, &resp);
    for (int c = 0; c < 2; ++c) {
      v1::TeachChunk chunk;
      chunk.set_session_id(id);
      for (int i = 50 * c; i < 50 * (c + 1); ++i) convert::ToProto(lane[i], chunk.add_poses()->mutable_position_m());
      ASSERT_TRUE(writer->Write(chunk));
    }
    // Both taught on the strand: the taught corridor (a task behind
    // them) counts their poses.
    for (int i = 0; i < 200; ++i) {
      grpc::ClientContext poll_ctx;
      poll_ctx.set_deadline(std::chrono::system_clock::now() + 30s);
      v1::FindCorridorResponse now;
      if (stub_->FindCorridor(&poll_ctx, corridor, &now).ok() &&
          now.envelope().reason().find("taught by 100 poses") != std::string::npos) {
        break;
      }
      std::this_thread::sleep_for(50ms);
    }
    Kill(SIGKILL);
  }
  Start();
  grpc::ClientContext again_ctx;
  again_ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  v1::FindCorridorResponse partial;
  ASSERT_TRUE(stub_->FindCorridor(&again_ctx, corridor, &partial).ok());
  EXPECT_THAT(partial.envelope().reason(), HasSubstr("taught by 100 poses"));
  grpc::ClientContext gone_ctx;
  gone_ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  EXPECT_EQ(stub_->Replan(&gone_ctx, replan, &window).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

// Receding-horizon missions are continued after a restart: Replan plans
// from the vehicle toward the stored mission's goal (without it: no
// mission, FAILED_PRECONDITION), and a Navigate stream flies on without
// goal_m. Only the last mission is kept in the log.
TEST_F(DurabilityTest, MissionsSurviveARestartAndOnlyTheLastIsStored) {
  Start();
  const std::string id = ForestSession(*client_, 25);
  auto planned = client_->PlanTrajectory(LaneRequest(id, v1::GRADIENT));
  ASSERT_TRUE(planned.ok()) << planned.status();
  ASSERT_EQ(planned->envelope().outcome(), v1::SUCCESS) << planned->envelope().reason();
  v1::ReplanRequest replan;
  replan.set_session_id(id);
  replan.set_planner(v1::GRADIENT);
  convert::ToProto(Vec3(3, 10, 1.5), replan.mutable_current()->mutable_position_m());
  const auto call_replan = [&](v1::ReplanResponse* out) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 30s);
    return stub_->Replan(&ctx, replan, out);
  };
  v1::ReplanResponse before;
  ASSERT_TRUE(call_replan(&before).ok());
  ASSERT_EQ(before.envelope().outcome(), v1::SUCCESS) << before.envelope().reason();

  Kill(SIGKILL);
  Start();
  v1::ReplanResponse after;
  const grpc::Status replanned = call_replan(&after);
  ASSERT_TRUE(replanned.ok()) << replanned.error_message();
  ASSERT_EQ(after.envelope().outcome(), v1::SUCCESS) << after.envelope().reason();
  EXPECT_TRUE(after.envelope().verification().passed());
  // The same global path from the same state: the same local target and,
  // the local planner being deterministic, the same trajectory.
  EXPECT_EQ(after.local_target_m().SerializeAsString(), before.local_target_m().SerializeAsString());
  EXPECT_EQ(after.trajectory().SerializeAsString(), before.trajectory().SerializeAsString());

  // A Navigate mission replaces it; a stream after the restart carries no goal.
  const auto navigate_step = [&](bool with_goal, v1::NavigateResponse* out) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 30s);
    auto stream = stub_->Navigate(&ctx);
    v1::NavigateRequest step;
    step.set_session_id(id);
    step.set_stamp_s(1.0);
    convert::ToProto(Vec3(2, 10, 1.5), step.mutable_odometry()->mutable_position_m());
    if (with_goal) convert::ToProto(Vec3(17, 10, 1.5), step.mutable_goal_m());
    const bool written = stream->Write(step);
    const bool read = written && stream->Read(out);
    stream->WritesDone();
    const grpc::Status status = stream->Finish();
    return read ? status : grpc::Status(grpc::StatusCode::UNKNOWN, "no answer: " + status.error_message());
  };
  v1::NavigateResponse flown;
  ASSERT_TRUE(navigate_step(true, &flown).ok());
  ASSERT_EQ(flown.envelope().outcome(), v1::SUCCESS) << flown.envelope().reason();
  Kill(SIGKILL);
  int code = 0;
  EXPECT_EQ(RunCommand("sqlite3 " + db_ + " 'SELECT count(*) FROM records WHERE kind = 5'", &code), "1\n");
  EXPECT_EQ(code, 0);
  Start();
  v1::NavigateResponse resumed;
  const grpc::Status resumed_status = navigate_step(false, &resumed);
  ASSERT_TRUE(resumed_status.ok()) << resumed_status.error_message();
  EXPECT_EQ(resumed.decision(), v1::FIRST_PLAN);
  ASSERT_EQ(resumed.envelope().outcome(), v1::SUCCESS) << resumed.envelope().reason();
  EXPECT_EQ(resumed.local_target_m().SerializeAsString(), flown.local_target_m().SerializeAsString());
}

// The stored records' decoders take damaged bytes without a crash.
TEST(StoredRecordsTest, RoundTripAndDamage) {
  const std::vector<Point3f> points = {Point3f(1, 2, 3), Point3f(-4.5f, 0, 1e-3f)};
  const std::string payload = server::EncodePointBatch(points, Vec3(1, 1, 2), true);
  auto decoded = server::DecodePointBatch(payload);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->points, points);
  ASSERT_TRUE(decoded->sensor_origin_m.has_value());
  EXPECT_EQ(*decoded->sensor_origin_m, Vec3(1, 1, 2));
  EXPECT_TRUE(decoded->replace);
  for (std::size_t cut = 0; cut < payload.size(); ++cut) {
    EXPECT_FALSE(server::DecodePointBatch(payload.substr(0, cut)).ok()) << cut;
  }
  std::string huge = server::EncodePointBatch({}, std::nullopt, false);
  huge[2] = '\xff';  // claims a vast size from a few bytes
  huge[9] = '\x7f';
  EXPECT_EQ(server::DecodePointBatch(huge).status().code(), absl::StatusCode::kDataLoss);
  auto bt = server::DecodeOctomap(server::EncodeOctomap("octomap bytes"));
  ASSERT_TRUE(bt.ok());
  EXPECT_EQ(*bt, "octomap bytes");
  v1::PlanTrajectoryRequest spec = LaneRequest("", v1::POINT_CLOUD_RRT);
  convert::ToProto(Vec3(4, 5, 6), spec.add_waypoints_m());
  const std::string mission = server::EncodeMission(server::MissionSource::kNavigate, spec);
  auto back = server::DecodeMission(mission);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->source, server::MissionSource::kNavigate);
  EXPECT_EQ(back->spec.SerializeAsString(), spec.SerializeAsString());
  for (const std::size_t at : {std::size_t{0}, std::size_t{1}}) {
    std::string damaged = mission;
    damaged[at] = '\x07';  // an unknown version, an unknown source
    EXPECT_EQ(server::DecodeMission(damaged).status().code(), absl::StatusCode::kDataLoss) << at;
  }
  EXPECT_EQ(server::DecodeMission(mission.substr(0, mission.size() - 3)).status().code(), absl::StatusCode::kDataLoss);
}

}  // namespace
}  // namespace aloft
