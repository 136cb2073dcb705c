#include "server/session.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <new>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::server {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

SessionParams ValidParams() {
  SessionParams p;
  p.bounds = {Vec3(0, 0, 0), Vec3(10, 10, 3)};
  return p;
}

void WaitIdle(const Session& s) {
  for (int i = 0; i < 2000 && s.busy(); ++i) std::this_thread::sleep_for(1ms);
  ASSERT_FALSE(s.busy());
}

TEST(SessionParamsTest, ValidationNamesTheField) {
  EXPECT_TRUE(ValidateSessionParams(ValidParams(), SessionConfig{}).ok());
  auto p = ValidParams();
  p.bounds.max_m.x() = -1;
  EXPECT_THAT(ValidateSessionParams(p, SessionConfig{}).message(), HasSubstr("bounds are empty"));
  p = ValidParams();
  p.bounds.min_m.y() = std::nan("");
  EXPECT_THAT(ValidateSessionParams(p, SessionConfig{}).message(), HasSubstr("bounds.min_m"));
  p = ValidParams();
  p.resolution_m = 0.001;
  EXPECT_THAT(ValidateSessionParams(p, SessionConfig{}).message(), HasSubstr("resolution_m"));
  p = ValidParams();
  p.robot_radius_m = -0.1;
  EXPECT_THAT(ValidateSessionParams(p, SessionConfig{}).message(), HasSubstr("robot_radius_m"));
  p = ValidParams();
  p.limits.max_acceleration_mps2 = 0;
  EXPECT_THAT(ValidateSessionParams(p, SessionConfig{}).message(), HasSubstr("max_acceleration_mps2"));
}

