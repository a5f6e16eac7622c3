// rostest node: roscpp's double intra-process link, and the lock that prevents it
// (bridge/topic_setup.h). For each of many topics, one thread advertises it while another
// subscribes to it, released together. Under topicSetupMutex() every subscription ends with
// exactly one link to the one publication of its topic, and each message arrives once.
//
// Without the lock (FCMNET_TOPIC_SETUP_UNLOCKED=1 in the environment, for showing that the test
// can fail) roscpp links some of the subscriptions twice.
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <atomic>
#include <condition_variable>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "fcmnet/Action.h"
#include "fcmnet/bridge/topic_setup.h"

#include "ros_test_util.h"

namespace {

/// Both threads wait here, then run at once.
class Gate {
 public:
  void open() {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = true;
    cv_.notify_all();
  }
  void wait() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return open_; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool open_ = false;
};

TEST(TopicSetup, ConcurrentAdvertiseAndSubscribeLinkOnce) {
  const bool locked = std::getenv("FCMNET_TOPIC_SETUP_UNLOCKED") == nullptr;
  ros::NodeHandle nh;
  const int topics = 40;
  std::vector<ros::Publisher> pubs(topics);
  std::vector<ros::Subscriber> subs(topics);
  std::vector<std::atomic<int>> got(topics);
  for (auto& g : got) g = 0;
  for (int k = 0; k < topics; ++k) {
    const std::string topic = "topic_setup_race/t" + std::to_string(k);
    Gate gate;
    std::thread advertiser([&] {
      gate.wait();
      std::unique_lock<std::mutex> lock(fcmnet::bridge::topicSetupMutex(), std::defer_lock);
      if (locked) lock.lock();
      pubs[k] = nh.advertise<fcmnet::Action>(topic, 10);
    });
    std::thread subscriber([&] {
      gate.wait();
      std::unique_lock<std::mutex> lock(fcmnet::bridge::topicSetupMutex(), std::defer_lock);
      if (locked) lock.lock();
      boost::function<void(const fcmnet::Action::ConstPtr&)> cb =
          [&got, k](const fcmnet::Action::ConstPtr&) { ++got[k]; };
      subs[k] = nh.subscribe<fcmnet::Action>(topic, 10, cb);
    });
    gate.open();
    advertiser.join();
    subscriber.join();
  }
  int doubled = 0;
  for (int k = 0; k < topics; ++k) {
    ASSERT_TRUE(pubs[k] && subs[k]) << k;
    doubled += subs[k].getNumPublishers() > 1;
    EXPECT_EQ(subs[k].getNumPublishers(), 1u) << "topic " << k << ": links to its publication";
  }
  // One message on each topic arrives once.
  for (int k = 0; k < topics; ++k) pubs[k].publish(fcmnet::Action());
  ros::AsyncSpinner spinner(1);
  spinner.start();
  ASSERT_TRUE(fcmnet::test::waitFor(
      [&] {
        for (int k = 0; k < topics; ++k)
          if (got[k] == 0) return false;
        return true;
      },
      10.0));
  ros::Duration(0.3).sleep();  // a second copy would be here by now
  for (int k = 0; k < topics; ++k) EXPECT_EQ(got[k].load(), 1) << "topic " << k;
  std::printf("topic_setup: %s, %d of %d subscriptions linked twice\n",
              locked ? "locked" : "UNLOCKED", doubled, topics);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_topic_setup");
  const int rc = RUN_ALL_TESTS();
  ros::shutdown();
  return rc;
}
