#include "fcmnet/bridge/own_messages.h"

#include <ros/publication.h>
#include <ros/topic_manager.h>

#include <boost/weak_ptr.hpp>

#include <mutex>
#include <string>
#include <unordered_map>

namespace fcmnet::bridge {

PublishedRegistry& ownMessages() {
  // Never destroyed: roscpp's threads may still deliver messages (and look them up) while the
  // process's static objects are destroyed at exit.
  static PublishedRegistry* registry = new PublishedRegistry(kOwnMessagesKept);
  return *registry;
}

namespace {
/// roscpp's publication of each topic, looked up once (TopicManager's lookup scans every
/// advertised topic under its lock).
ros::PublicationPtr publication(const std::string& topic) {
  // Never destroyed, as ownMessages().
  static std::mutex* mutex = new std::mutex;
  static auto* cache = new std::unordered_map<std::string, boost::weak_ptr<ros::Publication>>;
  std::lock_guard<std::mutex> lock(*mutex);
  ros::PublicationPtr p = (*cache)[topic].lock();
  if (!p || p->isDropped()) {
    p = ros::TopicManager::instance()->lookupPublication(topic);
    (*cache)[topic] = p;
  }
  return p;
}
}  // namespace

bool readOutsideProcess(const ros::Publisher& pub, const std::type_info& type) {
  // Off: with the test below team_node crashed at exit (a segfault, a heap error) in about one
  // launch in ten of the attack suite, and over-counted replays; always tagging, it did not
  // (docs/security.md). roscpp makes this test only under TopicManager's lock, after its
  // shutdown check; calling Publication::getPublishTypes() from outside may race with it.
  if (!kTagOnlyForOutsideReaders || !pub) return true;
  const ros::PublicationPtr p = publication(pub.getTopic());
  if (!p) return true;  // not known: assume the worst
  if (p->isLatched()) return true;
  bool serialize = false, nocopy = false;
  p->getPublishTypes(serialize, nocopy, type);
  return serialize;
}

}  // namespace fcmnet::bridge
