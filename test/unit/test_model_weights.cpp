// Weight files: round trip (full and actor-only), the actor-only file's rejections, files written
// before actor-only files existed, atomic saves; the LSTM cell against independently computed
// reference values. The format's other checks are in test_model_weights_rejections.cpp.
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
#include "lstm_kernels.h"  // src/model: the model's internal kernels
#include "model_test_util.h"
#include "test_util.h"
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
using test::tempPath;
using test::toVersion1;

/// Variant v with the options a file records beyond the defaults set: fcmnet's bits, random
/// order and message loss, commnet's rounds.
ModelConfig variantWithOptions(Variant v) {
  ModelConfig c;
  c.variant = v;
  if (c.variant == Variant::kFcmnet) {
    c.bits = 20;
    c.order = MessageOrder::kRandom;
    c.loss_prob = 0.03;
  }
  if (c.variant == Variant::kCommnet) c.commnet_rounds = 2;
  return c;
}

TEST(NnWeights, RoundTripEveryVariant) {
  for (const Variant v : {Variant::kFcmnet, Variant::kNocomm, Variant::kCommnet}) {
    ModelConfig c = variantWithOptions(v);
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
    ModelConfig c = variantWithOptions(v);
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
  const std::string path = tempPath("weights_actor_only.safetensors");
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
  const std::string path = tempPath("weights_test.safetensors");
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
