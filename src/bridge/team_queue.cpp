#include "fcmnet/bridge/team_queue.h"

#include <ros/ros.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>

namespace fcmnet::bridge {

namespace {
/// Wakes the team thread out of its wait on the queue (the queue has no other way).
class NoOp : public ros::CallbackInterface {
 public:
  CallResult call() override { return Success; }
};

class TeamQueue {
 public:
  TeamQueue() : thread_([this] { spin(); }) {}
  ~TeamQueue() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    queue_.disable();
    if (thread_.joinable()) thread_.join();
  }
  ros::CallbackQueue* queue() { return &queue_; }
  void claim() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++drivers_;
    }
    queue_.addCallback(boost::make_shared<NoOp>());
  }
  void release() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      --drivers_;
    }
    cv_.notify_all();
  }

 private:
  void spin() {
    while (ros::ok()) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait_for(lock, std::chrono::milliseconds(100), [&] { return stop_ || drivers_ == 0; });
        if (stop_) return;
        if (drivers_ > 0) continue;
      }
      queue_.callAvailable(ros::WallDuration(0.1));
    }
  }
  ros::CallbackQueue queue_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  int drivers_ = 0;
  std::thread thread_;  // last: starts once the rest exists
};

TeamQueue& team() {
  static TeamQueue t;
  return t;
}
}  // namespace

ros::CallbackQueue* teamCallbackQueue() {
  return team().queue();
}

TeamQueueDriver::TeamQueueDriver() {
  team().claim();
}

TeamQueueDriver::~TeamQueueDriver() {
  team().release();
}

}  // namespace fcmnet::bridge
