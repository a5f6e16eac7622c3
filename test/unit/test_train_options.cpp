// Training options: the shipped configs parse, the reference recipe is docs/design.md §4's, bad
// keys, types and ranges are rejected with messages that name them, and toYaml round-trips.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <string>

#include "enum_test_util.h"
#include "fcmnet/core/io.h"
#include "fcmnet/train/train_options.h"
#include "test_util.h"

using fcmnet::train::ConfigError;
using fcmnet::train::loadTrainOptions;
using fcmnet::train::parseTrainOptions;
using fcmnet::train::TrainOptions;

namespace {
// Runs `f`, expects a ConfigError whose message contains every one of `parts`.
template <typename F>
void expectError(F f, std::initializer_list<const char*> parts) {
  try {
    f();
    ADD_FAILURE() << "no ConfigError thrown";
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    for (const char* p : parts) EXPECT_NE(msg.find(p), std::string::npos) << msg << " lacks " << p;
  }
}
}  // namespace

TEST(TrainOptions, EnumWordsRoundTrip) {
  using fcmnet::test::expectEnumWords;
  using fcmnet::train::Teacher;
  using fcmnet::train::TrainOrder;
  expectEnumWords(
      "ppo.x", fcmnet::train::parseTeacher,
      {{Teacher::kOracle, "oracle"}, {Teacher::kLearned, "learned"}, {Teacher::kNone, "none"}},
      "oracle|learned|none");
  expectEnumWords("ppo.x", fcmnet::train::parseTrainOrder,
                  {{TrainOrder::kSame, "same"}, {TrainOrder::kRandom, "random"}}, "same|random");
  using fcmnet::train::Schedule;
  expectEnumWords("ppo.x", fcmnet::train::parseSchedule,
                  {{Schedule::kConstant, "constant"}, {Schedule::kLinear, "linear"}},
                  "constant|linear");
  // Each enum key of the options file reads every word of its enum and writes it back the same.
  for (const char* kv :
       {"model.variant=nocomm", "model.order=random", "model.train_order=random",
        "model.train_binarizer=sign", "ppo.teacher=none", "model.actor_input=own_state",
        "ppo.lr_schedule=constant", "ppo.entropy_schedule=linear"}) {
    const TrainOptions o = loadTrainOptions("", {kv});
    const std::string key = std::string(kv).substr(std::string(kv).find('.') + 1);
    const std::string yaml = fcmnet::train::toYaml(o);
    const std::string want = key.substr(0, key.find('=')) + ": " + key.substr(key.find('=') + 1);
    EXPECT_NE(yaml.find("  " + want + " "), std::string::npos) << kv << "\n" << yaml;
    EXPECT_EQ(fcmnet::train::toYaml(parseTrainOptions(yaml, "back")), yaml) << kv;
  }
}

// The schedules are enums; the words in files and the errors for others are those they had as
// strings.
TEST(TrainOptions, ScheduleWordsAndErrors) {
  using fcmnet::train::Schedule;
  EXPECT_EQ(loadTrainOptions("", {"ppo.lr_schedule=constant"}).ppo.lr_schedule,
            Schedule::kConstant);
  EXPECT_EQ(loadTrainOptions("", {"ppo.entropy_schedule=linear"}).ppo.entropy_schedule,
            Schedule::kLinear);
  expectError([] { loadTrainOptions("", {"ppo.lr_schedule=cosine"}); },
              {"override 'ppo.lr_schedule=cosine': ppo.lr_schedule = 'cosine': expected one of "
               "linear | constant"});
  expectError([] { loadTrainOptions("", {"ppo.entropy_schedule=Linear"}); },
              {"ppo.entropy_schedule = 'Linear': expected one of constant | linear"});
}

