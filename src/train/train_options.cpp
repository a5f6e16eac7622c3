#include "fcmnet/train/train_options.h"

#include "fcmnet/core/batch_runner.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <initializer_list>
#include <map>
#include <sstream>
#include <string_view>
#include <type_traits>
#include <utility>

#include "fcmnet/core/io.h"

namespace fcmnet::train {

namespace {

enum class Kind { kInt, kReal, kBool, kChoice, kEnum, kString };

/// One configuration key: its dotted name, type, range and how to reach it in TrainOptions.
struct Field {
  std::string key;  // "section.name"
  Kind kind;
  double min = 0, max = 0;           // kInt / kReal, inclusive
  bool min_open = false;             // kReal: (min, max]
  std::vector<std::string> choices;  // kChoice, kEnum: the allowed words
  std::function<void*(TrainOptions&)> ref;
  std::string doc;
  bool is64 = false;  // kInt: int64_t (else int)
  // kEnum: sets the field from its word (false for a word that is not one of `choices`), and
  // spells it.
  std::function<bool(TrainOptions&, const std::string&)> set_enum = nullptr;
  std::function<std::string(const TrainOptions&)> get_enum = nullptr;
};

std::string formatReal(double v) {
  // Shortest representation that reads back to the same double.
  char buf[64];
  for (int prec = 1; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof(buf), "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  // Make it look like a real (so a reader sees the type): 16 -> 16.0.
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

std::string formatRange(const Field& f) {
  auto num = [&](double x) {
    if (f.kind == Kind::kInt) return std::to_string(static_cast<int64_t>(x));
    return formatReal(x);
  };
  return std::string(f.min_open ? "(" : "[") + num(f.min) + ", " + num(f.max) + "]";
}

template <typename Getter>
Field intField(const std::string& key, Getter get, int64_t min, int64_t max, std::string doc) {
  using T = std::remove_reference_t<decltype(get(std::declval<TrainOptions&>()))>;
  static_assert(std::is_same_v<T, int> || std::is_same_v<T, int64_t>, "integer field type");
  Field f{key, Kind::kInt, double(min), double(max), false, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  f.is64 = std::is_same_v<T, int64_t>;
  return f;
}
template <typename Getter>
Field realField(const std::string& key, Getter get, double min, double max, std::string doc,
                bool min_open = false) {
  Field f{key, Kind::kReal, min, max, min_open, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}
template <typename Getter>
Field boolField(const std::string& key, Getter get, std::string doc) {
  Field f{key, Kind::kBool, 0, 0, false, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}
template <typename Getter>
Field choiceField(const std::string& key, Getter get, std::vector<std::string> choices,
                  std::string doc) {
  Field f{key, Kind::kChoice, 0, 0, false, std::move(choices), nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}

/// A choice held as an enum E: `values` in the order messages list them, each written as
/// toString(value) and read back by `parse`.
template <typename Getter, typename E>
Field enumField(const std::string& key, Getter get,
                E (*parse)(std::string_view, const std::string&), const std::vector<E>& values,
                std::string doc) {
  std::vector<std::string> words;
  for (const E e : values) words.push_back(toString(e));
  Field f{key, Kind::kEnum, 0, 0, false, std::move(words), nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  f.set_enum = [get, parse, key](TrainOptions& o, const std::string& s) {
    try {
      get(o) = parse(key, s);
      return true;
    } catch (const std::invalid_argument&) {
      return false;
    }
  };
  f.get_enum = [get](const TrainOptions& o) { return toString(get(const_cast<TrainOptions&>(o))); };
  return f;
}

/// Free text (a file path); written double-quoted by toYaml.
template <typename Getter>
Field stringField(const std::string& key, Getter get, std::string doc) {
  Field f{key, Kind::kString, 0, 0, false, {}, nullptr, std::move(doc)};
  f.ref = [get](TrainOptions& o) -> void* { return &get(o); };
  return f;
}

#define FCMNET_GET(sec, name)     \
  [](TrainOptions & o) -> auto& { \
    return o.sec.name;            \
  }

const std::vector<Field>& fields() {
  static const std::vector<Field> table = [] {
    const double kInf = 1e300;
    std::vector<Field> f;
    // model
    f.push_back(enumField("model.variant", FCMNET_GET(model, variant), parseVariant,
                          {Variant::kFcmnet, Variant::kNocomm, Variant::kCommnet},
                          "network variant (docs/design.md §2)"));
    f.push_back(
        intField("model.num_agents", FCMNET_GET(model, num_agents), 2, 16, "robots per team, n"));
    f.push_back(intField("model.hidden", FCMNET_GET(model, hidden), 1, 1024, "LSTM size H"));
    f.push_back(enumField("model.order", FCMNET_GET(model, order), parseMessageOrder,
                          {MessageOrder::kFixed, MessageOrder::kRandom},
                          "channel order: fixed (ref) or a random permutation per step"));
    f.push_back(enumField("model.train_order", FCMNET_GET(model, train_order), parseTrainOrder,
                          {TrainOrder::kSame, TrainOrder::kRandom},
                          "channel order while training only: same (= model.order) or random; "
                          "evaluation and weights keep model.order"));
    f.push_back(enumField("model.critic_variant", FCMNET_GET(model, critic_variant),
                          parseCriticVariant, {CriticVariant::kSame, CriticVariant::kNocomm},
                          "the critic's network: same (= model.variant, ref) or nocomm (one LSTM "
                          "per robot on the centralized state; its cost grows as n, not n^2)"));
    f.push_back(realField("model.loss_prob", FCMNET_GET(model, loss_prob), 0.0, 0.999,
                          "probability that an actor message is dropped"));
    f.push_back(intField("model.bits", FCMNET_GET(model, bits), 0, 64,
                         "0: real messages; >0: binarized messages with this many bits"));
    f.push_back(enumField("model.train_binarizer", FCMNET_GET(model, train_binarizer),
                          parseBinarizer, {Binarizer::kStochastic, Binarizer::kSign},
                          "binarizer while training: stochastic (docs/design.md §2) or sign "
                          "(straight-through); acting greedily uses model.binarizer"));
    f.push_back(
        enumField("model.binarizer", FCMNET_GET(model, binarizer), parseBinarizer,
                  {Binarizer::kSign, Binarizer::kStochastic},
                  "binarizer the model acts with (evaluation, robots; stored in the "
                  "weights): sign (docs/design.md §2) or stochastic (sampled from the step key)"));
    f.push_back(enumField("model.actor_input", FCMNET_GET(model, actor_input), parseActorInput,
                          {ActorInput::kObservation, ActorInput::kState, ActorInput::kOwnState},
                          "(ours) what the actor reads: observation (a robot policy), state or "
                          "own_state (privileged: a learned teacher, never a robot's)"));
    f.push_back(intField("model.input_fourier", FCMNET_GET(model, input_fourier), 0, 8,
                         "(ours) actor input: sin/cos(2^k pi o) of every observation value, "
                         "k < K (0 = the raw observation)"));
    f.push_back(intField("model.commnet_rounds", FCMNET_GET(model, commnet_rounds), 1, 16,
                         "commnet only: communication rounds per step"));
    f.push_back(intField("model.actor_embed", FCMNET_GET(model, actor_embed), 1, 4096,
                         "actor encoder width"));
    f.push_back(intField("model.critic_embed", FCMNET_GET(model, critic_embed), 1, 4096,
                         "critic encoder width"));
    // arena
    f.push_back(choiceField("arena.preset", FCMNET_GET(arena, preset),
                            {"reference", "bullet_contacts"}, "arena preset (docs/design.md §3)"));
    f.push_back(intField("arena.max_steps", FCMNET_GET(arena, max_steps), 1, 1000000,
                         "episode time limit [steps]"));
    f.push_back(realField("arena.success_radius_m", FCMNET_GET(arena, success_radius_m), 0.0, 10.0,
                          "success radius [m]", true));
    // ppo
    f.push_back(
        intField("ppo.num_arenas", FCMNET_GET(ppo, num_arenas), 1, 4096, "arenas per update, E"));
    f.push_back(intField("ppo.rollout_steps", FCMNET_GET(ppo, rollout_steps), 1, 1000000,
                         "steps per arena per update, T"));
    f.push_back(intField("ppo.epochs", FCMNET_GET(ppo, epochs), 1, 1000, "epochs per update"));
    f.push_back(intField("ppo.minibatches", FCMNET_GET(ppo, minibatches), 1, 1000000,
                         "minibatches per epoch"));
    f.push_back(realField("ppo.actor_lr", FCMNET_GET(ppo, actor_lr), 0.0, 1.0,
                          "initial actor learning rate", true));
    f.push_back(realField("ppo.critic_lr", FCMNET_GET(ppo, critic_lr), 0.0, 1.0,
                          "initial critic learning rate", true));
    f.push_back(enumField("ppo.lr_schedule", FCMNET_GET(ppo, lr_schedule), parseSchedule,
                          {Schedule::kLinear, Schedule::kConstant},
                          "learning-rate schedule over total_steps"));
    f.push_back(realField("ppo.lr_final_fraction", FCMNET_GET(ppo, lr_final_fraction), 0.0, 1.0,
                          "final learning rate / initial (linear schedule)"));
    f.push_back(
        realField("ppo.adam_eps", FCMNET_GET(ppo, adam_eps), 0.0, 1.0, "Adam epsilon", true));
    f.push_back(
        realField("ppo.adam_beta1", FCMNET_GET(ppo, adam_beta1), 0.0, 0.999999, "Adam beta1"));
    f.push_back(
        realField("ppo.adam_beta2", FCMNET_GET(ppo, adam_beta2), 0.0, 0.99999999, "Adam beta2"));
    f.push_back(realField("ppo.clip_ratio", FCMNET_GET(ppo, clip_ratio), 0.0, 1.0,
                          "PPO ratio clip epsilon", true));
    f.push_back(realField("ppo.clip_value", FCMNET_GET(ppo, clip_value), 0.0, kInf,
                          "value clip (0 = off)"));
    f.push_back(realField("ppo.max_grad_norm", FCMNET_GET(ppo, max_grad_norm), 0.0, kInf,
                          "global gradient-norm clip per network (0 = off)"));
    f.push_back(realField("ppo.entropy_coef", FCMNET_GET(ppo, entropy_coef), 0.0, 10.0,
                          "entropy bonus coefficient"));
    f.push_back(enumField("ppo.entropy_schedule", FCMNET_GET(ppo, entropy_schedule), parseSchedule,
                          {Schedule::kConstant, Schedule::kLinear},
                          "entropy coefficient schedule"));
    f.push_back(realField("ppo.entropy_coef_final", FCMNET_GET(ppo, entropy_coef_final), 0.0, 10.0,
                          "entropy coefficient at the end (linear schedule)"));
    f.push_back(realField("ppo.gamma", FCMNET_GET(ppo, gamma), 0.0, 1.0, "discount"));
    f.push_back(realField("ppo.gae_lambda", FCMNET_GET(ppo, gae_lambda), 0.0, 1.0, "GAE lambda"));
    f.push_back(boolField("ppo.normalize_advantages", FCMNET_GET(ppo, normalize_advantages),
                          "normalise advantages per minibatch"));
    f.push_back(boolField("ppo.value_normalization", FCMNET_GET(ppo, value_normalization),
                          "(ours) running normalisation of the critic's targets"));
    f.push_back(realField("ppo.value_norm_beta", FCMNET_GET(ppo, value_norm_beta), 0.0, 0.99999999,
                          "decay of the value normaliser's moments", true));
    f.push_back(realField("ppo.reward_scale", FCMNET_GET(ppo, reward_scale), 0.0, 1e6,
                          "(ours) reward multiplier", true));
    f.push_back(boolField("ppo.bootstrap_timeouts", FCMNET_GET(ppo, bootstrap_timeouts),
                          "(ours) bootstrap through time-limit ends"));
    f.push_back(boolField("ppo.critic_time_input", FCMNET_GET(ppo, critic_time_input),
                          "(ours) time remaining as a critic input"));
    f.push_back(enumField("ppo.teacher", FCMNET_GET(ppo, teacher), parseTeacher,
                          {Teacher::kOracle, Teacher::kLearned, Teacher::kNone},
                          "(ours) who labels the visited states for imitation: oracle (the "
                          "scripted expert), learned (ppo.teacher_weights) or none"));
    f.push_back(stringField("ppo.teacher_weights", FCMNET_GET(ppo, teacher_weights),
                            "(ours) ppo.teacher = learned: weight file of a privileged actor"));
    f.push_back(realField("ppo.teacher_coef", FCMNET_GET(ppo, teacher_coef), 0.0, 1e3,
                          "(ours) weight of the imitation loss on the actor (0 = off)"));
    f.push_back(intField("ppo.teacher_decay_steps", FCMNET_GET(ppo, teacher_decay_steps), 0,
                         int64_t(1) << 50,
                         "(ours) teacher_coef decays linearly to 0 at this many env steps "
                         "(0 = constant)"));
    f.push_back(realField("ppo.codec_recon_coef", FCMNET_GET(ppo, codec_recon_coef), 0.0, 1e3,
                          "(ours) binarized messages: weight of the codec reconstruction loss "
                          "(0 = off)"));
    f.push_back(intField("ppo.bit_dropout_keep", FCMNET_GET(ppo, bit_dropout_keep), 0, 64,
                         "(ours) binarized messages: bits from this index on are dropped with a "
                         "rising probability (0 = off)"));
    f.push_back(intField("ppo.bit_dropout_steps", FCMNET_GET(ppo, bit_dropout_steps), 0,
                         int64_t(1) << 50,
                         "(ours) env steps over which the bit-dropout probability rises 0 -> 1 "
                         "(0 = 1 at once)"));
    f.push_back(realField("ppo.goal_aux_coef", FCMNET_GET(ppo, goal_aux_coef), 0.0, 1e3,
                          "(ours) weight of the goal probe's loss back-propagated into the actor "
                          "(0 = the probe only measures)"));
    f.push_back(realField("ppo.bit_noise_coef", FCMNET_GET(ppo, bit_noise_coef), 0.0, 1e3,
                          "(ours) binarized messages: weight of the bit-noise penalty, the mean "
                          "variance of the sampled bits (0 = off)"));
    f.push_back(intField("ppo.bit_noise_start_steps", FCMNET_GET(ppo, bit_noise_start_steps), 0,
                         int64_t(1) << 50,
                         "(ours) env step at which the bit-noise penalty starts (0 before it)"));
    f.push_back(intField("ppo.bit_noise_ramp_steps", FCMNET_GET(ppo, bit_noise_ramp_steps), 0,
                         int64_t(1) << 50,
                         "(ours) env steps over which bit_noise_coef then rises from 0 (0 = at "
                         "once)"));
    // curriculum
    f.push_back(boolField("curriculum.enabled", FCMNET_GET(curriculum, enabled),
                          "(ours) success-radius curriculum"));
    f.push_back(realField("curriculum.start_radius_m", FCMNET_GET(curriculum, start_radius_m), 0.0,
                          10.0, "initial success radius [m]", true));
    f.push_back(realField("curriculum.shrink_factor", FCMNET_GET(curriculum, shrink_factor), 0.0,
                          1.0, "radius multiplier on promotion", true));
    f.push_back(realField("curriculum.success_threshold", FCMNET_GET(curriculum, success_threshold),
                          0.0, 1.0, "success fraction that promotes", true));
    f.push_back(intField("curriculum.window_episodes", FCMNET_GET(curriculum, window_episodes), 1,
                         1000000, "episodes in the success window"));
    // run
    f.push_back(intField("run.seed", FCMNET_GET(run, seed), 0, INT64_MAX / 2, "master seed"));
    f.push_back(intField("run.threads", FCMNET_GET(run, threads), 1, 256, "worker threads"));
    f.push_back(intField("run.pool_spin_us", FCMNET_GET(run, pool_spin_us), 0,
                         kMaxPoolSpinMicroseconds,
                         "idle worker threads poll this long before sleeping [us] (0 = sleep)"));
    f.push_back(intField("run.total_steps", FCMNET_GET(run, total_steps), 1, int64_t(1) << 50,
                         "arena steps of the run"));
    f.push_back(intField("run.eval_interval_steps", FCMNET_GET(run, eval_interval_steps), 1,
                         int64_t(1) << 50, "evaluate every this many arena steps"));
    f.push_back(intField("run.eval_episodes", FCMNET_GET(run, eval_episodes), 0, 1000000,
                         "greedy episodes per evaluation (0 = no evaluation)"));
    f.push_back(intField("run.checkpoint_every_updates", FCMNET_GET(run, checkpoint_every_updates),
                         1, 1000000, "checkpoint every this many updates"));
    f.push_back(intField("run.keep_checkpoints", FCMNET_GET(run, keep_checkpoints), 1, 1000,
                         "checkpoints kept"));
    f.push_back(intField("run.plot_every_updates", FCMNET_GET(run, plot_every_updates), 1, 1000000,
                         "redraw the learning curve every this many updates"));
    f.push_back(intField("run.max_nonfinite_updates", FCMNET_GET(run, max_nonfinite_updates), 1,
                         1000000, "stop after this many consecutive NaN/Inf updates"));
    f.push_back(intField("run.stop_at_update", FCMNET_GET(run, stop_at_update), 0, int64_t(1) << 40,
                         "stop after this update although total_steps is not reached (0 = off)"));
    f.push_back(intField("run.snapshot_every_updates", FCMNET_GET(run, snapshot_every_updates), 0,
                         1000000,
                         "write the actor to snapshots/ every this many updates (0 = off)"));
    return f;
  }();
  return table;
}

#undef FCMNET_GET

size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

const Field& findField(const std::string& key, const std::string& where) {
  for (const auto& f : fields())
    if (f.key == key) return f;
  std::string best;
  size_t best_d = 4;  // suggest only close matches
  for (const auto& f : fields()) {
    const size_t d = editDistance(key, f.key);
    if (d < best_d) best_d = d, best = f.key;
  }
  std::string msg = where + ": unknown key '" + key + "'";
  if (!best.empty()) msg += " (did you mean '" + best + "'?)";
  throw ConfigError(msg);
}

bool parseInt(const std::string& s, int64_t* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (*end == '\0' && errno == 0) {
    *out = v;
    return true;
  }
  // An exactly integral real such as 1e8.
  errno = 0;
  const double d = std::strtod(s.c_str(), &end);
  if (*end != '\0' || errno != 0 || !std::isfinite(d) || d != std::floor(d) ||
      std::fabs(d) > 9.0e15)
    return false;
  *out = static_cast<int64_t>(d);
  return true;
}

bool parseReal(const std::string& s, double* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const double d = std::strtod(s.c_str(), &end);
  if (*end != '\0' || errno == ERANGE || !std::isfinite(d)) return false;
  *out = d;
  return true;
}

void setField(TrainOptions& o, const Field& f, const std::string& value, const std::string& where) {
  const std::string head = where + ": " + f.key + " = '" + value + "'";
  void* p = f.ref(o);
  switch (f.kind) {
    case Kind::kInt: {
      int64_t v = 0;
      if (!parseInt(value, &v)) throw ConfigError(head + ": expected an integer");
      if (double(v) < f.min || double(v) > f.max)
        throw ConfigError(head + ": out of range, allowed " + formatRange(f));
      if (f.is64)
        *static_cast<int64_t*>(p) = v;
      else
        *static_cast<int*>(p) = static_cast<int>(v);
      break;
    }
    case Kind::kReal: {
      double v = 0;
      if (!parseReal(value, &v)) throw ConfigError(head + ": expected a finite real number");
      const bool low = f.min_open ? !(v > f.min) : !(v >= f.min);
      if (low || v > f.max) throw ConfigError(head + ": out of range, allowed " + formatRange(f));
      *static_cast<double*>(p) = v;
      break;
    }
    case Kind::kBool: {
      bool v;
      if (value == "true")
        v = true;
      else if (value == "false")
        v = false;
      else
        throw ConfigError(head + ": expected a boolean (true or false)");
      *static_cast<bool*>(p) = v;
      break;
    }
    case Kind::kChoice: {
      if (std::find(f.choices.begin(), f.choices.end(), value) == f.choices.end()) {
        std::string list;
        for (const auto& c : f.choices) list += (list.empty() ? "" : " | ") + c;
        throw ConfigError(head + ": expected one of " + list);
      }
      *static_cast<std::string*>(p) = value;
      break;
    }
    case Kind::kEnum: {
      if (!f.set_enum(o, value)) {
        std::string list;
        for (const auto& c : f.choices) list += (list.empty() ? "" : " | ") + c;
        throw ConfigError(head + ": expected one of " + list);
      }
      break;
    }
    case Kind::kString: {
      for (const char ch : value)
        if (static_cast<unsigned char>(ch) < 0x20)
          throw ConfigError(head + ": control characters are not allowed");
      *static_cast<std::string*>(p) = value;
      break;
    }
  }
}

std::string getField(const TrainOptions& o, const Field& f) {
  void* p = f.ref(const_cast<TrainOptions&>(o));
  switch (f.kind) {
    case Kind::kInt:
      return f.is64 ? std::to_string(*static_cast<int64_t*>(p))
                    : std::to_string(*static_cast<int*>(p));
    case Kind::kReal:
      return formatReal(*static_cast<double*>(p));
    case Kind::kBool:
      return *static_cast<bool*>(p) ? "true" : "false";
    case Kind::kEnum:
      return f.get_enum(o);
    case Kind::kChoice:
    case Kind::kString:
      return *static_cast<std::string*>(p);
  }
  return "";
}

/// "line N" of a parsed node (yaml-cpp counts from 0), or "?" when the node has no position.
std::string lineOf(const YAML::Node& n) {
  const YAML::Mark m = n.Mark();
  return m.line >= 0 ? "line " + std::to_string(m.line + 1) : std::string("?");
}

void applyYaml(TrainOptions& o, const YAML::Node& root, const std::string& source) {
  // Text without a single key (an empty file, comments only) is refused: a run would otherwise
  // start from the built-in defaults while its user believes it runs the file. No file at all is
  // loadTrainOptions("").
  if (!root || root.IsNull())
    throw ConfigError(source +
                      ": holds no options (empty, or comments only); give at least one section "
                      "(model, arena, ppo, curriculum, run), or no options file for the defaults");
  if (!root.IsMap()) throw ConfigError(source + ": top level must be a map of sections");
  // yaml-cpp keeps every entry of a map whose key repeats (the last would win): each repeated
  // section or key is an error naming both places.
  std::map<std::string, std::string> sections_seen;
  for (const auto& sec : root) {
    const std::string sname = sec.first.as<std::string>();
    const YAML::Node& body = sec.second;
    if (const auto seen = sections_seen.find(sname); seen != sections_seen.end())
      throw ConfigError(source + ": section '" + sname + "' is given twice (" + lineOf(sec.first) +
                        ", first at " + seen->second + "): merge them into one");
    sections_seen[sname] = lineOf(sec.first);
    bool known = false;
    for (const auto& f : fields())
      if (f.key.compare(0, sname.size() + 1, sname + ".") == 0) known = true;
    if (!known) {
      // Maybe a key written at the top level without its section.
      std::string hint;
      for (const auto& f : fields())
        if (f.key.substr(f.key.find('.') + 1) == sname) hint = " (did you mean '" + f.key + "'?)";
      throw ConfigError(source + ": unknown section '" + sname +
                        "' (sections: model, arena, ppo, curriculum, run)" + hint);
    }
    if (body.IsNull()) continue;
    if (!body.IsMap()) throw ConfigError(source + ": section '" + sname + "' must be a map");
    std::map<std::string, std::string> keys_seen;
    for (const auto& kv : body) {
      const std::string key = sname + "." + kv.first.as<std::string>();
      const Field& f = findField(key, source);
      if (const auto seen = keys_seen.find(key); seen != keys_seen.end())
        throw ConfigError(source + ": " + key + " is given twice (" + lineOf(kv.first) +
                          ", first at " + seen->second + "): keep one");
      keys_seen[key] = lineOf(kv.first);
      if (f.kind == Kind::kString && kv.second.IsNull()) {
        setField(o, f, "", source);  // `key:` with nothing after it: the empty string
        continue;
      }
      if (!kv.second.IsScalar())
        throw ConfigError(source + ": " + key + ": expected a scalar value, not a " +
                          (kv.second.IsMap()        ? "map"
                           : kv.second.IsSequence() ? "list"
                                                    : "null"));
      setField(o, f, kv.second.Scalar(), source);
    }
  }
}

}  // namespace

std::string toString(TrainOrder o) {
  switch (o) {
    case TrainOrder::kSame:
      return "same";
    case TrainOrder::kRandom:
      return "random";
  }
  throw std::invalid_argument("not a TrainOrder value: " + std::to_string(static_cast<int>(o)));
}

std::string toString(Teacher t) {
  switch (t) {
    case Teacher::kOracle:
      return "oracle";
    case Teacher::kLearned:
      return "learned";
    case Teacher::kNone:
      return "none";
  }
  throw std::invalid_argument("not a Teacher value: " + std::to_string(static_cast<int>(t)));
}

std::string toString(CriticVariant v) {
  switch (v) {
    case CriticVariant::kSame:
      return "same";
    case CriticVariant::kNocomm:
      return "nocomm";
  }
  throw std::invalid_argument("not a CriticVariant value: " + std::to_string(static_cast<int>(v)));
}

namespace {
template <typename E>
E parseEnum(std::string_view field, const std::string& s, std::initializer_list<E> values) {
  std::string allowed;
  for (const E e : values) {
    if (toString(e) == s) return e;
    allowed += (allowed.empty() ? "" : "|") + toString(e);
  }
  throw std::invalid_argument(std::string(field) + " = '" + s + "': must be one of " + allowed);
}
}  // namespace

TrainOrder parseTrainOrder(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {TrainOrder::kSame, TrainOrder::kRandom});
}

Teacher parseTeacher(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {Teacher::kOracle, Teacher::kLearned, Teacher::kNone});
}

CriticVariant parseCriticVariant(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {CriticVariant::kSame, CriticVariant::kNocomm});
}

void applyOverride(TrainOptions& opts, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ConfigError("override '" + assignment + "': expected section.key=value");
  const std::string key = assignment.substr(0, eq);
  const std::string where = "override '" + assignment + "'";
  setField(opts, findField(key, where), assignment.substr(eq + 1), where);
}

void validate(const TrainOptions& o) {
  // Ranges (also checked on load; repeated here for options built in code).
  TrainOptions copy = o;
  for (const auto& f : fields()) setField(copy, f, getField(o, f), "options");
  const int64_t batch = int64_t(o.ppo.num_arenas) * o.ppo.rollout_steps;
  if (o.ppo.minibatches > batch)
    throw ConfigError("ppo.minibatches = " + std::to_string(o.ppo.minibatches) +
                      ": more minibatches than team steps per update (num_arenas * "
                      "rollout_steps = " +
                      std::to_string(batch) + ")");
  if (o.curriculum.enabled && o.curriculum.start_radius_m < o.arena.success_radius_m)
    throw ConfigError(
        "curriculum.start_radius_m = " + formatReal(o.curriculum.start_radius_m) +
        ": must be >= arena.success_radius_m = " + formatReal(o.arena.success_radius_m));
  if (o.model.bits > 0 && o.model.variant != Variant::kFcmnet)
    throw ConfigError("model.bits = " + std::to_string(o.model.bits) +
                      ": binarized messages need model.variant = fcmnet, not " +
                      toString(o.model.variant));
  if (o.model.binarizer != Binarizer::kSign && o.model.bits == 0)
    throw ConfigError("model.binarizer = " + toString(o.model.binarizer) +
                      ": needs binarized messages (model.bits > 0); real-valued models take sign");
  if (o.ppo.bit_dropout_keep > 0 && o.ppo.bit_dropout_keep >= o.model.bits)
    throw ConfigError(
        "ppo.bit_dropout_keep = " + std::to_string(o.ppo.bit_dropout_keep) +
        ": needs binarized messages with more bits (model.bits = " + std::to_string(o.model.bits) +
        "); allowed: 0 (off) or 1.." + std::to_string(o.model.bits - 1));
  if (o.ppo.bit_noise_coef > 0 && o.model.bits == 0)
    throw ConfigError("ppo.bit_noise_coef = " + formatReal(o.ppo.bit_noise_coef) +
                      ": needs binarized messages (model.bits > 0); allowed for real-valued "
                      "messages: 0 (off)");
  if (o.ppo.teacher == Teacher::kLearned && o.ppo.teacher_weights.empty())
    throw ConfigError(
        "ppo.teacher = learned: needs ppo.teacher_weights, the weight file of a "
        "privileged actor (model.actor_input = state)");
  if (o.ppo.teacher != Teacher::kLearned && !o.ppo.teacher_weights.empty())
    throw ConfigError(
        "ppo.teacher_weights = '" + o.ppo.teacher_weights +
        "': only read with ppo.teacher = learned (ppo.teacher = " + toString(o.ppo.teacher) + ")");
  if (o.ppo.teacher == Teacher::kNone && o.ppo.teacher_coef > 0)
    throw ConfigError("ppo.teacher_coef = " + formatReal(o.ppo.teacher_coef) +
                      ": ppo.teacher = none gives no labels to imitate; allowed: 0");
  if (o.model.actor_input == ActorInput::kState && o.ppo.goal_aux_coef > 0)
    throw ConfigError("ppo.goal_aux_coef = " + formatReal(o.ppo.goal_aux_coef) +
                      ": a privileged actor (model.actor_input = " + toString(o.model.actor_input) +
                      ") reads its goal; "
                      "allowed: 0");
  if (o.model.order == MessageOrder::kRandom && o.model.variant != Variant::kFcmnet)
    throw ConfigError("model.order = random: needs model.variant = fcmnet, not " +
                      toString(o.model.variant));
  if (o.model.train_order == TrainOrder::kRandom && o.model.variant != Variant::kFcmnet)
    throw ConfigError("model.train_order = random: needs model.variant = fcmnet, not " +
                      toString(o.model.variant));
}

TrainOptions parseTrainOptions(const std::string& yaml_text, const std::string& source,
                               const std::vector<std::string>& overrides) {
  TrainOptions o;
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(source + ": not valid YAML: " + e.what());
  }
  applyYaml(o, root, source);
  for (const auto& a : overrides) applyOverride(o, a);
  validate(o);
  return o;
}

TrainOptions loadTrainOptions(const std::string& yaml_path,
                              const std::vector<std::string>& overrides) {
  if (yaml_path.empty()) {  // no file: the built-in defaults
    TrainOptions o;
    for (const auto& a : overrides) applyOverride(o, a);
    validate(o);
    return o;
  }
  std::string text;
  try {
    text = readFile(yaml_path, size_t(1) << 24);
  } catch (const std::exception& e) {
    throw ConfigError(e.what());
  }
  return parseTrainOptions(text, yaml_path, overrides);
}

std::string toYaml(const TrainOptions& opts) {
  std::ostringstream os;
  os << "# fcmnet training options (section.key; see include/fcmnet/train/train_options.h)\n";
  std::string section;
  for (const auto& f : fields()) {
    const std::string sec = f.key.substr(0, f.key.find('.'));
    if (sec != section) {
      os << sec << ":\n";
      section = sec;
    }
    std::string value = getField(opts, f);
    if (f.kind == Kind::kString) {
      std::string q = "\"";
      for (const char ch : value)
        q += (ch == '"' || ch == '\\') ? std::string("\\") + ch : std::string(1, ch);
      value = q + "\"";
    }
    std::string line = "  " + f.key.substr(sec.size() + 1) + ": " + value;
    if (line.size() < 40) line += std::string(40 - line.size(), ' ');
    os << line << "  # " << f.doc << "\n";
  }
  return os.str();
}

std::vector<std::string> trainOptionKeys() {
  std::vector<std::string> keys;
  for (const auto& f : fields()) keys.push_back(f.key);
  return keys;
}

std::string toString(Schedule s) {
  switch (s) {
    case Schedule::kConstant:
      return "constant";
    case Schedule::kLinear:
      return "linear";
  }
  throw std::invalid_argument("not a Schedule value: " + std::to_string(static_cast<int>(s)));
}

Schedule parseSchedule(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {Schedule::kConstant, Schedule::kLinear});
}

}  // namespace fcmnet::train
