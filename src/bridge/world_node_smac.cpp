// WorldNode's publishing for a SMAC world (~task smac; fcmnet/bridge/world_node.h): each agent's
// observation with its action mask, its critic state (the global state), tf for the allies and
// the enemies, and the units' markers.
#include <geometry_msgs/TransformStamped.h>
#include <visualization_msgs/MarkerArray.h>

#include <cstddef>
#include <string>
#include <vector>

#include "fcmnet/CriticState.h"
#include "fcmnet/Observation.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/smac_markers.h"
#include "fcmnet/bridge/world_node.h"

namespace fcmnet::bridge {

void WorldNode::publishSmacStep() {
  const ros::Time stamp(world_->simTime());
  if (opt_.team_queue && ros::Time::isSimTime()) ros::Time::setNow(stamp);
  const bool own = opt_.team_queue && opt_.auth.team_key;
  const smac::Env& env = smac_->env();
  const uint64_t run = opt_.auth.team_key ? run_.nonce : 0;
  const std::string& ns = opt_.auth.team_namespace;
  const int A = env.numActions();
  std::vector<uint8_t> avail(static_cast<size_t>(n_) * A);
  env.availActions(avail.data());
  for (int i = 0; i < n_; ++i) {
    auto obs = makeMessage<fcmnet::Observation>(own);
    obs->header.stamp = stamp;
    obs->header.frame_id = opt_.world_frame;
    obs->episode = env.episode();
    obs->step = static_cast<uint32_t>(env.episodeStep());
    obs->robot = static_cast<uint16_t>(i);
    obs->robots = static_cast<uint16_t>(n_);
    obs->data.resize(static_cast<size_t>(env.obsDim()));
    env.observation(i, obs->data.data());
    obs->avail_actions.assign(avail.begin() + static_cast<ptrdiff_t>(i) * A,
                              avail.begin() + static_cast<ptrdiff_t>(i + 1) * A);
    obs->run_nonce = run;
    publishTeamMessage(
        obs_pub_[i], obs, opt_.auth.team_key, own,
        [&ns](const TeamKey& k, fcmnet::Observation& m) { tagObservation(k, m, ns); });
  }
  std::vector<float> state(static_cast<size_t>(env.stateDim()));
  env.state(state.data());
  for (int i = 0; i < n_; ++i) {
    if (state_pub_[i].getNumSubscribers() == 0) continue;  // no oracle robots for SMAC
    auto st = boost::make_shared<fcmnet::CriticState>();
    st->header.stamp = stamp;
    st->header.frame_id = opt_.world_frame;
    st->episode = env.episode();
    st->step = static_cast<uint32_t>(env.episodeStep());
    st->robot = static_cast<uint16_t>(i);
    st->robots = static_cast<uint16_t>(n_);
    st->data = state;
    st->run_nonce = run;
    publishTeamMessage(
        state_pub_[i], st, opt_.auth.team_key, own,
        [&ns](const TeamKey& k, fcmnet::CriticState& m) { tagCriticState(k, m, ns); });
  }
}

void WorldNode::publishSmacObservers(const ros::Time& stamp) {
  const smac::Env& env = smac_->env();
  std::vector<geometry_msgs::TransformStamped> tfs;
  tfs.reserve(static_cast<size_t>(env.numUnits()));
  for (int u = 0; u < env.numUnits(); ++u) {
    const smac::Unit& unit = env.unit(u);
    const std::string child = unit.ally ? "robot_" + std::to_string(unit.id_in_side) + "/base_link"
                                        : "enemy_" + std::to_string(unit.id_in_side);
    tfs.push_back(
        makeTransform(opt_.world_frame, child, Eigen::Vector2d(unit.pos.x, unit.pos.y), stamp));
  }
  tf_.sendTransform(tfs);
  if (!opt_.publish_markers || marker_pub_.getNumSubscribers() == 0) return;
  const Clock::time_point now = Clock::now();
  if (opt_.marker_rate_hz > 0 &&
      std::chrono::duration<double>(now - last_markers_).count() < 1.0 / opt_.marker_rate_hz)
    return;
  last_markers_ = now;
  marker_pub_.publish(
      smacMarkers(env, smac_->episodesDone(), smac_->successes(), opt_.world_frame, stamp));
}

}  // namespace fcmnet::bridge