TEST(TrainOptions, EveryShippedConfigParses) {
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator("config")) {
    const std::string path = entry.path().string();
    if (entry.path().extension() != ".yaml") continue;
    // Only training configs: they have a ppo: or run: section. Other YAML files (node
    // parameters) belong to other parts.
    const std::string name = entry.path().filename().string();
    if (name != "reference.yaml" && name != "pathfinding.yaml" && name != "noexpert.yaml" &&
        name != "noexpert_teacher.yaml")
      continue;
    EXPECT_NO_THROW(loadTrainOptions(path)) << path;
    ++n;
  }
  EXPECT_EQ(n, 4);
  // The expert-free recipe names no scripted expert: a privileged teacher learned by plain
  // MAPPO (stage 1), whose weights label stage 2.
  const TrainOptions teacher = loadTrainOptions("config/noexpert_teacher.yaml");
  EXPECT_EQ(teacher.ppo.teacher, fcmnet::train::Teacher::kNone);
  EXPECT_EQ(teacher.model.actor_input, fcmnet::ActorInput::kOwnState);
  const TrainOptions student = loadTrainOptions("config/noexpert.yaml");
  EXPECT_EQ(student.ppo.teacher, fcmnet::train::Teacher::kLearned);
  EXPECT_EQ(student.ppo.teacher_weights, "models/teacher_noexpert.safetensors");
  EXPECT_EQ(student.model.actor_input, fcmnet::ActorInput::kObservation);
}

TEST(TrainOptions, ReferenceConfigIsTheReferenceRecipe) {
  const TrainOptions o = loadTrainOptions("config/reference.yaml");
  EXPECT_EQ(o.ppo.num_arenas, 16);
  EXPECT_EQ(o.ppo.rollout_steps, 2048);
  EXPECT_EQ(o.ppo.epochs, 8);
  EXPECT_EQ(o.ppo.minibatches, 8);
  EXPECT_DOUBLE_EQ(o.ppo.actor_lr, 4e-4);
  EXPECT_DOUBLE_EQ(o.ppo.critic_lr, 4e-4);
  EXPECT_EQ(o.ppo.lr_schedule, fcmnet::train::Schedule::kLinear);
  EXPECT_DOUBLE_EQ(o.ppo.lr_final_fraction, 0.0);
  EXPECT_DOUBLE_EQ(o.ppo.adam_eps, 1e-5);
  EXPECT_DOUBLE_EQ(o.ppo.clip_ratio, 0.2);
  EXPECT_DOUBLE_EQ(o.ppo.clip_value, 0.2);
  EXPECT_DOUBLE_EQ(o.ppo.max_grad_norm, 15.0);
  EXPECT_DOUBLE_EQ(o.ppo.entropy_coef, 0.01);
  EXPECT_EQ(o.ppo.entropy_schedule, fcmnet::train::Schedule::kConstant);
  EXPECT_DOUBLE_EQ(o.ppo.gamma, 0.99);
  EXPECT_DOUBLE_EQ(o.ppo.gae_lambda, 0.95);
  EXPECT_TRUE(o.ppo.normalize_advantages);
  EXPECT_FALSE(o.ppo.value_normalization);
  EXPECT_DOUBLE_EQ(o.ppo.reward_scale, 1.0);
  EXPECT_FALSE(o.ppo.bootstrap_timeouts);
  EXPECT_FALSE(o.ppo.critic_time_input);
  EXPECT_FALSE(o.curriculum.enabled);
  EXPECT_EQ(o.run.total_steps, 100000000);
  EXPECT_EQ(o.run.eval_interval_steps, 100000);
  EXPECT_EQ(o.run.eval_episodes, 16);
  EXPECT_EQ(o.model.variant, fcmnet::Variant::kFcmnet);
  EXPECT_EQ(o.model.num_agents, 5);
  EXPECT_EQ(o.model.hidden, 64);
  EXPECT_EQ(o.model.order, fcmnet::MessageOrder::kFixed);
  EXPECT_DOUBLE_EQ(o.model.loss_prob, 0.0);
  EXPECT_EQ(o.model.bits, 0);
  EXPECT_EQ(o.arena.preset, "reference");
  EXPECT_EQ(o.arena.max_steps, 1024);
  EXPECT_DOUBLE_EQ(o.arena.success_radius_m, 0.1);
  // The struct defaults are the same recipe.
  EXPECT_EQ(fcmnet::train::toYaml(o), fcmnet::train::toYaml(TrainOptions{}));
}

