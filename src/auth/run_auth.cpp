#include "fcmnet/core/run_auth.h"

#include <sodium.h>

#include <cstring>
#include <type_traits>

namespace fcmnet {

static_assert(sizeof(crypto_auth_hmacsha512256_state) <= 512, "RunTagger's state buffer");
static_assert(alignof(crypto_auth_hmacsha512256_state) <= 64, "RunTagger's state alignment");
static_assert(crypto_auth_hmacsha512256_BYTES == kAuthTagBytes, "tag size");
static_assert(crypto_auth_hmacsha512256_KEYBYTES == kTeamKeyBytes, "key size");

namespace {
// The encoding is little-endian; on a little-endian machine an array's bytes are its encoding.
constexpr bool kLittleEndian = __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__;
}  // namespace

RunIdentity newRunIdentity(const std::string& team_namespace) {
  initSodium();
  RunIdentity id;
  id.team_namespace = team_namespace;
  while (id.nonce == 0) randombytes_buf(&id.nonce, sizeof id.nonce);
  return id;
}

RunTagger::RunTagger(const TeamKey& key, const char* domain, const RunIdentity& run,
                     uint64_t sequence) {
  initSodium();
  if (run.team_namespace.size() > kMaxTeamNamespaceBytes)
    throw TeamAuthError("team namespace of " + std::to_string(run.team_namespace.size()) +
                        " bytes (at most " + std::to_string(kMaxTeamNamespaceBytes) + ")");
  auto* st = reinterpret_cast<crypto_auth_hmacsha512256_state*>(state_);
  crypto_auth_hmacsha512256_init(st, key.data(), kTeamKeyBytes);
  bytes(reinterpret_cast<const uint8_t*>(domain), std::strlen(domain));
  u64(run.nonce).text(run.team_namespace).u64(sequence);
}

RunTagger::~RunTagger() {
  sodium_memzero(state_, sizeof state_);
}

void RunTagger::raw(const void* p, size_t n) {
  if (done_) throw TeamAuthError("RunTagger: a field added after finish()");
  if (n == 0) return;
  crypto_auth_hmacsha512256_update(reinterpret_cast<crypto_auth_hmacsha512256_state*>(state_),
                                   static_cast<const unsigned char*>(p), n);
}

RunTagger& RunTagger::u8(uint8_t v) {
  raw(&v, 1);
  return *this;
}
RunTagger& RunTagger::u32(uint32_t v) {
  uint8_t b[4];
  for (int k = 0; k < 4; ++k) b[k] = uint8_t(v >> (8 * k));
  raw(b, 4);
  return *this;
}
RunTagger& RunTagger::u64(uint64_t v) {
  uint8_t b[8];
  for (int k = 0; k < 8; ++k) b[k] = uint8_t(v >> (8 * k));
  raw(b, 8);
  return *this;
}
RunTagger& RunTagger::f64(double v) {
  uint64_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  return u64(bits);
}
RunTagger& RunTagger::text(const std::string& s) {
  return bytes(reinterpret_cast<const uint8_t*>(s.data()), s.size());
}
RunTagger& RunTagger::bytes(const uint8_t* v, size_t n) {
  u32(static_cast<uint32_t>(n));
  raw(v, n);
  return *this;
}

template <typename T>
RunTagger& RunTagger::words(const T* v, size_t n) {
  static_assert(std::is_trivially_copyable_v<T>);
  u32(static_cast<uint32_t>(n));
  if constexpr (kLittleEndian) {
    raw(v, n * sizeof(T));
  } else {
    for (size_t k = 0; k < n; ++k) {
      uint8_t b[sizeof(T)], le[sizeof(T)];
      std::memcpy(b, &v[k], sizeof(T));
      for (size_t i = 0; i < sizeof(T); ++i) le[i] = b[sizeof(T) - 1 - i];
      raw(le, sizeof(T));
    }
  }
  return *this;
}
RunTagger& RunTagger::floats(const float* v, size_t n) {
  return words(v, n);
}
RunTagger& RunTagger::doubles(const double* v, size_t n) {
  return words(v, n);
}
RunTagger& RunTagger::i32s(const int32_t* v, size_t n) {
  return words(v, n);
}
RunTagger& RunTagger::u32s(const uint32_t* v, size_t n) {
  return words(v, n);
}
RunTagger& RunTagger::u64s(const uint64_t* v, size_t n) {
  return words(v, n);
}

AuthTag RunTagger::finish() {
  if (done_) throw TeamAuthError("RunTagger: finish() called twice");
  AuthTag tag;
  crypto_auth_hmacsha512256_final(reinterpret_cast<crypto_auth_hmacsha512256_state*>(state_),
                                  tag.data());
  done_ = true;
  return tag;
}

bool RunTagger::verify(const uint8_t* tag, size_t n) {
  const AuthTag mine = finish();
  if (tag == nullptr || n != kAuthTagBytes) return false;
  return sodium_memcmp(mine.data(), tag, kAuthTagBytes) == 0;
}

bool NewestSequence::accept(uint64_t run_nonce, uint64_t sequence) {
  if (have_ && run_nonce == nonce_ && sequence <= last_) return false;
  have_ = true;
  nonce_ = run_nonce;
  last_ = sequence;
  return true;
}

}  // namespace fcmnet
