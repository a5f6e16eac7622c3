#include "fcmnet/core/weights_file.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string_view>
#include <vector>

#include "fcmnet/core/io.h"
#include "fcmnet/core/network.h"
#include "weights_meta.h"

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "weight files are little-endian; this code assumes a little-endian host"
#endif

namespace fcmnet {

using nlohmann::json;

// The header helpers (weights_meta.cpp).
using weights_detail::checkFileCrc;
using weights_detail::compareConfig;
using weights_detail::fail;
using weights_detail::fileCrc;
using weights_detail::fileCrcPrefix;
using weights_detail::hex8;
using weights_detail::isHex8;
using weights_detail::maxDepth;
using weights_detail::metaEnum;
using weights_detail::metaInt;
using weights_detail::metaReal;
using weights_detail::metaStr;
using weights_detail::numStr;

namespace {
std::string saveImpl(const ModelConfig& config, const Parameters<float>& actor,
                     const Parameters<float>* critic, const uint32_t* signed_version,
                     const WeightsSigner* signer) {
  config.validate();
  const ParameterLayout la = actorSpec(config).layout(), lc = criticSpec(config).layout();
  if (actor.size() != la.size() || (critic && critic->size() != lc.size()))
    throw std::invalid_argument(
        "saveWeights: parameters do not match the config (actor " + std::to_string(actor.size()) +
        " vs " + std::to_string(la.size()) +
        (critic ? ", critic " + std::to_string(critic->size()) + " vs " + std::to_string(lc.size())
                : std::string()) +
        ")");
  std::vector<const Parameters<float>*> parts = {&actor};
  std::vector<const ParameterLayout*> layouts = {&la};
  if (critic) {
    parts.push_back(critic);
    layouts.push_back(&lc);
  }
  size_t floats = 0;
  for (const Parameters<float>* p : parts) {
    for (size_t i = 0; i < p->size(); ++i)
      if (!std::isfinite(p->data()[i]))
        throw std::invalid_argument(std::string("saveWeights: non-finite ") +
                                    (p == &actor ? "actor" : "critic") +
                                    " parameter at flat index " + std::to_string(i));
    floats += p->size();
  }
  std::string data(floats * sizeof(float), '\0');
  size_t at = 0;
  for (const Parameters<float>* p : parts) {
    std::memcpy(&data[0] + at, p->data(), p->size() * sizeof(float));
    at += p->size() * sizeof(float);
  }

  json header = json::object();
  json meta = json::object();
  meta["format"] = kWeightsFormat;
  meta["version"] = std::to_string(kWeightsVersion);
  meta["variant"] = toString(config.variant);
  meta["num_agents"] = std::to_string(config.num_agents);
  meta["obs_dim"] = std::to_string(config.obsDim());
  meta["state_dim"] = std::to_string(config.stateDim());
  meta["hidden"] = std::to_string(config.hidden);
  meta["actor_embed"] = std::to_string(config.actor_embed);
  meta["critic_embed"] = std::to_string(config.critic_embed);
  meta["num_actions"] = std::to_string(config.num_actions);
  meta["bits"] = std::to_string(config.bits);
  meta["order"] = toString(config.order);
  meta["loss_prob"] = numStr(config.loss_prob);
  meta["commnet_rounds"] = std::to_string(config.commnet_rounds);
  meta["binarizer"] = toString(config.binarizer);
  // Only when used: files of models without it stay byte for byte what they were.
  if (config.input_fourier > 0) meta["input_fourier"] = std::to_string(config.input_fourier);
  if (config.privileged()) meta["actor_input"] = toString(config.actor_input);
  if (config.task_obs_dim > 0 || config.task_state_dim > 0) meta["task_dims"] = "1";
  meta[kWeightsCriticKey] = critic ? kWeightsCriticIncluded : kWeightsCriticNone;
  meta["crc32"] = hex8(crc32(data.data(), data.size()));
  meta[kWeightsFileCrcKey] = "00000000";  // sealed below, once the file's bytes are known
  if (signed_version) {
    meta[kWeightsSignedVersionKey] = std::to_string(*signed_version);
    meta[kWeightsSignatureKey] = std::string(kWeightsSignatureHexDigits, '0');  // signed below
  }
  header["__metadata__"] = meta;
  size_t base = 0;
  for (const ParameterLayout* l : layouts) {
    for (const TensorInfo& t : l->tensors()) {
      json e = json::object();
      e["dtype"] = "F32";
      e["shape"] = t.shape;
      e["data_offsets"] = {(base + t.offset) * sizeof(float),
                           (base + t.offset + t.size) * sizeof(float)};
      header[t.name] = e;
    }
    base += l->size();
  }
  std::string h = header.dump();
  while ((8 + h.size()) % 8 != 0) h.push_back(' ');  // data 8-byte aligned (safetensors habit)
  std::string out(8, '\0');
  const uint64_t n = h.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  out += h;
  out += data;
  if (signer) {
    const std::string key = std::string("\"") + kWeightsSignatureKey + "\":\"";
    const size_t at = 8 + h.find(key) + key.size();
    const std::array<uint8_t, 64> sig = (*signer)(out);
    std::string hex;
    for (const uint8_t b : sig) {
      char buf[3];
      std::snprintf(buf, sizeof buf, "%02x", b);
      hex += buf;
    }
    out.replace(at, kWeightsSignatureHexDigits, hex);
  }
  const size_t digits = 8 + h.find(fileCrcPrefix()) + fileCrcPrefix().size();
  const std::string crc = hex8(fileCrc(out.data(), out.size(), digits));
  out.replace(digits, 8, crc);
  return out;
}
}  // namespace

std::string saveWeightsToBytes(const ModelConfig& config, const Parameters<float>& actor,
                               const Parameters<float>* critic) {
  return saveImpl(config, actor, critic, nullptr, nullptr);
}

std::string saveSignedWeightsToBytes(const WeightsFile& w, uint32_t signed_version,
                                     const WeightsSigner& signer) {
  return saveImpl(w.config, w.actor, w.has_critic ? &w.critic : nullptr, &signed_version, &signer);
}

void saveWeights(const std::string& path, const ModelConfig& config, const Parameters<float>& actor,
                 const Parameters<float>* critic) {
  writeFileAtomic(path, saveWeightsToBytes(config, actor, critic));
}

WeightsFile loadWeightsFromBytes(const void* bytes, size_t size, const ModelConfig* expected) {
  const char* p = static_cast<const char*>(bytes);
  if (size < 8)
    fail("file has " + std::to_string(size) + " bytes, too short for the 8-byte header length");
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= uint64_t(static_cast<unsigned char>(p[i])) << (8 * i);
  if (n < 2 || n > size - 8 || n > kMaxHeaderBytes)
    fail("header length " + std::to_string(n) + " out of bounds (file has " + std::to_string(size) +
         " bytes, header limit " + std::to_string(kMaxHeaderBytes) + ")");
  const char* hp = p + 8;
  if (maxDepth(hp, n) > 8) fail("header JSON is nested too deeply");
  const json header = json::parse(hp, hp + n, nullptr, false);
  if (header.is_discarded()) fail("header is not valid JSON");
  if (!header.is_object()) fail("header JSON is not an object");
  auto mit = header.find("__metadata__");
  if (mit == header.end() || !mit->is_object()) fail("header has no __metadata__ object");
  const json& meta = *mit;
  if (metaStr(meta, "format") != kWeightsFormat)
    fail("metadata format is '" + metaStr(meta, "format") + "', expected '" + kWeightsFormat + "'");
  WeightsFile wf;
  wf.format_version = metaInt(meta, "version");
  if (wf.format_version == kWeightsVersion)
    checkFileCrc(p, size, n, meta);  // before anything else is believed of the header
  else if (wf.format_version == 1)
    wf.integrity_note =
        "format version 1: its CRC-32 covers the tensor data only, not the header and metadata "
        "(fcmnet export re-saves it as version " +
        std::to_string(kWeightsVersion) + ", whose CRC covers the whole file)";
  else
    fail("metadata version " + metaStr(meta, "version") + " is not supported (expected 1 or " +
         std::to_string(kWeightsVersion) + ")");
  ModelConfig& c = wf.config;
  c.variant = metaEnum(meta, "variant", parseVariant);
  c.num_agents = metaInt(meta, "num_agents");
  c.hidden = metaInt(meta, "hidden");
  c.actor_embed = metaInt(meta, "actor_embed");
  c.critic_embed = metaInt(meta, "critic_embed");
  c.num_actions = metaInt(meta, "num_actions");
  c.bits = metaInt(meta, "bits");
  c.order = metaEnum(meta, "order", parseMessageOrder);
  c.loss_prob = metaReal(meta, "loss_prob");
  c.commnet_rounds = metaInt(meta, "commnet_rounds");
  // Optional: files written before the key existed execute with the sign (docs/design.md §2).
  if (meta.contains("binarizer")) c.binarizer = metaEnum(meta, "binarizer", parseBinarizer);
  if (meta.contains("input_fourier")) c.input_fourier = metaInt(meta, "input_fourier");
  if (meta.contains("actor_input")) c.actor_input = metaEnum(meta, "actor_input", parseActorInput);
  // Another task's sizes (ModelConfig::task_obs_dim): obs_dim / state_dim are then the task's.
  if (meta.contains("task_dims")) {
    c.task_obs_dim = metaInt(meta, "obs_dim");
    c.task_state_dim = metaInt(meta, "state_dim");
  }
  try {
    c.validate();
  } catch (const std::invalid_argument& e) {
    fail(std::string("metadata: ") + e.what());
  }
  if (metaInt(meta, "obs_dim") != c.obsDim())
    fail("metadata obs_dim " + metaStr(meta, "obs_dim") + " does not match num_agents " +
         std::to_string(c.num_agents) + " (expected " + std::to_string(c.obsDim()) + ")");
  if (metaInt(meta, "state_dim") != c.stateDim())
    fail("metadata state_dim " + metaStr(meta, "state_dim") + " does not match num_agents " +
         std::to_string(c.num_agents) + " (expected " + std::to_string(c.stateDim()) + ")");
  if (expected) compareConfig(c, *expected);
  const std::string& crc_s = metaStr(meta, "crc32");
  if (!isHex8(crc_s)) fail("metadata crc32 '" + crc_s + "' is not 8 lowercase hex digits");
  const uint32_t crc_file = static_cast<uint32_t>(std::strtoul(crc_s.c_str(), nullptr, 16));
  for (auto it = meta.begin(); it != meta.end(); ++it)
    if (!it->is_string()) fail("metadata '" + it.key() + "' must be a string");
  // A signed file: the signature's form here; whether it verifies, verifyWeightsSignature.
  if (meta.contains(kWeightsSignatureKey) || meta.contains(kWeightsSignedVersionKey)) {
    if (wf.format_version < 2) fail("metadata: a version 1 file cannot be signed");
    const std::string& sig = metaStr(meta, kWeightsSignatureKey);
    if (sig.size() != kWeightsSignatureHexDigits ||
        sig.find_first_not_of("0123456789abcdef") != std::string::npos)
      fail(std::string("metadata ") + kWeightsSignatureKey + " is not " +
           std::to_string(kWeightsSignatureHexDigits) + " lowercase hex digits");
    const std::string& v = metaStr(meta, kWeightsSignedVersionKey);
    errno = 0;
    char* end = nullptr;
    const unsigned long long sv = std::strtoull(v.c_str(), &end, 10);
    if (v.empty() || v.size() > 10 || v.find_first_not_of("0123456789") != std::string::npos ||
        *end != '\0' || errno == ERANGE || sv > 0xffffffffULL)
      fail(std::string("metadata ") + kWeightsSignedVersionKey + " = '" + v +
           "' is not a version (0..4294967295)");
    wf.is_signed = true;
    wf.signed_version = static_cast<uint32_t>(sv);
  }
  // No `critic` key: a file written before actor-only files existed, which always holds a critic.
  if (meta.contains(kWeightsCriticKey)) {
    const std::string& v = metaStr(meta, kWeightsCriticKey);
    if (v != kWeightsCriticIncluded && v != kWeightsCriticNone)
      fail(std::string("metadata '") + kWeightsCriticKey + "' = '" + v + "', expected '" +
           kWeightsCriticIncluded + "' or '" + kWeightsCriticNone + "'");
    wf.has_critic = v == kWeightsCriticIncluded;
  }

  const ParameterLayout la = actorSpec(c).layout(), lc = criticSpec(c).layout();
  wf.actor = Parameters<float>(la);
  if (wf.has_critic) wf.critic = Parameters<float>(lc);
  const size_t data_size = size - 8 - n;
  const char* data = hp + n;
  struct Range {
    uint64_t begin, end;
    const TensorInfo* t;
    float* dst;
  };
  std::vector<Range> ranges;
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__") continue;
    const TensorInfo* t = la.tryFind(it.key());
    Parameters<float>* dst = &wf.actor;
    if (!t && !wf.has_critic && it.key().compare(0, 7, "critic.") == 0)
      fail("tensor '" + it.key() + "' in an actor-only file (metadata " + kWeightsCriticKey +
           " = " + kWeightsCriticNone + ")");
    if (!t) {
      t = lc.tryFind(it.key());
      dst = &wf.critic;
    }
    if (!t) fail("unexpected tensor '" + it.key() + "' for this config");
    const json& e = *it;
    if (!e.is_object()) fail("tensor '" + t->name + "': entry is not an object");
    auto dt = e.find("dtype");
    if (dt == e.end() || !dt->is_string() || dt->get_ref<const std::string&>() != "F32")
      fail("tensor '" + t->name + "': dtype must be \"F32\"");
    auto sh = e.find("shape");
    if (sh == e.end() || !sh->is_array()) fail("tensor '" + t->name + "': shape missing");
    bool ok = sh->size() == t->shape.size();
    for (size_t i = 0; ok && i < t->shape.size(); ++i)
      ok = (*sh)[i].is_number_unsigned() && (*sh)[i].get<uint64_t>() == uint64_t(t->shape[i]);
    if (!ok) {
      std::string want = "[";
      for (size_t i = 0; i < t->shape.size(); ++i)
        want += (i ? "," : "") + std::to_string(t->shape[i]);
      fail("tensor '" + t->name + "': shape " + sh->dump() + ", expected " + want + "]");
    }
    auto off = e.find("data_offsets");
    if (off == e.end() || !off->is_array() || off->size() != 2 || !(*off)[0].is_number_unsigned() ||
        !(*off)[1].is_number_unsigned())
      fail("tensor '" + t->name + "': data_offsets must be two unsigned integers");
    const uint64_t b = (*off)[0].get<uint64_t>(), en = (*off)[1].get<uint64_t>();
    if (b > en || en > data_size)
      fail("tensor '" + t->name + "': data_offsets [" + std::to_string(b) + ", " +
           std::to_string(en) + "] outside the data section of " + std::to_string(data_size) +
           " bytes");
    if (en - b != uint64_t(t->size) * sizeof(float))
      fail("tensor '" + t->name + "': " + std::to_string(en - b) + " bytes, expected " +
           std::to_string(t->size * sizeof(float)));
    ranges.push_back({b, en, t, dst->data() + t->offset});
  }
  for (const TensorInfo& t : la.tensors())
    if (!header.contains(t.name)) fail("missing tensor '" + t.name + "'");
  if (wf.has_critic)
    for (const TensorInfo& t : lc.tensors())
      if (!header.contains(t.name))
        fail("missing tensor '" + t.name + "' (the file claims a critic: " +
             (meta.contains(kWeightsCriticKey)
                  ? std::string("metadata ") + kWeightsCriticKey + " = " + kWeightsCriticIncluded
                  : std::string("no '") + kWeightsCriticKey + "' key, a file with actor + critic") +
             ")");
  std::sort(ranges.begin(), ranges.end(),
            [](const Range& a, const Range& b) { return a.begin < b.begin; });
  uint64_t pos = 0;
  for (const Range& r : ranges) {
    if (r.begin != pos)
      fail("tensor '" + r.t->name + "' starts at byte " + std::to_string(r.begin) + ", expected " +
           std::to_string(pos) + " (tensors must tile the data section without gaps or overlap)");
    pos = r.end;
  }
  if (pos != data_size)
    fail("data section has " + std::to_string(data_size) + " bytes, the tensors cover " +
         std::to_string(pos));
  const uint32_t crc_data = crc32(data, data_size);
  if (crc_data != crc_file)
    fail("CRC-32 mismatch: metadata says " + crc_s + ", data has " + hex8(crc_data) +
         " (corrupted or truncated data)");
  for (const Range& r : ranges) {
    std::memcpy(r.dst, data + r.begin, r.end - r.begin);
    for (size_t i = 0; i < r.t->size; ++i)
      if (!std::isfinite(r.dst[i]))
        fail("tensor '" + r.t->name + "' holds a non-finite value at index " + std::to_string(i));
  }
  return wf;
}

