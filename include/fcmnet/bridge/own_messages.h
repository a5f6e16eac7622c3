#pragma once
/// @file own_messages.h
/// In one process (team_node) the team's messages skip the team key's work where it protects
/// nothing (docs/security.md, "Messages a process published itself"):
/// - a message this process published itself (registerOwn() before publish(); roscpp's
///   intra-process link hands the subscriber that very object) is not checked again: isOwn();
///   anything that came over TCPROS is a fresh object and is checked as before;
/// - a message is tagged only when someone outside the process may read it: readOutsideProcess().
/// Used only by the node objects of team_node (PolicyNodeOptions::peers_in_process,
/// WorldNodeOptions::team_queue); a process per robot registers nothing and tags everything.

#include <ros/publisher.h>

#include <boost/shared_ptr.hpp>

#include <memory>
#include <typeinfo>

#include "fcmnet/core/published_registry.h"

namespace fcmnet::bridge {

/// The process's registry: the last kOwnMessagesKept messages published on team topics.
constexpr size_t kOwnMessagesKept = 4096;
PublishedRegistry& ownMessages();

/// Registers `msg` as this process's own; it must not change afterwards.
template <class M>
void registerOwn(const boost::shared_ptr<M>& msg) {
  boost::shared_ptr<const M> held(msg);
  ownMessages().add<M>(std::shared_ptr<const M>(held.get(), [held](const M*) {}));
}

/// Whether `msg` is an object this process registered (came over the intra-process link).
template <class M>
bool isOwn(const boost::shared_ptr<const M>& msg) {
  return ownMessages().contains<M>(msg.get());
}

/// Whether a message of type `type` published on `pub` now is serialized for anyone: a
/// subscriber in another process (a TCPROS link: rosbag, rviz, a robot elsewhere, an attacker),
/// an in-process one of another type (e.g. a topic_tools::ShapeShifter), or a latched topic's
/// late joiners. False only when every subscriber gets the published object itself (roscpp's
/// nocopy path) or there is none. A subscriber that connects between this check and the
/// publish gets that one message untagged (and refuses it); the next one is tagged.
/// Off for now (kTagOnlyForOutsideReaders false: always true), see own_messages.cpp.
constexpr bool kTagOnlyForOutsideReaders = false;
bool readOutsideProcess(const ros::Publisher& pub, const std::type_info& type);

}  // namespace fcmnet::bridge
