#pragma once
/// @file team_auth.h
/// Team authentication without ROS (docs/security.md): a 32-byte team key shared by every robot
/// (and the world), read from a key file of mode 0600, and message authentication tags with
/// libsodium's crypto_auth (HMAC-SHA512-256, 32-byte tags) over a canonical byte encoding of a
/// message's content and identity. A tag binds a message to its type (a domain string), its step
/// (episode, step), its sender and receiver and its payload, so a tagged message cannot be
/// altered, moved to another step, channel or robot, or passed off as another message type.
///
/// Replay: a valid tag is valid forever, so a receiver must also refuse a message it has already
/// accepted and one outside the step it is in. The chain protocol does that with its own step
/// logic (fcmnet::ChainProtocol::receive: a cell takes one message per step; past steps are stale;
/// the same stepWindow() as ReplayGuard); ReplayGuard is the same rule for other message streams
/// (observations, actions).
///
/// Not protected: confidentiality (messages are not encrypted), the ROS master and parameter
/// server, topic metadata, denial of service. See docs/security.md.

#include <array>
#include <cstddef>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "fcmnet/core/chain_protocol.h"

namespace fcmnet {

constexpr size_t kTeamKeyBytes = 32;  ///< crypto_auth_KEYBYTES
constexpr size_t kAuthTagBytes = 32;  ///< crypto_auth_BYTES

/// A key file that cannot be used, libsodium failing to start, and the like; the message names
/// the file and what is wrong.
class TeamAuthError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Starts libsodium (once; thread-safe). @throw TeamAuthError when sodium_init fails.
void initSodium();

/// The team's shared secret. Wiped from memory when destroyed.
class TeamKey {
 public:
  TeamKey();  ///< all zeros (a placeholder: use loadTeamKey / randomTeamKey)
  explicit TeamKey(const std::array<uint8_t, kTeamKeyBytes>& bytes);
  TeamKey(const TeamKey&);
  TeamKey& operator=(const TeamKey&);
  ~TeamKey();
  const uint8_t* data() const { return bytes_.data(); }

 private:
  std::array<uint8_t, kTeamKeyBytes> bytes_;
};

/// A fresh random key (libsodium's CSPRNG).
TeamKey randomTeamKey();
/// Reads the key file `path`: exactly kTeamKeyBytes raw bytes, a regular file readable by its
/// owner only (no group or world permission bits). @throw TeamAuthError naming the path: missing
/// or unreadable, not a regular file, group/world-accessible, wrong size.
TeamKey loadTeamKey(const std::string& path);
/// Writes a fresh random key to `path` with mode 0600 (created; an existing file is never
/// overwritten). @throw TeamAuthError naming the path.
TeamKey makeTeamKey(const std::string& path);
/// The key in `path`, made first (as makeTeamKey, mode 0600) when there is no such file: for the
/// launch files' default key of a one-machine team. Safe when several processes start at once: the
/// key is written to a temporary file of this process and linked into place (link() never
/// replaces a file), so every process reads the same complete key. `made`: whether this call made
/// it. @throw TeamAuthError naming the path (as loadTeamKey, or the file cannot be made).
TeamKey loadOrMakeTeamKey(const std::string& path, bool* made = nullptr);

using AuthTag = std::array<uint8_t, kAuthTagBytes>;

/// The canonical encoding that is tagged: a domain string (the message type and a format
/// version) then the fields, integers little-endian at their wire width, floats as their IEEE-754
/// bits little-endian, arrays prefixed with their length (uint32).
class AuthEncoder {
 public:
  explicit AuthEncoder(const char* domain);
  AuthEncoder& u8(uint8_t v);
  AuthEncoder& u16(uint16_t v);
  AuthEncoder& u32(uint32_t v);
  AuthEncoder& u64(uint64_t v);
  AuthEncoder& floats(const float* v, size_t n);
  AuthEncoder& bytes(const uint8_t* v, size_t n);
  const std::vector<uint8_t>& data() const { return buf_; }

