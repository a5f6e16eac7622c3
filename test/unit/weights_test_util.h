#pragma once
// Helpers of the weights-file tests (test_model_weights*.cpp): a valid file to damage, its
// error, and the header split and resealed.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>

#include "fcmnet/core/init.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::test {

struct Fixture {
  ModelConfig config;
  Parameters<float> actor, critic;
  std::string bytes;       ///< actor + critic
  std::string actor_only;  ///< the same actor, no critic
};

inline Fixture make(const ModelConfig& c) {
  Fixture f{c,
            Parameters<float>(actorSpec(c).layout()),
            Parameters<float>(criticSpec(c).layout()),
            {},
            {}};
  initParameters(actorSpec(c), f.actor, 1);
  initParameters(criticSpec(c), f.critic, 2);
  f.bytes = saveWeightsToBytes(c, f.actor, f.critic);
  f.actor_only = saveWeightsToBytes(c, f.actor);
  return f;
}

inline std::string errorOf(const std::string& bytes, const ModelConfig* expected = nullptr) {
  try {
    loadWeightsFromBytes(bytes, expected);
  } catch (const WeightsError& e) {
    return e.what();
  }
  return "";
}

/// Splits a file into (header JSON, data) and rebuilds one from them.
inline std::pair<nlohmann::json, std::string> split(const std::string& b) {
  uint64_t n = 0;
  std::memcpy(&n, b.data(), 8);
  return {nlohmann::json::parse(b.substr(8, n)), b.substr(8 + n)};
}
/// The file CRC of a version-2 file, by the format's rule: CRC-32 of every byte of the file with
/// the 8 hex digits of metadata `file_crc32` read as "00000000" (written without spaces).
inline uint32_t fileCrcBySpec(std::string b) {
  const std::string key = "\"file_crc32\":\"";
  const size_t at = b.find(key);
  if (at == std::string::npos) return 0;
  b.replace(at + key.size(), 8, "00000000");
  return crc32(b.data(), b.size());
}
inline std::string hex8(uint32_t v) {
  char buf[9];
  std::snprintf(buf, sizeof buf, "%08x", v);
  return buf;
}
/// Rebuilds a file from (header JSON, data). A header with `file_crc32` (version 2) is sealed
/// again, so that an edit reaches the checks after the file CRC.
inline std::string join(const nlohmann::json& h, const std::string& data) {
  const std::string s = h.dump();
  std::string out(8, '\0');
  const uint64_t n = s.size();
  std::memcpy(&out[0], &n, 8);
  out += s + data;
  const std::string key = "\"file_crc32\":\"";
  const size_t at = out.find(key);
  if (h.is_object() && h.contains("__metadata__") && h["__metadata__"].contains("file_crc32") &&
      at != std::string::npos && at < 8 + n)
    out.replace(at + key.size(), 8, hex8(fileCrcBySpec(out)));
  return out;
}
/// What a file written before the file CRC existed looks like: version 1, no `file_crc32`.
inline void toVersion1(nlohmann::json& h) {
  h["__metadata__"]["version"] = "1";
  h["__metadata__"].erase("file_crc32");
}

}  // namespace fcmnet::test
