// The weights file's checks: damaged bytes, another model, bad header fields, single-bit
// flips in the metadata, version-1 files, mutation fuzz. Each error names what is wrong.
#include <gtest/gtest.h>

#include <unistd.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>

#include "enum_test_util.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/weights_file.h"
#include "model_test_util.h"
#include "weights_test_util.h"

namespace fcmnet {
namespace {

using test::errorOf;
using test::fileCrcBySpec;
using test::Fixture;
using test::hex8;
using test::join;
using test::make;
using test::split;
using test::toVersion1;

// Each case damages a valid file in one way; the error names what is wrong.
struct DamageCase {
  const char* what;
  std::function<std::string(const std::string&)> damage;
  const char* expected;
};

TEST(NnWeights, RejectsDamagedBytes) {
  const std::string b = make(ModelConfig{}).bytes;
  const std::vector<DamageCase> cases = {
      {"truncated to 5 bytes", [](const std::string& s) { return s.substr(0, 5); }, "too short"},
      {"truncated in the header", [](const std::string& s) { return s.substr(0, 100); },
       "header length"},
      // a version 2 file: its whole-file CRC, checked first, catches the truncation
      {"truncated data", [](const std::string& s) { return s.substr(0, s.size() - 4); },
       "CRC-32 mismatch"},
      {"a bit flipped in the data",
       [](std::string s) {
         s[s.size() - 1000] ^= 0x10;
         return s;
       },
       "CRC-32 mismatch"},
      {"oversized header length",
       [](std::string s) {
         const uint64_t huge = uint64_t(1) << 40;
         std::memcpy(&s[0], &huge, 8);
         return s;
       },
       "out of bounds"},
      {"garbage JSON",
       [](std::string s) {
         s[8] = '#';
         return s;
       },
       "not valid JSON"},
      {"a header that is an array",
       [](const std::string&) {
         return join(nlohmann::json::array({1, 2}), "");
       },
       "not an object"},
      {"deeply nested JSON",
       [](const std::string&) {
         return join(nlohmann::json::parse("[[[[[[[[[[[[1]]]]]]]]]]]]"), "");
       },
       "deeply"},
      {"file_crc32 not hex (not resealed)",
       [](std::string s) {
         s[s.find("\"file_crc32\":\"") + 20] = 'g';
         return s;
       },
       "not 8 lowercase hex digits"},
      {"file_crc32 not hex, quoted",
       [](std::string s) {
         s[s.find("\"file_crc32\":\"") + 20] = 'g';
         return s;
       },
       "file_crc32 '"},
  };
  for (const DamageCase& k : cases) {
    SCOPED_TRACE(k.what);
    const std::string error = errorOf(k.damage(b));
    EXPECT_NE(error.find(k.expected), std::string::npos) << error;
  }
}

TEST(NnWeights, RejectsAnotherModelNamingTheField) {
  const ModelConfig c;
  const std::string b = make(c).bytes;
  struct Case {
    std::function<void(ModelConfig&)> change;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {[](ModelConfig& m) { m.variant = Variant::kNocomm; }, "variant is fcmnet, expected nocomm"},
      {[](ModelConfig& m) { m.num_agents = 4; }, "num_agents is 5, expected 4"},
      {[](ModelConfig& m) { m.bits = 20; }, "bits is 0, expected 20"},
  };
  for (const Case& k : cases) {
    SCOPED_TRACE(k.expected);
    ModelConfig other = c;
    k.change(other);
    const std::string error = errorOf(b, &other);
    EXPECT_NE(error.find(k.expected), std::string::npos) << error;
  }
}

// Each case edits the header (and maybe the data) of a valid file and seals it again (join
// recomputes the file CRC), so the check that fires is the one named.
TEST(NnWeights, RejectsBadHeaderFields) {
  auto [h, data] = split(make(ModelConfig{}).bytes);
  using Edit = std::function<void(nlohmann::json&, std::string&)>;
  const std::vector<std::pair<Edit, const char*>> cases = {
      {[](auto& j, auto&) {
         j["actor.head.weight"]["shape"] = {5, 383};
       },
       "'actor.head.weight': shape [5,383], expected [5,384]"},
      {[](auto& j, auto&) { j["actor.head.bias"]["dtype"] = "F16"; }, "dtype"},
      {[](auto& j, auto&) { j.erase("critic.memory.weight_hh"); },
       "missing tensor 'critic.memory.weight_hh'"},
      {[](auto& j, auto&) { j["actor.extra"] = j["actor.head.bias"]; },
       "unexpected tensor 'actor.extra'"},
      {[](auto& j, auto&) { j["__metadata__"]["format"] = "pytorch"; }, "format"},
      {[](auto& j, auto&) { j["__metadata__"]["variant"] = "gru"; }, "ModelConfig.variant = 'gru'"},
      {[](auto& j, auto&) { j["__metadata__"]["hidden"] = "6x4"; },
       "'hidden' = '6x4' is not an integer"},
      {[](auto& j, auto&) { j["__metadata__"]["obs_dim"] = "11"; }, "obs_dim"},
      {[](auto& j, auto&) { j["__metadata__"]["version"] = "3"; }, "version"},
      {[](auto& j, auto&) { j["__metadata__"].erase("crc32"); }, "crc32"},
      {[](auto& j, auto&) { j["__metadata__"].erase("file_crc32"); }, "missing 'file_crc32'"},
      {[](auto& j, auto&) { j.erase("__metadata__"); }, "__metadata__"},
      // overlapping ranges: two tensors' offsets of different sizes
      {[](auto& j, auto&) {
         j["actor.head.bias"]["data_offsets"] = j["actor.encoder.bias"]["data_offsets"];
       },
       "actor.head.bias"},
      {[](auto& j, auto&) {
         j["actor.head.bias"]["data_offsets"] = {-4, 16};
       },
       "data_offsets"},
      // a NaN with a matching data CRC
      {[](auto& j, std::string& d) {
         const float nan = NAN;
         std::memcpy(&d[4 * 10], &nan, 4);
         char buf[9];
         std::snprintf(buf, sizeof buf, "%08x", crc32(d.data(), d.size()));
         j["__metadata__"]["crc32"] = buf;
       },
       "non-finite"},
      // extra data after the tensors
      {[](auto&, std::string& d) { d += "xxxx"; }, "tensors cover"},
  };
  for (const auto& [edit, expected] : cases) {
    SCOPED_TRACE(expected);
    nlohmann::json h2 = h;
    std::string d2 = data;
    edit(h2, d2);
    const std::string error = errorOf(join(h2, d2));
    EXPECT_NE(error.find(expected), std::string::npos) << error;
  }
}

// The data CRC alone let single-bit flips in the metadata through: a file loaded with another
// commnet_rounds or critic_embed. Every single-bit flip anywhere in a new file's 8-byte length
// and header (metadata included), full and actor-only, is rejected.
TEST(NnWeights, MetadataBitFlipsAreRejected) {
  ModelConfig c = test::smallConfig(Variant::kCommnet, 3);
  const Fixture f = make(c);
  for (const std::string* base : {&f.bytes, &f.actor_only}) {
    SCOPED_TRACE(base == &f.bytes ? "full file" : "actor-only file");
    uint64_t hn = 0;
    std::memcpy(&hn, base->data(), 8);
    const size_t meta_at = base->find("\"__metadata__\"");
    ASSERT_LT(meta_at, 8 + hn);
    const size_t meta_end = base->find('}', meta_at);
    int accepted = 0, accepted_in_metadata = 0, flips = 0;
    std::string first;
    for (size_t pos = 0; pos < 8 + hn; ++pos)
      for (int bit = 0; bit < 8; ++bit) {
        std::string m = *base;
        m[pos] = static_cast<char>(m[pos] ^ (1u << bit));
        ++flips;
        try {
          const WeightsFile w = loadWeightsFromBytes(m);
          ++accepted;
          if (pos > meta_at && pos < meta_end) ++accepted_in_metadata;
          if (first.empty())
            first = "byte " + std::to_string(pos) + " bit " + std::to_string(bit) + ": " +
                    w.config.describe();
        } catch (const WeightsError&) {
        }
      }
    EXPECT_GT(flips, 8 * 200);
    EXPECT_EQ(accepted, 0) << accepted_in_metadata << " in the metadata; first " << first;
  }
  // The two: a flipped digit of commnet_rounds and of critic_embed.
  for (const char* key : {"commnet_rounds", "critic_embed"}) {
    std::string m = f.bytes;
    const size_t at = m.find(std::string("\"") + key + "\":\"");
    ASSERT_NE(at, std::string::npos) << key;
    m[at + std::strlen(key) + 4] ^= 0x01;  // first digit of the value
    EXPECT_NE(errorOf(m).find("CRC-32 mismatch"), std::string::npos) << key << ": " << errorOf(m);
  }
}

// Files written before the file CRC (version 1: the CRC covers the data only) still load, with a
// note saying so; every shipped model is one. New files carry no note.
TEST(NnWeights, Version1FilesLoadWithANote) {
  const ModelConfig c = test::smallConfig();
  const Fixture f = make(c);
  EXPECT_EQ(loadWeightsFromBytes(f.bytes).integrity_note, "");
  auto [h, data] = split(f.bytes);
  toVersion1(h);
  const WeightsFile w = loadWeightsFromBytes(join(h, data), &c);
  EXPECT_EQ(w.format_version, 1);
  EXPECT_NE(w.integrity_note.find("version 1"), std::string::npos) << w.integrity_note;
  EXPECT_NE(w.integrity_note.find("data only"), std::string::npos) << w.integrity_note;
  EXPECT_EQ(0, std::memcmp(w.actor.data(), f.actor.data(), f.actor.size() * 4));
  // Its data CRC is still checked.
  std::string flipped = join(h, data);
  flipped[flipped.size() - 5] ^= 0x04;
  EXPECT_NE(errorOf(flipped).find("CRC-32 mismatch"), std::string::npos);
  // A version 1 file re-saved is a version 2 file, byte for byte what a fresh save writes.
  EXPECT_EQ(saveWeightsToBytes(w), f.bytes);
  // The shipped models written before version 2 still load, each with the note; those written
  // since are version 2, without one.
  int shipped_v1 = 0;
  for (const auto& entry : std::filesystem::directory_iterator("models")) {
    if (entry.path().extension() != ".safetensors") continue;
    SCOPED_TRACE(entry.path().string());
    const WeightsFile m = loadWeights(entry.path().string());
    if (m.format_version == 1) {
      EXPECT_FALSE(m.integrity_note.empty());
      ++shipped_v1;
    } else {
      EXPECT_EQ(m.format_version, 2);
      EXPECT_TRUE(m.integrity_note.empty()) << m.integrity_note;
    }
  }
  EXPECT_GE(shipped_v1, 8);
}

/// Random mutations of a valid file (byte flips, truncation, byte runs in the header) for a
/// bounded time, full and actor-only files alike: every load either succeeds or throws
/// WeightsError; nothing else escapes. A load that succeeds returns a consistent file.
TEST(NnWeights, MutationFuzz) {
  ModelConfig c = test::smallConfig();
  c.bits = 3;
  const Fixture f = make(c);
  for (const std::string* base : {&f.bytes, &f.actor_only}) {
    SCOPED_TRACE(base == &f.bytes ? "full file" : "actor-only file");
    uint64_t hn = 0;
    std::memcpy(&hn, base->data(), 8);
    Rng rng(2024);
    const auto t0 = std::chrono::steady_clock::now();
    int runs = 0, ok = 0;
    while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(1500)) {
      std::string m = *base;
      const int kind = int(rng.uniformInt(5));
      if (kind == 4) {
        // Relabel the file: metadata critic "none" <-> "included" (header length fixed up), so
        // the structure is valid and only the critic check can reject it.
        const std::string none = "\"critic\":\"none\"", incl = "\"critic\":\"included\"";
        std::string h = m.substr(8, hn);
        size_t k = h.find(none);
        if (k != std::string::npos)
          h.replace(k, none.size(), incl);
        else if ((k = h.find(incl)) != std::string::npos)
          h.replace(k, incl.size(), none);
        const uint64_t n2 = h.size();
        std::memcpy(&m[0], &n2, 8);
        m = m.substr(0, 8) + h + m.substr(8 + hn);
      }
      const int edits = kind == 4 ? int(rng.uniformInt(2)) : 1 + int(rng.uniformInt(4));
      for (int e = 0; e < edits; ++e) {
        const size_t limit = kind == 0 ? m.size() : std::min<size_t>(m.size(), 8 + hn);
        const size_t pos = rng.uniformInt(limit);
        if (kind == 3)
          m.resize(rng.uniformInt(m.size() + 1));
        else if (kind == 2)
          m[pos] = "{}[]\",:0123456789-e. \\"[rng.uniformInt(22)];
        else
          m[pos] = static_cast<char>(m[pos] ^ (1u << rng.uniformInt(8)));
        if (m.empty()) break;
      }
      try {
        const WeightsFile w = loadWeightsFromBytes(m);
        EXPECT_FALSE(kind == 4 && edits == 0) << "a relabelled file was accepted";
        EXPECT_EQ(w.actor.size(), actorSpec(w.config).layout().size());
        EXPECT_EQ(w.critic.size(), w.has_critic ? criticSpec(w.config).layout().size() : 0u);
        ++ok;
      } catch (const WeightsError&) {
      }
      ++runs;
    }
    EXPECT_GT(runs, 300);
    EXPECT_LT(ok, runs);
  }
}

}  // namespace
}  // namespace fcmnet

FCMNET_GTEST_MAIN
