#pragma once
/// @file weights_file.h
/// Weight files (DESIGN.md §2): safetensors (8-byte little-endian header length, JSON header,
/// raw little-endian float32 data). Tensor names `actor.encoder.weight`, ..., `critic.head.bias`;
/// `__metadata__` holds format, version, the ModelConfig and the CRC-32 of the data section.

#include <cstddef>
#include <stdexcept>
#include <string>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/parameters.h"

namespace fcmnet {

/// A weight file that failed validation; the message names what is wrong.
struct WeightsError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The content of a weight file.
struct WeightsFile {
  ModelConfig config;
  Parameters<float> actor;
  Parameters<float> critic;
};

constexpr const char* kWeightsFormat = "fcmnet-weights";
constexpr int kWeightsVersion = 1;
/// Largest accepted JSON header [bytes].
constexpr size_t kMaxHeaderBytes = size_t(16) << 20;

/// Serializes to the bytes of a weight file. @throw std::invalid_argument when the parameters do
/// not match the config's layouts.
std::string saveWeightsToBytes(const ModelConfig& config, const Parameters<float>& actor,
                               const Parameters<float>& critic);
/// Writes atomically (temporary file, fsync, rename). @throw std::runtime_error.
void saveWeights(const std::string& path, const ModelConfig& config, const Parameters<float>& actor,
                 const Parameters<float>& critic);

/// Parses and validates the bytes of a weight file: magic/header length bounds, JSON, metadata
/// (and, when `expected` is given, that it matches), every tensor's name, dtype, shape and byte
/// range, that the tensors tile the data section, the CRC-32, finite values. Never reads out of
/// bounds. @throw WeightsError naming what is wrong.
WeightsFile loadWeightsFromBytes(const void* data, size_t size,
                                 const ModelConfig* expected = nullptr);
inline WeightsFile loadWeightsFromBytes(const std::string& bytes,
                                        const ModelConfig* expected = nullptr) {
  return loadWeightsFromBytes(bytes.data(), bytes.size(), expected);
}
/// Reads and validates a file. @throw WeightsError (prefixed with the path).
WeightsFile loadWeights(const std::string& path, const ModelConfig* expected = nullptr);

}  // namespace fcmnet
