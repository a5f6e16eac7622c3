#pragma once
/// @file weights_meta.h
/// Internal to fcmnet_model (weights_file.cpp, weights_meta.cpp): reading the weight file's JSON
/// header (typed metadata fields, each error naming the field), the whole-file CRC-32 of format
/// version 2, and the comparison of a file's ModelConfig with an expected one.

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <string_view>

#include "fcmnet/core/weights_file.h"

namespace fcmnet::weights_detail {

using nlohmann::json;

/// Throws WeightsError("weights: " + what).
[[noreturn]] void fail(const std::string& what);
/// v as 8 lowercase hex digits.
std::string hex8(uint32_t v);
/// v with 17 significant digits.
std::string numStr(double v);
/// JSON nesting depth outside strings (guards the recursive parser against deep nesting).
int maxDepth(const char* p, size_t n);
/// The metadata's string field `key`; missing or not a string: fail().
const std::string& metaStr(const json& meta, const char* key);
/// The metadata's field `key` as an integer in [-1e9, 1e9] (written as a string).
int metaInt(const json& meta, const char* key);
/// The metadata's field `key` as a finite number (written as a string).
double metaReal(const json& meta, const char* key);

/// A choice of the model (variant, order, ...) from its word in the metadata.
template <typename E>
E metaEnum(const json& meta, const char* key, E (*parse)(std::string_view, const std::string&)) {
  const std::string& s = metaStr(meta, key);
  try {
    return parse(std::string("ModelConfig.") + key, s);
  } catch (const std::invalid_argument& e) {
    fail(std::string("metadata: ") + e.what());
  }
}

/// The key and opening quote before the 8 hex digits of the whole-file CRC in the header text.
std::string fileCrcPrefix();
/// Whether s is 8 lowercase hex digits.
bool isHex8(const std::string& s);
/// CRC-32 of `size` bytes with the 8 bytes at `digits` read as "00000000".
uint32_t fileCrc(const char* p, size_t size, size_t digits);
/// Version 2: the metadata's file_crc32 against the whole file (header length `n`).
void checkFileCrc(const char* p, size_t size, uint64_t n, const json& meta);
/// fail() naming the first field in which `got` differs from `want`.
void compareConfig(const ModelConfig& got, const ModelConfig& want);

}  // namespace fcmnet::weights_detail
