// Weight files: round trip (full and actor-only), every rejection, files written before
// actor-only files existed, a bounded random-mutation fuzz loop; the LSTM cell against
// independently computed reference values.
#include <gtest/gtest.h>

#include <unistd.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "enum_test_util.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/weights_file.h"
#include "lstm_kernels.h"  // src/model: the model's internal kernels
#include "model_test_util.h"

namespace fcmnet {
namespace {

/// A temporary file name of this process alone: ctest runs test_model_weights and its
/// _noavx512 twin at the same time, and a shared name let one remove the other's file.
std::string uniqueTempPath(const std::string& name) {
  return ::testing::TempDir() + "/" + std::to_string(::getpid()) + "_" + name;
}

struct Fixture {
  ModelConfig config;
  Parameters<float> actor, critic;
  std::string bytes;       ///< actor + critic
  std::string actor_only;  ///< the same actor, no critic
};

Fixture make(const ModelConfig& c) {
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

std::string errorOf(const std::string& bytes, const ModelConfig* expected = nullptr) {
  try {
    loadWeightsFromBytes(bytes, expected);
  } catch (const WeightsError& e) {
    return e.what();
  }
  return "";
}

/// Splits a file into (header JSON, data) and rebuilds one from them.
std::pair<nlohmann::json, std::string> split(const std::string& b) {
  uint64_t n = 0;
  std::memcpy(&n, b.data(), 8);
  return {nlohmann::json::parse(b.substr(8, n)), b.substr(8 + n)};
}
/// The file CRC of a version-2 file, by the format's rule: CRC-32 of every byte of the file with
/// the 8 hex digits of metadata `file_crc32` read as "00000000" (written without spaces).
uint32_t fileCrcBySpec(std::string b) {
  const std::string key = "\"file_crc32\":\"";
  const size_t at = b.find(key);
  if (at == std::string::npos) return 0;
  b.replace(at + key.size(), 8, "00000000");
  return crc32(b.data(), b.size());
}
std::string hex8(uint32_t v) {
  char buf[9];
  std::snprintf(buf, sizeof buf, "%08x", v);
  return buf;
}
/// Rebuilds a file from (header JSON, data). A header with `file_crc32` (version 2) is sealed
/// again, so that an edit reaches the checks after the file CRC.
std::string join(const nlohmann::json& h, const std::string& data) {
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
void toVersion1(nlohmann::json& h) {
  h["__metadata__"]["version"] = "1";
  h["__metadata__"].erase("file_crc32");
}

TEST(NnWeights, RoundTripEveryVariant) {
  for (const Variant v : {Variant::kFcmnet, Variant::kNocomm, Variant::kCommnet}) {
    ModelConfig c;
    c.variant = v;
    if (c.variant == Variant::kFcmnet) {
      c.bits = 20;
      c.order = MessageOrder::kRandom;
      c.loss_prob = 0.03;
    }
    if (c.variant == Variant::kCommnet) c.commnet_rounds = 2;
    const Fixture f = make(c);
    const WeightsFile w = loadWeightsFromBytes(f.bytes, &c);
    EXPECT_EQ(w.config, c);
    ASSERT_EQ(w.actor.size(), f.actor.size());
    EXPECT_EQ(0, std::memcmp(w.actor.data(), f.actor.data(), f.actor.size() * 4));
    EXPECT_EQ(0, std::memcmp(w.critic.data(), f.critic.data(), f.critic.size() * 4));
    EXPECT_EQ(loadWeightsFromBytes(f.bytes).config, c);  // no expected config
  }
}

TEST(NnWeights, EnumWordsRoundTrip) {
  using test::expectEnumWords;
  expectEnumWords(
      "ModelConfig.x", parseVariant,
      {{Variant::kFcmnet, "fcmnet"}, {Variant::kNocomm, "nocomm"}, {Variant::kCommnet, "commnet"}},
      "fcmnet|nocomm|commnet");
  expectEnumWords("ModelConfig.x", parseMessageOrder,
                  {{MessageOrder::kFixed, "fixed"}, {MessageOrder::kRandom, "random"}},
                  "fixed|random");
  expectEnumWords("ModelConfig.x", parseBinarizer,
                  {{Binarizer::kSign, "sign"}, {Binarizer::kStochastic, "stochastic"}},
                  "sign|stochastic");
  expectEnumWords("ModelConfig.x", parseActorInput,
                  {{ActorInput::kObservation, "observation"},
                   {ActorInput::kState, "state"},
                   {ActorInput::kOwnState, "own_state"}},
                  "observation|state|own_state");
}

TEST(NnWeights, ActorOnlyRoundTripEveryVariant) {
  for (const Variant v : {Variant::kFcmnet, Variant::kNocomm, Variant::kCommnet}) {
    ModelConfig c;
    c.variant = v;
    if (c.variant == Variant::kFcmnet) {
      c.bits = 20;
      c.order = MessageOrder::kRandom;
      c.loss_prob = 0.03;
    }
    if (c.variant == Variant::kCommnet) c.commnet_rounds = 2;
    const Fixture f = make(c);
    const WeightsFile w = loadWeightsFromBytes(f.actor_only, &c);
    EXPECT_EQ(w.config, c);
    EXPECT_FALSE(w.has_critic);
    EXPECT_EQ(w.critic.size(), 0u);
    EXPECT_TRUE(w.critic.tensors().empty());
    ASSERT_EQ(w.actor.size(), f.actor.size());
    EXPECT_EQ(0, std::memcmp(w.actor.data(), f.actor.data(), f.actor.size() * 4));
    // Saving what was loaded gives the same bytes (actor-only stays actor-only).
    EXPECT_EQ(saveWeightsToBytes(w), f.actor_only);
    // The full file says it holds a critic.
    const WeightsFile full = loadWeightsFromBytes(f.bytes, &c);
    EXPECT_TRUE(full.has_critic);
    EXPECT_EQ(saveWeightsToBytes(full), f.bytes);
    // The actor-only data section is the full file's actor part, and nothing else.
    const auto [ha, da] = split(f.actor_only);
    const auto [hf, df] = split(f.bytes);
    EXPECT_EQ(da.size(), f.actor.size() * 4);
    EXPECT_EQ(da, df.substr(0, da.size()));
    EXPECT_EQ(ha["__metadata__"]["critic"], "none");
    EXPECT_EQ(hf["__metadata__"]["critic"], "included");
    for (auto it = ha.begin(); it != ha.end(); ++it)
      EXPECT_NE(it.key().rfind("critic.", 0), 0u) << it.key();
  }
}

TEST(NnWeights, ActorOnlyIsMuchSmallerForTheDefaultModel) {
  const Fixture f = make(ModelConfig{});
  // n = 5: actor about 1.2 MB, actor + critic about 3.2 MB.
  EXPECT_LT(f.actor_only.size(), size_t(1300000));
  EXPECT_GT(f.bytes.size(), size_t(3000000));
}

TEST(NnWeights, SaveActorOnlyToDisk) {
  const Fixture f = make(ModelConfig{});
  const std::string path = uniqueTempPath("fcmnet_weights_actor_only.safetensors");
  saveWeights(path, f.config, f.actor);
  EXPECT_EQ(readFile(path), f.actor_only);
  const WeightsFile w = loadWeights(path, &f.config);
  EXPECT_FALSE(w.has_critic);
  EXPECT_EQ(0, std::memcmp(w.actor.data(), f.actor.data(), f.actor.size() * 4));
  std::remove(path.c_str());
}

// averageWeights: the element-wise mean, computed here independently per parameter in double.
TEST(NnWeights, AverageIsTheElementWiseMean) {
  const ModelConfig c = test::smallConfig();
  std::vector<WeightsFile> files(3);
  for (int k = 0; k < 3; ++k) {
    files[k] = {c,
                Parameters<float>(actorSpec(c).layout()),
                Parameters<float>(criticSpec(c).layout()),
                true,
                kWeightsVersion,
                ""};
    initParameters(actorSpec(c), files[k].actor, 10 + k);
    initParameters(criticSpec(c), files[k].critic, 20 + k);
  }
  const WeightsFile m = averageWeights(files);
  EXPECT_EQ(m.config, c);
  ASSERT_TRUE(m.has_critic);
  ASSERT_EQ(m.actor.size(), files[0].actor.size());
  ASSERT_EQ(m.critic.size(), files[0].critic.size());
  int differ = 0;
  for (size_t j = 0; j < m.actor.size(); ++j) {
    const double want = (double(files[0].actor.data()[j]) + double(files[1].actor.data()[j]) +
                         double(files[2].actor.data()[j])) /
                        3.0;
    ASSERT_EQ(m.actor.data()[j], float(want)) << "actor " << j;
    differ += files[0].actor.data()[j] != files[1].actor.data()[j];
  }
  EXPECT_GT(differ, int(m.actor.size() / 2)) << "the inputs should differ";
  for (size_t j = 0; j < m.critic.size(); ++j) {
    const double want = (double(files[0].critic.data()[j]) + double(files[1].critic.data()[j]) +
                         double(files[2].critic.data()[j])) /
                        3.0;
    ASSERT_EQ(m.critic.data()[j], float(want)) << "critic " << j;
  }
  // One file: itself. The result saves and loads as a valid file.
  const WeightsFile one = averageWeights({files[1]});
  EXPECT_EQ(0, std::memcmp(one.actor.data(), files[1].actor.data(), one.actor.size() * 4));
  EXPECT_EQ(loadWeightsFromBytes(saveWeightsToBytes(m)).config, c);
  // A file without a critic: the mean has none.
  files[2].has_critic = false;
  files[2].critic = Parameters<float>();
  EXPECT_FALSE(averageWeights(files).has_critic);
}

TEST(NnWeights, AverageRejectsOtherModelsAndNoFiles) {
  EXPECT_THROW(averageWeights({}), std::invalid_argument);
  const ModelConfig a = test::smallConfig();
  ModelConfig b = a;
  b.hidden = a.hidden * 2;
  std::vector<WeightsFile> files = {{a, Parameters<float>(actorSpec(a).layout()),
                                     Parameters<float>(), false, kWeightsVersion, ""},
                                    {b, Parameters<float>(actorSpec(b).layout()),
                                     Parameters<float>(), false, kWeightsVersion, ""}};
  try {
    averageWeights(files, {"first.safetensors", "second.safetensors"});
    FAIL() << "configs differ";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("second.safetensors"), std::string::npos) << m;
    EXPECT_NE(m.find("first.safetensors"), std::string::npos) << m;
    EXPECT_NE(m.find("hidden=" + std::to_string(b.hidden)), std::string::npos) << m;
  }
}

TEST(NnWeights, SaveRejectsMismatchedParameters) {
  const Fixture f = make(test::smallConfig());
  Parameters<float> wrong(criticSpec(f.config).layout());
  EXPECT_THROW(saveWeightsToBytes(f.config, wrong), std::invalid_argument);
  const Parameters<float> empty;
  EXPECT_THROW(saveWeightsToBytes(f.config, f.actor, empty), std::invalid_argument);
  Parameters<float> nan_actor = f.actor;
  nan_actor.data()[3] = NAN;
  EXPECT_THROW(saveWeightsToBytes(f.config, nan_actor), std::invalid_argument);
}

/// Files written before actor-only files existed have no `critic` metadata key and hold a critic.
TEST(NnWeights, FilesWithoutTheCriticKeyLoadAsBefore) {
  const ModelConfig c = test::smallConfig();
  const Fixture f = make(c);
  auto [h, data] = split(f.bytes);
  toVersion1(h);
  h["__metadata__"].erase("critic");
  const std::string old = join(h, data);
  const WeightsFile w = loadWeightsFromBytes(old, &c);
  EXPECT_TRUE(w.has_critic);
  ASSERT_EQ(w.critic.size(), f.critic.size());
  EXPECT_EQ(0, std::memcmp(w.actor.data(), f.actor.data(), f.actor.size() * 4));
  EXPECT_EQ(0, std::memcmp(w.critic.data(), f.critic.data(), f.critic.size() * 4));
  // Such a file without its critic tensors is still rejected: it claims a critic.
  nlohmann::json h2 = h;
  h2.erase("critic.head.bias");
  const std::string e = errorOf(join(h2, data));
  EXPECT_NE(e.find("missing tensor 'critic.head.bias'"), std::string::npos) << e;
  // ... and an actor-only file stripped of its key is a full file missing the critic.
  auto [ha, da] = split(f.actor_only);
  toVersion1(ha);
  ha["__metadata__"].erase("critic");
  EXPECT_NE(errorOf(join(ha, da)).find("missing tensor 'critic."), std::string::npos);
}

/// A byte-exact file as written before the `critic` key existed (the old saver's layout: JSON
/// header padded with spaces to 8 bytes), rebuilt here from the old format's rules.
TEST(NnWeights, OldFormatBytesLoad) {
  const ModelConfig c = test::smallConfig(Variant::kNocomm, 2);
  const Fixture f = make(c);
  auto [h, data] = split(f.bytes);
  toVersion1(h);
  h["__metadata__"].erase("critic");
  h["__metadata__"].erase("binarizer");
  std::string s = h.dump();
  while ((8 + s.size()) % 8 != 0) s.push_back(' ');
  std::string old(8, '\0');
  const uint64_t n = s.size();
  std::memcpy(&old[0], &n, 8);
  old += s + data;
  const WeightsFile w = loadWeightsFromBytes(old, &c);
  EXPECT_TRUE(w.has_critic);
  EXPECT_EQ(0, std::memcmp(w.critic.data(), f.critic.data(), f.critic.size() * 4));
}

/// The binarizer a binarized model acts with travels in the file; files without the key (written
/// before it existed) act with the sign; an unknown or misplaced value is refused, named.
TEST(NnWeights, BinarizerRoundTripsAndDefaultsToSign) {
  ModelConfig c = test::smallConfig();
  c.bits = 6;
  c.binarizer = Binarizer::kStochastic;
  const Fixture f = make(c);
  EXPECT_EQ(loadWeightsFromBytes(f.bytes, &c).config.binarizer, Binarizer::kStochastic);
  ModelConfig want_sign = c;
  want_sign.binarizer = Binarizer::kSign;
  EXPECT_NE(errorOf(f.bytes, &want_sign).find("binarizer is stochastic, expected sign"),
            std::string::npos);
  auto [h, data] = split(f.bytes);
  h["__metadata__"].erase("binarizer");
  EXPECT_EQ(loadWeightsFromBytes(join(h, data)).config.binarizer, Binarizer::kSign);
  h["__metadata__"]["binarizer"] = "dither";
  EXPECT_NE(errorOf(join(h, data)).find("binarizer = 'dither'"), std::string::npos);
  // a real-valued model has nothing to binarize
  const Fixture r = make(test::smallConfig());
  auto [hr, dr] = split(r.bytes);
  hr["__metadata__"]["binarizer"] = "stochastic";
  EXPECT_NE(errorOf(join(hr, dr)).find("bits = 0"), std::string::npos);
}

TEST(NnWeights, InputFourierRoundTripsAndDefaultsToNone) {
  ModelConfig c = test::smallConfig();
  c.bits = 6;
  c.input_fourier = 3;
  const Fixture f = make(c);
  const WeightsFile w = loadWeightsFromBytes(f.bytes, &c);
  EXPECT_EQ(w.config.input_fourier, 3);
  EXPECT_EQ(w.actor.size(), f.actor.size());
  ModelConfig want_none = c;
  want_none.input_fourier = 0;
  EXPECT_NE(errorOf(f.bytes, &want_none).find("input_fourier is 3, expected 0"), std::string::npos);
  // a model without the features writes no key (its files stay what they were) and loads as 0
  const Fixture r = make(test::smallConfig());
  auto [hr, dr] = split(r.bytes);
  EXPECT_FALSE(hr["__metadata__"].contains("input_fourier"));
  EXPECT_EQ(loadWeightsFromBytes(r.bytes).config.input_fourier, 0);
  auto [h, data] = split(f.bytes);
  h["__metadata__"]["input_fourier"] = "9";
  EXPECT_NE(errorOf(join(h, data)).find("input_fourier = 9"), std::string::npos);
  h["__metadata__"].erase("input_fourier");  // the tensor is then one too many
  EXPECT_FALSE(errorOf(join(h, data)).empty());
}

// A privileged actor (actor_input = state) reads the centralized state: its file says so and
// loads as one (its encoder is stateDim wide); files without the key are robot policies.
TEST(NnWeights, ActorInputRoundTripsAndDefaultsToObservation) {
  ModelConfig c = test::smallConfig();
  c.variant = Variant::kNocomm;
  c.actor_input = ActorInput::kState;
  const Fixture f = make(c);
  const WeightsFile w = loadWeightsFromBytes(f.actor_only, &c);
  EXPECT_EQ(w.config.actor_input, ActorInput::kState);
  EXPECT_EQ(actorSpec(w.config).in_dim, c.stateDim());
  EXPECT_EQ(w.actor.tensors()[0].shape[1], c.stateDim());  // encoder.weight [E][stateDim]
  ModelConfig robot = c;
  robot.actor_input = ActorInput::kObservation;
  EXPECT_NE(errorOf(f.bytes, &robot).find("actor_input is state, expected observation"),
            std::string::npos);
  const Fixture r = make(test::smallConfig());
  auto [hr, dr] = split(r.bytes);
  EXPECT_FALSE(hr["__metadata__"].contains("actor_input"));
  EXPECT_EQ(loadWeightsFromBytes(r.bytes).config.actor_input, ActorInput::kObservation);
  auto [h, data] = split(f.bytes);
  h["__metadata__"]["actor_input"] = "goal";
  EXPECT_NE(errorOf(join(h, data)).find("actor_input = 'goal'"), std::string::npos);
  h["__metadata__"].erase("actor_input");  // the encoder is then of the wrong width
  EXPECT_FALSE(errorOf(join(h, data)).empty());
}

TEST(NnWeights, ActorOnlyRejections) {
  const ModelConfig c = test::smallConfig();
  const Fixture f = make(c);
  const auto [hf, df] = split(f.bytes);
  const auto [ha, da] = split(f.actor_only);
  auto errorWith = [](nlohmann::json h, std::string d,
                      const std::function<void(nlohmann::json&, std::string&)>& edit) {
    edit(h, d);
    return errorOf(join(h, d));
  };
  // The full file relabelled actor-only: its critic tensors are named.
  std::string e = errorWith(hf, df, [](auto& j, auto&) { j["__metadata__"]["critic"] = "none"; });
  EXPECT_NE(e.find("tensor 'critic."), std::string::npos) << e;
  EXPECT_NE(e.find("in an actor-only file"), std::string::npos) << e;
  // One critic tensor (with its data, a matching CRC) added to an actor-only file.
  e = errorWith(ha, da, [&](nlohmann::json& j, std::string& d) {
    const size_t at = d.size();
    d.append(8 * 4, '\0');
    j["critic.head.bias"] = {{"dtype", "F32"}, {"shape", {1}}, {"data_offsets", {at, at + 4}}};
    char buf[9];
    std::snprintf(buf, sizeof buf, "%08x", crc32(d.data(), d.size()));
    j["__metadata__"]["crc32"] = buf;
  });
  EXPECT_NE(e.find("tensor 'critic.head.bias' in an actor-only file"), std::string::npos) << e;
  // A critic-like name that is not in the layout is still named as a critic tensor.
  e = errorWith(ha, da, [](auto& j, auto&) { j["critic.extra"] = j["actor.head.bias"]; });
  EXPECT_NE(e.find("tensor 'critic.extra' in an actor-only file"), std::string::npos) << e;
  // An actor-only file claiming a critic.
  e = errorWith(ha, da, [](auto& j, auto&) { j["__metadata__"]["critic"] = "included"; });
  EXPECT_NE(e.find("missing tensor 'critic."), std::string::npos) << e;
  EXPECT_NE(e.find("claims a critic"), std::string::npos) << e;
  // A full file missing one critic tensor.
  e = errorWith(hf, df, [](auto& j, auto&) { j.erase("critic.memory.bias_hh"); });
  EXPECT_NE(e.find("missing tensor 'critic.memory.bias_hh'"), std::string::npos) << e;
  // An actor-only file missing an actor tensor.
  e = errorWith(ha, da, [](auto& j, auto&) { j.erase("actor.head.weight"); });
  EXPECT_NE(e.find("missing tensor 'actor.head.weight'"), std::string::npos) << e;
  // Bad values of the key.
  e = errorWith(ha, da, [](auto& j, auto&) { j["__metadata__"]["critic"] = "no"; });
  EXPECT_NE(e.find("metadata 'critic' = 'no', expected 'included' or 'none'"), std::string::npos)
      << e;
  e = errorWith(ha, da, [](auto& j, auto&) { j["__metadata__"]["critic"] = false; });
  EXPECT_NE(e.find("'critic' must be a string"), std::string::npos) << e;
  // The usual checks apply to actor-only files too: CRC, truncation, trailing data.
  std::string flipped = f.actor_only;
  flipped[flipped.size() - 10] ^= 0x01;
  EXPECT_NE(errorOf(flipped).find("CRC-32 mismatch"), std::string::npos);
  EXPECT_NE(errorOf(f.actor_only.substr(0, f.actor_only.size() - 4)).find("CRC-32 mismatch"),
            std::string::npos);
  e = errorWith(ha, da, [](auto&, std::string& d) { d += "xxxx"; });
  EXPECT_NE(e.find("tensors cover"), std::string::npos) << e;
  // The expected config is checked for actor-only files as well.
  ModelConfig other = c;
  other.hidden = c.hidden + 1;
  EXPECT_NE(errorOf(f.actor_only, &other).find("hidden"), std::string::npos);
}

TEST(NnWeights, FileNamesAndMetadataFollowTheDesign) {
  ModelConfig c;
  c.bits = 20;
  const Fixture f = make(c);
  auto [h, data] = split(f.bytes);
  EXPECT_EQ(h["__metadata__"]["format"], "fcmnet-weights");
  EXPECT_EQ(h["__metadata__"]["obs_dim"], "12");
  EXPECT_EQ(h["__metadata__"]["state_dim"], "36");
  EXPECT_EQ(h["__metadata__"]["bits"], "20");
  EXPECT_EQ(h["actor.encoder.weight"]["shape"], nlohmann::json({128, 12}));
  EXPECT_EQ(h["actor.channel0.weight_ih"]["shape"], nlohmann::json({256, 128}));
  EXPECT_EQ(h["actor.channel4.weight_hh"]["shape"], nlohmann::json({256, 64}));
  EXPECT_EQ(h["actor.memory.bias_ih"]["shape"], nlohmann::json({256}));
  EXPECT_EQ(h["actor.head.weight"]["shape"], nlohmann::json({5, 384}));
  EXPECT_EQ(h["critic.encoder.weight"]["shape"], nlohmann::json({256, 36}));
  EXPECT_EQ(h["critic.head.weight"]["shape"], nlohmann::json({1, 384}));
  EXPECT_EQ(h["actor.channel3.codec.enc2.weight"]["shape"], nlohmann::json({20, 64}));
  EXPECT_EQ(h["actor.channel3.codec.dec2.weight"]["shape"], nlohmann::json({128, 64}));
  EXPECT_FALSE(h.contains("critic.channel0.codec.enc1.weight"));
  EXPECT_EQ(h["__metadata__"]["crc32"].get<std::string>().size(), 8u);
  EXPECT_EQ((8 + f.bytes.size() - data.size()) % 8, 8 % 8);
  // Version 2: `file_crc32` covers every byte of the file (its own digits read as zeros).
  EXPECT_EQ(h["__metadata__"]["version"], "2");
  EXPECT_EQ(h["__metadata__"]["crc32"], hex8(crc32(data.data(), data.size())));
  EXPECT_EQ(h["__metadata__"]["file_crc32"], hex8(fileCrcBySpec(f.bytes)));
  EXPECT_EQ(loadWeightsFromBytes(f.bytes).integrity_note, "");
}

TEST(NnWeights, SaveIsAtomicAndLoadsFromDisk) {
  const Fixture f = make(ModelConfig{});
  const std::string path = uniqueTempPath("fcmnet_weights_test.safetensors");
  saveWeights(path, f.config, f.actor, f.critic);
  EXPECT_EQ(readFile(path), f.bytes);
  EXPECT_EQ(loadWeights(path).config, f.config);
  std::remove(path.c_str());
  const std::string err = [&] {
    try {
      loadWeights(path);
    } catch (const WeightsError& e) {
      return std::string(e.what());
    }
    return std::string();
  }();
  EXPECT_NE(err.find(path), std::string::npos);
  // a directory where a file is expected: said so (not an absurd size)
  const std::string dir_err = [&] {
    try {
      loadWeights(::testing::TempDir());
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string();
  }();
  EXPECT_NE(dir_err.find("is a directory"), std::string::npos) << dir_err;
}

TEST(NnWeights, Rejections) {
  ModelConfig c;
  const Fixture f = make(c);
  const std::string& b = f.bytes;
  // truncated anywhere
  EXPECT_NE(errorOf(b.substr(0, 5)).find("too short"), std::string::npos);
  EXPECT_NE(errorOf(b.substr(0, 100)).find("header length"), std::string::npos);
  // (a version 2 file: its whole-file CRC, checked first, catches the truncation)
  EXPECT_NE(errorOf(b.substr(0, b.size() - 4)).find("CRC-32 mismatch"), std::string::npos);
  // a bit flipped in the data -> CRC
  std::string flipped = b;
  flipped[b.size() - 1000] ^= 0x10;
  EXPECT_NE(errorOf(flipped).find("CRC-32 mismatch"), std::string::npos);
  // oversized header length
  std::string big = b;
  const uint64_t huge = uint64_t(1) << 40;
  std::memcpy(&big[0], &huge, 8);
  EXPECT_NE(errorOf(big).find("out of bounds"), std::string::npos);
  // garbage JSON
  std::string garbage = b;
  garbage[8] = '#';
  EXPECT_NE(errorOf(garbage).find("not valid JSON"), std::string::npos);
  EXPECT_NE(errorOf(join(nlohmann::json::array({1, 2}), "")).find("not an object"),
            std::string::npos);
  // deeply nested JSON
  EXPECT_NE(errorOf(join(nlohmann::json::parse("[[[[[[[[[[[[1]]]]]]]]]]]]"), "")).find("deeply"),
            std::string::npos);
  // wrong variant / mismatching expected config, naming the field
  ModelConfig other = c;
  other.variant = Variant::kNocomm;
  EXPECT_NE(errorOf(b, &other).find("variant is fcmnet, expected nocomm"), std::string::npos);
  other = c;
  other.num_agents = 4;
  EXPECT_NE(errorOf(b, &other).find("num_agents is 5, expected 4"), std::string::npos);
  other = c;
  other.bits = 20;
  EXPECT_NE(errorOf(b, &other).find("bits is 0, expected 20"), std::string::npos);

  auto [h, data] = split(b);
  auto with = [&](const std::function<void(nlohmann::json&, std::string&)>& edit) {
    nlohmann::json h2 = h;
    std::string d2 = data;
    edit(h2, d2);
    return errorOf(join(h2, d2));
  };
  EXPECT_NE(with([](auto& j, auto&) {
              j["actor.head.weight"]["shape"] = {5, 383};
            }).find("'actor.head.weight': shape [5,383], expected [5,384]"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) { j["actor.head.bias"]["dtype"] = "F16"; }).find("dtype"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) {
              j.erase("critic.memory.weight_hh");
            }).find("missing tensor 'critic.memory.weight_hh'"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) {
              j["actor.extra"] = j["actor.head.bias"];
            }).find("unexpected tensor 'actor.extra'"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) { j["__metadata__"]["format"] = "pytorch"; }).find("format"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) {
              j["__metadata__"]["variant"] = "gru";
            }).find("ModelConfig.variant = 'gru'"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) {
              j["__metadata__"]["hidden"] = "6x4";
            }).find("'hidden' = '6x4' is not an integer"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) { j["__metadata__"]["obs_dim"] = "11"; }).find("obs_dim"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) { j["__metadata__"]["version"] = "3"; }).find("version"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) { j["__metadata__"].erase("crc32"); }).find("crc32"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) {
              j["__metadata__"].erase("file_crc32");
            }).find("missing 'file_crc32'"),
            std::string::npos);
  std::string bad_hex = b;  // (join would seal it again)
  bad_hex[bad_hex.find("\"file_crc32\":\"") + 20] = 'g';
  EXPECT_NE(errorOf(bad_hex).find("file_crc32 '"), std::string::npos) << errorOf(bad_hex);
  EXPECT_NE(errorOf(bad_hex).find("not 8 lowercase hex digits"), std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) { j.erase("__metadata__"); }).find("__metadata__"),
            std::string::npos);
  // overlapping ranges: swap two tensors' offsets of different sizes
  EXPECT_NE(with([](auto& j, auto&) {
              j["actor.head.bias"]["data_offsets"] = j["actor.encoder.bias"]["data_offsets"];
            }).find("actor.head.bias"),
            std::string::npos);
  EXPECT_NE(with([](auto& j, auto&) {
              j["actor.head.bias"]["data_offsets"] = {-4, 16};
            }).find("data_offsets"),
            std::string::npos);
  // a NaN with a matching CRC
  EXPECT_NE(with([](auto& j, std::string& d) {
              const float nan = NAN;
              std::memcpy(&d[4 * 10], &nan, 4);
              char buf[9];
              std::snprintf(buf, sizeof buf, "%08x", crc32(d.data(), d.size()));
              j["__metadata__"]["crc32"] = buf;
            }).find("non-finite"),
            std::string::npos);
  // extra data after the tensors
  EXPECT_NE(with([](auto&, std::string& d) { d += "xxxx"; }).find("tensors cover"),
            std::string::npos);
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

