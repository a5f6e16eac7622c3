// rostest node for trainer_node (embedded mode) with a team of policy nodes following its weights.
//
// - The trainer publishes weights versions 1, 2, ... (strictly increasing, CRC valid) and finishes
//   with version updates + 1; its status reports the run.
// - Every robot reports, step by step, a non-decreasing weights version, saw several versions, and
//   ends on the newest; its actions carry the same version as its step reports.
// - The node's final weights are byte-for-byte those of an in-process fcmnet::train::Trainer run
//   with the same options (what `fcmnet train` runs), and its run directory holds them too.
// - The trainer signs every weights message (~weights_secret_key_file); the robots check them
//   (~weights_public_key).
// - Malformed weights published on the same topic (bad CRC, truncated, another model) and unsigned,
//   foreign-signed or version-forged ones at the largest version are rejected and counted by every
//   robot (the signature failures also as weights_unsigned), which keeps its version and keeps
//   acting, and then still switches to a newer signed version.
//
// Private parameters: ~config, ~set (the trainer's), ~run_dir (the trainer's), ~robots,
// ~timeout_s (bound on every wait, wall time), ~weights_secret_key_file and ~weights_public_key
// (the trainer's key pair).
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>

#include "fcmnet/Action.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/Weights.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"

#include "ros_test_util.h"

namespace {

using fcmnet::test::waitFor;

using StepId = std::pair<uint64_t, uint32_t>;

struct Recorder {
  explicit Recorder(ros::NodeHandle nh) {
    ros::NodeHandle p("~");
    fcmnet::bridge::ParamReader params(p);
    config = params.requiredStr("config");
    sets = params.strList("set");
    run_dir = params.requiredStr("run_dir");
    robots = static_cast<int>(params.integer("robots", 2, 2, 16));
    seed = static_cast<uint64_t>(params.integer("seed", 0, 0, INT32_MAX));
    timeout_s = params.real("timeout_s", 60.0, 1.0, 600.0);
    secret = fcmnet::loadWeightsSecretKey(params.requiredStr("weights_secret_key_file"));
    pub = fcmnet::loadWeightsPublicKey(params.requiredStr("weights_public_key"));
    params.finish();
    subs.push_back(nh.subscribe("fcmnet/trainer_status", 10, &Recorder::onStatus, this));
    last_step.resize(robots);
    versions.resize(robots);
    action_versions.resize(robots);
    for (int i = 0; i < robots; ++i) {
      const std::string ns = "robot_" + std::to_string(i);
      boost::function<void(const fcmnet::PolicyStep::ConstPtr&)> scb =
          [this, i](const fcmnet::PolicyStep::ConstPtr& m) { onStep(i, m); };
      boost::function<void(const fcmnet::Action::ConstPtr&)> acb =
          [this, i](const fcmnet::Action::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex);
            action_versions[i][{m->episode, m->step}] = m->weights_version;
          };
      boost::function<void(const fcmnet::Observation::ConstPtr&)> ocb =
          [this, i](const fcmnet::Observation::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex);
            if (m->step != 0) return;
            auto& v = first_obs[{m->episode, m->step}];
            v.resize(this->robots);
            v[i] = m;
          };
      subs.push_back(nh.subscribe<fcmnet::PolicyStep>(ns + "/fcmnet/step", 1000, scb));
      subs.push_back(nh.subscribe<fcmnet::Observation>(ns + "/observation", 1000, ocb));
      subs.push_back(nh.subscribe<fcmnet::Action>(ns + "/action", 1000, acb));
    }
  }

  /// The trainer starts updating once this test is its third weights subscriber (after the two
  /// robots): subscribe once the team is stepping, so that the robots see the versions change.
  void subscribeWeightsWhenTheTeamSteps(ros::NodeHandle nh) {
    waitFor(
        [&] {
          std::lock_guard<std::mutex> lock(mutex);
          for (const auto& s : last_step)
            if (!s) return false;
          return true;
        },
        timeout_s);
    subs.push_back(nh.subscribe("fcmnet/weights", 10, &Recorder::onWeights, this));
  }

  void onWeights(const ros::MessageEvent<const fcmnet::Weights>& ev) {
    std::lock_guard<std::mutex> lock(mutex);
    if (ev.getPublisherName() != "/trainer") return;  // the bad ones this test publishes
    weights.push_back(ev.getConstMessage());
    latency_s.push_back(ros::WallTime::now().toSec() - ev.getConstMessage()->header.stamp.toSec());
  }
  void onStatus(const fcmnet::TrainerStatus::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    status = m;
  }
  void onStep(int i, const fcmnet::PolicyStep::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    last_step[i] = m;
    versions[i].emplace_back(StepId{m->episode, m->step}, m->weights_version);
    if (m->step == 0) {
      auto& v = first_steps[{m->episode, m->step}];
      v.resize(robots);
      v[i] = m;
    }
  }

  std::string config, run_dir;
  std::vector<std::string> sets;
  int robots = 2;
  uint64_t seed = 0;  // the team's step-key seed
  double timeout_s = 60;
  fcmnet::WeightsSecretKey secret;  ///< the trainer's (the test signs with it too)
  fcmnet::WeightsPublicKey pub{};

  std::mutex mutex;
  std::vector<fcmnet::Weights::ConstPtr> weights;  // from the trainer, in arrival order
  std::vector<double> latency_s;                   // publication -> arrival here [s]
  fcmnet::TrainerStatus::ConstPtr status;
  std::vector<fcmnet::PolicyStep::ConstPtr> last_step;
  std::vector<std::vector<std::pair<StepId, uint32_t>>> versions;  // [robot]: per step, in order
  std::vector<std::map<StepId, uint32_t>> action_versions;
  // Episode starts (zero self-memory): every robot's observation and step report.
  std::map<StepId, std::vector<fcmnet::Observation::ConstPtr>> first_obs;
  std::map<StepId, std::vector<fcmnet::PolicyStep::ConstPtr>> first_steps;
  std::vector<ros::Subscriber> subs;
};

