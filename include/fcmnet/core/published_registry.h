#pragma once
/// @file published_registry.h
/// The messages a process has published itself, recognised by their address (docs/security.md,
/// "Messages a process published itself"). In one process (team_node) roscpp hands a subscriber
/// the very object the publisher published; anything that came over a socket was deserialized
/// into a fresh object. The registry keeps each registered object alive (so its address cannot be
/// taken by any other object while it is registered) in a bounded FIFO, with a set of
/// (address, type) for lookup: an object is recognised only while it is registered, and only as
/// the type it was registered as. ROS-free: the bridge registers roscpp's messages
/// (bridge/own_messages.h).

#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <set>
#include <typeindex>
#include <typeinfo>
#include <utility>

namespace fcmnet {

class PublishedRegistry {
 public:
  /// At most `capacity` objects registered (> 0); the oldest goes first.
  explicit PublishedRegistry(size_t capacity) : capacity_(capacity == 0 ? 1 : capacity) {}

  /// Registers `obj` (held until `capacity` later registrations have pushed it out). `obj` must
  /// not change after this: a subscriber that recognises it trusts its content.
  template <class T>
  void add(std::shared_ptr<const T> obj) {
    if (!obj) return;
    const Key key{static_cast<const void*>(obj.get()), std::type_index(typeid(T))};
    std::lock_guard<std::mutex> lock(mutex_);
    if (!keys_.insert(key).second) return;  // already registered (published twice)
    fifo_.emplace_back(key, std::shared_ptr<const void>(std::move(obj)));
    while (fifo_.size() > capacity_) {
      keys_.erase(fifo_.front().first);
      fifo_.pop_front();  // may free the object: after its key is gone
    }
  }

  /// Whether `obj` is a registered object of type T (not a copy, not another type at its address).
  template <class T>
  bool contains(const T* obj) const {
    if (!obj) return false;
    const Key key{static_cast<const void*>(obj), std::type_index(typeid(T))};
    std::lock_guard<std::mutex> lock(mutex_);
    return keys_.count(key) != 0;
  }

  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return fifo_.size();
  }
  size_t capacity() const { return capacity_; }

 private:
  using Key = std::pair<const void*, std::type_index>;
  const size_t capacity_;
  mutable std::mutex mutex_;
  std::set<Key> keys_;
  std::deque<std::pair<Key, std::shared_ptr<const void>>> fifo_;
};

}  // namespace fcmnet
