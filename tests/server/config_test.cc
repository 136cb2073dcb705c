#include "server/config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::server {
namespace {

using ::testing::HasSubstr;

TEST(ConfigTest, DefaultsAreValid) {
  const auto c = ParseConfig("", {});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->listen_address, "127.0.0.1:50051");
  EXPECT_EQ(c->max_receive_message_bytes, 64LL << 20);
  EXPECT_GT(c->sessions.idle_ttl_s, 0);
}

TEST(ConfigTest, YamlThenOverrides) {
  const auto c = ParseConfig(
      "worker_threads: 4\nsessions:\n  idle_ttl_s: 30\n  max_points: 1000\nlog_level: debug\n",
      {"sessions.idle_ttl_s=45", "listen_address=0.0.0.0:7000"});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->worker_threads, 4);
  EXPECT_DOUBLE_EQ(c->sessions.idle_ttl_s, 45);  // the flag wins over the file
  EXPECT_EQ(c->sessions.max_points, 1000);
  EXPECT_EQ(c->log_level, "debug");
  EXPECT_EQ(c->listen_address, "0.0.0.0:7000");
}

TEST(ConfigTest, UnknownKeysAreRefusedByName) {
  auto c = ParseConfig("worker_thread: 3\n", {});
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(c.status().message(), HasSubstr("unknown config key 'worker_thread'"));
  c = ParseConfig("sessions:\n  ttl: 3\n", {});
  EXPECT_THAT(c.status().message(), HasSubstr("'sessions.ttl'"));
  c = ParseConfig("", {"nope=1"});
  EXPECT_THAT(c.status().message(), HasSubstr("'nope'"));
}

TEST(ConfigTest, OutOfRangeAndMistypedValuesNameTheKey) {
  auto c = ParseConfig("worker_threads: 0\n", {});
  EXPECT_THAT(c.status().message(), HasSubstr("'worker_threads'"));
  EXPECT_THAT(c.status().message(), HasSubstr("out of range"));
  c = ParseConfig("", {"sessions.idle_ttl_s=-5"});
  EXPECT_THAT(c.status().message(), HasSubstr("'sessions.idle_ttl_s'"));
  c = ParseConfig("", {"shutdown_grace_s=nan"});
  EXPECT_THAT(c.status().message(), HasSubstr("'shutdown_grace_s'"));
  c = ParseConfig("queue_capacity: lots\n", {});
  EXPECT_THAT(c.status().message(), HasSubstr("not an integer"));
  c = ParseConfig("log_level: loud\n", {});
  EXPECT_THAT(c.status().message(), HasSubstr("not one of"));
  c = ParseConfig("", {"worker_threads"});
  EXPECT_THAT(c.status().message(), HasSubstr("key=value"));
}

TEST(ConfigTest, MalformedYamlIsRefused) {
  EXPECT_EQ(ParseConfig("worker_threads: [1, 2\n", {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(ParseConfig("- a\n- b\n", {}).status().message(), HasSubstr("mapping"));
  EXPECT_THAT(ParseConfig("sessions: [1]\n", {}).status().message(), HasSubstr("lists"));
}

TEST(ConfigTest, MissingFileIsNotFound) {
  EXPECT_EQ(LoadConfig("/nonexistent/aloftd.yaml", {}).status().code(), absl::StatusCode::kNotFound);
}

TEST(ConfigTest, HelpListsEveryKey) {
  const std::string help = ConfigHelp();
  for (const char* key : {"listen_address", "worker_threads", "queue_capacity",
                          "max_receive_message_bytes", "shutdown_grace_s", "log_level", "port_file",
                          "sessions.max_sessions", "sessions.idle_ttl_s", "sessions.max_points",
                          "sessions.max_queued_requests"}) {
    EXPECT_THAT(help, HasSubstr(std::string("--") + key + "=")) << key;
  }
}

}  // namespace
}  // namespace aloft::server

namespace aloft::server {
namespace {

TEST(ConfigTest, ShippedContainerConfigsAreValid) {
  for (const char* path : {ALOFT_SOURCE_DIR "/deploy/aloftd.yaml", ALOFT_SOURCE_DIR "/deploy/k8s/aloftd-config.yaml"}) {
    const auto c = LoadConfig(path, {});
    ASSERT_TRUE(c.ok()) << path << ": " << c.status();
    EXPECT_EQ(c->listen_address, "0.0.0.0:50051") << path;
    // Prometheus scrapes the replicas there (deploy/prometheus.yml, the pods' annotations).
    EXPECT_EQ(c->metrics_address, "0.0.0.0:9464") << path;
    EXPECT_EQ(c->worker_threads, 2) << path;
    EXPECT_EQ(c->seed, 0u) << path;  // replicas draw their own: session ids never collide
  }
}

}  // namespace
}  // namespace aloft::server
