// Load scenarios: the shipped files parse, and bad ones are refused by name.
#include "load_tests/scenario.h"

#include <filesystem>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::load {
namespace {

using ::testing::HasSubstr;

TEST(ScenarioTest, ShippedScenariosParse) {
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(std::string(ALOFT_SOURCE_DIR) + "/load_tests/scenarios")) {
    if (entry.path().extension() != ".yaml") continue;
    ++files;
    absl::StatusOr<Scenario> s = LoadScenario(entry.path().string(), {});
    ASSERT_TRUE(s.ok()) << entry.path() << ": " << s.status();
    EXPECT_EQ(s->name, entry.path().stem().string());
  }
  EXPECT_GE(files, 4);
  absl::StatusOr<Scenario> mix = LoadScenario(std::string(ALOFT_SOURCE_DIR) + "/load_tests/scenarios/plan-mix.yaml", {});
  ASSERT_TRUE(mix.ok());
  EXPECT_GT(mix->mix[static_cast<int>(CallKind::kFmmBezier)], 0.0);
  EXPECT_EQ(mix->mix[static_cast<int>(CallKind::kGetSession)], 0.0);
}

TEST(ScenarioTest, OverridesApplyAfterTheFile) {
  absl::StatusOr<Scenario> s =
      ParseScenario("name: x\nload:\n  rate_per_s: 5\nmix:\n  get_session: 1\n", {"load.rate_per_s=40", "load.mode=closed"});
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->load.rate_per_s, 40.0);
  EXPECT_EQ(s->load.mode, "closed");
}

TEST(ScenarioTest, RefusesBadScenariosByName) {
  const auto error = [](const std::string& yaml, const std::vector<std::string>& overrides = {}) {
    absl::StatusOr<Scenario> s = ParseScenario(yaml, overrides);
    return s.ok() ? std::string("accepted") : std::string(s.status().message());
  };
  EXPECT_THAT(error("mix:\n  get_session: 1\nload:\n  rate: 5\n"), HasSubstr("unknown config key 'load.rate'"));
  EXPECT_THAT(error("mix:\n  get_session: 1\nload:\n  mode: burst\n"), HasSubstr("load.mode"));
  EXPECT_THAT(error("mix:\n  get_session: -1\n"), HasSubstr("mix.get_session"));
  EXPECT_THAT(error("name: nothing\n"), HasSubstr("no positive share"));
  EXPECT_THAT(error("mix:\n  get_session: 1\n", {"sessions.bounds_max_m=1,1,nan"}), HasSubstr("sessions.bounds_max_m"));
  EXPECT_THAT(error("mix:\n  get_session: 1\n", {"sessions.bounds_min_m=0,30,0"}), HasSubstr("below"));
  EXPECT_THAT(error("mix: [1, 2]\n"), HasSubstr("lists are not accepted"));
  // Navigate streams need no mix.
  EXPECT_EQ(error("load:\n  mode: streams\n"), "accepted");
}

TEST(ScenarioTest, HelpNamesEveryKey) {
  const std::string help = ScenarioHelp();
  for (const char* key : {"load.mode", "load.rate_per_s", "sessions.layers", "mix.fmm_bezier", "mix.session_churn",
                          "navigate.vehicles", "sweep.factor"}) {
    EXPECT_THAT(help, HasSubstr(key));
  }
}

}  // namespace
}  // namespace aloft::load
