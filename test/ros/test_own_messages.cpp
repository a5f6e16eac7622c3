// rostest node: team_node's lazy tags (bridge/own_messages.h, docs/security.md "Messages a
// process published itself"). publishTaggedWhenSerialized must tag a message exactly when roscpp
// serializes it, before any reader has it: a subscriber of the same type in this process gets the
// published object itself, untagged; a subscriber that reads bytes (here a
// topic_tools::ShapeShifter, as rosbag and rostopic read them; a process elsewhere reads the same
// bytes) and a latched topic's late joiner get it tagged, with a tag that verifies.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <topic_tools/shape_shifter.h>

#include <atomic>
#include <mutex>
#include <vector>

#include "fcmnet/Action.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/own_messages.h"

#include "ros_test_util.h"

namespace {

using fcmnet::bridge::publishTaggedWhenSerialized;
using fcmnet::test::waitFor;

const fcmnet::TeamKey& key() {
  static const fcmnet::TeamKey k = fcmnet::randomTeamKey();
  return k;
}

boost::shared_ptr<fcmnet::Action> action(uint32_t step) {
  auto a = boost::make_shared<fcmnet::Action>();
  a->episode = 3;
  a->step = step;
  a->robot = 1;
  a->action = 2;
  a->logits = {0.5f, -1.0f, 0.25f, 2.0f, 0.0f};
  a->weights_version = 7;
  return a;
}

/// What the subscribers of one topic got.
struct Inbox {
  std::mutex mutex;
  std::vector<fcmnet::Action::ConstPtr> typed;  ///< same-type subscriber: the objects
  std::vector<fcmnet::Action> bytes;            ///< ShapeShifter subscriber: deserialized
  size_t typedCount() {
    std::lock_guard<std::mutex> lock(mutex);
    return typed.size();
  }
  size_t bytesCount() {
    std::lock_guard<std::mutex> lock(mutex);
    return bytes.size();
  }
};

ros::Subscriber subscribeTyped(ros::NodeHandle& nh, const std::string& topic, Inbox& in) {
  boost::function<void(const fcmnet::Action::ConstPtr&)> cb = [&in](const auto& m) {
    std::lock_guard<std::mutex> lock(in.mutex);
    in.typed.push_back(m);
  };
  return nh.subscribe<fcmnet::Action>(topic, 10, cb);
}

ros::Subscriber subscribeBytes(ros::NodeHandle& nh, const std::string& topic, Inbox& in) {
  boost::function<void(const topic_tools::ShapeShifter::ConstPtr&)> cb = [&in](const auto& m) {
    const auto a = m->template instantiate<fcmnet::Action>();
    std::lock_guard<std::mutex> lock(in.mutex);
    in.bytes.push_back(*a);
  };
  return nh.subscribe<topic_tools::ShapeShifter>(topic, 10, cb);
}

/// Publishes `a` lazily tagged under the test key; returns how often the tag ran.
int publishCountingTags(const ros::Publisher& pub, const boost::shared_ptr<fcmnet::Action>& a) {
  auto tags = std::make_shared<std::atomic<int>>(0);
  publishTaggedWhenSerialized(pub, a, [tags](fcmnet::Action& m) {
    ++*tags;
    fcmnet::bridge::tagAction(key(), m);
  });
  return tags->load();
}

TEST(OwnMessages, SameTypeReaderInProcessGetsTheObjectUntagged) {
  ros::NodeHandle nh;
  Inbox in;
  ros::Publisher pub = nh.advertise<fcmnet::Action>("own_typed", 10);
  ros::Subscriber sub = subscribeTyped(nh, "own_typed", in);
  ASSERT_TRUE(waitFor([&] { return pub.getNumSubscribers() == 1; }, 10.0));
  const auto a = action(1);
  EXPECT_EQ(publishCountingTags(pub, a), 0);
  ASSERT_TRUE(waitFor([&] { return in.typedCount() == 1; }, 10.0));
  EXPECT_EQ(in.typed[0].get(), a.get());  // the object itself: roscpp's nocopy path
  EXPECT_TRUE(in.typed[0]->mac.empty());
}

TEST(OwnMessages, ReaderOfBytesGetsATaggedCopyAndTheObjectIsTaggedFirst) {
  ros::NodeHandle nh;
  Inbox in;
  ros::Publisher pub = nh.advertise<fcmnet::Action>("own_bytes", 10);
  ros::Subscriber typed = subscribeTyped(nh, "own_bytes", in);
  ros::Subscriber bytes = subscribeBytes(nh, "own_bytes", in);
  // One subscription in this process for both (one intra-process link, callbacks of two types).
  ASSERT_TRUE(waitFor([&] { return pub.getNumSubscribers() == 1; }, 10.0));
  for (uint32_t step = 1; step <= 3; ++step) {
    const auto a = action(step);
    EXPECT_EQ(publishCountingTags(pub, a), 1) << "step " << step;
  }
  ASSERT_TRUE(waitFor([&] { return in.typedCount() == 3 && in.bytesCount() == 3; }, 10.0));
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(in.bytes[i].step, i + 1);
    EXPECT_TRUE(fcmnet::bridge::verifyAction(key(), in.bytes[i])) << "message " << i;
    // The same-type reader was handed the object after the tag was written.
    EXPECT_EQ(in.typed[i]->mac, in.bytes[i].mac) << "message " << i;
  }
  // A forged tag (another key) does not verify: the check above can fail.
  fcmnet::Action forged = in.bytes[0];
  fcmnet::bridge::tagAction(fcmnet::randomTeamKey(), forged);
  EXPECT_FALSE(fcmnet::bridge::verifyAction(key(), forged));
}

TEST(OwnMessages, LatchedTopicIsTaggedForLateJoiners) {
  ros::NodeHandle nh;
  ros::Publisher pub = nh.advertise<fcmnet::Action>("own_latched", 1, /*latch=*/true);
  EXPECT_EQ(publishCountingTags(pub, action(5)), 1);
  Inbox in;
  ros::Subscriber bytes = subscribeBytes(nh, "own_latched", in);
  ASSERT_TRUE(waitFor([&] { return in.bytesCount() == 1; }, 10.0));
  EXPECT_EQ(in.bytes[0].step, 5u);
  EXPECT_TRUE(fcmnet::bridge::verifyAction(key(), in.bytes[0]));
}

TEST(OwnMessages, NoReaderNoTag) {
  ros::NodeHandle nh;
  ros::Publisher pub = nh.advertise<fcmnet::Action>("own_unread", 10);
  EXPECT_EQ(publishCountingTags(pub, action(1)), 0);
  ros::Publisher invalid;  // as Publisher::publish, an invalid publisher publishes nothing
  EXPECT_EQ(publishCountingTags(invalid, action(1)), 0);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_own_messages");
  ros::AsyncSpinner spinner(1);
  spinner.start();
  const int rc = RUN_ALL_TESTS();
  ros::shutdown();
  return rc;
}
