#pragma once
/// @file policy_team_replayer.h
/// The recorder and centralized replayer of test_policy_team (test_policy_team.cpp,
/// test_policy_team_recovery.cpp): it records every robot's observation and PolicyStep report and
/// replays each step through the centralized TeamForward.
//
// It records every robot's observation and every robot's PolicyStep report (action, logits, and
// which incoming messages were received or lost), replays each step through the centralized
// one-sample team forward (fcmnet::TeamForward, the batched code path) with the same weights, the
// same step key and the messages the robots actually lost zeroed, and compares actions (identical)
// and logits (|a - b| <= 1e-5 max(1, |b|)).
//
// Private parameters (the model ones must match the policy nodes'):
//   ~robots, ~init_seed, ~weights, ~variant, ~bits, ~order, ~loss_prob, ~binarizer, ~seed   the
//                     team's model (a weights file, else fresh weights from init_seed) and keys
//   ~min_steps        steps that must be compared within ~timeout_s
//   ~expect_lost      none | some | from_robot: which lost messages are allowed
//   ~drop_robot       with from_robot: the robot whose outgoing messages are all dropped
//   ~inject_bad       publish malformed and spoofed messages into robot_1's inbox; they must be
//                     dropped and counted, and the comparison must still hold
//   ~kill_robot       kill this robot's policy process (SIGKILL) mid-run; the world must keep
//                     stepping and the respawned robot must act again
//   ~team_key_file    the team's key (an authenticated team): with ~record_bag, every recorded
//                     peer message must carry a valid tag, and the recording and the replay check
//                     the tags as the robots did
//   ~record_bag       record observations, inboxes and step reports into this bag until every
//                     robot has ~min_steps steps in it in full; then the bag must replay offline
//                     (fcmnet::bridge::replayBag) exactly those steps to the same decisions, bit
//                     for bit
//   ~timeout_s        bound on every wait (wall time)
//   ~max_rate_hz      the world's step-rate cap, when it has one: the steps it made must keep to it
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <std_srvs/Empty.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/WorldStats.h"
#include "fcmnet/bridge/bag_replay.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/policy_node.h"

#include "ros_test_util.h"

