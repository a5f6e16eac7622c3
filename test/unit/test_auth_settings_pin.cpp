// Security settings that fail closed across a restart (fcmnet/core/settings_pin.h): the first
// start records them; a later start with a weaker or changed value is refused, naming the
// setting and both values, unless overridden; a stronger value is taken; a damaged or foreign
// record is an error, never a fresh start.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "fcmnet/core/settings_pin.h"
#include "test_util.h"

using fcmnet::PinnedSetting;
using fcmnet::pinSettings;
using fcmnet::SettingsPinError;
using fcmnet::SettingStrength;

namespace {

class SettingsPin : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fcmnet::test::freshTempPath(
        std::string("pin_") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    path_ = (dir_ / "run" / "robot_2-policy.fcmnet_settings.json").string();
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  static std::vector<PinnedSetting> settings(const std::string& require_auth,
                                             const std::string& key_file,
                                             const std::string& topic = "",
                                             const std::string& pub = "") {
    return {{"require_auth", require_auth, SettingStrength::kTrueIsStronger},
            {"team_key_file", key_file, SettingStrength::kSetIsStronger},
            {"weights_topic", topic, SettingStrength::kUnsetIsStronger},
            {"weights_public_key", pub, SettingStrength::kSetIsStronger}};
  }
  /// The error pinSettings throws ("" when it does not).
  std::string refusal(const std::vector<PinnedSetting>& now) {
    try {
      pinSettings(path_, "policy 2", now, false, "OVERRIDE=1");
    } catch (const SettingsPinError& e) {
      return e.what();
    }
    return "";
  }

  std::filesystem::path dir_;
  std::string path_;
};

}  // namespace

TEST_F(SettingsPin, TheFirstStartRecordsAndTheSameSettingsPass) {
  const auto s = settings("true", "/etc/fcmnet/team.key");
  const fcmnet::PinOutcome first = pinSettings(path_, "policy 2", s, false, "OVERRIDE=1");
  EXPECT_TRUE(first.first);
  EXPECT_TRUE(first.changes.empty());
  struct stat st {};
  ASSERT_EQ(::stat(path_.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  const fcmnet::PinOutcome again = pinSettings(path_, "policy 2", s, false, "OVERRIDE=1");
  EXPECT_FALSE(again.first);
  EXPECT_TRUE(again.changes.empty());
}

TEST_F(SettingsPin, AWeakerSettingIsRefusedNamingItAndBothValues) {
  pinSettings(path_, "policy 2", settings("true", "/k", "", "/pub"), false, "OVERRIDE=1");
  const std::string e = refusal(settings("false", "/k", "", "/pub"));
  EXPECT_NE(e.find("~require_auth: 'true' when first started, 'false' now"), std::string::npos)
      << e;
  EXPECT_NE(e.find("OVERRIDE=1"), std::string::npos) << e;
  EXPECT_NE(e.find(path_), std::string::npos) << e;
  EXPECT_NE(refusal(settings("true", "", "", "/pub")).find("~team_key_file: '/k'"),
            std::string::npos);
  EXPECT_NE(refusal(settings("true", "/other.key", "", "/pub")).find("'/other.key' now"),
            std::string::npos);  // sideways: refused as well
  EXPECT_NE(refusal(settings("true", "/k", "fcmnet/weights", "/pub")).find("~weights_topic"),
            std::string::npos);
  EXPECT_NE(refusal(settings("true", "/k", "", "")).find("~weights_public_key: '/pub'"),
            std::string::npos);
  // Refused starts leave the record as it was.
  EXPECT_EQ(refusal(settings("true", "/k", "", "/pub")), "");
}

TEST_F(SettingsPin, AStrongerSettingIsTakenAndThenHolds) {
  pinSettings(path_, "policy 2", settings("false", "", "fcmnet/weights"), false, "OVERRIDE=1");
  const fcmnet::PinOutcome o =
      pinSettings(path_, "policy 2", settings("true", "/k", ""), false, "OVERRIDE=1");
  ASSERT_EQ(o.changes.size(), 3u);
  for (const auto& c : o.changes) EXPECT_TRUE(c.stronger) << c.name;
  // The record moved: going back is now a weakening.
  EXPECT_NE(refusal(settings("false", "/k", "")).find("~require_auth"), std::string::npos);
}

TEST_F(SettingsPin, TheOverrideAcceptsAndRecordsAChange) {
  pinSettings(path_, "policy 2", settings("true", "/k"), false, "OVERRIDE=1");
  const fcmnet::PinOutcome o =
      pinSettings(path_, "policy 2", settings("false", "/k"), true, "OVERRIDE=1");
  ASSERT_EQ(o.changes.size(), 1u);
  EXPECT_TRUE(o.changes[0].weaker);
  EXPECT_EQ(refusal(settings("false", "/k")), "");
}

TEST_F(SettingsPin, ADamagedOrWritableRecordIsAnErrorNotAFreshStart) {
  pinSettings(path_, "policy 2", settings("true", "/k"), false, "OVERRIDE=1");
  { std::ofstream(path_) << "{ not json"; }
  EXPECT_NE(refusal(settings("false", "/k")).find("does not parse"), std::string::npos);
  { std::ofstream(path_) << R"({"format": "something/else", "settings": {}})"; }
  EXPECT_NE(refusal(settings("false", "/k")).find("is not a fcmnet/settings/1"), std::string::npos);
  pinSettings(path_ + ".b", "policy 2", settings("true", "/k"), false, "OVERRIDE=1");
  ASSERT_EQ(::chmod((path_ + ".b").c_str(), 0666), 0);
  path_ += ".b";
  EXPECT_NE(refusal(settings("true", "/k")).find("group or others"), std::string::npos);
  std::filesystem::create_symlink(path_, path_ + ".link");
  path_ += ".link";
  EXPECT_NE(refusal(settings("true", "/k")).find("not a regular file"), std::string::npos);
}

TEST(SettingsRecordName, IsTheNodeNameAsRoslaunchNamesLogs) {
  EXPECT_EQ(fcmnet::settingsRecordName("/robot_2/policy", ".x"), "robot_2-policy.x");
  EXPECT_EQ(fcmnet::settingsRecordName("/world-/robot_1", ""), "world--robot_1");
  EXPECT_EQ(fcmnet::settingsRecordName("/a b/c", ""), "a-b-c");
}
