#pragma once
/// @file weights_signing.h
/// Signed weight files without ROS (docs/security.md, "Signed weights"): an Ed25519 key pair
/// (libsodium's crypto_sign: 64-byte secret key, 32-byte public key, 64-byte signatures), the
/// trainer (or `fcmnet export --sign`) signing a weight file together with its weights version,
/// and robots verifying it with the public key before they believe anything else of the file.
///
/// The signature travels inside the file: a signed file is a version 2 weight file
/// (weights_file.h) whose metadata also holds `signed_version` (the weights version, decimal) and
/// `signature` (128 lowercase hex digits), each written once as `"key":"value"`. The signature is
/// crypto_sign_detached over kWeightsSignatureDomain followed by every byte of the file with the
/// 128 digits of `signature` and the 8 digits of `file_crc32` read as '0' (the file CRC is sealed
/// after signing, over the signature too). So it covers the header length, every tensor entry, the
/// whole metadata (the model config, `signed_version`) and the data. An unsigned file and a signed
/// one load alike with loadWeightsFromBytes; only verifyWeightsSignature checks the signature.

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "fcmnet/core/weights_file.h"

namespace fcmnet {

constexpr size_t kWeightsSecretKeyBytes = 64;  ///< crypto_sign_SECRETKEYBYTES
constexpr size_t kWeightsPublicKeyBytes = 32;  ///< crypto_sign_PUBLICKEYBYTES
constexpr size_t kWeightsSignatureBytes = 64;  ///< crypto_sign_BYTES
/// What is signed starts with this string (and its terminating zero byte), so that a signature of
/// a weight file is no signature of anything else made with the same key.
constexpr const char* kWeightsSignatureDomain = "fcmnet-weights-signature/1";

/// A key file that cannot be used; the message names the file and what is wrong.
struct WeightsKeyError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
/// A weights message or file whose signature is missing or does not verify (a WeightsError, so
/// that callers that only catch WeightsError still reject it).
struct WeightsSignatureError : WeightsError {
  using WeightsError::WeightsError;
};

/// The trainer's signing key. Wiped from memory when destroyed.
class WeightsSecretKey {
 public:
  WeightsSecretKey();  ///< all zeros (a placeholder)
  explicit WeightsSecretKey(const std::array<uint8_t, kWeightsSecretKeyBytes>& bytes);
  WeightsSecretKey(const WeightsSecretKey&);
  WeightsSecretKey& operator=(const WeightsSecretKey&);
  ~WeightsSecretKey();
  const uint8_t* data() const { return bytes_.data(); }

 private:
  std::array<uint8_t, kWeightsSecretKeyBytes> bytes_;
};

using WeightsPublicKey = std::array<uint8_t, kWeightsPublicKeyBytes>;

/// A fresh key pair (libsodium's CSPRNG).
void randomWeightsKeyPair(WeightsSecretKey& secret, WeightsPublicKey& pub);
/// Writes a fresh key pair: the secret key (64 raw bytes) to `secret_path` with mode 0600, the
/// public key (32 raw bytes) to `public_path` with mode 0644. Neither file may exist (a key file is
/// never overwritten); nothing is left behind when either cannot be written.
/// @throw WeightsKeyError naming the path.
WeightsPublicKey makeWeightsKeyPair(const std::string& secret_path, const std::string& public_path);
/// Reads a secret key file: exactly 64 raw bytes, a regular file (no symbolic link) readable by its
/// owner only. @throw WeightsKeyError naming the path and what is wrong.
WeightsSecretKey loadWeightsSecretKey(const std::string& path);
/// Reads a public key file: exactly 32 raw bytes, a regular file (no symbolic link) that neither
/// its group nor others may write (whoever can replace it can make robots take their weights).
/// @throw WeightsKeyError naming the path and what is wrong.
WeightsPublicKey loadWeightsPublicKey(const std::string& path);
/// The public half of a secret key (its last 32 bytes, as libsodium stores it).
WeightsPublicKey publicKeyOf(const WeightsSecretKey& secret);

/// The bytes of `w` as a signed weight file of weights version `version`.
/// @throw std::invalid_argument as saveWeightsToBytes.
std::string signWeights(const WeightsFile& w, uint32_t version, const WeightsSecretKey& key);
/// Checks the signature of the weight file `data` (`size` bytes) under `key` before anything is
/// parsed (only the header length's bounds and the two fields the signature leaves out are looked
/// at, by their exact text), and returns the signed weights version.
/// @throw WeightsSignatureError: no signature (an unsigned file), a malformed one, or one that does
/// not verify (another key, or any byte of the file changed).
uint32_t verifyWeightsSignature(const void* data, size_t size, const WeightsPublicKey& key);
inline uint32_t verifyWeightsSignature(const std::string& bytes, const WeightsPublicKey& key) {
  return verifyWeightsSignature(bytes.data(), bytes.size(), key);
}

}  // namespace fcmnet
