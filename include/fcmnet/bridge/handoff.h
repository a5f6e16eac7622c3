#pragma once
/// @file handoff.h
/// Handing a message from roscpp's receiving thread to a callback queue with a bounded share per
/// sender, instead of roscpp's one queue per subscription (which, when full, silently drops its
/// oldest message, whoever sent it: a flood of one topic then costs its legitimate publisher
/// messages that no counter shows). A subscription on an InlineCallbackQueue runs a short gate
/// (authenticate, drop replays, take a unit of the sender's share) in the receiving thread and
/// posts the accepted message to the real queue with postCallback(); the message's handler gives
/// the unit back. A sender whose share is full loses its own new messages (counted by the caller),
/// never another sender's. The policy node's ~callbacks spinner / team (docs/security.md).

#include <ros/callback_queue_interface.h>

#include <boost/make_shared.hpp>

#include <cstddef>
#include <functional>
#include <map>
#include <mutex>
#include <string>

namespace fcmnet::bridge {

/// Per-sender shares of a hand-off: at most `per_sender` messages of one sender (a caller id)
/// outstanding; past `max_senders` distinct senders with messages outstanding, the others share
/// one share. The expected senders (reserve()) always have a share of their own.
class HandoffShares {
 public:
  explicit HandoffShares(size_t per_sender, size_t max_senders = 64)
      : per_sender_(per_sender), max_senders_(max_senders) {}
  /// `sender` always gets a share of its own (the team's peers).
  void reserve(const std::string& sender) {
    std::lock_guard<std::mutex> lock(mutex_);
    reserved_.emplace(sender, 0);
  }
  /// Takes a unit of `sender`'s share; false (nothing taken) when it is full. Returns the key to
  /// give back (the sender, or the shared key).
  bool take(const std::string& sender, std::string* key) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = reserved_.find(sender);
    if (it == reserved_.end()) {
      it = out_.find(sender);
      if (it == out_.end())
        it = out_.emplace(out_.size() >= max_senders_ ? std::string(kShared) : sender, 0).first;
    }
    if (it->second >= per_sender_) return false;
    ++it->second;
    *key = it->first;
    return true;
  }
  /// Gives back a unit taken for `key`.
  void give(const std::string& key) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto r = reserved_.find(key);
    if (r != reserved_.end()) {
      if (r->second > 0) --r->second;
      return;
    }
    auto it = out_.find(key);
    if (it == out_.end()) return;
    if (it->second > 0) --it->second;
    if (it->second == 0 && key != kShared) out_.erase(it);
  }
  size_t outstanding(const std::string& sender) const {
    std::lock_guard<std::mutex> lock(mutex_);
    auto r = reserved_.find(sender);
    if (r != reserved_.end()) return r->second;
    auto it = out_.find(sender);
    return it == out_.end() ? 0 : it->second;
  }

 private:
  static constexpr const char* kShared = "*";  // not a valid ROS node name
  mutable std::mutex mutex_;
  std::map<std::string, size_t> reserved_, out_;
  size_t per_sender_, max_senders_;
};

/// A callback that runs a function once.
class FunctionCallback : public ros::CallbackInterface {
 public:
  explicit FunctionCallback(std::function<void()> f) : f_(std::move(f)) {}
  CallResult call() override {
    f_();
    return Success;
  }

 private:
  std::function<void()> f_;
};

/// Queues `f` on `queue` under `owner_id` (queue->removeByID(owner_id) drops those not yet run).
inline void postCallback(ros::CallbackQueueInterface* queue, std::function<void()> f,
                         uint64_t owner_id) {
  queue->addCallback(boost::make_shared<FunctionCallback>(std::move(f)), owner_id);
}

}  // namespace fcmnet::bridge