Recorder* g_rec = nullptr;

bool finished(Recorder& r) {
  std::lock_guard<std::mutex> lock(r.mutex);
  return r.status && r.status->state == fcmnet::TrainerStatus::FINISHED;
}

TEST(TrainerNode, VersionsIncreaseAndTheTeamFollows) {
  Recorder& r = *g_rec;
  ASSERT_TRUE(waitFor([&] { return finished(r); }, r.timeout_s)) << "the trainer did not finish";
  fcmnet::TrainerStatus st;
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    st = *r.status;
  }
  EXPECT_EQ(st.env_steps, st.total_steps);
  EXPECT_GT(st.updates, 2u);
  const uint32_t final_version = static_cast<uint32_t>(st.updates + 1);
  EXPECT_EQ(st.weights_version, final_version);
  EXPECT_GT(st.steps_per_s, 0.0);
  EXPECT_TRUE(std::isfinite(st.eval_episode_length));
  EXPECT_EQ(st.eta_s, 0.0);
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        return !r.weights.empty() && r.weights.back()->version == final_version;
      },
      r.timeout_s));
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    EXPECT_EQ(r.weights.front()->version, 1u) << "the initial weights were not published first";
    for (size_t k = 1; k < r.weights.size(); ++k)
      EXPECT_GT(r.weights[k]->version, r.weights[k - 1]->version);
    for (const auto& w : r.weights) {
      EXPECT_NO_THROW(fcmnet::bridge::weightsFromMessage(*w)) << "version " << w->version;
      // Signed by the trainer, with the message's version.
      EXPECT_EQ(fcmnet::bridge::verifySignedWeightsMessage(*w, r.pub), w->version);
    }
    EXPECT_GE(r.weights.size(), 3u) << "the test saw too few versions";
    EXPECT_EQ(r.weights.back()->data.size(), st.weights_bytes);
    std::vector<double> l(r.latency_s.begin() + 1, r.latency_s.end());  // [0]: latched, old
    std::sort(l.begin(), l.end());
    if (!l.empty())
      std::printf(
          "weights: %zu versions of %u bytes, publish -> receive median %.1f ms, max %.1f ms\n",
          r.weights.size(), st.weights_bytes, 1e3 * l[l.size() / 2], 1e3 * l.back());
  }
  // Every robot ends on the final version.
  const bool all_final = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        for (const auto& s : r.last_step)
          if (!s || s->weights_version != final_version) return false;
        return true;
      },
      r.timeout_s);
  std::lock_guard<std::mutex> lock(r.mutex);
  ASSERT_TRUE(all_final) << "not every robot switched to version " << final_version;
  std::set<uint32_t> published;
  for (const auto& w : r.weights) published.insert(w->version);
  for (int i = 0; i < r.robots; ++i) {
    const auto& v = r.versions[i];
    std::set<uint32_t> seen;
    for (size_t k = 0; k < v.size(); ++k) {
      seen.insert(v[k].second);
      if (k > 0) {
        EXPECT_GE(v[k].second, v[k - 1].second) << "robot " << i << " went back";
      }
      EXPECT_TRUE(published.count(v[k].second))
          << "robot " << i << " ran unknown version " << v[k].second;
      const auto a = r.action_versions[i].find(v[k].first);
      if (a != r.action_versions[i].end()) {
        EXPECT_EQ(a->second, v[k].second) << "robot " << i << ": action and step report differ";
      }
    }
    EXPECT_GE(seen.size(), 2u) << "robot " << i << " ran only one version";
    EXPECT_EQ(r.last_step[i]->weights_rejected, 0u);
    EXPECT_GE(r.last_step[i]->weights_switches, seen.size() - 1);
    std::printf("robot %d: %zu steps, %zu versions (%u..%u), %lu switches\n", i, v.size(),
                seen.size(), *seen.begin(), *seen.rbegin(),
                static_cast<unsigned long>(r.last_step[i]->weights_switches));
  }
  // The version a robot reports is the one that computed its step: at episode starts (zero
  // self-memory) where the whole team ran one version, the centralized forward of that version
  // gives the reported logits.
  std::map<uint32_t, std::unique_ptr<fcmnet::ActorModel>> models;
  for (const auto& w : r.weights)
    models[w->version] =
        std::make_unique<fcmnet::ActorModel>(fcmnet::bridge::weightsFromMessage(*w).config,
                                             fcmnet::bridge::weightsFromMessage(*w).actor);
  int compared = 0;
  double max_rel_err = 0;
  std::set<uint32_t> versions_compared;
  for (const auto& [id, steps] : r.first_steps) {
    const auto o = r.first_obs.find(id);
    if (o == r.first_obs.end()) continue;
    bool complete = static_cast<int>(steps.size()) == r.robots;
    for (int i = 0; complete && i < r.robots; ++i)
      complete = steps[i] && o->second[i] && steps[i]->weights_version == steps[0]->weights_version;
    if (!complete || !models.count(steps[0]->weights_version)) continue;
    bool all_received = true;
    for (const auto& st : steps)
      for (uint8_t x : st->status)
        all_received =
            all_received && (x == fcmnet::PolicyStep::FIRST || x == fcmnet::PolicyStep::RECEIVED);
    if (!all_received) continue;
    const fcmnet::ActorModel& model = *models[steps[0]->weights_version];
    const int od = model.config().obsDim(), A = model.config().num_actions;
    std::vector<float> obs(size_t(r.robots) * od), logits(size_t(r.robots) * A);
    for (int i = 0; i < r.robots; ++i)
      std::copy(o->second[i]->data.begin(), o->second[i]->data.end(), obs.begin() + size_t(i) * od);
    fcmnet::TeamForward team(model);
    team.run(obs.data(), nullptr, nullptr, fcmnet::StepKey{r.seed, id.first, id.second}, false,
             false, logits.data());
    for (int i = 0; i < r.robots; ++i) {
      ASSERT_EQ(steps[i]->logits.size(), size_t(A));
      for (int a = 0; a < A; ++a) {
        const double want = logits[size_t(i) * A + a];
        max_rel_err = std::max(
            max_rel_err, std::fabs(steps[i]->logits[a] - want) / std::max(1.0, std::fabs(want)));
      }
    }
    ++compared;
    versions_compared.insert(steps[0]->weights_version);
  }
  std::printf(
      "episode starts compared with their version's centralized forward: %d (%zu versions), "
      "max relative logit error %.3g\n",
      compared, versions_compared.size(), max_rel_err);
  EXPECT_GE(versions_compared.size(), 2u) << "too few episode starts to compare";
  EXPECT_LE(max_rel_err, 1e-5) << "a robot's logits are not those of the version it reports";
}