namespace fcmnet::test::policy_team {

struct Params {
  fcmnet::bridge::PolicyNodeOptions model;
  int min_steps = 100;
  std::string expect_lost = "none";
  int drop_robot = -1;
  bool inject_bad = false;
  int kill_robot = -1;
  std::string record_bag;
  double timeout_s = 60.0;
  double max_rate_hz = 0.0;  // the world's ~max_rate_hz (0: uncapped)
  // The largest relative logit difference from the centralized model that is float rounding: the
  // robots' per-robot kernels and the batched model sum in other orders, and the difference grows
  // through an episode's memory (the shipped n = 8 team reached 1.4e-5 by step 16).
  double logit_rel_tol = 1e-5;
};

inline Params readParams() {
  ros::NodeHandle p("~");
  Params q;
  int robots = 5, init_seed = 1, bits = 0, seed = 0;
  p.param("robots", robots, robots);
  p.param("init_seed", init_seed, init_seed);
  p.param("bits", bits, bits);
  p.param("seed", seed, seed);
  q.model.robots = robots;
  q.model.init_seed = init_seed;
  p.param<std::string>("weights", q.model.weights, "");
  q.model.bits = bits;
  q.model.seed = static_cast<uint64_t>(seed);
  std::string variant, order, binarizer;
  p.param<std::string>("variant", variant, "fcmnet");
  p.param<std::string>("order", order, "");
  p.param("loss_prob", q.model.loss_prob, -1.0);
  p.param<std::string>("binarizer", binarizer, "");
  q.model.variant = fcmnet::parseVariant("~variant", variant);
  if (!order.empty()) q.model.order = fcmnet::parseMessageOrder("~order", order);
  if (!binarizer.empty()) q.model.binarizer = fcmnet::parseBinarizer("~binarizer", binarizer);
  p.param("min_steps", q.min_steps, q.min_steps);
  p.param<std::string>("expect_lost", q.expect_lost, "none");
  p.param("drop_robot", q.drop_robot, q.drop_robot);
  p.param("inject_bad", q.inject_bad, q.inject_bad);
  p.param("kill_robot", q.kill_robot, q.kill_robot);
  p.param("timeout_s", q.timeout_s, q.timeout_s);
  p.param("max_rate_hz", q.max_rate_hz, q.max_rate_hz);
  p.param("logit_rel_tol", q.logit_rel_tol, q.logit_rel_tol);
  p.param<std::string>("record_bag", q.record_bag, "");
  p.param<std::string>("team_key_file", q.model.team_key_file, "");
  if (!q.model.team_key_file.empty()) {
    q.model.team_key =
        std::make_shared<const fcmnet::TeamKey>(fcmnet::loadTeamKey(q.model.team_key_file));
    q.model.require_auth = true;
  }
  return q;
}

using StepId = std::pair<uint64_t, uint32_t>;  // (episode, step)

/// Bag record time: wall clock (simulated time is 0 until the first /clock, which rosbag refuses).
inline ros::Time bagTime() {
  return ros::Time(ros::WallTime::now().toSec());
}

/// Records the team and replays it centrally, one step at a time in episode order.
class Replayer {
 public:
  explicit Replayer(const Params& p)
      : p_(p),
        n_(p.model.robots),
        model_(fcmnet::bridge::loadActorModel(p.model)),
        team_(model_),
        H_(model_.config().hidden),
        A_(model_.config().num_actions),
        // The bag's observations and reports are written without their publishers' headers:
        // replayBag then expects the peers of a team of nodes at the root, as here.
        peers_(fcmnet::bridge::recordedPeerCallerIds("/", "", "", p.model)) {
    for (int i = 0; i < n_; ++i) {
      const std::string ns = "robot_" + std::to_string(i);
      boost::function<void(const fcmnet::Observation::ConstPtr&)> ocb =
          [this](const fcmnet::Observation::ConstPtr& m) { onObs(m); };
      boost::function<void(const fcmnet::PolicyStep::ConstPtr&)> scb =
          [this](const fcmnet::PolicyStep::ConstPtr& m) { onStep(m); };
      subs_.push_back(nh_.subscribe<fcmnet::Observation>(ns + "/observation", 2000, ocb));
      subs_.push_back(nh_.subscribe<fcmnet::PolicyStep>(ns + "/fcmnet/step", 2000, scb));
      if (!p.record_bag.empty()) {
        boost::function<void(const ros::MessageEvent<const fcmnet::ChannelMessage>&)> icb =
            [this, ns, i](const ros::MessageEvent<const fcmnet::ChannelMessage>& ev) {
              std::lock_guard<std::mutex> lock(mutex_);
              if (!recording_) return;
              const auto& c = *ev.getConstMessage();
              bag_.write(ns + "/fcmnet/inbox", bagTime(), ev.getConstMessage(),
                         ev.getConnectionHeaderPtr());
              if (p_.model.team_key && c.sender < peers_.size() &&
                  ev.getPublisherName() == peers_[c.sender]) {
                ++peer_messages_;
                tagged_ += fcmnet::verifyChainMessage(
                    *p_.model.team_key, fcmnet::bridge::chainFromChannelMessage(c, ""));
              }
              if (fcmnet::bridge::acceptedInboxMessage(c, ev.getPublisherName(), p_.model, model_,
                                                       i, peers_))
                recorded_[i][{c.episode, c.step}].inbox.insert(c.channel);
            };
        inbox_subs_.push_back(
            nh_.subscribe<fcmnet::ChannelMessage>(ns + "/fcmnet/inbox", 2000, icb));
      }
    }
    // Recording starts in RecordedBagReplaysOffline, once every link of the recorder is up.
    recorded_.resize(n_);
    if (!p.record_bag.empty()) bag_.open(p.record_bag, rosbag::bagmode::Write);
    subs_.push_back(nh_.subscribe("world_stats", 100, &Replayer::onStats, this));
  }

  /// Once this node hears every robot, asks the world for a fresh episode (the world's ~reset):
  /// the world may have started stepping before this node subscribed, and a replay can only begin
  /// at an episode's step 0 (waiting for the next one takes a whole episode, 50 s when a silent
  /// robot's successors make every step last 0.4 s). An error message, or "" on success.
  std::string startFreshEpisode() {
    const bool linked = waitFor(
        [&] {
          for (const auto& s : subs_)
            if (s.getNumPublishers() == 0) return false;
          return true;
        },
        p_.timeout_s);
    if (!linked)
      return "the robots' topics have no publisher after " + std::to_string(p_.timeout_s) + " s";
    if (!ros::service::waitForService("world/reset", ros::Duration(p_.timeout_s)))
      return "no service world/reset";
    std_srvs::Empty srv;
    if (!ros::service::call("world/reset", srv)) return "world/reset failed";
    return "";
  }

  void onObs(const fcmnet::Observation::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (recording_) {
      bag_.write("robot_" + std::to_string(m->robot) + "/observation", bagTime(), m);
      if (m->robot < n_) recorded_[m->robot][{m->episode, m->step}].obs = true;
    }
    obs_[{m->episode, m->step}][m->robot] = m;
    replay();
  }
  void onStep(const fcmnet::PolicyStep::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (recording_) {
      bag_.write("robot_" + std::to_string(m->robot) + "/fcmnet/step", bagTime(), m);
      if (m->robot < n_) recorded_[m->robot][{m->episode, m->step}].report = m;
    }
    steps_[{m->episode, m->step}][m->robot] = m;
    last_step_[m->robot] = m;
    replay();
  }
  void onStats(const fcmnet::WorldStats::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_ = m;
    if (!first_stats_) {
      first_stats_ = m;
      first_stats_wall_ = ros::WallTime::now();
    }
  }

