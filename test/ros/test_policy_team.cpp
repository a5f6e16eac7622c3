// rostest node for a team of policy nodes: distributed == centralized. The recorder and replayer
// and the node's private parameters: policy_team_replayer.h; the bag and the killed robot:
// test_policy_team_recovery.cpp (one binary, test/ros/CMakeLists.txt).
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <cmath>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "policy_team_replayer.h"

namespace {

using fcmnet::test::waitFor;
using fcmnet::test::policy_team::g_replayer;
using fcmnet::test::policy_team::Replayer;

TEST(PolicyTeam, DistributedEqualsCentralized) {
  Replayer& r = *g_replayer;
  const std::string fresh = r.startFreshEpisode();
  ASSERT_EQ(fresh, "");
  const bool ok = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        return r.compared_ >= r.p_.min_steps;
      },
      r.p_.timeout_s);
  std::lock_guard<std::mutex> lock(r.mutex_);
  ASSERT_TRUE(ok) << "only " << r.compared_ << " of " << r.p_.min_steps << " steps replayed in "
                  << r.p_.timeout_s << " s";
  EXPECT_EQ(r.action_mismatches_, 0) << "actions differ from the centralized model";
  EXPECT_LE(r.max_rel_err_, r.p_.logit_rel_tol)
      << "logits differ from the centralized model, first at " << r.first_bad_;
  EXPECT_EQ(r.bad_reports_, 0) << "reports with wrong predecessors, statuses or sizes";
  if (r.p_.model.binarizer == fcmnet::Binarizer::kStochastic) {
    EXPECT_TRUE(r.model_.config().stochasticBits());
    EXPECT_GT(r.sign_differs_, r.compared_ / 2) << "sampled bits barely differ from the sign";
  }
  RecordProperty("steps_compared", r.compared_);
  RecordProperty("max_rel_err", std::to_string(r.max_rel_err_));
  std::printf("compared %d steps, max relative logit error %.3g, %d messages received, %d lost\n",
              r.compared_, r.max_rel_err_, r.received_total_, r.lost_total_);
  if (r.p_.expect_lost == "none") {
    EXPECT_EQ(r.lost_total_, 0) << "messages were lost in a team without loss";
  } else if (r.p_.expect_lost == "some") {
    EXPECT_GT(r.lost_total_, 0) << "loss injection lost nothing";
    EXPECT_GT(r.received_total_, 0);
  } else if (r.p_.expect_lost == "from_robot") {  // ("any": no check)
    EXPECT_EQ(r.received_from_drop_robot_, 0) << "a message of the dropping robot arrived";
    EXPECT_GT(r.lost_from_drop_robot_, 0);
    EXPECT_EQ(r.lost_total_, r.lost_from_drop_robot_) << "other robots' messages were lost too";
  }
  // The team acted every step within the world's deadline.
  ASSERT_TRUE(r.stats_ != nullptr);
  for (size_t i = 0; i < r.stats_->missed_actions.size(); ++i)
    EXPECT_EQ(r.stats_->missed_actions[i], 0u) << "robot " << i << " missed a step's deadline";
  if (r.p_.max_rate_hz > 0) {
    // The world kept to its cap. One-sided, so a loaded machine cannot fail it: the steps since
    // the first statistics this node received, against the wall time since then, with 0.1 s worth
    // of slack for that first message arriving late (uncapped, a 3-robot team makes ~1000 steps a
    // second, a one-process one ~7000).
    const double elapsed = (ros::WallTime::now() - r.first_stats_wall_).toSec();
    const double steps = double(r.stats_->total_steps - r.first_stats_->total_steps);
    std::printf("world: %.0f steps in %.2f s (%.0f per second; cap %.0f)\n", steps, elapsed,
                steps / elapsed, r.p_.max_rate_hz);
    EXPECT_LE(steps, r.p_.max_rate_hz * (elapsed + 0.1)) << "the world outran ~max_rate_hz";
  }
}

