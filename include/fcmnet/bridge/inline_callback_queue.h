#pragma once
/// @file inline_callback_queue.h
/// A callback queue that runs each callback at once, in the thread that queues it. Given to a
/// subscription, its callbacks run in roscpp's poll thread, which read the message, instead of
/// being handed to a spinner thread: one thread hand-off less per message. Measured on this
/// machine (bench/ros_pingpong --inline): one TCPROS hop 62 -> 37 us, CPU per message 64 -> 40 us.
/// Callbacks must then be short and must not block (the policy node's are: one LSTM cell and a
/// publish, under its mutex).

#include <ros/callback_queue_interface.h>

#include <thread>

namespace fcmnet::bridge {

class InlineCallbackQueue : public ros::CallbackQueueInterface {
 public:
  void addCallback(const ros::CallbackInterfacePtr& callback, uint64_t /*owner_id*/) override {
    while (callback->call() == ros::CallbackInterface::TryAgain) std::this_thread::yield();
  }
  void removeByID(uint64_t /*owner_id*/) override {}
};

}  // namespace fcmnet::bridge
