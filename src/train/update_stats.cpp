#include "fcmnet/train/update_stats.h"

namespace fcmnet::train {

namespace {

/// One metrics.csv column: its name is the UpdateStats member it reads (FCMNET_METRIC), so the
/// header and the values come from this one list.
struct MetricColumn {
  const char* name;
  double (*value)(const UpdateStats&);
};
#define FCMNET_METRIC(member)                                      \
  MetricColumn {                                                   \
#member, [](const UpdateStats& s) { return double(s.member); } \
  }

const std::vector<MetricColumn>& metricColumnTable() {
  static const std::vector<MetricColumn> table = {
      FCMNET_METRIC(update),
      FCMNET_METRIC(env_steps),
      FCMNET_METRIC(wall_time_s),
      FCMNET_METRIC(steps_per_s),
      FCMNET_METRIC(train_episode_length),
      FCMNET_METRIC(train_success_rate),
      FCMNET_METRIC(episodes),
      FCMNET_METRIC(eval_episode_length),
      FCMNET_METRIC(eval_success_rate),
      FCMNET_METRIC(mean_sq_dist),
      FCMNET_METRIC(policy_loss),
      FCMNET_METRIC(value_loss),
      FCMNET_METRIC(entropy),
      FCMNET_METRIC(approx_kl),
      FCMNET_METRIC(clip_fraction),
      FCMNET_METRIC(actor_grad_norm),
      FCMNET_METRIC(critic_grad_norm),
      FCMNET_METRIC(first_ratio_deviation),
      FCMNET_METRIC(actor_lr),
      FCMNET_METRIC(critic_lr),
      FCMNET_METRIC(entropy_coef),
      FCMNET_METRIC(success_radius_m),
      FCMNET_METRIC(skipped_minibatches),
      FCMNET_METRIC(update_seconds),
      FCMNET_METRIC(collect_seconds),
      FCMNET_METRIC(learn_seconds),
      FCMNET_METRIC(eval_seconds),
      FCMNET_METRIC(arena_seconds),
      FCMNET_METRIC(teacher_coef),
      FCMNET_METRIC(teacher_loss),
      FCMNET_METRIC(teacher_agreement),
      FCMNET_METRIC(codec_mse),
      FCMNET_METRIC(bit_drop_prob),
      FCMNET_METRIC(goal_rmse_m),
      FCMNET_METRIC(goal_rmse_worst_m),
      FCMNET_METRIC(bit_noise_coef),
      FCMNET_METRIC(bit_noise),
  };
  return table;
}
#undef FCMNET_METRIC

}  // namespace

std::vector<std::string> metricsColumns() {
  std::vector<std::string> names;
  for (const MetricColumn& c : metricColumnTable()) names.push_back(c.name);
  return names;
}

std::vector<double> metricsRow(const UpdateStats& s) {
  std::vector<double> row;
  for (const MetricColumn& c : metricColumnTable()) row.push_back(c.value(s));
  return row;
}

}  // namespace fcmnet::train
