#pragma once
/// @file published_registry.h
/// The messages a process has published itself and that are still alive, recognised by their
/// address (docs/security.md, "Messages a process published itself"). In one process (team_node)
/// roscpp hands a subscriber the very object the publisher published; anything that came over a
/// socket was deserialized into a fresh object. An object is registered for its lifetime: the
/// owner adds it when it makes it and removes it before it frees it (bridge/own_messages.h does
/// both in the message's deleter), so while an address is registered no other object can live
/// there. Keyed by (address, type): an object is recognised only as the type it was registered
/// as. ROS-free.

#include <cstddef>
#include <functional>
#include <mutex>
#include <typeindex>
#include <typeinfo>
#include <unordered_set>

namespace fcmnet {

class PublishedRegistry {
 public:
  /// Registers `obj` until remove(). The caller must remove it before the object is destroyed,
  /// and must not change it after a subscriber may have it: a subscriber that recognises it
  /// trusts its content.
  template <class T>
  void add(const T* obj) {
    if (!obj) return;
    std::lock_guard<std::mutex> lock(mutex_);
    keys_.insert(key<T>(obj));
  }

  template <class T>
  void remove(const T* obj) {
    if (!obj) return;
    std::lock_guard<std::mutex> lock(mutex_);
    keys_.erase(key<T>(obj));
  }

  /// Whether `obj` is a registered object of type T (not a copy, not another type at its address).
  template <class T>
  bool contains(const T* obj) const {
    if (!obj) return false;
    std::lock_guard<std::mutex> lock(mutex_);
    return keys_.count(key<T>(obj)) != 0;
  }

  /// Objects registered now.
  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return keys_.size();
  }

 private:
  struct Key {
    const void* address;
    std::type_index type;
    bool operator==(const Key& o) const { return address == o.address && type == o.type; }
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      return std::hash<const void*>()(k.address) ^
             (k.type.hash_code() * size_t(0x9e3779b97f4a7c15ULL));
    }
  };
  template <class T>
  static Key key(const T* obj) {
    return Key{static_cast<const void*>(obj), std::type_index(typeid(T))};
  }

  mutable std::mutex mutex_;
  std::unordered_set<Key, KeyHash> keys_;
};

}  // namespace fcmnet
