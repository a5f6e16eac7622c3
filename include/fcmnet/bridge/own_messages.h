#pragma once
/// @file own_messages.h
/// In one process (team_node) the team's messages skip the team key's work where it protects
/// nothing (docs/security.md, "Messages a process published itself"):
/// - a message this process made for publishing (makeOwn(); roscpp's
///   intra-process link hands the subscriber that very object) is not checked again: isOwn();
///   anything that came over TCPROS is a fresh object and is checked as before;
/// - a message is tagged only when roscpp serializes it, i.e. when someone outside the process may
///   read it: publishTaggedWhenSerialized().
/// Used only by the node objects of team_node (PolicyNodeOptions::peers_in_process,
/// WorldNodeOptions::team_queue); a process per robot registers nothing and tags everything.

#include <ros/publisher.h>
#include <ros/serialization.h>
#include <ros/topic_manager.h>

#include <boost/make_shared.hpp>
#include <boost/shared_ptr.hpp>

#include <memory>
#include <typeinfo>

#include "fcmnet/core/published_registry.h"
#include "fcmnet/core/team_auth.h"

namespace fcmnet::bridge {

/// The process's registry of its own live team messages.
PublishedRegistry& ownMessages();

/// A new message of type M, registered as this process's own for as long as it lives: its
/// deleter unregisters it before freeing it, so no other object can take its address while it is
/// registered. It must not change after it is published, apart from the tag
/// publishTaggedWhenSerialized() writes before any reader has it.
template <class M>
boost::shared_ptr<M> makeOwn() {
  std::unique_ptr<M> obj(new M());
  ownMessages().add<M>(obj.get());
  // (boost::shared_ptr calls the deleter if it throws.)
  return boost::shared_ptr<M>(obj.release(), [](M* m) {
    ownMessages().remove<M>(m);
    delete m;
  });
}

/// A new message to publish: makeOwn() where `own` (team_node's node objects with a team key),
/// else a plain shared one.
template <class M>
boost::shared_ptr<M> makeMessage(bool own) {
  return own ? makeOwn<M>() : boost::make_shared<M>();
}

/// Whether `msg` is an object this process registered (came over the intra-process link).
template <class M>
bool isOwn(const boost::shared_ptr<const M>& msg) {
  return ownMessages().contains<M>(msg.get());
}

/// Publishes `msg` on `pub` as `pub.publish(msg)` does, with one difference: `tag(*msg)` runs
/// exactly when roscpp serializes the message, and before it does. roscpp serializes a message
/// for a subscriber in another process (a TCPROS link: rosbag, rviz, a robot elsewhere, an
/// attacker's sniffer), for an in-process subscriber of another C++ type (e.g. a
/// topic_tools::ShapeShifter) and for a latched topic's late joiners; a subscriber of the same
/// type in this process gets the published object itself (roscpp's nocopy path) and needs no tag
/// (it recognises the object: isOwn()). The decision and the serialization happen inside
/// ros::TopicManager::publish, under roscpp's own lock and after its shutdown check, in the
/// publishing thread and before any subscriber is handed the object, so no reader can see the
/// message while `tag` writes it and no subscriber connecting meanwhile gets it untagged. (A
/// publisher's own publish() calls the same TopicManager::publish with a plain serializer.)
template <class M, class Tag>
void publishTaggedWhenSerialized(const ros::Publisher& pub, const boost::shared_ptr<M>& msg,
                                 Tag tag) {
  if (!pub || !msg) return;  // as Publisher::publish on an invalid publisher (minus the assert)
  ros::SerializedMessage m;
  m.type_info = &typeid(M);
  m.message = msg;
  const boost::function<ros::SerializedMessage(void)> serialize = [msg, tag]() {
    tag(*msg);
    return ros::serialization::serializeMessage(*msg);
  };
  ros::TopicManager::instance()->publish(pub.getTopic(), serialize, m);
}

/// Publishes `msg` tagged with `tag` under `key` (untagged without a key): with `lazy` (team_node)
/// only when roscpp serializes it (publishTaggedWhenSerialized), else at once.
/// `tag(key, msg)` writes the tag.
template <class M, class Tag>
void publishTeamMessage(const ros::Publisher& pub, const boost::shared_ptr<M>& msg,
                        const std::shared_ptr<const TeamKey>& key, bool lazy, Tag tag) {
  if (key && lazy) {
    publishTaggedWhenSerialized(pub, msg, [key, tag](M& m) { tag(*key, m); });
    return;
  }
  if (key) tag(*key, *msg);
  pub.publish(msg);
}

}  // namespace fcmnet::bridge
