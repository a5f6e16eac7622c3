#pragma once
/// @file topic_setup.h
/// One process-wide lock for advertising and subscribing where several nodes of one process set
/// up their topics at once (team_node starts its robots side by side).
///
/// roscpp links a subscription to a publisher in its own process from both ends: advertise()
/// links the new publication to the subscriptions it finds, and subscribe() links the new
/// subscription to the publications it finds before adding it to that list. When one thread
/// advertises a topic while another subscribes to it, both can find the other, and the
/// subscription gets two intra-process links to one publication: it then receives every message
/// twice. Taking this lock around each advertise and subscribe of such topics makes every pair
/// of calls happen one after the other, so each makes the one link.

#include <mutex>

namespace fcmnet::bridge {

/// The lock; hold it only around roscpp's advertise / subscribe calls (never while waiting for
/// peers).
inline std::mutex& topicSetupMutex() {
  static std::mutex m;
  return m;
}

}  // namespace fcmnet::bridge
