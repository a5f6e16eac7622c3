// The rollout's teachers and privileged actors: the same rollout on any thread count, a learned
// teacher's labels are the privileged actor's greedy actions, a privileged actor reads the
// state, the collector's state with a learned teacher restores exactly, an own-state teacher
// serves another team size.
#include "trainer_test_util.h"

namespace {
/// One rollout of `E` arenas by a fresh collector of `o` (radius 0.1, arena and key seeds 5),
/// acting with freshly initialised networks (actor seed 1, critic seed 2), on `threads` threads.
struct OneRollout {
  fcmnet::Parameters<float> actor;
  fcmnet::train::RolloutStorage storage;
};
OneRollout collectOnce(const TrainOptions& o, int E, int threads = 1) {
  fcmnet::train::RolloutCollector col(o, E, threads);
  col.reset(0.1, 5, 5);
  const fcmnet::NetworkSpec as = fcmnet::train::trainingActorSpec(o);
  const fcmnet::NetworkSpec cs = fcmnet::train::trainingCriticSpec(o);
  OneRollout r{fcmnet::Parameters<float>(as.layout()),
               fcmnet::train::RolloutStorage(fcmnet::train::rolloutShapeFor(o, E))};
  fcmnet::Parameters<float> critic(cs.layout());
  fcmnet::initParameters(as, r.actor, 1);
  fcmnet::initParameters(cs, critic, 2);
  fcmnet::train::CollectInfo info;
  fcmnet::train::ValueNormalizer vn;
  EXPECT_TRUE(col.collect(r.actor, critic, vn, &r.storage, &info));
  return r;
}

/// A privileged actor (model.actor_input = state, nocomm) of tiny()'s sizes with random weights,
/// saved to `path`; returns its config and parameters.
std::pair<fcmnet::ModelConfig, fcmnet::Parameters<float>> writePrivilegedTeacher(
    const std::string& path) {
  const TrainOptions to = tiny({"model.variant=nocomm", "model.actor_input=state",
                                "ppo.teacher=none", "ppo.teacher_coef=0"});
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(to);
  const fcmnet::NetworkSpec spec = fcmnet::actorSpec(cfg);
  fcmnet::Parameters<float> p(spec.layout());
  fcmnet::initParameters(spec, p, 123);
  fcmnet::saveWeights(path, cfg, p, nullptr);
  return {cfg, p};
}
}  // namespace

// The collector runs each step's actor, critic and teacher forwards, sampling and labels as one
// chunk per thread over the arenas: the rollout is the same, bit for bit, on 1, 2 or 3 threads
// (5 arenas: uneven chunks), with the scripted oracle, a learned teacher and no teacher.
TEST(Trainer, RolloutIsTheSameOnAnyThreadCount) {
  const std::string dir = tempDir("rollout_threads");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/teacher.safetensors";
  writePrivilegedTeacher(path);
  const std::vector<std::vector<std::string>> cases = {
      {"ppo.teacher=oracle"},
      {"ppo.teacher=learned", "ppo.teacher_weights=" + path, "ppo.teacher_coef=1"},
      {"ppo.teacher=none", "ppo.teacher_coef=0"}};
  const int E = 5;
  for (const auto& extra : cases) {
    SCOPED_TRACE(extra[0]);
    const TrainOptions o = tiny(extra);
    const OneRollout one = collectOnce(o, E, 1);
    const fcmnet::train::RolloutStorage& a = one.storage;
    int labelled = 0;
    for (int32_t l : a.teacher_actions) labelled += l >= 0;
    EXPECT_EQ(labelled, extra[0] == "ppo.teacher=none" ? 0 : int(a.teacher_actions.size()));
    for (int threads : {2, 3}) {
      SCOPED_TRACE("threads " + std::to_string(threads));
      const OneRollout other = collectOnce(o, E, threads);
      const fcmnet::train::RolloutStorage& b = other.storage;
      fcmnet::test::expectSameSampleArrays(a, b);
      EXPECT_EQ(a.rewards, b.rewards);
      EXPECT_EQ(a.dones, b.dones);
      EXPECT_EQ(a.terminal_values, b.terminal_values);
      EXPECT_EQ(a.last_values, b.last_values);
    }
  }
  std::filesystem::remove_all(dir);
}

