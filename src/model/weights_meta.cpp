// The weight file's header helpers (weights_meta.h): the metadata's typed fields, the whole-file
// CRC-32 of format version 2, and the comparison with an expected ModelConfig.
#include "weights_meta.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string_view>

#include "fcmnet/core/io.h"

namespace fcmnet::weights_detail {

void fail(const std::string& what) {
  throw WeightsError("weights: " + what);
}

std::string hex8(uint32_t v) {
  char buf[9];
  std::snprintf(buf, sizeof buf, "%08x", v);
  return buf;
}

std::string numStr(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

/// JSON nesting depth outside strings (guards the recursive parser against deep nesting).
int maxDepth(const char* p, size_t n) {
  int depth = 0, best = 0;
  bool in_str = false;
  for (size_t i = 0; i < n; ++i) {
    const char ch = p[i];
    if (in_str) {
      if (ch == '\\')
        ++i;
      else if (ch == '"')
        in_str = false;
    } else if (ch == '"') {
      in_str = true;
    } else if (ch == '{' || ch == '[') {
      best = std::max(best, ++depth);
    } else if (ch == '}' || ch == ']') {
      --depth;
    }
  }
  return best;
}

const std::string& metaStr(const json& meta, const char* key) {
  auto it = meta.find(key);
  if (it == meta.end()) fail(std::string("metadata is missing '") + key + "'");
  if (!it->is_string()) fail(std::string("metadata '") + key + "' must be a string");
  return it->get_ref<const std::string&>();
}

int metaInt(const json& meta, const char* key) {
  const std::string& s = metaStr(meta, key);
  errno = 0;
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || errno == ERANGE || v < -1000000000L || v > 1000000000L)
    fail(std::string("metadata '") + key + "' = '" + s + "' is not an integer");
  return static_cast<int>(v);
}

double metaReal(const json& meta, const char* key) {
  const std::string& s = metaStr(meta, key);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !std::isfinite(v))
    fail(std::string("metadata '") + key + "' = '" + s + "' is not a finite number");
  return v;
}

/// The key and opening quote before the 8 hex digits of the whole-file CRC in the header text.
std::string fileCrcPrefix() {
  return std::string("\"") + kWeightsFileCrcKey + "\":\"";
}

bool isHex8(const std::string& s) {
  return s.size() == 8 && s.find_first_not_of("0123456789abcdef") == std::string::npos;
}

/// CRC-32 of `size` bytes with the 8 bytes at `digits` read as "00000000".
uint32_t fileCrc(const char* p, size_t size, size_t digits) {
  uint32_t crc = crc32(p, digits);
  crc = crc32("00000000", 8, crc);
  return crc32(p + digits + 8, size - digits - 8, crc);
}

/// Version 2: the metadata's file_crc32 against the whole file (header length `n`).
void checkFileCrc(const char* p, size_t size, uint64_t n, const json& meta) {
  const std::string& want = metaStr(meta, kWeightsFileCrcKey);
  if (!isHex8(want))
    fail(std::string("metadata ") + kWeightsFileCrcKey + " '" + want +
         "' is not 8 lowercase hex digits");
  const std::string key = fileCrcPrefix();
  const std::string_view header(p + 8, n);
  const size_t at = header.find(key);
  if (at == std::string_view::npos || header.find(key, at + 1) != std::string_view::npos ||
      header.compare(at + key.size(), 8, want) != 0)
    fail(std::string("metadata ") + kWeightsFileCrcKey + " must appear once in the header, as " +
         key + "<8 hex digits>\" (as fcmnet writes it)");
  const uint32_t got = fileCrc(p, size, 8 + at + key.size());
  if (got != static_cast<uint32_t>(std::strtoul(want.c_str(), nullptr, 16)))
    fail("CRC-32 mismatch: metadata " + std::string(kWeightsFileCrcKey) + " says " + want +
         ", the file has " + hex8(got) +
         " (header, metadata or data corrupted, or the file truncated)");
}

void compareConfig(const ModelConfig& got, const ModelConfig& want) {
  auto mism = [](const char* field, const std::string& g, const std::string& w) {
    fail(std::string("metadata ") + field + " is " + g + ", expected " + w);
  };
  if (got.variant != want.variant) mism("variant", toString(got.variant), toString(want.variant));
  if (got.num_agents != want.num_agents)
    mism("num_agents", std::to_string(got.num_agents), std::to_string(want.num_agents));
  if (got.hidden != want.hidden)
    mism("hidden", std::to_string(got.hidden), std::to_string(want.hidden));
  if (got.actor_embed != want.actor_embed)
    mism("actor_embed", std::to_string(got.actor_embed), std::to_string(want.actor_embed));
  if (got.critic_embed != want.critic_embed)
    mism("critic_embed", std::to_string(got.critic_embed), std::to_string(want.critic_embed));
  if (got.num_actions != want.num_actions)
    mism("num_actions", std::to_string(got.num_actions), std::to_string(want.num_actions));
  if (got.bits != want.bits) mism("bits", std::to_string(got.bits), std::to_string(want.bits));
  if (got.order != want.order) mism("order", toString(got.order), toString(want.order));
  if (got.loss_prob != want.loss_prob)
    mism("loss_prob", numStr(got.loss_prob), numStr(want.loss_prob));
  if (got.commnet_rounds != want.commnet_rounds)
    mism("commnet_rounds", std::to_string(got.commnet_rounds), std::to_string(want.commnet_rounds));
  if (got.binarizer != want.binarizer)
    mism("binarizer", toString(got.binarizer), toString(want.binarizer));
  if (got.input_fourier != want.input_fourier)
    mism("input_fourier", std::to_string(got.input_fourier), std::to_string(want.input_fourier));
  if (got.actor_input != want.actor_input)
    mism("actor_input", toString(got.actor_input), toString(want.actor_input));
  if (got.obsDim() != want.obsDim())
    mism("obs_dim", std::to_string(got.obsDim()), std::to_string(want.obsDim()));
  if (got.stateDim() != want.stateDim())
    mism("state_dim", std::to_string(got.stateDim()), std::to_string(want.stateDim()));
}

}  // namespace fcmnet::weights_detail
