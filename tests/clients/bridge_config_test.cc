#include "clients/bridge/config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::bridge {
namespace {

using ::testing::HasSubstr;

TEST(BridgeConfigTest, YamlAndOverridesBecomeTheBridgesOptions) {
  const auto c = ParseBridgeConfig(
      "server_address: 10.0.0.2:50051\nplanner: point_cloud_rrt\ngoal_m: 17,5,1.5\n"
      "session:\n  bounds_max_m: 20,10,4\n  resolution_m: 0.2\nlink:\n  answer_timeout_s: 1.5\n",
      {"lockstep=true", "filter.depth_stride=2"});
  ASSERT_TRUE(c.ok()) << c.status();
  const BridgeOptions b = ToBridgeOptions(*c);
  EXPECT_EQ(b.server_address, "10.0.0.2:50051");
  EXPECT_EQ(b.planner, v1::POINT_CLOUD_RRT);
  EXPECT_EQ(b.goal_m, Vec3(17, 5, 1.5));
  EXPECT_EQ(b.session.bounds().max_m().y(), 10.0);
  EXPECT_EQ(b.filter.leaf_m, 0.2) << "the leaf is the session resolution unless set";
  EXPECT_EQ(b.depth_stride, 2);
  EXPECT_EQ(b.answer_timeout_s, 1.5);
  ASSERT_EQ(b.session.layers_size(), 2);  // raw points and the ESDF for the ch. 5 planner
  EXPECT_TRUE(Validate(b).ok());
  EXPECT_TRUE(ToNodeOptions(*c).lockstep);
}

TEST(BridgeConfigTest, BadKeysAndValuesAreRefusedByName) {
  EXPECT_THAT(ParseBridgeConfig("plannner: gradient\n", {}).status().message(), HasSubstr("unknown config key 'plannner'"));
  EXPECT_THAT(ParseBridgeConfig("", {"goal_m=1,2"}).status().message(), HasSubstr("is not x,y,z"));
  EXPECT_THAT(ParseBridgeConfig("", {"planner=fmm"}).status().message(), HasSubstr("not one of"));
  // A repeat flight flies a taught session: without one the options are refused.
  auto repeat = ParseBridgeConfig("", {"planner=teach_repeat", "session.existing_id=s-1"});
  ASSERT_TRUE(repeat.ok()) << repeat.status();
  const BridgeOptions r = ToBridgeOptions(*repeat);
  EXPECT_EQ(r.planner, v1::TEACH_REPEAT);
  EXPECT_EQ(r.existing_session_id, "s-1");
  EXPECT_TRUE(Validate(r).ok());
  EXPECT_FALSE(Validate(ToBridgeOptions(*ParseBridgeConfig("", {"planner=teach_repeat"}))).ok());
  EXPECT_THAT(ParseBridgeConfig("", {"setpoint_rate_hz=1"}).status().message(), HasSubstr("out of range"));
  EXPECT_THAT(ParseBridgeConfig("", {"lockstep=yes"}).status().message(), HasSubstr("true or false"));
  EXPECT_THAT(BridgeConfigHelp(), HasSubstr("--trajectory.brake_acceleration_mps2=VALUE"));
}

}  // namespace
}  // namespace aloft::bridge