// ppo.teacher = learned: the labels of every visited state are the greedy actions of the
// privileged actor in the weight file, run on the robots' centralized states with its own memory
// (reset when an episode ends); the scripted oracle is not consulted. Replayed here step by step
// with a plain Network forward (no packed kernel), so a near-tie may differ by rounding alone.
TEST(Trainer, LearnedTeacherLabelsAreThePrivilegedActorsGreedyActions) {
  const std::string dir = tempDir("learned_teacher");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/teacher.safetensors";
  const auto [tcfg, tparams] = writePrivilegedTeacher(path);
  const TrainOptions o =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + path, "ppo.teacher_coef=1"});
  const int E = 4;
  OneRollout one = collectOnce(o, E);
  fcmnet::train::RolloutStorage& st = one.storage;

  const fcmnet::NetworkSpec ts = fcmnet::actorSpec(tcfg);
  fcmnet::Network<float> net(ts);
  fcmnet::Workspace<float> ws(ts, E);
  const int n = ts.n, H = ts.hidden, A = ts.out, T = st.shape().steps;
  const int sd = st.shape().state_dim;
  ASSERT_EQ(sd, tcfg.stateDim());  // no time input in tiny(): the stored state is the raw one
  const size_t mem = size_t(E) * n * H;
  std::vector<float> h(mem, 0.f), c(mem, 0.f), h2(mem, 0.f), c2(mem, 0.f);
  std::vector<float> z(size_t(E) * n * A, 0.f);
  int labels = 0, mismatches = 0;
  for (int t = 0; t < T; ++t) {
    fcmnet::ForwardArgs<float> f;
    f.batch = E;
    f.input = st.statesAt(t);
    f.mem_h = h.data();
    f.mem_c = c.data();
    f.keys = st.keysAt(t);
    f.head = z.data();
    f.new_mem_h = h2.data();
    f.new_mem_c = c2.data();
    net.forward(tparams.data(), f, ws);
    const int32_t* got = st.teacherActionsAt(t);
    for (int r = 0; r < E * n; ++r) {
      const float* zr = z.data() + size_t(r) * A;
      const int want = fcmnet::argmaxAction(zr, A);
      ++labels;
      if (got[r] == want) continue;
      ++mismatches;
      ASSERT_GE(got[r], 0);
      EXPECT_LT(std::fabs(zr[got[r]] - zr[want]), 1e-4f) << "step " << t << " row " << r;
    }
    h.swap(h2);
    c.swap(c2);
    for (int e = 0; e < E; ++e)
      if (st.donesAt(t)[e]) {
        std::fill_n(h.begin() + size_t(e) * n * H, size_t(n) * H, 0.f);
        std::fill_n(c.begin() + size_t(e) * n * H, size_t(n) * H, 0.f);
      }
  }
  EXPECT_EQ(labels, T * E * n);
  EXPECT_LE(mismatches, 2);
  std::filesystem::remove_all(dir);
}

// A privileged actor acts on the centralized states (model.actor_input = state: the whole row;
// own_state: its first 6 values, own position, goal and velocity): the collector stores them as
// its input; ppo.teacher = none labels nothing; a robot refuses such a model.
TEST(Trainer, PrivilegedActorReadsTheStateAndNoTeacherLabelsNothing) {
  for (const std::string input : {"state", "own_state"}) {
    SCOPED_TRACE(input);
    const TrainOptions o = tiny({"model.variant=nocomm", "model.actor_input=" + input,
                                 "ppo.teacher=none", "ppo.teacher_coef=0"});
    const int E = 4, n = 3, sd = 6 + 6 * n, width = input == "state" ? sd : 6;
    ASSERT_EQ(fcmnet::train::trainingActorSpec(o).in_dim, width);
    OneRollout one = collectOnce(o, E);
    fcmnet::train::RolloutStorage& st = one.storage;
    const fcmnet::Parameters<float>& actor = one.actor;
    ASSERT_EQ(st.shape().obs_dim, width);
    ASSERT_EQ(st.shape().state_dim, sd);
    for (int t = 0; t < st.shape().steps; ++t) {
      for (int r = 0; r < E * n; ++r)
        for (int k = 0; k < width; ++k)
          ASSERT_EQ(st.obsAt(t)[size_t(r) * width + k], st.statesAt(t)[size_t(r) * sd + k])
              << "step " << t << " row " << r << " value " << k;
      for (int r = 0; r < E * n; ++r) ASSERT_EQ(st.teacherActionsAt(t)[r], -1);
    }
    const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
    EXPECT_THROW(
        {
          fcmnet::ActorModel model(cfg, actor);
          fcmnet::RobotStep step(model, 0);
        },
        std::invalid_argument);
    // A short run of it trains and reports no teacher agreement (NaN).
    const std::string dir = tempDir("privileged_run");
    Trainer tr(o, dir, false);
    tr.step();
    EXPECT_TRUE(std::isnan(tr.lastStats().teacher_agreement));
    std::filesystem::remove_all(dir);
  }
}

