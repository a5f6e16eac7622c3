#pragma once
/// @file weights_file.h
/// Weight files (docs/design.md §2): safetensors (8-byte little-endian header length, JSON header,
/// raw little-endian float32 data). Tensor names `actor.encoder.weight`, ..., `critic.head.bias`;
/// `__metadata__` holds format, version, the ModelConfig, `crc32` (the CRC-32 of the data section)
/// and, from version 2 on, `file_crc32`: the CRC-32 of every byte of the file (length, header,
/// metadata, data) with its own 8 hex digits read as "00000000", written without whitespace
/// (`"file_crc32":"1a2b3c4d"`, once). Version 1 files (no `file_crc32`: a flipped bit in their
/// header or metadata goes unnoticed) still load, with WeightsFile::integrity_note saying so.
///
/// Actor-only files (what robots need: they run only the actor) omit every `critic.*` tensor and
/// say so in the metadata: `critic` = `none`; a full file says `critic` = `included`. Files
/// written before this key existed have no `critic` key and hold a critic: they load as full
/// files.
///
/// Signed files (weights_signing.h) also hold `signed_version` and `signature` in the metadata;
/// loading one here checks their form, not the signature.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/parameters.h"

namespace fcmnet {

/// A weight file that failed validation; the message names what is wrong.
struct WeightsError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

constexpr const char* kWeightsFormat = "fcmnet-weights";
/// The version written: 2, whose metadata `file_crc32` covers the whole file. Version 1 (the CRC
/// covers the data section only) still loads, with WeightsFile::integrity_note saying so.
constexpr int kWeightsVersion = 2;

/// The content of a weight file.
struct WeightsFile {
  ModelConfig config;
  Parameters<float> actor;
  Parameters<float> critic;  ///< empty (no layout, size 0) when `has_critic` is false
  bool has_critic = true;    ///< false for an actor-only file (metadata `critic` = `none`)
  int format_version = kWeightsVersion;  ///< metadata `version` of the file read
  /// Empty for a current file; for an older one, what its integrity check does not cover.
  std::string integrity_note;
  /// A signed file (metadata `signature`; weights_signing.h): the weights version it was signed
  /// with. Not verified by the loader: verifyWeightsSignature does that.
  bool is_signed = false;
  uint32_t signed_version = 0;
};

/// Largest accepted JSON header [bytes].
constexpr size_t kMaxHeaderBytes = size_t(16) << 20;
/// Metadata key of the whole-file CRC (version 2).
constexpr const char* kWeightsFileCrcKey = "file_crc32";
/// Metadata key and values telling whether the file holds the critic.
constexpr const char* kWeightsCriticKey = "critic";
constexpr const char* kWeightsCriticIncluded = "included";
constexpr const char* kWeightsCriticNone = "none";
/// Metadata keys of a signed file (weights_signing.h): the signature (128 lowercase hex digits)
/// and the weights version signed with it (decimal, 0..4294967295).
constexpr const char* kWeightsSignatureKey = "signature";
constexpr const char* kWeightsSignedVersionKey = "signed_version";
constexpr size_t kWeightsSignatureHexDigits = 128;

/// Serializes to the bytes of a weight file: actor and critic, or the actor alone when `critic`
/// is null (an actor-only file). @throw std::invalid_argument when the parameters do not match the
/// config's layouts or hold a non-finite value.
std::string saveWeightsToBytes(const ModelConfig& config, const Parameters<float>& actor,
                               const Parameters<float>* critic);
inline std::string saveWeightsToBytes(const ModelConfig& config, const Parameters<float>& actor,
                                      const Parameters<float>& critic) {
  return saveWeightsToBytes(config, actor, &critic);
}
/// An actor-only file.
inline std::string saveWeightsToBytes(const ModelConfig& config, const Parameters<float>& actor) {
  return saveWeightsToBytes(config, actor, nullptr);
}
/// The bytes of `w` (actor-only when `w.has_critic` is false).
inline std::string saveWeightsToBytes(const WeightsFile& w) {
  return saveWeightsToBytes(w.config, w.actor, w.has_critic ? &w.critic : nullptr);
}
/// Given the bytes of a file whose `signature` and `file_crc32` digits are still zeros, returns its
/// 64-byte signature (weights_signing.h's signWeights passes one).
using WeightsSigner = std::function<std::array<uint8_t, 64>(const std::string& bytes)>;
/// The bytes of `w` as a signed file: metadata `signed_version` = `signed_version`, `signature` =
/// what `signer` returns for the file with those digits zero; the file CRC is sealed last.
std::string saveSignedWeightsToBytes(const WeightsFile& w, uint32_t signed_version,
                                     const WeightsSigner& signer);
/// Writes atomically (temporary file, fsync, rename); actor-only when `critic` is null.
/// @throw std::invalid_argument (see saveWeightsToBytes), std::runtime_error (I/O).
void saveWeights(const std::string& path, const ModelConfig& config, const Parameters<float>& actor,
                 const Parameters<float>* critic);
inline void saveWeights(const std::string& path, const ModelConfig& config,
                        const Parameters<float>& actor, const Parameters<float>& critic) {
  saveWeights(path, config, actor, &critic);
}
/// An actor-only file.
inline void saveWeights(const std::string& path, const ModelConfig& config,
                        const Parameters<float>& actor) {
  saveWeights(path, config, actor, nullptr);
}

/// Parses and validates the bytes of a weight file: magic/header length bounds, JSON, the version
/// and (version 2) the whole-file CRC-32 before anything else is read from the metadata, then the
/// metadata (and, when `expected` is given, that it matches), every tensor's name, dtype, shape and
/// byte range, that the tensors tile the data section, the data CRC-32, finite values; a full file
/// must hold every actor and critic tensor, an actor-only file every actor tensor and no `critic.*`
/// tensor. Never reads out of bounds. @throw WeightsError naming what is wrong.
WeightsFile loadWeightsFromBytes(const void* data, size_t size,
                                 const ModelConfig* expected = nullptr);
inline WeightsFile loadWeightsFromBytes(const std::string& bytes,
                                        const ModelConfig* expected = nullptr) {
  return loadWeightsFromBytes(bytes.data(), bytes.size(), expected);
}
/// Reads and validates a file. @throw WeightsError (prefixed with the path).
WeightsFile loadWeights(const std::string& path, const ModelConfig* expected = nullptr);

/// The element-wise mean of the parameters of `files` (weight averaging, as in stochastic weight
/// averaging: snapshots of one run late in training), summed in double in the given order and
/// rounded to float once. Every file must have the same config; the result holds a critic only
/// when every file does. `names` (optional, one per file) label the files in errors.
/// @throw std::invalid_argument when `files` is empty or the configs differ (naming both).
WeightsFile averageWeights(const std::vector<WeightsFile>& files,
                           const std::vector<std::string>& names = {});

}  // namespace fcmnet