// Reference values from test/unit/lstm_reference.py (plain Python, math module only):
//   h' -0.183988228719535, 0.0763271228753028, 0.227253786275204
//   c' -0.334886240402691, 0.141800929765772, 0.496395331783249
TEST(NnLstmReference, MatchesIndependentPython) {
  const int H = 3, I = 4;
  std::vector<double> wih(4 * H * I), whh(4 * H * H), b(4 * H);
  for (int r = 0; r < 4 * H; ++r) {
    for (int k = 0; k < I; ++k) wih[r * I + k] = 0.1 * std::sin(1.3 * r + 0.7 * k + 0.2);
    for (int k = 0; k < H; ++k) whh[r * H + k] = 0.2 * std::cos(0.9 * r - 1.1 * k + 0.4);
    b[r] = (0.05 * r - 0.3) + (-0.02 * r + 0.1);
  }
  const std::vector<double> x = {0.5, -1.0, 0.25, 2.0}, h = {0.1, -0.2, 0.3}, c = {-0.5, 0.4, 0.9};
  std::vector<double> a(4 * H), hh(4 * H), c2(H), h2(H);
  kernels::gemmNT<double>(1, 4 * H, I, x.data(), I, wih.data(), I, a.data(), 4 * H, false);
  kernels::addBias<double>(1, 4 * H, a.data(), 4 * H, b.data());
  kernels::gemmNT<double>(1, 4 * H, H, h.data(), H, whh.data(), H, hh.data(), 4 * H, false);
  kernels::lstmRow<double>(a.data(), hh.data(), c.data(), c2.data(), h2.data(), H);
  const double ref_h[3] = {-0.183988228719535, 0.0763271228753028, 0.227253786275204};
  const double ref_c[3] = {-0.334886240402691, 0.141800929765772, 0.496395331783249};
  for (int j = 0; j < H; ++j) {
    EXPECT_NEAR(h2[j], ref_h[j], 1e-13);
    EXPECT_NEAR(c2[j], ref_c[j], 1e-13);
  }
}

}  // namespace
}  // namespace fcmnet

FCMNET_GTEST_MAIN
