#pragma once
/// @file team_queue.h
/// One callback queue for every fcmnet node object of a process (`~callbacks: team`, the default
/// in team_node). In team_node, which hosts the world and every robot's policy node in one
/// process, a message between two of them is handed over in-process (roscpp's intra-process link:
/// a shared pointer, no serialization); with every subscription on this queue, a whole control
/// step (observations -> n(n-1) channel hops -> actions) runs in one thread, one callback after
/// another, without a thread hand-off per hop. Callbacks are never nested inside roscpp's publish
/// (roscpp holds a subscription's lock while it queues a callback: running it there, as
/// InlineCallbackQueue does, would deadlock when a chain comes back to that subscription).
///
/// Who runs the queue: a thread of its own, unless a TeamQueueDriver exists; then the driver's
/// thread runs it (team_node's world, while it waits for a step's actions: the step then costs no
/// thread wake-up at all).

#include <ros/callback_queue.h>

namespace fcmnet::bridge {

/// The process's team queue. Its own thread starts on the first call (it stops at
/// ros::shutdown() and parks while a TeamQueueDriver exists).
ros::CallbackQueue* teamCallbackQueue();

/// While one exists, the team queue's own thread leaves the queue to the thread that calls run().
class TeamQueueDriver {
 public:
  TeamQueueDriver();
  ~TeamQueueDriver();
  TeamQueueDriver(const TeamQueueDriver&) = delete;
  TeamQueueDriver& operator=(const TeamQueueDriver&) = delete;
  /// Runs the team's callbacks until `done()` or `timeout` (wall time) has passed; `done` is
  /// checked before each batch.
  template <class Done>
  void run(Done done, ros::WallDuration timeout) {
    const ros::WallTime until = ros::WallTime::now() + timeout;
    while (!done()) {
      const ros::WallDuration left = until - ros::WallTime::now();
      if (left <= ros::WallDuration(0)) return;
      teamCallbackQueue()->callAvailable(std::min(left, ros::WallDuration(0.01)));
    }
  }
};

}  // namespace fcmnet::bridge