TEST(TrainerNode, SameWeightsAsAnInProcessTrainer) {
  Recorder& r = *g_rec;
  ASSERT_TRUE(waitFor([&] { return finished(r); }, r.timeout_s));
  std::string node_bytes;
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    ASSERT_FALSE(r.weights.empty());
    node_bytes.assign(r.weights.back()->data.begin(), r.weights.back()->data.end());
  }
  const std::string dir =
      ::testing::TempDir() + "fcmnet_trainer_node_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  fcmnet::train::Trainer tr(fcmnet::train::loadTrainOptions(r.config, r.sets), dir, false);
  tr.run();
  // The node signs what it publishes (deterministic Ed25519: the same bytes for the same key).
  const uint32_t final_version = static_cast<uint32_t>(tr.updates() + 1);
  const std::string mine = fcmnet::bridge::trainerWeightsBytes(tr, final_version, &r.secret);
  ASSERT_EQ(mine.size(), node_bytes.size());
  if (mine != node_bytes) {
    const auto a = fcmnet::loadWeightsFromBytes(mine), b = fcmnet::loadWeightsFromBytes(node_bytes);
    size_t diff = 0;
    double max_abs = 0;
    for (size_t k = 0; k < a.actor.size(); ++k)
      if (a.actor.data()[k] != b.actor.data()[k]) {
        ++diff;
        max_abs = std::max(max_abs, double(std::fabs(a.actor.data()[k] - b.actor.data()[k])));
      }
    ADD_FAILURE() << "the node's weights differ from the in-process trainer's: " << diff
                  << " actor parameters, max |diff| " << max_abs;
  }
  // The node's run directory: its weights file holds the same weights, checkpoints exist.
  std::ifstream f(r.run_dir + "/weights.safetensors", std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  EXPECT_EQ(ss.str(), fcmnet::bridge::trainerWeightsBytes(tr))  // the file is not signed
      << r.run_dir << "/weights.safetensors";
  EXPECT_TRUE(std::filesystem::exists(r.run_dir + "/metrics.csv"));
  EXPECT_FALSE(std::filesystem::is_empty(r.run_dir + "/checkpoints"));
  std::filesystem::remove_all(dir);
}

