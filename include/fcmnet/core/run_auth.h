#pragma once
/// @file run_auth.h
/// Tags bound to a run (docs/security.md, "Authenticated training"), without ROS: a RunIdentity
/// (a random nonce drawn when a run starts plus the team namespace) inside every tag, so that a
/// tagged message of one run (or of another team under the same key) never verifies in another,
/// and the tag over (message type, identity, sequence number, payload) in the canonical encoding of
/// team_auth.h (AuthEncoder: the same bytes, streamed: a RunTagger's tag equals authTag over the
/// AuthEncoder of the same fields). Any message stream can use it: the training messages do
/// (bridge/training_auth.h), and so can the robots' messages later.

#include <cstddef>
#include <cstdint>
#include <string>

#include "fcmnet/core/team_auth.h"

namespace fcmnet {

/// Who a tagged message belongs to: a run (its nonce, drawn at random when the run starts, never
/// 0) of a team (its namespace, e.g. the ROS namespace of the trainer and workers).
struct RunIdentity {
  uint64_t nonce = 0;  ///< 0: none (not yet adopted)
  std::string team_namespace;
  bool known() const { return nonce != 0; }
  bool operator==(const RunIdentity& o) const {
    return nonce == o.nonce && team_namespace == o.team_namespace;
  }
  bool operator!=(const RunIdentity& o) const { return !(*this == o); }
};

/// A fresh identity of `team_namespace` with a random nonce (libsodium's CSPRNG; never 0).
RunIdentity newRunIdentity(const std::string& team_namespace);

/// Longest team namespace a tag takes [bytes] (a ROS namespace is far shorter).
constexpr size_t kMaxTeamNamespaceBytes = 1024;

/// A tag computed as the fields are added (HMAC-SHA512-256 = crypto_auth, incrementally: nothing
/// is copied into a buffer, so a chunk of megabytes costs one pass). The encoding is AuthEncoder's:
/// the domain string, then the identity (nonce u64, namespace bytes), the sequence number (u64),
/// then the fields in the order added; floats by their IEEE-754 bits, integers little-endian at
/// their width, arrays prefixed with their length (u32).
class RunTagger {
 public:
  /// @throw TeamAuthError when libsodium cannot start or the namespace is longer than
  /// kMaxTeamNamespaceBytes.
  RunTagger(const TeamKey& key, const char* domain, const RunIdentity& run, uint64_t sequence);
  ~RunTagger();
  RunTagger(const RunTagger&) = delete;
  RunTagger& operator=(const RunTagger&) = delete;

  RunTagger& u8(uint8_t v);
  RunTagger& u32(uint32_t v);
  RunTagger& u64(uint64_t v);
  RunTagger& f64(double v);               ///< its IEEE-754 bits as a u64
  RunTagger& text(const std::string& s);  ///< as bytes
  RunTagger& bytes(const uint8_t* v, size_t n);
  RunTagger& floats(const float* v, size_t n);
  RunTagger& doubles(const double* v, size_t n);
  RunTagger& i32s(const int32_t* v, size_t n);
  RunTagger& u32s(const uint32_t* v, size_t n);
  RunTagger& u64s(const uint64_t* v, size_t n);

  /// The tag of everything added (once: the tagger is spent afterwards).
  AuthTag finish();
  /// Whether `tag` (`n` bytes; another length fails) is the tag of everything added, compared in
  /// constant time (finish()).
  bool verify(const uint8_t* tag, size_t n);

 private:
  void raw(const void* p, size_t n);
  template <typename T>
  RunTagger& words(const T* v, size_t n);
  alignas(64) unsigned char state_[512];  // crypto_auth_hmacsha512256_state (checked in the .cpp)
  bool done_ = false;
};

/// The replay rule of a stream of tagged messages from one sender: a message is fresh when its
/// sequence number is newer than every one accepted before; a newer identity (another run) starts
/// the numbering afresh. Call accept() only for messages whose tag verified.
class NewestSequence {
 public:
  /// Whether a verified message of run `run_nonce`, sequence `sequence` is fresh (then remembered).
  bool accept(uint64_t run_nonce, uint64_t sequence);
  uint64_t runNonce() const { return nonce_; }

 private:
  bool have_ = false;
  uint64_t nonce_ = 0, last_ = 0;
};

}  // namespace fcmnet