TEST(TrainOptions, ReferenceConfigNamesEveryKey) {
  // The reference recipe is written out in full: no key silently falls back to a default.
  const std::string text = fcmnet::readFile("config/reference.yaml");
  for (const auto& k : fcmnet::train::trainOptionKeys()) {
    if (k.find('.') == std::string::npos) {  // a top-level key (task)
      EXPECT_NE(text.find("\n" + k + ": "), std::string::npos) << k;
      continue;
    }
    const std::string section = k.substr(0, k.find('.')), leaf = k.substr(k.find('.') + 1);
    EXPECT_NE(text.find("\n" + section + ":"), std::string::npos) << section;
    EXPECT_NE(text.find("\n  " + leaf + ": "), std::string::npos) << k;
  }
}

TEST(TrainOptions, OverridesUseDottedKeys) {
  const TrainOptions o =
      loadTrainOptions("config/reference.yaml",
                       {"ppo.clip_ratio=0.1", "run.total_steps=2.5e6", "model.order=random",
                        "ppo.value_normalization=true", "run.seed=42", "ppo.clip_ratio=0.15"});
  EXPECT_DOUBLE_EQ(o.ppo.clip_ratio, 0.15);  // the last one wins
  EXPECT_EQ(o.run.total_steps, 2500000);
  EXPECT_EQ(o.model.order, fcmnet::MessageOrder::kRandom);
  EXPECT_TRUE(o.ppo.value_normalization);
  EXPECT_EQ(o.run.seed, 42);
}

TEST(TrainOptions, UnknownKeysAreErrors) {
  expectError([] { parseTrainOptions("ppo:\n  clip_ratoi: 0.1\n", "t.yaml"); },
              {"t.yaml", "ppo.clip_ratoi", "did you mean 'ppo.clip_ratio'"});
  expectError([] { parseTrainOptions("optim:\n  lr: 0.1\n", "t.yaml"); },
              {"unknown section", "optim"});
  expectError([] { parseTrainOptions("epochs: 3\n", "t.yaml"); }, {"epochs", "ppo.epochs"});
  expectError([] { loadTrainOptions("", {"ppo.epoch=3"}); }, {"ppo.epoch", "did you mean"});
  expectError([] { loadTrainOptions("", {"ppo.epochs"}); }, {"section.key=value"});
}

TEST(TrainOptions, WrongTypesAreErrors) {
  expectError([] { parseTrainOptions("ppo:\n  epochs: many\n", "t.yaml"); },
              {"ppo.epochs", "many", "integer"});
  expectError([] { loadTrainOptions("", {"ppo.epochs=2.5"}); }, {"ppo.epochs", "2.5", "integer"});
  expectError([] { loadTrainOptions("", {"ppo.gamma=high"}); }, {"ppo.gamma", "high", "real"});
  expectError([] { loadTrainOptions("", {"ppo.gamma=nan"}); }, {"ppo.gamma", "nan"});
  expectError([] { loadTrainOptions("", {"ppo.value_normalization=1"}); },
              {"ppo.value_normalization", "'1'", "boolean"});
  expectError([] { loadTrainOptions("", {"model.variant=transformer"}); },
              {"model.variant", "transformer", "fcmnet | nocomm | commnet"});
  expectError([] { parseTrainOptions("ppo:\n  epochs: [1, 2]\n", "t.yaml"); },
              {"ppo.epochs", "scalar", "list"});
  expectError([] { parseTrainOptions("ppo: 3\n", "t.yaml"); }, {"ppo", "map"});
  expectError([] { parseTrainOptions("ppo: [\n", "t.yaml"); }, {"t.yaml", "YAML"});
}

