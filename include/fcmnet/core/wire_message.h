#pragma once
/// @file wire_message.h
/// What one cell of a channel sends to the next: the payload of a channel message, and the one
/// check of its sizes and values that the per-robot step (RobotStep::runChannel) and the chain
/// protocol's acceptance rule (validateChainMessage) both apply.

#include <cstdint>
#include <string>
#include <vector>

namespace fcmnet {

/// One message between two cells of a channel: the (h, c) of the sender's cell, H floats each,
/// or, for binarized models, the encoded bits packed LSB-first (bit j in byte j/8, 1 = +1).
struct WireMessage {
  std::vector<float> h, c;
  std::vector<uint8_t> bits;
  bool binary() const { return !bits.empty(); }
  bool empty() const { return h.empty() && bits.empty(); }
};

/// Packs ±1 values (x >= 0 -> 1) into ceil(n/8) bytes; unpacks to ±1.
void packBits(const float* pm1, int n, uint8_t* out);
void unpackBits(const uint8_t* in, int n, float* pm1_out);

/// What is wrong with `w` as a message between cells of `hidden` floats with `bits` encoded bits
/// (0: real-valued): a binarized message carries ceil(bits/8) bytes of bits and no h or c; a
/// real-valued one h and c of `hidden` floats each, every one finite, and no bits. Empty when
/// it is well-formed. (Bounds on the values are the chain protocol's: validateChainMessage.)
std::string wireMessageError(const WireMessage& w, int hidden, int bits);

}  // namespace fcmnet