TEST(TrainerNode, RobotsRejectMalformedWeights) {
  Recorder& r = *g_rec;
  ASSERT_TRUE(waitFor([&] { return finished(r); }, r.timeout_s));
  fcmnet::Weights good;
  uint32_t before_version = 0;
  uint64_t before_steps = 0;
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    ASSERT_FALSE(r.weights.empty());
    good = *r.weights.back();
    ASSERT_TRUE(r.last_step[0] != nullptr);
    before_version = r.last_step[0]->weights_version;
    before_steps = r.last_step[0]->steps;
  }
  ros::NodeHandle nh;
  ros::Publisher pub = nh.advertise<fcmnet::Weights>("fcmnet/weights", 10);
  ASSERT_TRUE(waitFor([&] { return int(pub.getNumSubscribers()) >= r.robots; }, r.timeout_s));
  ros::WallDuration(0.5).sleep();  // every robot connected

  // Each is rejected and counted; `unsigned_` of them for their signature, before any other
  // check (the others are signed with the trainer's key and fail a later check).
  std::vector<fcmnet::Weights> bad;
  size_t unsigned_ = 0;
  const fcmnet::WeightsFile good_file =
      fcmnet::loadWeightsFromBytes(std::string(good.data.begin(), good.data.end()));
  auto signedMessage = [&](const fcmnet::WeightsFile& w, uint32_t version) {
    fcmnet::Weights out;
    fcmnet::bridge::fillWeightsMessage(version, fcmnet::signWeights(w, version, r.secret), out);
    return out;
  };
  fcmnet::Weights m = signedMessage(good_file, good.version + 10);  // 1: the CRC does not match
  m.crc32 ^= 1u;
  bad.push_back(m);
  m = signedMessage(good_file, good.version + 11);  // 2: truncated (with a matching CRC)
  m.data.resize(m.data.size() / 2);
  fcmnet::bridge::fillWeightsMessage(m.version, std::string(m.data.begin(), m.data.end()), m);
  bad.push_back(m);
  ++unsigned_;
  {  // 3: a valid, signed weight file for another model (hidden 32)
    fcmnet::WeightsFile w;
    w.config = good_file.config;
    w.config.hidden = 32;
    w.actor = fcmnet::Parameters<float>(fcmnet::actorSpec(w.config).layout());
    w.critic = fcmnet::Parameters<float>(fcmnet::criticSpec(w.config).layout());
    fcmnet::initParameters(fcmnet::actorSpec(w.config), w.actor, 1);
    fcmnet::initParameters(fcmnet::criticSpec(w.config), w.critic, 2);
    bad.push_back(signedMessage(w, good.version + 12));
    w.config.hidden = 64;  // 4: for 3 robots
    w.config.num_agents = 3;
    w.actor = fcmnet::Parameters<float>(fcmnet::actorSpec(w.config).layout());
    w.critic = fcmnet::Parameters<float>(fcmnet::criticSpec(w.config).layout());
    bad.push_back(signedMessage(w, good.version + 13));
  }
  {  // 5: poisoned weights of this model, unsigned, at the largest version (which once blocked
     // every robot until restarted)
    fcmnet::WeightsFile w = good_file;
    for (size_t k = 0; k < w.actor.size(); ++k) w.actor.data()[k] = -w.actor.data()[k];
    fcmnet::bridge::fillWeightsMessage(4294967295u, fcmnet::saveWeightsToBytes(w), m);
    bad.push_back(m);
    ++unsigned_;
    // 6: the same, signed with another key
    fcmnet::WeightsSecretKey other;
    fcmnet::WeightsPublicKey other_pub;
    fcmnet::randomWeightsKeyPair(other, other_pub);
    fcmnet::bridge::fillWeightsMessage(4294967295u, fcmnet::signWeights(w, 4294967295u, other), m);
    bad.push_back(m);
    ++unsigned_;
  }
  m = good;  // 7: the trainer's genuine signed file under a forged message version
  m.version = 4294967295u;
  bad.push_back(m);
  ++unsigned_;
  // One at a time: a robot keeps only the newest weights message in its queue, so on a stalled
  // machine a burst could reach it as fewer messages than were sent.
  for (size_t j = 0; j < bad.size(); ++j) {
    pub.publish(bad[j]);
    waitFor(
        [&] {
          std::lock_guard<std::mutex> lock(r.mutex);
          for (const auto& s : r.last_step)
            if (!s || s->weights_rejected < j + 1) return false;
          return true;
        },
        r.timeout_s / double(bad.size()));
  }
  const bool rejected = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        for (const auto& s : r.last_step)
          if (!s || s->weights_rejected < bad.size() || s->steps < before_steps + 20) return false;
        return true;
      },
      r.timeout_s);
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    for (int i = 0; i < r.robots; ++i) {
      EXPECT_EQ(r.last_step[i]->weights_rejected, bad.size()) << "robot " << i;
      EXPECT_EQ(r.last_step[i]->weights_unsigned, unsigned_) << "robot " << i;
      EXPECT_EQ(r.last_step[i]->weights_version, before_version) << "robot " << i;
    }
  }
  ASSERT_TRUE(rejected) << "the robots did not reject every malformed message, or stopped acting";
  // Not blocked by the forged largest version: a newer signed version is still installed.
  const uint32_t next = good.version + 20;
  pub.publish(signedMessage(good_file, next));
  const bool switched = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        for (const auto& s : r.last_step)
          if (!s || s->weights_version != next) return false;
        return true;
      },
      r.timeout_s);
  EXPECT_TRUE(switched) << "a robot did not switch to signed version " << next
                        << " after the forged ones";
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_trainer_node");
  ros::AsyncSpinner spinner(2);
  spinner.start();
  int rc = 0;
  {
    ros::NodeHandle nh;
    Recorder rec(nh);
    rec.subscribeWeightsWhenTheTeamSteps(nh);
    g_rec = &rec;
    rc = RUN_ALL_TESTS();
    spinner.stop();
    g_rec = nullptr;
  }
  ros::shutdown();
  return rc;
}