  /// Replays every complete step that follows the last replayed one (caller holds mutex_).
  void replay() {
    while (true) {
      StepId next;
      if (!tracking_) {
        // Start at the first step 0 of an episode with all reports in.
        bool found = false;
        for (const auto& kv : steps_)
          if (kv.first.second == 0 && complete(kv.first)) {
            next = kv.first;
            found = true;
            break;
          }
        if (!found) return;
      } else {
        next = {current_.first, current_.second + 1};
        if (!complete(next)) {
          // The episode may have ended: the next one starts at step 0.
          bool moved = false;
          for (const auto& kv : steps_)
            if (kv.first.first > current_.first && kv.first.second == 0 && complete(kv.first)) {
              next = kv.first;
              moved = true;
              break;
            }
          if (!moved) return;
        }
      }
      if (!tracking_ || next.second == 0) {
        mem_h_.assign(size_t(n_) * H_, 0.0f);
        mem_c_.assign(size_t(n_) * H_, 0.0f);
      }
      tracking_ = true;
      current_ = next;
      compareStep(next);
      obs_.erase(obs_.begin(), obs_.upper_bound(next));
      steps_.erase(steps_.begin(), steps_.upper_bound(next));
    }
  }

  /// Robot i's steps that a faithful offline replay of the bag reproduces (caller holds mutex_):
  /// those whose observation, report and every message the report says was received were
  /// recorded, in an unbroken run of steps from an episode's step 0 (memory is known only there).
  /// Whatever the recorder itself lost (a loaded machine drops messages to a slow subscriber) is
  /// thereby excluded, and only that.
  int replayable(int i) const {
    int count = 0;
    bool known = false;
    StepId prev{0, 0};
    for (const auto& [id, rec] : recorded_[i]) {
      if (id.second == 0)
        known = true;
      else if (!(id.first == prev.first && id.second == prev.second + 1))
        known = false;
      prev = id;
      bool ok = rec.obs && rec.report &&
                static_cast<int>(rec.report->status.size()) == model_.spec().numChannels();
      for (size_t k = 0; ok && k < rec.report->status.size(); ++k)
        if (rec.report->status[k] == fcmnet::PolicyStep::RECEIVED && !rec.inbox.count(int(k)))
          ok = false;
      if (known && ok)
        ++count;
      else
        known = false;
    }
    return count;
  }

  /// Robot i's steps in the bag as replayBag reads them (caller holds mutex_): those with the
  /// robot's observation or its report. Inbox messages alone make no step: a peer's message is
  /// recorded without them when both went astray on their way to this recorder (a loaded
  /// machine), or when the recording stopped between the message and the robot's own
  /// observation (the world's copy to this node can arrive after a peer's message of that step).
  int inBag(int i) const {
    int count = 0;
    for (const auto& [id, rec] : recorded_[i]) count += (rec.obs || rec.report) ? 1 : 0;
    return count;
  }

  bool complete(const StepId& id) const {
    auto a = obs_.find(id);
    auto b = steps_.find(id);
    return a != obs_.end() && b != steps_.end() && static_cast<int>(a->second.size()) == n_ &&
           static_cast<int>(b->second.size()) == n_;
  }