// The collector's saved state holds the learned teacher's memory: restored into a new collector,
// the next rollout (labels included) is the one the original collects.
TEST(Trainer, CollectorStateWithALearnedTeacherRestoresExactly) {
  const std::string dir = tempDir("teacher_state");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/teacher.safetensors";
  writePrivilegedTeacher(path);
  const TrainOptions o =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + path, "ppo.teacher_coef=1"});
  const int E = 4;
  const fcmnet::NetworkSpec as = fcmnet::train::trainingActorSpec(o);
  const fcmnet::NetworkSpec cs = fcmnet::train::trainingCriticSpec(o);
  fcmnet::Parameters<float> actor(as.layout()), critic(cs.layout());
  fcmnet::initParameters(as, actor, 1);
  fcmnet::initParameters(cs, critic, 2);
  fcmnet::train::ValueNormalizer vn;
  fcmnet::train::CollectInfo info;
  fcmnet::train::RolloutStorage a(fcmnet::train::rolloutShapeFor(o, E)), b = a;
  fcmnet::train::RolloutCollector one(o, E, 1);
  one.reset(0.1, 5, 5);
  ASSERT_TRUE(one.collect(actor, critic, vn, &a, &info));
  const std::string saved = one.saveState();
  ASSERT_TRUE(one.collect(actor, critic, vn, &a, &info));
  fcmnet::train::RolloutCollector two(o, E, 1);
  two.restoreState(saved);
  ASSERT_TRUE(two.collect(actor, critic, vn, &b, &info));
  EXPECT_EQ(a.teacher_actions, b.teacher_actions);
  EXPECT_EQ(a.actions, b.actions);
  // A collector without a teacher refuses that state (another shape), with a clear error.
  fcmnet::train::RolloutCollector plain(tiny(), E, 1);
  EXPECT_THROW(plain.restoreState(saved), std::invalid_argument);
  std::filesystem::remove_all(dir);
}

// An own_state nocomm teacher has one layout for every team size: trained on 2 robots, it labels
// a 3-robot run with its greedy actions on each robot's own state; a whole-state teacher of
// another team size is refused, naming both sizes.
TEST(Trainer, OwnStateTeacherServesAnotherTeamSize) {
  const std::string dir = tempDir("own_state_teacher");
  std::filesystem::create_directories(dir);
  auto write = [&](const std::string& input) {
    const TrainOptions to = tiny({"model.num_agents=2", "model.variant=nocomm",
                                  "model.actor_input=" + input, "ppo.teacher=none"});
    const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(to);
    const fcmnet::NetworkSpec spec = fcmnet::actorSpec(cfg);
    fcmnet::Parameters<float> p(spec.layout());
    fcmnet::initParameters(spec, p, 321);
    const std::string path = dir + "/" + input + ".safetensors";
    fcmnet::saveWeights(path, cfg, p, nullptr);
    return std::make_pair(path, p);
  };
  const auto [own_path, own] = write("own_state");
  const auto [state_path, state] = write("state");
  const int E = 4, n = 3;
  const TrainOptions o =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + own_path, "ppo.teacher_coef=1"});
  OneRollout one = collectOnce(o, E);
  fcmnet::train::RolloutStorage& st = one.storage;
  // Step 0 (zero memory): the 2-robot network's greedy action on each row's first 6 state values.
  fcmnet::ModelConfig tcfg = fcmnet::train::modelConfigFrom(o);
  tcfg.variant = fcmnet::Variant::kNocomm;
  tcfg.actor_input = fcmnet::ActorInput::kOwnState;
  const fcmnet::NetworkSpec ts = fcmnet::actorSpec(tcfg);
  ASSERT_EQ(ts.layout().size(), own.size());
  fcmnet::Network<float> net(ts);
  fcmnet::Workspace<float> ws(ts, E);
  std::vector<float> in, z(size_t(E) * n * 5, 0.f);
  const float* x = tcfg.actorInput(E * n, nullptr, st.statesAt(0), in);
  fcmnet::ForwardArgs<float> f;
  f.batch = E;
  f.input = x;
  f.keys = st.keysAt(0);
  f.head = z.data();
  net.forward(own.data(), f, ws);
  int agree = 0;
  for (int r = 0; r < E * n; ++r)
    agree += st.teacherActionsAt(0)[r] == fcmnet::argmaxAction(z.data() + size_t(r) * 5, 5);
  EXPECT_GE(agree, E * n - 1);
  const TrainOptions bad =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + state_path, "ppo.teacher_coef=1"});
  try {
    fcmnet::train::RolloutCollector refused(bad, E, 1);
    ADD_FAILURE() << "a 2-robot whole-state teacher was accepted for 3 robots";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("2 robots"), std::string::npos) << m;
    EXPECT_NE(m.find("own_state"), std::string::npos) << m;
  }
  std::filesystem::remove_all(dir);
}
