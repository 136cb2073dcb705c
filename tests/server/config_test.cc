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
      {"sessions.idle_ttl_s=45", "listen_address=0.0.0.0:7000", "plaintext=any"});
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

namespace aloft::server {
namespace {

TEST(ConfigTest, LoopbackAddresses) {
  for (const char* a : {"127.0.0.1:50051", "127.1.2.3:0", "localhost:1", "[::1]:50051", "unix:/tmp/aloftd.sock"}) {
    EXPECT_TRUE(IsLoopbackAddress(a)) << a;
  }
  for (const char* a : {"0.0.0.0:50051", "[::]:50051", "10.0.0.7:50051", "128.0.0.1:1", "127.0.0:1", "127.0.0.256:1",
                        "example.com:443", "127.0.0.1.example.com:1"}) {
    EXPECT_FALSE(IsLoopbackAddress(a)) << a;
  }
}

TEST(ConfigTest, PlaintextOnlyOnLoopbackUnlessAllowed) {
  EXPECT_TRUE(ParseConfig("", {}).ok());  // the default: plaintext on 127.0.0.1
  const auto remote = ParseConfig("listen_address: 0.0.0.0:50051\n", {});
  ASSERT_FALSE(remote.ok());
  EXPECT_NE(remote.status().message().find("not a loopback address"), std::string::npos) << remote.status();
  EXPECT_TRUE(ParseConfig("listen_address: 0.0.0.0:50051\nplaintext: any\n", {}).ok());
  EXPECT_FALSE(ParseConfig("plaintext: never\n", {}).ok());  // and no TLS
  EXPECT_TRUE(ParseConfig("plaintext: never\ntls:\n  cert_file: c.pem\n  key_file: k.pem\n", {}).ok());
  EXPECT_TRUE(ParseConfig("listen_address: 0.0.0.0:1\ntls:\n  cert_file: c.pem\n  key_file: k.pem\n", {}).ok());
  EXPECT_FALSE(ParseConfig("tls:\n  cert_file: c.pem\n", {}).ok());  // a key too
  EXPECT_FALSE(ParseConfig("tls:\n  client_ca_file: ca.pem\n", {}).ok());  // mutual TLS needs TLS
  EXPECT_FALSE(ParseConfig("plaintext: sometimes\n", {}).ok());
}

}  // namespace
}  // namespace aloft::server
