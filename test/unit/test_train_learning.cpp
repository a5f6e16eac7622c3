// What the trainer learns, on small teams: a tiny team learns to finish, the goal probe measures
// and its loss teaches the goals, the bit-noise penalty makes the bits chosen, imitating the
// oracle raises the agreement with it.
#include "trainer_test_util.h"

// A tiny learning test (seconds): 2 robots, a small model, short episodes. After a few thousand
// steps of our recipe the greedy team must collect clearly more return on fixed evaluation seeds
// than the same network untrained (the improvement is asserted, not a number copied from a run).
TEST(Trainer, TinyTeamLearns) {
  const std::string dir = tempDir("learn");
  const TrainOptions o =
      tiny({"model.num_agents=2", "model.hidden=16", "model.actor_embed=32",
            "model.critic_embed=32", "arena.max_steps=48", "ppo.num_arenas=8",
            "ppo.rollout_steps=48", "ppo.epochs=4", "ppo.minibatches=4", "ppo.actor_lr=3e-3",
            "ppo.critic_lr=3e-3", "ppo.value_normalization=true", "run.total_steps=15360",
            "run.eval_interval_steps=1000000", "run.checkpoint_every_updates=1000"});
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
  const auto arena = fcmnet::train::arenaOptionsFrom(o, 0.1);
  Trainer tr(o, dir, false);
  const auto before = fcmnet::train::evaluateGreedy(cfg, tr.actorParams(), arena, 32, 99, 1);
  tr.run();
  const auto after = fcmnet::train::evaluateGreedy(cfg, tr.actorParams(), arena, 32, 99, 1);
  std::printf("greedy mean return over 32 episodes: untrained %.3f, trained %.3f\n",
              before.mean_return, after.mean_return);
  // The reward is negative (a step penalty plus squared distances): learning raises it.
  EXPECT_GT(after.mean_return, before.mean_return + 0.25 * std::fabs(before.mean_return));
  std::filesystem::remove_all(dir);
}

// The goal probe (ppo.goal_aux_coef): at 0 it only measures, learning from zero weights (an RMSE
// of |goal|, ~0.8 m, at first) to read the goals better; with a weight its loss teaches the team
// to tell each robot its goal, which it then reads clearly better than the measuring probe does.
TEST(Trainer, GoalProbeMeasuresAndItsLossTeachesTheGoals) {
  const auto measured = trainSmallTeam("goal_measured", {});
  const auto taught = trainSmallTeam("goal_taught", {"ppo.goal_aux_coef=20"});
  ASSERT_EQ(measured.size(), 40u);
  ASSERT_EQ(taught.size(), 40u);
  for (const auto* v : {&measured, &taught})
    for (const auto& s : *v) {
      EXPECT_TRUE(std::isfinite(s.goal_rmse_m));
      EXPECT_GE(s.goal_rmse_worst_m, s.goal_rmse_m);
    }
  EXPECT_GT(measured.front().goal_rmse_m, 0.6);
  const double r_measured = lastFiveMean(measured, &fcmnet::train::UpdateStats::goal_rmse_m);
  const double r_taught = lastFiveMean(taught, &fcmnet::train::UpdateStats::goal_rmse_m);
  std::printf("goal RMSE (last 5 updates): measured %.3f m, taught %.3f m (first %.3f m)\n",
              r_measured, r_taught, measured.front().goal_rmse_m);
  EXPECT_LT(r_measured, 0.95 * measured.front().goal_rmse_m);
  EXPECT_LT(r_taught, 0.8 * r_measured);
}

// The bit-noise penalty (ppo.bit_noise_coef): with it the sampled bits of a small binarized team
// become clearly less noisy than without; its weight is 0 until bit_noise_start_steps, then
// rises linearly over bit_noise_ramp_steps; real-valued messages have no bit noise.
TEST(Trainer, BitNoisePenaltyMakesTheBitsChosen) {
  const std::vector<std::string> bin = {"model.bits=4", "model.train_binarizer=stochastic",
                                        "model.binarizer=stochastic"};
  const auto plain = trainSmallTeam("noise_plain", bin);
  std::vector<std::string> with = bin;
  with.insert(with.end(), {"ppo.bit_noise_coef=20", "ppo.bit_noise_start_steps=1920",
                           "ppo.bit_noise_ramp_steps=3840"});
  const auto pushed = trainSmallTeam("noise_pushed", with);
  ASSERT_EQ(plain.size(), 40u);
  ASSERT_EQ(pushed.size(), 40u);
  for (const auto& s : plain) {
    EXPECT_EQ(s.bit_noise_coef, 0.0);
    EXPECT_GT(s.bit_noise, 0.0);
    EXPECT_LT(s.bit_noise, 1.0);
  }
  // 384 steps per update; the weight uses the steps done before the update.
  for (const auto& s : pushed) {
    const double done = double(s.env_steps - 384);
    const double want = done < 1920 ? 0.0 : 20.0 * std::min(1.0, (done - 1920) / 3840);
    EXPECT_NEAR(s.bit_noise_coef, want, 1e-9) << "update " << s.update;
  }
  const double n_plain = lastFiveMean(plain, &fcmnet::train::UpdateStats::bit_noise);
  const double n_pushed = lastFiveMean(pushed, &fcmnet::train::UpdateStats::bit_noise);
  std::printf("bit variance (last 5 updates): without the penalty %.3f, with %.3f (first %.3f)\n",
              n_plain, n_pushed, plain.front().bit_noise);
  EXPECT_LT(n_pushed, 0.5 * n_plain);
  const auto real = trainSmallTeam("noise_real", {"run.total_steps=768"});
  ASSERT_FALSE(real.empty());
  EXPECT_TRUE(std::isnan(real.back().bit_noise));
}

// The oracle-imitation term (ppo.teacher_coef): the same tiny team trained with the teacher must
// agree with the oracle's actions clearly more often than without it, and the coefficient follows
// its linear decay to 0 at ppo.teacher_decay_steps.
TEST(Trainer, TeacherImitationRaisesAgreementWithTheOracle) {
  const std::vector<std::string> two = {"model.num_agents=2", "ppo.actor_lr=3e-3",
                                        "ppo.critic_lr=3e-3"};
  const auto plain = trainSmallTeam("noteacher", two);
  std::vector<std::string> with = two;
  with.insert(with.end(), {"ppo.teacher_coef=5", "ppo.teacher_decay_steps=30720"});
  const auto taught = trainSmallTeam("teacher", with);
  ASSERT_EQ(plain.size(), 40u);
  ASSERT_EQ(taught.size(), 40u);
  for (const auto& s : plain) EXPECT_EQ(s.teacher_coef, 0.0);
  // Linear decay from 5 to 0 at 30720 steps, evaluated at the steps done before each update.
  for (const auto& s : taught)
    EXPECT_NEAR(s.teacher_coef, 5.0 * (1.0 - double(s.env_steps - 384) / 30720.0), 1e-9);
  const double a_plain = lastFiveMean(plain, &fcmnet::train::UpdateStats::teacher_agreement);
  const double a_taught = lastFiveMean(taught, &fcmnet::train::UpdateStats::teacher_agreement);
  std::printf("agreement with the oracle (last 5 updates): without teacher %.3f, with %.3f\n",
              a_plain, a_taught);
  // (The agreement is measured on the minibatches while they are being fitted, so even the
  // first update of the taught run is already above chance; compare the two runs instead.)
  EXPECT_GT(a_taught, a_plain + 0.1);
  for (const auto& s : taught) EXPECT_TRUE(std::isfinite(s.teacher_loss));
}