  void compareStep(const StepId& id) {
    const int od = model_.config().obsDim();
    std::vector<float> obs(size_t(n_) * od), logits(size_t(n_) * A_), nh(size_t(n_) * H_),
        nc(size_t(n_) * H_);
    std::vector<uint8_t> lost(size_t(n_) * n_, 0);
    const fcmnet::StepKey key{p_.model.seed, id.first, id.second};
    std::vector<int> order = fcmnet::robotOrder(key, n_, model_.config().randomOrder());
    std::vector<int> chain(n_);
    for (int i = 0; i < n_; ++i) {
      const auto& o = obs_[id][i];
      std::copy(o->data.begin(), o->data.end(), obs.begin() + size_t(i) * od);
      const auto& s = steps_[id][i];
      if (static_cast<int>(s->status.size()) != model_.spec().numChannels()) {
        ++bad_reports_;
        continue;
      }
      for (int k = 0; k < model_.spec().numChannels(); ++k) {
        fcmnet::channelChain(k, order, chain.data());
        const int pos = static_cast<int>(std::find(chain.begin(), chain.end(), i) - chain.begin());
        const uint8_t st = s->status[k];
        if (pos == 0) {
          if (st != fcmnet::PolicyStep::FIRST) ++bad_reports_;
          continue;
        }
        if (s->predecessor[k] != chain[pos - 1]) ++bad_reports_;
        if (st == fcmnet::PolicyStep::LOST_DEADLINE || st == fcmnet::PolicyStep::LOST_INJECTED) {
          lost[size_t(k) * n_ + pos] = 1;
          ++lost_total_;
          if (chain[pos - 1] == p_.drop_robot) ++lost_from_drop_robot_;
          if (st == fcmnet::PolicyStep::LOST_DEADLINE) ++lost_deadline_;
        } else if (st == fcmnet::PolicyStep::RECEIVED) {
          ++received_total_;
          if (chain[pos - 1] == p_.drop_robot) ++received_from_drop_robot_;
        }
      }
    }
    const bool sampled = model_.config().stochasticBits();
    team_.run(obs.data(), mem_h_.data(), mem_c_.data(), key, sampled, false, logits.data(),
              nh.data(), nc.data(), nullptr, lost.data());
    if (sampled) {  // the sampled bits must matter: the sign would have given other logits
      std::vector<float> sl(logits.size()), sh(nh.size()), sc(nc.size());
      team_.run(obs.data(), mem_h_.data(), mem_c_.data(), key, false, false, sl.data(), sh.data(),
                sc.data(), nullptr, lost.data());
      for (size_t j = 0; j < sl.size(); ++j)
        if (std::fabs(sl[j] - logits[j]) > 1e-4f) {
          ++sign_differs_;
          break;
        }
    }
    for (int i = 0; i < n_; ++i) {
      const auto& s = steps_[id][i];
      if (static_cast<int>(s->logits.size()) != A_) {
        ++bad_reports_;
        continue;
      }
      for (int a = 0; a < A_; ++a) {
        const double want = logits[size_t(i) * A_ + a];
        const double err = std::fabs(s->logits[a] - want) / std::max(1.0, std::fabs(want));
        max_rel_err_ = std::max(max_rel_err_, err);
        if (err > p_.logit_rel_tol && first_bad_.empty())
          first_bad_ = "episode " + std::to_string(id.first) + " step " +
                       std::to_string(id.second) + " robot " + std::to_string(i);
      }
      int best = 0;
      for (int a = 1; a < A_; ++a)
        if (logits[size_t(i) * A_ + a] > logits[size_t(i) * A_ + best]) best = a;
      if (best != s->action) ++action_mismatches_;
    }
    mem_h_ = nh;
    mem_c_ = nc;
    ++compared_;
  }

  Params p_;
  rosbag::Bag bag_;
  bool recording_ = false;
  struct Recorded {  // what the bag holds of one robot's step
    bool obs = false;
    fcmnet::PolicyStep::ConstPtr report;
    std::set<int> inbox;  // channels with an acceptable message
  };
  std::vector<std::map<StepId, Recorded>> recorded_;  // per robot: step -> what was recorded
  int n_;
  fcmnet::ActorModel model_;
  fcmnet::TeamForward team_;
  int H_, A_;
  std::vector<std::string> peers_;  // the caller id each robot's messages must come from
  ros::NodeHandle nh_;
  std::vector<ros::Subscriber> subs_;
  std::vector<ros::Subscriber> inbox_subs_;  // with ~record_bag: robot i's, from every peer
  // With ~team_key_file and ~record_bag: recorded messages from the peers, and those with a
  // valid tag.
  uint64_t peer_messages_ = 0, tagged_ = 0;
  std::mutex mutex_;
  std::map<StepId, std::map<int, fcmnet::Observation::ConstPtr>> obs_;
  std::map<StepId, std::map<int, fcmnet::PolicyStep::ConstPtr>> steps_;
  std::map<int, fcmnet::PolicyStep::ConstPtr> last_step_;
  fcmnet::WorldStats::ConstPtr stats_, first_stats_;
  ros::WallTime first_stats_wall_;  // when first_stats_ arrived
  bool tracking_ = false;
  StepId current_;
  std::vector<float> mem_h_, mem_c_;
  int compared_ = 0;
  double max_rel_err_ = 0.0;
  std::string first_bad_;  ///< the first step whose logits differ (for the failure message)
  int action_mismatches_ = 0, bad_reports_ = 0;
  int sign_differs_ = 0;  // stochastic binarizer: steps whose logits the sign would change
  int lost_total_ = 0, lost_deadline_ = 0, received_total_ = 0;
  int lost_from_drop_robot_ = 0, received_from_drop_robot_ = 0;
};

/// The process's one replayer (made in main, test_policy_team.cpp).
inline Replayer* g_replayer = nullptr;

}  // namespace fcmnet::test::policy_team
