#include "fcmnet/bridge/own_messages.h"

namespace fcmnet::bridge {

PublishedRegistry& ownMessages() {
  // Never destroyed: roscpp's threads may still deliver messages (and look them up) while the
  // process's static objects are destroyed at exit.
  static PublishedRegistry* registry = new PublishedRegistry;
  return *registry;
}

}  // namespace fcmnet::bridge
