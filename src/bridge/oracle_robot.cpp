#include "fcmnet/bridge/oracle_robot.h"

#include "fcmnet/Action.h"
#include "fcmnet/bridge/bounded_messages.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/sim/oracle.h"

namespace fcmnet::bridge {

const ParamTable<OracleRobotOptions>& OracleRobotOptions::paramTable() {
  static const ParamTable<OracleRobotOptions> table = [] {
    ParamTable<OracleRobotOptions> t;
    t.integer("robots", FCMNET_PARAM_FIELD(robots), 2, 16, "team size n");
    t.integer("index", FCMNET_PARAM_FIELD(index), 0, 15, "this robot (< ~robots)").required();
    t.choice("preset", FCMNET_PARAM_FIELD(arena.preset), {"reference", "bullet_contacts"},
             "the dynamics the oracle plans with");
    t.choice("task", FCMNET_PARAM_FIELD(task), {"pathfinding", "smac"},
             "the world's task; smac is refused (there is no scripted SMAC player)");
    teamAuthParamRows(t, FCMNET_PARAM_FIELD(auth));
    return t;
  }();
  return table;
}

namespace {
void checkIndexInTeam(const OracleRobotOptions& o) {
  if (o.index >= o.robots)
    throw std::invalid_argument("parameter ~index = " + std::to_string(o.index) +
                                " is invalid: must be < ~robots = " + std::to_string(o.robots));
}
}  // namespace

OracleRobotOptions OracleRobotOptions::fromParams(ParamReader& p) {
  OracleRobotOptions o;
  paramTable().read(p, o);
  if (o.task != "pathfinding")
    p.fail("task", o.task,
           "the oracle plays path-finding only; there is no scripted SMAC player (with task smac "
           "run controller policy)");
  checkIndexInTeam(o);
  o.arena.num_agents = o.robots;
  o.auth.check(p);
  p.finish();
  o.arena.validate();
  return o;
}

OracleRobot::OracleRobot(ros::NodeHandle nh, const OracleRobotOptions& options) : opt_(options) {
  opt_.auth.team_namespace = teamPrefix(nh.getNamespace(), opt_.index);  // in every tag
  // Advertise the action last: the world starts stepping once it sees it (see WorldNode).
  ros::NodeHandle inh(nh);
  inh.setCallbackQueue(&inline_queue_);
  // The bounded read (bounded_messages.h): an oversized one arrives without data (malformed).
  state_sub_ = subscribeBounded<fcmnet::CriticState>(
      inh, "critic_state", 10,
      [this](const ros::MessageEvent<const fcmnet::CriticState>& e) {
        onState(e.getConstMessage());
      },
      ros::TransportHints().tcpNoDelay());
  action_pub_ = nh.advertise<fcmnet::Action>("action", 10);
  opt_.auth.logStartup("oracle robot " + std::to_string(opt_.index),
                       "critic states and actions are");
  ROS_INFO("oracle robot %d of %d ready", opt_.index, opt_.robots);
}

void OracleRobot::onState(const fcmnet::CriticState::ConstPtr& msg) {
  try {
    if (!action_pub_) return;  // not ready yet
    const std::string err = validateCriticState(*msg, opt_.robots, opt_.index);
    if (!err.empty()) {
      ++dropped_;
      ROS_WARN_THROTTLE(5.0, "oracle robot %d: dropped critic state: %s (%lu dropped)", opt_.index,
                        err.c_str(), static_cast<unsigned long>(dropped_));
      return;
    }
    if (!authenticCriticState(opt_.auth, *msg)) {
      ++unauthenticated_;
      ROS_WARN_THROTTLE(5.0, "oracle robot %d: dropped unauthenticated critic state (%lu dropped)",
                        opt_.index, static_cast<unsigned long>(unauthenticated_));
      return;
    }
    if (opt_.auth.team_key && !msg->mac.empty()) {
      // Authentic critic states come one a step, in order: an older step's is a replay. The oracle
      // answers in the run its critic state names (the world refuses other runs' actions); a
      // new run (a restarted world) numbers its steps afresh.
      if (have_step_ && msg->run_nonce != run_nonce_) have_step_ = false;
      if (have_step_ &&
          (msg->episode < episode_ || (msg->episode == episode_ && msg->step <= step_))) {
        ++stale_;
        ROS_WARN_THROTTLE(5.0, "oracle robot %d: dropped a repeated critic state (%lu dropped)",
                          opt_.index, static_cast<unsigned long>(stale_));
        return;
      }
      have_step_ = true;
      run_nonce_ = msg->run_nonce;
      episode_ = msg->episode;
      step_ = msg->step;
    }
    const OwnState s = ownStateFromCriticState(*msg);
    fcmnet::Action a;
    a.header.stamp = msg->header.stamp;
    a.header.frame_id = msg->header.frame_id;
    a.episode = msg->episode;
    a.step = msg->step;
    a.robot = static_cast<uint16_t>(opt_.index);
    a.action = static_cast<uint8_t>(sim::oracleAction(s.position, s.velocity, s.goal, opt_.arena));
    a.run_nonce = msg->run_nonce;
    if (opt_.auth.team_key) tagAction(*opt_.auth.team_key, a, opt_.auth.team_namespace);
    action_pub_.publish(a);
    ++sent_;
  } catch (const std::exception& e) {
    ++dropped_;
    ROS_ERROR_THROTTLE(5.0, "oracle robot %d: %s", opt_.index, e.what());
  }
}

}  // namespace fcmnet::bridge
