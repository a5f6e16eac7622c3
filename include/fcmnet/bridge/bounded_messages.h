#pragma once
/// Bounded receive types (docs/security.md, "Size before cost"): roscpp reads a whole message
/// from the socket, then deserializes it into the subscriber's type before any callback runs.
/// For fcmnet/Action (world side) and fcmnet/ChannelMessage, fcmnet/Observation and
/// fcmnet/CriticState (robot side) the read below takes each array's (and string's) uint32 length
/// first; one over its bound (kBoundedLogits for an action's logits, kMaxReceivedPayload for every
/// other array and for the header's frame_id) marks the message oversized and stops there: the
/// fields after it keep their defaults (0), nothing of that array is allocated or copied, and every
/// array of the message is left empty (no partial payload). Otherwise the fields are read in the
/// generated deserializer's order, into the wrapped real message, equal to what that deserializer
/// gives. A truncated buffer throws roscpp's ros::serialization::StreamOverrunException (roscpp's
/// MessageDeserializer catches it, logs it and drops the message) before anything of the missing
/// part is allocated.
///
/// Bounded<M> is a ROS message type of its own (the real message's MD5 sum, type and definition,
/// as topic_tools::ShapeShifter does). The nodes subscribe with subscribeBounded() instead: the
/// subscription's C++ type stays M, so an in-process publisher's object is still handed over
/// without serialization (own_messages.h), and only a message read from a socket goes through
/// the bounded read. The callback gets M as before; receivedOversized() tells whether it was
/// marked (its arrays are then empty).
#include <ros/message_event.h>
#include <ros/node_handle.h>
#include <ros/serialization.h>
#include <ros/subscription_callback_helper.h>

#include <boost/function.hpp>
#include <boost/make_shared.hpp>
#include <boost/shared_ptr.hpp>
#include <string>
#include <utility>

#include "fcmnet/Action.h"
#include "fcmnet/ChannelMessage.h"
#include "fcmnet/CriticState.h"
#include "fcmnet/Observation.h"

namespace fcmnet::bridge {

/// An action's logits: empty or one per action (actionSized: 5 in the path-finding arena, a SMAC
/// map's 6 + enemies); more than any model has (ModelConfig::num_actions' bound) is oversized.
constexpr uint32_t kBoundedLogits = 128;

template <class M>
struct Bounded {
  M msg;                   ///< the real message (fields up to an oversized array)
  bool oversized = false;  ///< an array's or string's length was over its bound
};
using BoundedAction = Bounded<fcmnet::Action>;
using BoundedChannelMessage = Bounded<fcmnet::ChannelMessage>;
using BoundedObservation = Bounded<fcmnet::Observation>;
using BoundedCriticState = Bounded<fcmnet::CriticState>;

/// The bounded reads (bounded_messages.cpp); throw ros::serialization::StreamOverrunException
/// on a truncated buffer. Extra bytes after the last field are ignored (as roscpp's own read).
void readBounded(ros::serialization::IStream& s, BoundedAction& m);
void readBounded(ros::serialization::IStream& s, BoundedChannelMessage& m);
void readBounded(ros::serialization::IStream& s, BoundedObservation& m);
void readBounded(ros::serialization::IStream& s, BoundedCriticState& m);

/// The deleter of a message that subscribeBounded() deserialized: carries the mark.
template <class M>
struct OversizeMark {
  bool oversized = false;
  void operator()(M* p) const { delete p; }
};

/// Whether `msg` came through a bounded read and was marked oversized (false for an
/// in-process object and for any other message).
template <class M>
bool receivedOversized(const boost::shared_ptr<const M>& msg) {
  const OversizeMark<M>* d = boost::get_deleter<OversizeMark<M>>(msg);
  return d != nullptr && d->oversized;
}

/// roscpp's helper for a MessageEvent<const M> callback, with the bounded read for a message
/// from a socket (getTypeInfo stays typeid(M): in-process objects are handed over as they are).
template <class M>
class BoundedCallbackHelper
    : public ros::SubscriptionCallbackHelperT<const ros::MessageEvent<const M>&> {
 public:
  using Base = ros::SubscriptionCallbackHelperT<const ros::MessageEvent<const M>&>;
  using Base::Base;
  ros::VoidConstPtr deserialize(
      const ros::SubscriptionCallbackHelperDeserializeParams& p) override {
    Bounded<M> b;
    ros::serialization::IStream s(p.buffer, p.length);
    readBounded(s, b);
    boost::shared_ptr<M> m(new M(std::move(b.msg)), OversizeMark<M>{b.oversized});
    ros::serialization::PreDeserializeParams<M> pre;
    pre.message = m;
    pre.connection_header = p.connection_header;
    ros::serialization::PreDeserialize<M>::notify(pre);
    return m;
  }
};

/// nh.subscribe(topic, queue, cb, hints) for M with the bounded read (on nh's callback queue).
template <class M>
ros::Subscriber subscribeBounded(ros::NodeHandle& nh, const std::string& topic, uint32_t queue,
                                 const boost::function<void(const ros::MessageEvent<const M>&)>& cb,
                                 const ros::TransportHints& hints) {
  ros::SubscribeOptions ops;
  ops.topic = topic;
  ops.queue_size = queue;
  ops.md5sum = ros::message_traits::md5sum<M>();
  ops.datatype = ros::message_traits::datatype<M>();
  ops.helper = boost::make_shared<BoundedCallbackHelper<M>>(cb);
  ops.transport_hints = hints;
  return nh.subscribe(ops);
}

}  // namespace fcmnet::bridge

namespace ros {
namespace message_traits {
template <class M>
struct IsMessage<fcmnet::bridge::Bounded<M>> : TrueType {};
template <class M>
struct MD5Sum<fcmnet::bridge::Bounded<M>> {
  static const char* value() { return MD5Sum<M>::value(); }
  static const char* value(const fcmnet::bridge::Bounded<M>&) { return value(); }
};
template <class M>
struct DataType<fcmnet::bridge::Bounded<M>> {
  static const char* value() { return DataType<M>::value(); }
  static const char* value(const fcmnet::bridge::Bounded<M>&) { return value(); }
};
template <class M>
struct Definition<fcmnet::bridge::Bounded<M>> {
  static const char* value() { return Definition<M>::value(); }
  static const char* value(const fcmnet::bridge::Bounded<M>&) { return value(); }
};
}  // namespace message_traits
namespace serialization {
/// Reading only from an IStream; writing writes the wrapped message as it is.
template <class M>
struct Serializer<fcmnet::bridge::Bounded<M>> {
  static void read(IStream& s, fcmnet::bridge::Bounded<M>& m) { fcmnet::bridge::readBounded(s, m); }
  template <typename Stream>
  static void write(Stream& s, const fcmnet::bridge::Bounded<M>& m) {
    serialize(s, m.msg);
  }
  static uint32_t serializedLength(const fcmnet::bridge::Bounded<M>& m) {
    return serializationLength(m.msg);
  }
};
}  // namespace serialization
}  // namespace ros