TEST(TrainOptions, OutOfRangeIsAnError) {
  expectError([] { loadTrainOptions("", {"ppo.clip_ratio=1.5"}); },
              {"ppo.clip_ratio", "1.5", "(0.0, 1.0]"});
  expectError([] { loadTrainOptions("", {"ppo.clip_ratio=0"}); }, {"ppo.clip_ratio", "(0.0"});
  expectError([] { loadTrainOptions("", {"model.num_agents=1"}); },
              {"model.num_agents", "'1'", "[2, 16]"});
  expectError([] { loadTrainOptions("", {"ppo.epochs=0"}); }, {"ppo.epochs", "[1, 1000]"});
  // Cross-field constraints.
  expectError([] { loadTrainOptions("", {"ppo.bit_dropout_keep=20"}); },
              {"ppo.bit_dropout_keep", "20", "model.bits = 0"});
  expectError(
      [] {
        loadTrainOptions("", {"model.bits=20", "ppo.bit_dropout_keep=20"});
      },
      {"ppo.bit_dropout_keep", "1..19"});
  EXPECT_NO_THROW(loadTrainOptions("", {"model.bits=64", "ppo.bit_dropout_keep=20"}));
  expectError([] { loadTrainOptions("", {"ppo.bit_noise_coef=0.5"}); },
              {"ppo.bit_noise_coef", "0.5", "model.bits > 0"});
  expectError(
      [] {
        loadTrainOptions("", {"model.bits=20", "ppo.bit_noise_coef=-1"});
      },
      {"ppo.bit_noise_coef"});
  EXPECT_NO_THROW(loadTrainOptions("", {"model.bits=20", "ppo.bit_noise_coef=0.5"}));
  expectError([] { loadTrainOptions("", {"model.binarizer=stochastic"}); },
              {"model.binarizer", "stochastic", "model.bits > 0"});
  expectError(
      [] {
        loadTrainOptions("", {"model.bits=20", "model.binarizer=random"});
      },
      {"model.binarizer", "random", "sign", "stochastic"});
  EXPECT_EQ(loadTrainOptions("", {"model.bits=20", "model.binarizer=stochastic"}).model.binarizer,
            fcmnet::Binarizer::kStochastic);
  expectError(
      [] {
        loadTrainOptions("", {"ppo.num_arenas=2", "ppo.rollout_steps=3", "ppo.minibatches=7"});
      },
      {"ppo.minibatches", "7", "6"});
  expectError(
      [] {
        loadTrainOptions("", {"curriculum.enabled=true", "curriculum.start_radius_m=0.05"});
      },
      {"curriculum.start_radius_m", "arena.success_radius_m"});
  expectError(
      [] {
        loadTrainOptions("", {"model.variant=nocomm", "model.bits=20"});
      },
      {"model.bits", "nocomm"});
}

TEST(TrainOptions, MissingFileIsAnError) {
  EXPECT_THROW(loadTrainOptions("config/does_not_exist.yaml"), ConfigError);
}

// An empty options file (or one of comments only) used to start a run with the built-in defaults
// without a word; a key or section given twice kept its last value without a word. Both are
// errors naming the file and the key; no file at all (loadTrainOptions("")) still means the
// defaults.
TEST(TrainOptions, EmptyFilesAndDuplicateKeysAreErrors) {
  const std::string dir = fcmnet::test::makeTempDir("options");
  const std::string empty = dir + "/empty.yaml", comments = dir + "/comments.yaml";
  fcmnet::writeFileAtomic(empty, "");
  fcmnet::writeFileAtomic(comments, "# ppo:\n#   epochs: 3\n\n");
  expectError([&] { loadTrainOptions(empty); }, {"empty.yaml", "no options"});
  expectError([&] { loadTrainOptions(comments); }, {"comments.yaml", "no options"});
  expectError([] { parseTrainOptions("", "t.yaml"); }, {"t.yaml", "no options"});
  expectError([] { parseTrainOptions("---\n", "t.yaml"); }, {"t.yaml", "no options"});
  // A duplicate key, in block and in flow style, names the file, the key and both lines.
  expectError([] { parseTrainOptions("ppo:\n  epochs: 3\n  gamma: 0.9\n  epochs: 4\n", "t.yaml"); },
              {"t.yaml", "ppo.epochs", "twice", "line 4", "line 2"});
  expectError([] { parseTrainOptions("ppo: {epochs: 3, epochs: 4}\n", "t.yaml"); },
              {"t.yaml", "ppo.epochs", "twice"});
  // A section given twice, even with other keys in it.
  expectError(
      [] {
        parseTrainOptions("ppo:\n  epochs: 3\nrun:\n  seed: 1\nppo:\n  gamma: 0.9\n", "t.yaml");
      },
      {"t.yaml", "section 'ppo'", "twice", "line 5", "line 1"});
  // The defaults without a file, and distinct keys, still load.
  EXPECT_EQ(loadTrainOptions("").ppo.epochs, TrainOptions().ppo.epochs);
  const TrainOptions o = parseTrainOptions("ppo:\n  epochs: 3\n  gamma: 0.9\n", "t.yaml");
  EXPECT_EQ(o.ppo.epochs, 3);
  EXPECT_EQ(o.ppo.gamma, 0.9);
  std::filesystem::remove_all(dir);
}