TEST(PolicyTeam, DropsMalformedAndSpoofedMessages) {
  Replayer& r = *g_replayer;
  if (!r.p_.inject_bad) GTEST_SKIP() << "~inject_bad is off in this launch";
  ros::NodeHandle nh;
  ros::Publisher pub = nh.advertise<fcmnet::ChannelMessage>("robot_1/fcmnet/inbox", 100);
  // Robot 1, and with ~record_bag this node's own recorder (linked in-process at once: counting
  // it alone, the messages could go out before robot 1 is linked).
  const uint32_t links = r.p_.record_bag.empty() ? 1 : 2;
  ASSERT_TRUE(waitFor([&] { return pub.getNumSubscribers() >= links; }, r.p_.timeout_s));
  fcmnet::PolicyStep::ConstPtr before;
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        before = r.last_step_[1];
        return before != nullptr;
      },
      r.p_.timeout_s));
  const int H = r.H_;
  const int compared_before = r.compared_;
  // Robot 1 is second on channel 2 (fixed order, n >= 3): its predecessor there is robot 0.
  auto base = [&] {
    fcmnet::ChannelMessage m;
    m.episode = before->episode;
    m.step = before->step + 1;
    m.channel = 2;
    m.sender = 0;
    m.receiver = 1;
    m.position = 1;
    m.h.assign(H, 0.5f);
    m.c.assign(H, -0.5f);
    return m;
  };
  std::vector<fcmnet::ChannelMessage> malformed;
  auto m = base();
  m.h.pop_back();  // wrong size
  malformed.push_back(m);
  m = base();
  m.c[3] = std::nanf("");  // NaN
  malformed.push_back(m);
  m = base();
  m.h[0] = INFINITY;  // Inf
  malformed.push_back(m);
  m = base();
  m.channel = 40;  // unknown channel
  malformed.push_back(m);
  m = base();
  m.receiver = 2;  // not for robot 1
  malformed.push_back(m);
  m = base();
  m.sender = 3;  // not robot 1's predecessor on channel 2
  malformed.push_back(m);
  const int spoofed = 5;  // well-formed, claims to be robot 0, published by this test node
  for (const auto& bad : malformed) pub.publish(bad);
  for (int s = 0; s < spoofed; ++s) {
    auto ok = base();
    ok.step = before->step + 1 + (s % 2);
    pub.publish(ok);
  }
  fcmnet::PolicyStep::ConstPtr after;
  const bool counted = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        after = r.last_step_[1];
        return after->dropped_malformed >= before->dropped_malformed + malformed.size() &&
               after->dropped_spoofed >= before->dropped_spoofed + spoofed;
      },
      r.p_.timeout_s);
  ASSERT_TRUE(counted) << "malformed " << after->dropped_malformed - before->dropped_malformed
                       << " of " << malformed.size() << ", spoofed "
                       << after->dropped_spoofed - before->dropped_spoofed << " of " << spoofed;
  EXPECT_EQ(after->dropped_malformed - before->dropped_malformed, malformed.size());
  EXPECT_EQ(after->dropped_spoofed - before->dropped_spoofed, static_cast<uint64_t>(spoofed));
  // The robot's decisions are unchanged: the team keeps matching the centralized model.
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        return r.compared_ >= compared_before + 50;
      },
      r.p_.timeout_s));
  std::lock_guard<std::mutex> lock(r.mutex_);
  EXPECT_EQ(r.action_mismatches_, 0);
  EXPECT_LE(r.max_rel_err_, 1e-5);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_policy_team");
  ros::AsyncSpinner spinner(2);
  spinner.start();
  int rc = 0;
  {
    Replayer replayer(fcmnet::test::policy_team::readParams());
    g_replayer = &replayer;
    rc = RUN_ALL_TESTS();
    spinner.stop();
    g_replayer = nullptr;
  }
  ros::shutdown();
  return rc;
}