WeightsFile loadWeights(const std::string& path, const ModelConfig* expected) {
  std::string bytes;
  try {
    bytes = readFile(path, size_t(1) << 31);
  } catch (const std::exception& e) {
    throw WeightsError(std::string("weights: ") + e.what());
  }
  try {
    return loadWeightsFromBytes(bytes, expected);
  } catch (const WeightsError& e) {
    throw WeightsError(path + ": " + e.what());
  }
}

WeightsFile averageWeights(const std::vector<WeightsFile>& files,
                           const std::vector<std::string>& names) {
  if (files.empty()) throw std::invalid_argument("averageWeights: no weight file to average");
  auto name = [&](size_t i) {
    return i < names.size() ? names[i] : "file " + std::to_string(i + 1);
  };
  bool critic = true;
  for (size_t i = 0; i < files.size(); ++i) {
    if (files[i].config != files[0].config)
      throw std::invalid_argument(
          "averageWeights: " + name(i) + " is " + files[i].config.describe() + ", " + name(0) +
          " is " + files[0].config.describe() + " (only one model's weights average)");
    critic = critic && files[i].has_critic;
  }
  auto mean = [&](const Parameters<float> WeightsFile::*part) {
    const Parameters<float>& first = files[0].*part;
    std::vector<double> sum(first.size(), 0.0);
    for (const WeightsFile& f : files) {
      const float* d = (f.*part).data();
      for (size_t j = 0; j < sum.size(); ++j) sum[j] += d[j];
    }
    Parameters<float> out(first.layout());
    for (size_t j = 0; j < sum.size(); ++j) out.data()[j] = float(sum[j] / double(files.size()));
    return out;
  };
  WeightsFile out;
  out.config = files[0].config;
  out.actor = mean(&WeightsFile::actor);
  out.has_critic = critic;
  if (critic) out.critic = mean(&WeightsFile::critic);
  return out;
}

}  // namespace fcmnet
