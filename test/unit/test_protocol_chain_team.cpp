// A team of chain protocols (fcmnet::ChainProtocol) routed in-process with a fake clock: the
// acceptance rule's names, the team equal to the centralized team forward (fixed and random
// order, loss, binarized, with and without a team key), the memory across episodes, the weights
// switch at a step boundary, dropped outgoing messages and bad options.
#include "chain_test_util.h"

namespace fcmnet::chain_test {
namespace {

void expectTeamEqualsCentralized(const ModelConfig& c,
                                 std::shared_ptr<const TeamKey> key = nullptr) {
  Team team(c, 3, key);
  const int n = c.num_agents, A = c.num_actions, H = c.hidden;
  TeamForward central(*team.model);
  std::vector<float> mem_h(static_cast<size_t>(n * H), 0.f), mem_c(mem_h.size(), 0.f);
  std::vector<float> logits(static_cast<size_t>(n * A)), new_h(mem_h.size()), new_c(mem_h.size());
  int compared = 0, lost_injected = 0;
  for (uint64_t episode = 4; episode < 6; ++episode)
    for (uint32_t step = 0; step < 8; ++step) {
      team.observeAll(episode, step, t(10.0 * step));
      team.pump();
      std::vector<float> obs;
      for (int i = 0; i < n; ++i) {
        const auto o = observation(c, episode, step, i);
        obs.insert(obs.end(), o.begin(), o.end());
      }
      if (step == 0) {
        std::fill(mem_h.begin(), mem_h.end(), 0.f);
        std::fill(mem_c.begin(), mem_c.end(), 0.f);
      }
      central.run(obs.data(), mem_h.data(), mem_c.data(), StepKey{5, episode, step}, false, true,
                  logits.data(), new_h.data(), new_c.data());
      mem_h = new_h;
      mem_c = new_c;
      for (int i = 0; i < n; ++i) {
        ASSERT_FALSE(team[i].active())
            << "robot " << i << " episode " << episode << " step " << step;
        ASSERT_FALSE(team.finished[i].empty());
        const FinishedStep& f = team.finished[i].back();
        EXPECT_EQ(f.episode, episode);
        EXPECT_EQ(f.step, step);
        EXPECT_TRUE(f.publish_action);
        for (uint8_t s : f.status) {
          EXPECT_NE(s, ChainProtocol::kLostDeadline);
          lost_injected += s == ChainProtocol::kLostInjected;
        }
        for (int a = 0; a < A; ++a)
          EXPECT_NEAR(f.logits[a], logits[i * A + a],
                      1e-5 * std::max(1.0f, std::fabs(logits[i * A + a])));
        ++compared;
      }
    }
  EXPECT_EQ(compared, 2 * 8 * n);
  if (c.loss_prob > 0) {
    EXPECT_GT(lost_injected, 0);
  }
  uint64_t stale = 0;
  for (int i = 0; i < n; ++i) {
    const auto& k = team[i].counters();
    EXPECT_EQ(k.steps, 16u);
    EXPECT_EQ(k.dropped_malformed + k.dropped_spoofed + k.dropped_future, 0u);
    EXPECT_EQ(k.dropped_unauthenticated, 0u);
    EXPECT_EQ(k.lost_deadline, 0u);
    stale += k.dropped_stale;
  }
  // The sender of a message that loss injection drops still sends it; its receiver has run that
  // cell on zeros already and drops it as stale.
  EXPECT_EQ(stale, static_cast<uint64_t>(lost_injected));
}

// The acceptance rule's names.
/// A team configuration the distributed team is held to the centralized forward on.
struct CentralizedCase {
  const char* name;
  ModelConfig config;
  bool keyed;  ///< every robot tags and checks with one team key
};

class TeamEqualsCentralized : public ::testing::TestWithParam<CentralizedCase> {};

TEST_P(TeamEqualsCentralized, ActionsAndLogits) {
  const CentralizedCase& c = GetParam();
  expectTeamEqualsCentralized(c.config, c.keyed ? teamKey() : nullptr);
}

INSTANTIATE_TEST_SUITE_P(
    CoreChainProtocol, TeamEqualsCentralized,
    ::testing::Values(
        CentralizedCase{"FixedOrder", smallConfig(3), false},
        CentralizedCase{"RandomOrderWithLoss", smallConfig(5, MessageOrder::kRandom, 0.3), false},
        CentralizedCase{"Binarized", smallConfig(3, MessageOrder::kRandom, 0.0, 20), false},
        CentralizedCase{"AuthenticatedRandomOrderWithLoss",
                        smallConfig(5, MessageOrder::kRandom, 0.3), true},
        CentralizedCase{"AuthenticatedBinarized", smallConfig(3, MessageOrder::kRandom, 0.0, 20),
                        true}),
    [](const ::testing::TestParamInfo<CentralizedCase>& info) { return info.param.name; });

TEST(CoreChainProtocol, TeamPrefixAndPeerCallerIds) {
  struct Prefix {
    const char* ns;
    int index;
    const char* prefix;
  };
  for (const Prefix& r : std::vector<Prefix>{{"/robot_2", 2, "/"},
                                             {"/team/robot_2", 2, "/team/"},
                                             {"/a/b/robot_12", 12, "/a/b/"},
                                             {"/team/robot_3", 2, "/"},  // not this robot's
                                             {"", 0, "/"}})
    EXPECT_EQ(teamPrefix(r.ns, r.index), r.prefix) << r.ns << " " << r.index;
  struct Peer {
    const char* prefix;
    int j;
    const char* node;
    bool in_process;
    const char* process;
    const char* caller_id;
  };
  for (const Peer& r :
       std::vector<Peer>{{"/team/", 1, "policy", false, "/team/world", "/team/robot_1/policy"},
                         {"/", 0, "ctl/policy", false, "/world", "/robot_0/ctl/policy"},
                         {"/team/", 1, "policy", true, "/team/world", "/team/world"}})
    EXPECT_EQ(peerCallerId(r.prefix, r.j, r.node, r.in_process, r.process), r.caller_id)
        << r.prefix << " " << r.j << " " << r.node;
}

TEST(CoreChainProtocol, ANewEpisodeResetsTheMemory) {
  Team team(smallConfig(3));
  for (uint32_t s = 0; s < 3; ++s) {
    team.observeAll(1, s, t(10.0 * s));
    team.pump();
  }
  team.observeAll(2, 0, t(40));
  team.pump();
  Team fresh(smallConfig(3));
  fresh.observeAll(2, 0, t(0));
  fresh.pump();
  for (int i = 0; i < 3; ++i)
    EXPECT_EQ(team.finished[i].back().logits, fresh.finished[i][0].logits);
}

TEST(CoreChainProtocol, WeightsSwitchOnlyAtAStepBoundary) {
  const ModelConfig c = smallConfig(3);
  Team team(c);
  ChainProtocol& r = team[2];
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  team.deliver(onChannel(ms, 0));
  // A newer version mid-step waits for the step's end.
  EXPECT_TRUE(r.weightsOffered(2));
  auto v2 = makeModel(c, 99);
  const ActorModel v2copy(v2->config(), v2->params());
  EXPECT_EQ(r.offerModel(std::move(v2), 2), ChainProtocol::Offer::kPending);
  EXPECT_EQ(r.weightsVersion(), 1u);
  EXPECT_FALSE(r.weightsOffered(2));  // a latched repeat needs no checking
  EXPECT_EQ(r.counters().weights_received, 2u);
  team.deliver(onChannel(ms, 1));
  team.deliver(onChannel(ms, 2));
  ASSERT_EQ(team.finished[2].size(), 1u);
  const FinishedStep& f0 = team.finished[2][0];
  EXPECT_EQ(f0.weights_version, 1u);  // computed by the old weights, all of it
  const auto o0 = observation(c, 1, 0, 2);
  EXPECT_EQ(f0.logits, directLogits(*team.model, 2, o0, StepKey{5, 1, 0},
                                    {&onChannel(ms, 0).payload, &onChannel(ms, 1).payload,
                                     &onChannel(ms, 2).payload}));
  EXPECT_EQ(r.weightsVersion(), 2u);
  EXPECT_EQ(r.counters().weights_switches, 1u);
  EXPECT_EQ(f0.counters.weights_switches, 0u);
  // The next step runs the new weights on the memory the old ones left.
  auto ms1 = messagesForRobot2(team, 1, 1, t(10));
  team.observe(2, 1, 1, t(10));
  for (auto& m : ms1) team.deliver(m);
  ASSERT_EQ(team.finished[2].size(), 2u);
  EXPECT_EQ(team.finished[2][1].weights_version, 2u);
  RobotStep old_step(*team.model, 2);
  old_step.begin(o0.data(), StepKey{5, 1, 0});
  for (int k = 0; k < 3; ++k) old_step.runChannel(k, &onChannel(ms, k).payload);
  old_step.finish(true);
  RobotStep s(v2copy, 2);
  s.setMemory(old_step.memoryH().data(), old_step.memoryC().data());
  const auto o1 = observation(c, 1, 1, 2);
  s.begin(o1.data(), StepKey{5, 1, 1});
  for (int k = 0; k < 3; ++k) s.runChannel(k, &onChannel(ms1, k).payload);
  EXPECT_EQ(team.finished[2][1].logits, s.finish(true).logits);
  // Between steps a newer version is installed at once; an older one is ignored; one for
  // another model is rejected and counted, and the robot keeps its weights.
  EXPECT_EQ(r.offerModel(makeModel(c, 7), 5), ChainProtocol::Offer::kInstalled);
  EXPECT_EQ(r.weightsVersion(), 5u);
  EXPECT_EQ(r.offerModel(makeModel(c, 8), 4), ChainProtocol::Offer::kNotNewer);
  ModelConfig other = c;
  other.hidden = 16;
  std::string why;
  EXPECT_EQ(r.offerModel(makeModel(other, 8), 6, &why), ChainProtocol::Offer::kMismatch);
  EXPECT_NE(why.find("weights version 6"), std::string::npos) << why;
  EXPECT_EQ(r.counters().weights_rejected, 1u);
  EXPECT_EQ(r.weightsVersion(), 5u);
  EXPECT_THROW(
      {
        team.observe(2, 1, 2, t(20));
        r.installModel(makeModel(c, 9), 7);
      },
      std::logic_error);
}

TEST(CoreChainProtocol, ALaterOfferReplacesAPendingOne) {
  const ModelConfig c = smallConfig(3);
  Team team(c);
  team.observe(2, 1, 0, t(0));
  EXPECT_EQ(team[2].offerModel(makeModel(c, 11), 2), ChainProtocol::Offer::kPending);
  EXPECT_EQ(team[2].offerModel(makeModel(c, 12), 3), ChainProtocol::Offer::kPending);
  Decisions d;
  team[2].expire(t(40), d);
  ASSERT_EQ(d.finished.size(), 1u);
  EXPECT_EQ(team[2].weightsVersion(), 3u);
  EXPECT_EQ(team[2].counters().weights_switches, 1u);
}

TEST(CoreChainProtocol, DroppedOutgoingMessagesAreNotSent) {
  const ModelConfig c = smallConfig(3);
  auto model = makeModel(c, 3);
  ChainProtocolOptions o = options(0, 3);
  o.drop_outgoing_prob = 1.0;
  ChainProtocol r(o);
  r.installModel(std::make_unique<ActorModel>(model->config(), model->params()), 0);
  Decisions d;
  const auto obs = observation(c, 1, 0, 0);
  r.observe(1, 0, obs.data(), t(0), d);
  EXPECT_TRUE(d.sends.empty());
  EXPECT_EQ(r.counters().messages_sent, 0u);
  // Robot 0 is first on ch1 and ch2 and waits only for ch0 (last there).
  EXPECT_EQ(d.runs.size(), 2u);
}

TEST(CoreChainProtocol, RejectsBadOptions) {
  ChainProtocolOptions o = options(3, 3);
  EXPECT_THROW(ChainProtocol{o}, std::invalid_argument);
  o = options(0, 3);
  o.peer_caller_ids.pop_back();
  EXPECT_THROW(ChainProtocol{o}, std::invalid_argument);
  ChainProtocol r(options(0, 3));
  const std::vector<float> obs(16, 0.f);
  Decisions d;
  EXPECT_THROW(r.observe(0, 0, obs.data(), t(0), d), std::logic_error);  // no weights yet
}

}  // namespace
}  // namespace fcmnet::chain_test
