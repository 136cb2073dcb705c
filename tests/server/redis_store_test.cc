// The Redis session store against a real redis-server (Debian's, started
// here on a free port with appendfsync always), and two aloftd replicas
// sharing it: the replica that takes over restores a killed replica's
// session on its first call, with the same points and the same plan.
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>

#include "server/store/records.h"
#include "server/store/session_store.h"
#include "tests/server/aloftd_process.h"
#include "tests/server/contract_fixture.h"

namespace aloft {
namespace {

using testing_process::FreeLoopbackPort;
using testing_process::Spawn;
using testing_process::WaitForListener;

class RedisStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (access("/usr/bin/redis-server", X_OK) != 0) GTEST_SKIP() << "redis-server is not installed";
    dir_ = testing_process::MakeTempDir("redis");
    port_ = FreeLoopbackPort();
    redis_ = Spawn({"/usr/bin/redis-server", "--port", std::to_string(port_), "--bind", "127.0.0.1", "--dir", dir_,
                    "--save", "", "--appendonly", "yes", "--appendfsync", "always", "--loglevel", "warning"});
    ASSERT_TRUE(WaitForListener(port_)) << "redis-server did not start";
    address_ = "127.0.0.1:" + std::to_string(port_);
  }
  void TearDown() override {
    for (pid_t pid : {aloftd_[0], aloftd_[1], redis_}) {
      if (pid > 0) {
        kill(pid, SIGKILL);
        waitpid(pid, nullptr, 0);
      }
    }
    testing_process::RemoveTempDir(dir_);
  }

  std::unique_ptr<server::SessionStore> Open(const std::string& instance) {
    auto store = server::OpenRedisStore(address_, "test", instance);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? *std::move(store) : nullptr;
  }

  std::string dir_, address_;
  int port_ = 0;
  pid_t redis_ = 0;
  pid_t aloftd_[2] = {0, 0};
};

TEST_F(RedisStoreTest, RecordsInOrderAndOnlyTheOwnerExpires) {
  auto a = Open("replica-a"), b = Open("replica-b");
  ASSERT_TRUE(a && b);
  EXPECT_TRUE(a->shared());
  ASSERT_TRUE(a->PutSession({"s-1", "acme", "params-bytes", 12.5, {}}).ok());
  std::vector<std::int64_t> seqs;
  for (int i = 0; i < 12; ++i) {  // seq 10 sorts after 9: numbers, not strings
    auto seq = a->Append("s-1", server::RecordKind::kPoints, "payload " + std::to_string(i));
    ASSERT_TRUE(seq.ok()) << seq.status();
    seqs.push_back(*seq);
  }
  ASSERT_TRUE(a->Remove("s-1", seqs[3]).ok());
  EXPECT_EQ(a->Append("s-missing", server::RecordKind::kPoints, "x").status().code(), absl::StatusCode::kNotFound);

  auto loaded = b->Load("s-1");  // b claims it
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_TRUE(loaded->has_value());
  const server::StoredSession& s = **loaded;
  EXPECT_EQ(s.tenant, "acme");
  EXPECT_EQ(s.params, "params-bytes");
  EXPECT_DOUBLE_EQ(s.created_unix_s, 12.5);
  ASSERT_EQ(s.records.size(), 11u);
  for (std::size_t i = 1; i < s.records.size(); ++i) EXPECT_LT(s.records[i - 1].seq, s.records[i].seq);
  EXPECT_EQ(s.records.back().payload, "payload 11");

  ASSERT_TRUE(b->Compact("s-1", seqs[10]).ok());
  auto compacted = a->Load("s-1");  // a claims it back
  ASSERT_TRUE(compacted.ok() && compacted->has_value());
  EXPECT_EQ((*compacted)->records.size(), 2u);

  ASSERT_TRUE(b->Expire("s-1").ok());  // b is no longer the owner: a stale copy's expiry
  EXPECT_TRUE(a->Load("s-1")->has_value());
  ASSERT_TRUE(a->Expire("s-1").ok());
  EXPECT_FALSE(b->Load("s-1")->has_value());
  auto all = a->LoadAll();
  ASSERT_TRUE(all.ok());
  EXPECT_TRUE(all->empty());
}

TEST_F(RedisStoreTest, AReplicaRestoresAKilledReplicasSession) {
  int ports[2] = {0, 0};
  for (int i = 0; i < 2; ++i) {
    const auto [pid, port] = testing_process::StartAloftd(
        ALOFTD_PATH, dir_ + "/port" + std::to_string(i),
        {"--store.redis_address=" + address_, "--store.redis_prefix=fleet", "--seed=" + std::to_string(7 + i)});
    ASSERT_GT(port, 0);
    aloftd_[i] = pid;
    ports[i] = port;
  }
  client::Client first = client::Client::Connect("127.0.0.1:" + std::to_string(ports[0]));
  client::Client second = client::Client::Connect("127.0.0.1:" + std::to_string(ports[1]));
  const std::string id = ForestSession(first, 23);
  auto plan = first.PlanTrajectory(LaneRequest(id, v1::FMM_BEZIER));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->envelope().outcome(), v1::SUCCESS);
  const auto before = first.GetSession(id);
  ASSERT_TRUE(before.ok());
  auto listed = second.ListSessions();  // the second holds none in memory
  ASSERT_TRUE(listed.ok());
  EXPECT_TRUE(listed->empty());

  kill(aloftd_[0], SIGKILL);
  waitpid(aloftd_[0], nullptr, 0);
  aloftd_[0] = 0;
  const auto after = second.GetSession(id);  // restored on this first call
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_EQ(after->point_count(), before->point_count());
  EXPECT_DOUBLE_EQ(after->created_unix_s(), before->created_unix_s());
  auto replanned = second.PlanTrajectory(LaneRequest(id, v1::FMM_BEZIER));
  ASSERT_TRUE(replanned.ok()) << replanned.status();
  EXPECT_EQ(replanned->envelope().outcome(), v1::SUCCESS);
  EXPECT_TRUE(replanned->envelope().verification().passed());  // on the restored map
  EXPECT_EQ(replanned->trajectory().SerializeAsString(), plan->trajectory().SerializeAsString());
  // An unknown id is still NOT_FOUND, and deletion reaches the store.
  EXPECT_EQ(second.GetSession("s-00000000deadbeef").status().code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(second.DeleteSession(id).ok());
  auto store = Open("inspector");
  ASSERT_TRUE(store);
  auto gone = store->LoadAll();
  ASSERT_TRUE(gone.ok());
  EXPECT_TRUE(gone->empty());
}

}  // namespace
}  // namespace aloft