 private:
  std::vector<uint8_t> buf_;
};

AuthTag authTag(const TeamKey& key, const std::vector<uint8_t>& encoded);
/// Constant-time check of `tag` (`tag_len` bytes; any other length than kAuthTagBytes fails).
bool authVerify(const TeamKey& key, const std::vector<uint8_t>& encoded, const uint8_t* tag,
                size_t tag_len);

/// Every robot-side encoding below starts, after its domain string (version 2 since the run
/// identity is in it), with the run identity (docs/security.md, "Runs"): the run nonce (u64, the
/// message's `run_nonce`: the world's announced run) and the team namespace (length-prefixed
/// bytes: the receiver's own, e.g. "/" for robots at /robot_<i>, "/team/" under /team; it is not
/// on the wire). So a tag recorded in one run, or in another team under the same key, does not
/// verify as a message of this run and team.
///
/// A channel message's encoding: domain "fcmnet/ChannelMessage/2", run nonce, namespace, then
/// episode, step, channel, sender, receiver, position, h, c, bits (not `mac`, not `caller_id`).
std::vector<uint8_t> encodeChainMessage(const ChainMessage& msg,
                                        const std::string& team_namespace = "/");
/// Sets msg.mac to the message's tag (under its msg.run_nonce and `team_namespace`).
void tagChainMessage(const TeamKey& key, ChainMessage& msg,
                     const std::string& team_namespace = "/");
/// Whether msg.mac is a valid tag of the message under `key`, in the run it names (msg.run_nonce)
/// of team `team_namespace`. Whether that run is the receiver's is a separate check
/// (checkChainMessage).
bool verifyChainMessage(const TeamKey& key, const ChainMessage& msg,
                        const std::string& team_namespace = "/");

/// An observation's encoding (fcmnet/Observation: domain "fcmnet/Observation/2", run nonce,
/// namespace, episode, step, robot, robots, data) and an action's (fcmnet/Action:
/// "fcmnet/Action/2", run nonce, namespace, episode, step, robot, action, logits,
/// weights_version), for the ROS side to tag and check.
std::vector<uint8_t> encodeObservation(uint64_t run_nonce, const std::string& team_namespace,
                                       uint64_t episode, uint32_t step, uint16_t robot,
                                       uint16_t robots, const float* data, size_t n);
/// An observation with an action mask (fcmnet/Observation's avail_actions, `na` bytes): with
/// na = 0 the encoding above, bit for bit (path-finding); else domain "fcmnet/Observation/3" and
/// the mask (length-prefixed bytes) after the data, so a mask cannot be added, removed or
/// changed without the tag failing.
std::vector<uint8_t> encodeObservation(uint64_t run_nonce, const std::string& team_namespace,
                                       uint64_t episode, uint32_t step, uint16_t robot,
                                       uint16_t robots, const float* data, size_t n,
                                       const uint8_t* avail, size_t na);
std::vector<uint8_t> encodeAction(uint64_t run_nonce, const std::string& team_namespace,
                                  uint64_t episode, uint32_t step, uint16_t robot, uint8_t action,
                                  const float* logits, size_t n, uint32_t weights_version);
/// A critic state's (fcmnet/CriticState, world to robot i: the oracle robots' input), as an
/// observation's but of its own type ("fcmnet/CriticState/2").
std::vector<uint8_t> encodeCriticState(uint64_t run_nonce, const std::string& team_namespace,
                                       uint64_t episode, uint32_t step, uint16_t robot,
                                       uint16_t robots, const float* data, size_t n);

/// Replay protection for a stream of tagged messages keyed by (sender, episode, step, channel):
/// accepts each key once, and only within the step window of the newest step it has been told
/// about (stepWindow, as the chain protocol's): not before it, at most kMaxStepsAhead ahead.
/// Call accept() only for messages whose tag verified.
class ReplayGuard {
 public:
  /// The receiver's current step (a newer one forgets the keys of older steps).
  void advance(uint64_t episode, uint32_t step);
  /// Whether a verified message of this key is fresh (then it is remembered).
  bool accept(uint16_t sender, uint64_t episode, uint32_t step, uint8_t channel = 0);
  size_t remembered() const { return seen_.size(); }

 private:
  bool have_ = false;
  uint64_t episode_ = 0;
  uint32_t step_ = 0;
  std::set<std::tuple<uint64_t, uint32_t, uint16_t, uint8_t>> seen_;
};

}  // namespace fcmnet