TEST(TrainOptions, ToYamlRoundTrips) {
  TrainOptions o = loadTrainOptions(
      "", {"ppo.actor_lr=0.0003", "ppo.critic_lr=1.234567890123e-4", "run.seed=123456789012",
           "model.variant=commnet", "ppo.bootstrap_timeouts=true", "curriculum.enabled=true",
           "curriculum.start_radius_m=0.3", "ppo.gamma=0.995", "run.total_steps=123456789"});
  const std::string y = fcmnet::train::toYaml(o);
  const TrainOptions back = parseTrainOptions(y, "roundtrip");
  EXPECT_EQ(fcmnet::train::toYaml(back), y);
  EXPECT_EQ(back.ppo.critic_lr, 1.234567890123e-4);  // exact
  EXPECT_EQ(back.ppo.actor_lr, 0.0003);
  EXPECT_EQ(back.run.seed, 123456789012);
  EXPECT_EQ(back.model.variant, fcmnet::Variant::kCommnet);
  EXPECT_TRUE(back.ppo.bootstrap_timeouts);
  EXPECT_EQ(back.curriculum.start_radius_m, 0.3);
  EXPECT_EQ(back.run.total_steps, 123456789);
  // Every key is written.
  for (const auto& k : fcmnet::train::trainOptionKeys()) {
    if (k.find('.') == std::string::npos) {  // a top-level key (task)
      EXPECT_EQ(y.find("\n" + k + ": ") != std::string::npos || y.rfind(k + ": ", 0) == 0, true)
          << k;
      continue;
    }
    const std::string leaf = k.substr(k.find('.') + 1);
    EXPECT_NE(y.find("  " + leaf + ":"), std::string::npos) << k;
  }
}

// The teacher (ppo.teacher): a learned one needs its weight file and nothing else reads one; no
// teacher takes no imitation weight; a privileged actor has no goal to probe for.
TEST(TrainOptions, TeacherCombinationsAreChecked) {
  expectError([] { loadTrainOptions("", {"ppo.teacher=learned"}); },
              {"ppo.teacher = learned", "ppo.teacher_weights"});
  expectError([] { loadTrainOptions("", {"ppo.teacher_weights=t.safetensors"}); },
              {"ppo.teacher_weights", "t.safetensors", "ppo.teacher = learned"});
  expectError(
      [] {
        loadTrainOptions("", {"ppo.teacher=none", "ppo.teacher_coef=1"});
      },
      {"ppo.teacher_coef", "none", "allowed: 0"});
  expectError(
      [] {
        loadTrainOptions("", {"model.actor_input=state", "ppo.goal_aux_coef=1"});
      },
      {"ppo.goal_aux_coef", "actor_input = state"});
  expectError([] { loadTrainOptions("", {"model.actor_input=goal"}); },
              {"model.actor_input", "observation | state | own_state"});
  expectError([] { loadTrainOptions("", {"ppo.teacher=expert"}); },
              {"ppo.teacher", "oracle | learned | none"});
  const TrainOptions o =
      loadTrainOptions("", {"ppo.teacher=learned", "ppo.teacher_weights=runs/t/w.safetensors"});
  EXPECT_EQ(o.ppo.teacher_weights, "runs/t/w.safetensors");
}

// A path written by toYaml reads back exactly, quotes and backslashes included; an empty one is
// written as "" and a bare `teacher_weights:` reads as empty.
TEST(TrainOptions, StringValuesRoundTrip) {
  const TrainOptions o = loadTrainOptions(
      "", {"ppo.teacher=learned", "ppo.teacher_weights=a dir/\"q\" \\x: #1.safetensors"});
  const TrainOptions back = parseTrainOptions(fcmnet::train::toYaml(o), "roundtrip");
  EXPECT_EQ(back.ppo.teacher_weights, "a dir/\"q\" \\x: #1.safetensors");
  const TrainOptions none = parseTrainOptions(fcmnet::train::toYaml(TrainOptions{}), "defaults");
  EXPECT_EQ(none.ppo.teacher_weights, "");
  EXPECT_EQ(parseTrainOptions("ppo:\n  teacher_weights:\n", "t.yaml").ppo.teacher_weights, "");
}