TEST(SessionParamsTest, EsdfLayerIsSizedFromBoundsAndResolutionAndLimited) {
  auto p = ValidParams();  // 10 x 10 x 3 m
  p.layers = {Layer::kRawPoints, Layer::kPointCloud, Layer::kOccupancy, Layer::kEsdf};
  p.resolution_m = 0.1;
  EXPECT_EQ(GridDims(p), Index3(100, 100, 30));
  EXPECT_TRUE(ValidateSessionParams(p, SessionConfig{}).ok());
  SessionConfig small;
  small.max_esdf_voxels = 299'999;
  const absl::Status refused = ValidateSessionParams(p, small);
  EXPECT_EQ(refused.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(refused.message(), HasSubstr("300000 voxels"));
  auto maps = MakeSessionMaps(p);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_TRUE(maps->esdf.has_value());
  ASSERT_TRUE(maps->point_map.has_value());
  ASSERT_TRUE(maps->occupancy.has_value());
  EXPECT_DOUBLE_EQ(maps->occupancy->resolution_m(), 0.1);
  EXPECT_EQ(maps->esdf->voxel_count(), 300'000u);
  EXPECT_TRUE(maps->esdf->WindowBounds().min_m.isApprox(p.bounds.min_m));
  EXPECT_FALSE(MakeSessionMaps(ValidParams())->esdf.has_value());
}

TEST(SessionTest, TasksOfOneSessionRunOneAtATimeInOrder) {
  WorkerPool pool(4, 100);
  SessionManager manager(SessionConfig{}, 1);
  auto s = manager.Create(ValidParams());
  ASSERT_TRUE(s.ok());
  std::atomic<int> running{0}, max_running{0};
  std::vector<int> order;
  for (int i = 0; i < 12; ++i) {
    ASSERT_TRUE((*s)->Schedule(pool, 100, [&, i](SessionMaps&, Rng&) {
                   const int now = ++running;
                   max_running = std::max(max_running.load(), now);
                   std::this_thread::sleep_for(2ms);
                   order.push_back(i);  // safe: the strand serializes
                   --running;
                 }).ok());
  }
  WaitIdle(**s);
  EXPECT_EQ(max_running.load(), 1);
  ASSERT_EQ(order.size(), 12u);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(order[static_cast<std::size_t>(i)], i);
  EXPECT_EQ((*s)->requests_served(), 12u);
}

TEST(SessionTest, DifferentSessionsRunInParallel) {
  WorkerPool pool(2, 100);
  SessionManager manager(SessionConfig{}, 1);
  auto a = manager.Create(ValidParams());
  auto b = manager.Create(ValidParams());
  ASSERT_TRUE(a.ok() && b.ok());
  std::atomic<int> running{0}, max_running{0};
  const auto task = [&](SessionMaps&, Rng&) {
    const int now = ++running;
    max_running = std::max(max_running.load(), now);
    std::this_thread::sleep_for(50ms);
    --running;
  };
  ASSERT_TRUE((*a)->Schedule(pool, 10, task).ok());
  ASSERT_TRUE((*b)->Schedule(pool, 10, task).ok());
  WaitIdle(**a);
  WaitIdle(**b);
  EXPECT_EQ(max_running.load(), 2);
}

TEST(SessionTest, FullQueuesAreRefused) {
  WorkerPool pool(1, 100);
  SessionManager manager(SessionConfig{}, 1);
  auto s = manager.Create(ValidParams());
  ASSERT_TRUE(s.ok());
  std::atomic<bool> release{false};
  std::atomic<int> started{0};
  const auto blocker = [&](SessionMaps&, Rng&) {
    ++started;
    while (!release) std::this_thread::sleep_for(1ms);
  };
  const auto wait_started = [&](int n) {
    for (int i = 0; i < 2000 && started < n; ++i) std::this_thread::sleep_for(1ms);
    ASSERT_EQ(started.load(), n);
  };
  ASSERT_TRUE((*s)->Schedule(pool, 2, blocker).ok());  // running
  wait_started(1);
  ASSERT_TRUE((*s)->Schedule(pool, 2, blocker).ok());  // queued 1
  ASSERT_TRUE((*s)->Schedule(pool, 2, blocker).ok());  // queued 2
  const absl::Status full = (*s)->Schedule(pool, 2, blocker);
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(full.message(), HasSubstr("queued"));
  release = true;
  WaitIdle(**s);

  // A full pool refuses a new session's work too.
  WorkerPool tiny(1, 1);
  auto t1 = manager.Create(ValidParams());
  auto t2 = manager.Create(ValidParams());
  auto t3 = manager.Create(ValidParams());
  release = false;
  started = 0;
  ASSERT_TRUE((*t1)->Schedule(tiny, 4, blocker).ok());
  wait_started(1);
  ASSERT_TRUE((*t2)->Schedule(tiny, 4, blocker).ok());  // waits in the pool's one slot
  EXPECT_EQ((*t3)->Schedule(tiny, 4, blocker).code(), absl::StatusCode::kResourceExhausted);
  EXPECT_FALSE((*t3)->busy());
  release = true;
  WaitIdle(**t1);
  WaitIdle(**t2);
}

// A request that would not start before its deadline is refused at once,
// from its kind's average run time and the work ahead; an idle pool, or
// one with time enough, takes it.
TEST(SessionTest, RefusesWorkThatWouldNotStartBeforeItsDeadline) {
  SessionManager manager(SessionConfig{}, 3);
  WorkerPool pool(1, 16);
  auto a = manager.Create(ValidParams());
  auto b = manager.Create(ValidParams());
  ASSERT_TRUE(a.ok() && b.ok());
  const auto soon = [] { return Session::Clock::now() + 1ms; };
  // Nothing has run: no estimate, nothing refused.
  EXPECT_EQ(pool.JobEstimate("slow"), 0.0);
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE((*a)->Schedule(pool, 8, [](SessionMaps&, Rng&) { std::this_thread::sleep_for(30ms); }, soon(), "slow")
                    .ok());
    WaitIdle(**a);
  }
  ASSERT_TRUE((*a)->Schedule(pool, 8, [](SessionMaps&, Rng&) {}, soon(), "quick").ok());
  WaitIdle(**a);
  EXPECT_GE(pool.JobEstimate("slow"), 0.025);
  EXPECT_LT(pool.JobEstimate("quick"), 0.005);
  // Idle again: nothing ahead, so even a 1 ms budget is taken.
  std::atomic<bool> release{false};
  std::atomic<int> ran{0};
  const auto blocker = [&](SessionMaps&, Rng&) {
    ++ran;
    while (!release) std::this_thread::sleep_for(1ms);
  };
  ASSERT_TRUE((*a)->Schedule(pool, 8, blocker, soon(), "slow").ok());
  for (int i = 0; i < 2000 && ran == 0; ++i) std::this_thread::sleep_for(1ms);
  // Behind a's running "slow" task (about 30 ms left by its estimate): a
  // 1 ms budget is refused as DEADLINE_EXCEEDED, 10 s is not.
  const absl::Status late = (*a)->Schedule(pool, 8, blocker, soon(), "quick");
  EXPECT_EQ(late.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(late.message(), HasSubstr("past its deadline"));
  ASSERT_TRUE((*a)->Schedule(pool, 8, blocker, Session::Clock::now() + 10s, "slow").ok());
  // Another session waits for the shared worker behind a's queued "slow"
  // request: refused with 1 ms, admitted without a deadline.
  EXPECT_EQ((*b)->Schedule(pool, 8, blocker, soon(), "quick").code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_TRUE((*b)->Schedule(pool, 8, blocker).ok());
  EXPECT_EQ(pool.waiting(), 2u);  // refused requests reserved nothing
  release = true;
  WaitIdle(**a);
  WaitIdle(**b);
  EXPECT_EQ(ran.load(), 3);
  // Once a's long-running task has overrun its estimate, what it has left
  // counts as nothing: only queued work delays a request.
  release = false;
  ran = 0;
  ASSERT_TRUE((*a)->Schedule(pool, 8, blocker, soon(), "quick").ok());
  for (int i = 0; i < 2000 && ran == 0; ++i) std::this_thread::sleep_for(1ms);
  std::this_thread::sleep_for(10ms);
  EXPECT_TRUE((*a)->Schedule(pool, 8, blocker, soon(), "quick").ok());
  release = true;
  WaitIdle(**a);
}

TEST(SessionManagerTest, CreateGetListDeleteAndLimits) {
  SessionConfig config;
  config.max_sessions = 2;
  SessionManager manager(config, 3);
  auto a = manager.Create(ValidParams());
  auto b = manager.Create(ValidParams());
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE((*a)->id(), (*b)->id());
  EXPECT_EQ(manager.Create(ValidParams()).status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(manager.List().size(), 2u);
  EXPECT_EQ(manager.Get((*a)->id()).value()->id(), (*a)->id());
  EXPECT_TRUE(manager.Delete((*a)->id()).ok());
  const auto gone = manager.Get((*a)->id());
  EXPECT_EQ(gone.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(gone.status().message(), HasSubstr((*a)->id()));
  EXPECT_EQ(manager.Delete((*a)->id()).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(manager.Create(ValidParams()).status().code(), absl::StatusCode::kOk);
}

TEST(SessionManagerTest, IdleSessionsExpireButBusyOnesDoNot) {
  SessionConfig config;
  config.idle_ttl_s = 10;
  SessionManager manager(config, 3);
  WorkerPool pool(1, 10);
  auto idle = manager.Create(ValidParams());
  auto busy = manager.Create(ValidParams());
  std::atomic<bool> release{false};
  ASSERT_TRUE((*busy)->Schedule(pool, 4, [&](SessionMaps&, Rng&) {
                        while (!release) std::this_thread::sleep_for(1ms);
                      }).ok());
  const auto later = Session::Clock::now() + 11s;
  EXPECT_TRUE(manager.ExpireIdle(Session::Clock::now()).empty());
  const auto expired = manager.ExpireIdle(later);
  ASSERT_EQ(expired.size(), 1u);
  EXPECT_EQ(expired[0], (*idle)->id());
  EXPECT_TRUE(manager.Get((*busy)->id()).ok());
  release = true;
  WaitIdle(**busy);
  EXPECT_EQ(manager.ExpireIdle(later).size(), 1u);
}

TEST(SessionTest, WorkersRotateAmongSessionsOneRequestAtATime) {
  // One worker; session a floods ten requests, then b sends one. b runs
  // right after the request of a's that was running, not after all ten.
  WorkerPool pool(1, 100);
  SessionManager manager(SessionConfig{}, 1);
  auto a = manager.Create(ValidParams());
  auto b = manager.Create(ValidParams());
  ASSERT_TRUE(a.ok() && b.ok());
  std::mutex mu;
  std::vector<std::string> starts;
  const auto task = [&](const std::string& name) {
    return [&, name](SessionMaps&, Rng&) {
      {
        std::lock_guard<std::mutex> lock(mu);
        starts.push_back(name);
      }
      std::this_thread::sleep_for(10ms);
    };
  };
  for (int i = 0; i < 10; ++i) ASSERT_TRUE((*a)->Schedule(pool, 100, task("a" + std::to_string(i))).ok());
  for (int i = 0; i < 200; ++i) {
    {
      std::lock_guard<std::mutex> lock(mu);
      if (!starts.empty()) break;
    }
    std::this_thread::sleep_for(1ms);
  }
  ASSERT_TRUE((*b)->Schedule(pool, 100, task("b")).ok());
  WaitIdle(**a);
  WaitIdle(**b);
  ASSERT_EQ(starts.size(), 11u);
  EXPECT_EQ(starts[0], "a0");
  EXPECT_EQ(starts[1], "b") << "b waited behind more than one of a's requests";
}

TEST(SessionTest, QueueCapacityCountsWaitingRequestsServerWide) {
  // queue_capacity 2: two requests of one session waiting fill it, and a
  // third from another session is refused.
  WorkerPool pool(1, 2);
  SessionManager manager(SessionConfig{}, 1);
  auto a = manager.Create(ValidParams());
  auto b = manager.Create(ValidParams());
  std::atomic<bool> release{false};
  std::atomic<int> started{0};
  const auto blocker = [&](SessionMaps&, Rng&) {
    ++started;
    while (!release) std::this_thread::sleep_for(1ms);
  };
  ASSERT_TRUE((*a)->Schedule(pool, 8, blocker).ok());
  for (int i = 0; i < 2000 && started == 0; ++i) std::this_thread::sleep_for(1ms);
  ASSERT_TRUE((*a)->Schedule(pool, 8, blocker).ok());
  ASSERT_TRUE((*a)->Schedule(pool, 8, blocker).ok());
  EXPECT_EQ(pool.waiting(), 2u);
  const absl::Status full = (*b)->Schedule(pool, 8, blocker);
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(full.message(), HasSubstr("queue_capacity"));
  release = true;
  WaitIdle(**a);
  EXPECT_EQ(pool.waiting(), 0u);
  EXPECT_TRUE((*b)->Schedule(pool, 8, blocker).ok());
  WaitIdle(**b);
}

TEST(SessionTest, AThrowingTaskLeavesTheSessionUsable) {
  WorkerPool pool(1, 10);
  SessionManager manager(SessionConfig{}, 1);
  auto s = manager.Create(ValidParams());
  std::atomic<int> ran{0};
  ASSERT_TRUE((*s)->Schedule(pool, 4, [](SessionMaps&, Rng&) { throw std::bad_alloc(); }).ok());
  ASSERT_TRUE((*s)->Schedule(pool, 4, [&](SessionMaps&, Rng&) { ++ran; }).ok());
  WaitIdle(**s);
  EXPECT_EQ(ran.load(), 1);
  EXPECT_EQ((*s)->failed_tasks(), 1u);
  EXPECT_EQ((*s)->requests_served(), 2u);
  // And the pool survives a job that throws past everything.
  pool.Submit([] { throw std::runtime_error("escaped"); });
  ASSERT_TRUE((*s)->Schedule(pool, 4, [&](SessionMaps&, Rng&) { ++ran; }).ok());
  WaitIdle(**s);
  EXPECT_EQ(ran.load(), 2);
  EXPECT_EQ(pool.failed_jobs(), 1u);
}

TEST(SessionManagerTest, ASessionThatExpiresAfterItsLookupRefusesTheRequest) {
  // The window between SessionManager::Get and Session::Schedule: the
  // reaper expires the session there. The request must not run on the
  // orphan (an upload would be lost behind an OK).
  SessionConfig config;
  config.idle_ttl_s = 1;
  SessionManager manager(config, 3);
  WorkerPool pool(1, 10);
  auto created = manager.Create(ValidParams());
  ASSERT_TRUE(created.ok());
  auto found = manager.Get((*created)->id());
  ASSERT_TRUE(found.ok());
  ASSERT_EQ(manager.ExpireIdle(Session::Clock::now() + 2s).size(), 1u);
  bool ran = false;
  const absl::Status late = (*found)->Schedule(pool, 4, [&](SessionMaps&, Rng&) { ran = true; });
  EXPECT_EQ(late.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(late.message(), HasSubstr("expired"));
  // A deleted session refuses new work too.
  auto other = manager.Create(ValidParams());
  ASSERT_TRUE(manager.Delete((*other)->id()).ok());
  EXPECT_EQ((*other)->Schedule(pool, 4, [&](SessionMaps&, Rng&) { ran = true; }).code(),
            absl::StatusCode::kNotFound);
  EXPECT_FALSE(ran);
}

TEST(SessionManagerTest, SameSeedSameIds) {
  SessionManager a(SessionConfig{}, 42), b(SessionConfig{}, 42);
  EXPECT_EQ(a.Create(ValidParams()).value()->id(), b.Create(ValidParams()).value()->id());
}

}  // namespace
}  // namespace aloft::server
