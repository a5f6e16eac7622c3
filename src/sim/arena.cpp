#include "fcmnet/sim/arena.h"

#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include "range_check.h"

namespace fcmnet::sim {

namespace {

using detail::fmt;

void checkRange(const char* field, double value, double lo, bool lo_open, double hi, bool hi_open) {
  detail::checkRange("ArenaOptions", field, value, lo, lo_open, hi, hi_open);
}

}  // namespace

void ArenaOptions::validate() const {
  checkRange("num_agents", num_agents, 2, false, 16, false);
  if (preset != "reference" && preset != "bullet_contacts")
    throw std::invalid_argument("ArenaOptions.preset = '" + preset +
                                "': must be one of reference|bullet_contacts");
  checkRange("force_newtons", force_newtons, 0, true, 1000, false);
  checkRange("mass_kg", mass_kg, 0, true, 1000, false);
  checkRange("dt_s", dt_s, 0, true, 1, false);
  checkRange("damping", damping, 0, false, 1, true);
  checkRange("goal_teleport_prob", goal_teleport_prob, 0, false, 1, false);
  checkRange("success_radius_m", success_radius_m, 0, true, 10, false);
  checkRange("spawn_half_extent_m", spawn_half_extent_m, 0, true, 100, false);
  checkRange("max_steps", max_steps, 1, false, 1e8, false);
  checkRange("reward_own_weight", reward_own_weight, 0, false, 1, false);
  checkRange("step_penalty", step_penalty, 0, false, 100, false);
  checkRange("robot_radius_m", robot_radius_m, 0, true, 0.5, false);
  checkRange("contact_substeps", contact_substeps, 1, false, 64, false);
  if (contacts()) {
    // Rejection sampling of non-overlapping spawns must succeed quickly: the robots' exclusion
    // discs (radius 2r) may cover at most half of the spawn square.
    const double covered = num_agents * M_PI * 4.0 * robot_radius_m * robot_radius_m;
    const double square = 4.0 * spawn_half_extent_m * spawn_half_extent_m;
    if (covered > 0.5 * square)
      throw std::invalid_argument("ArenaOptions.robot_radius_m = " + fmt(robot_radius_m) + ": " +
                                  std::to_string(num_agents) +
                                  " robots of this radius do not fit in a spawn square of "
                                  "half extent " +
                                  fmt(spawn_half_extent_m) +
                                  " m (need n*pi*(2r)^2 <= half its area)");
    if (walls)
      checkRange("wall_half_extent_m", wall_half_extent_m, spawn_half_extent_m + robot_radius_m,
                 true, 1000, false);
  }
}

/// btDiscreteDynamicsWorld that can skip collision detection: in the reference preset robots never
/// collide (their collision mask is 0 as well), so the broadphase pass (AABB updates, tree
/// queries; ~17% of a step) is skipped. Nothing else in the step depends on it.
class ArenaWorld : public btDiscreteDynamicsWorld {
 public:
  ArenaWorld(btDispatcher* d, btBroadphaseInterface* b, btConstraintSolver* s,
             btCollisionConfiguration* c, bool collide)
      : btDiscreteDynamicsWorld(d, b, s, c), collide_(collide) {}
  void performDiscreteCollisionDetection() override {
    if (collide_) btDiscreteDynamicsWorld::performDiscreteCollisionDetection();
  }

 private:
  bool collide_;
};

/// The Bullet world. Members are destroyed in reverse order: bodies are removed from the world in
/// the destructor first.
struct Arena::Bullet {
  /// Bullet's default pools (4096 manifolds and algorithms, ~4 MB zeroed per world) would cost
  /// 1.1 GB and 3.7 s for 256 arenas; size them for the pairs this world can have (beyond the
  /// pool, Bullet falls back to the heap).
  static btDefaultCollisionConstructionInfo poolInfo(int n, bool contacts) {
    btDefaultCollisionConstructionInfo info;
    const int pairs = contacts ? n * (n - 1) / 2 + 4 * n : 0;
    info.m_defaultMaxPersistentManifoldPoolSize = std::max(8, 2 * pairs);
    info.m_defaultMaxCollisionAlgorithmPoolSize = std::max(8, 2 * pairs);
    return info;
  }
  Bullet(int n, bool contacts)
      : config(poolInfo(n, contacts)),
        world(&dispatcher, &broadphase, &solver, &config, contacts) {}

  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  ArenaWorld world;
  std::unique_ptr<btSphereShape> sphere;
  std::unique_ptr<btBoxShape> wall_x, wall_y;
  std::vector<std::unique_ptr<btRigidBody>> robots;
  std::vector<std::unique_ptr<btRigidBody>> walls;

  ~Bullet() {
    for (auto& b : walls) world.removeRigidBody(b.get());
    for (auto& b : robots) world.removeRigidBody(b.get());
  }
};

Arena::Arena(const ArenaOptions& options, uint64_t seed)
    : opt_(options), n_(options.num_agents), seed_(seed) {
  opt_.validate();
  bt_ = std::make_unique<Bullet>(n_, opt_.contacts());
  btDiscreteDynamicsWorld& w = bt_->world;
  w.setGravity(btVector3(0, 0, 0));
  const bool contacts = opt_.contacts();
  const btScalar r = btScalar(contacts ? opt_.robot_radius_m : 0.05);
  bt_->sphere = std::make_unique<btSphereShape>(r);
  const btScalar mass = btScalar(opt_.mass_kg);
  btVector3 inertia(0, 0, 0);
  bt_->sphere->calculateLocalInertia(mass, inertia);
  for (int i = 0; i < n_; ++i) {
    btRigidBody::btRigidBodyConstructionInfo info(mass, nullptr, bt_->sphere.get(), inertia);
    info.m_linearDamping = 0;  // the arena applies (1 - damping) itself, exactly
    info.m_angularDamping = 0;
    info.m_friction = 0;
    info.m_rollingFriction = 0;
    info.m_spinningFriction = 0;
    info.m_restitution = 0;
    auto body = std::make_unique<btRigidBody>(info);
    body->setActivationState(DISABLE_DEACTIVATION);
    body->setLinearFactor(btVector3(1, 1, 0));
    body->setAngularFactor(btScalar(0));
    body->setFlags(0);  // no gyroscopic term: robots never rotate (saves ~10% of a step)
    if (contacts) {
      // Speculative contacts / motion clamping for fast robots (up to ~F dt / (m damping) * dt per
      // substep, more than a radius at the defaults).
      body->setCcdMotionThreshold(r * btScalar(0.5));
      body->setCcdSweptSphereRadius(r * btScalar(0.9));
      w.addRigidBody(body.get());
    } else {
      // Collision mask 0: the broadphase never pairs robots, so nothing ever collides.
      w.addRigidBody(body.get(), btBroadphaseProxy::DefaultFilter, 0);
    }
    bt_->robots.push_back(std::move(body));
  }
  if (contacts && opt_.walls) {
    const btScalar W = btScalar(opt_.wall_half_extent_m), T = btScalar(0.5);
    bt_->wall_x = std::make_unique<btBoxShape>(btVector3(T, W + 2 * T, T));  // walls at ±x
    bt_->wall_y = std::make_unique<btBoxShape>(btVector3(W + 2 * T, T, T));  // walls at ±y
    const btVector3 centers[4] = {{W + T, 0, 0}, {-(W + T), 0, 0}, {0, W + T, 0}, {0, -(W + T), 0}};
    for (int k = 0; k < 4; ++k) {
      btCollisionShape* shape = k < 2 ? bt_->wall_x.get() : bt_->wall_y.get();
      btRigidBody::btRigidBodyConstructionInfo info(0, nullptr, shape);
      info.m_friction = 0;
      info.m_restitution = 0;
      auto wall = std::make_unique<btRigidBody>(info);
      btTransform t;
      t.setIdentity();
      t.setOrigin(centers[k]);
      wall->setWorldTransform(t);
      w.addRigidBody(wall.get());
      bt_->walls.push_back(std::move(wall));
    }
  }
  pos_.assign(n_, Vec2::Zero());
  vel_.assign(n_, Vec2::Zero());
  goal_.assign(n_, Vec2::Zero());
  dist_.assign(n_, 0.0);
  rewards_.assign(n_, 0.0);
  startEpisode();
}

Arena::~Arena() = default;

void Arena::reset() {
  ++episode_;
  startEpisode();
}

void Arena::startEpisode() {
  rng_.reseed(counterHash(seed_, episode_));
  const double h = opt_.spawn_half_extent_m;
  const bool contacts = opt_.contacts();
  // Spawn: uniform; bullet_contacts rejects positions closer than 2r (+1 mm) to an earlier robot.
  const double min_sq = std::pow(2.0 * opt_.robot_radius_m + 1e-3, 2);
  for (int i = 0; i < n_; ++i) {
    for (int attempt = 0;; ++attempt) {
      const double x = rng_.uniform(-h, h);
      const double y = rng_.uniform(-h, h);
      pos_[i] = Vec2(x, y);  // rounded to float by Bullet: read back below
      if (!contacts) break;
      bool free = true;
      for (int j = 0; j < i && free; ++j) free = (pos_[i] - pos_[j]).squaredNorm() >= min_sq;
      if (free) break;
      if (attempt > 100000)
        throw std::runtime_error("Arena::reset: could not place robot " + std::to_string(i) +
                                 " without overlap");
    }
  }
  for (int i = 0; i < n_; ++i) {
    const double x = rng_.uniform(-h, h);
    const double y = rng_.uniform(-h, h);
    goal_[i] = Vec2(x, y);
  }
  for (int i = 0; i < n_; ++i) placeRobot(i, pos_[i], Vec2(0, 0));
  if (contacts) bt_->solver.reset();
  readBack();  // what we report is what Bullet has (float)
  steps_ = 0;
  teleports_ = 0;
  episode_return_ = 0.0;
  std::fill(rewards_.begin(), rewards_.end(), 0.0);
  updateDistances();
}

namespace {
// A body at (p, 0) with linear velocity `vel`: its transform, interpolation transform and velocity.
void setBodyPose(btRigidBody* b, const Vec2& p, const btVector3& vel) {
  btTransform t;
  t.setIdentity();
  t.setOrigin(btVector3(btScalar(p.x()), btScalar(p.y()), 0));
  b->setWorldTransform(t);
  b->setInterpolationWorldTransform(t);
  b->setLinearVelocity(vel);
}
}  // namespace

void Arena::placeRobot(int i, const Vec2& p, const Vec2& v) {
  btRigidBody* b = bt_->robots[i].get();
  const btVector3 vel(btScalar(v.x()), btScalar(v.y()), 0);
  setBodyPose(b, p, vel);
  b->setAngularVelocity(btVector3(0, 0, 0));
  b->setInterpolationLinearVelocity(vel);
  b->setInterpolationAngularVelocity(btVector3(0, 0, 0));
  b->clearForces();
  if (opt_.contacts()) {
    // Forget contact manifolds (and their warm-start impulses) of the robot's past.
    bt_->broadphase.getOverlappingPairCache()->cleanProxyFromPairs(b->getBroadphaseHandle(),
                                                                   &bt_->dispatcher);
    bt_->world.updateSingleAabb(b);
  }
}

void Arena::updateDistances() {
  for (int i = 0; i < n_; ++i) dist_[i] = (pos_[i] - goal_[i]).squaredNorm();
}

void Arena::readBack() {
  for (int i = 0; i < n_; ++i) {
    const btRigidBody* b = bt_->robots[i].get();
    const btVector3& p = b->getWorldTransform().getOrigin();
    const btVector3& v = b->getLinearVelocity();
    pos_[i] = Vec2(p.x(), p.y());
    vel_[i] = Vec2(v.x(), v.y());
  }
}

StepResult Arena::step(const int* actions) {
  for (int i = 0; i < n_; ++i)
    if (actions[i] < 0 || actions[i] >= kNumActions)
      throw std::invalid_argument("Arena::step: action of robot " + std::to_string(i) + " = " +
                                  std::to_string(actions[i]) + ": must be in 0..4");
  // 1. actions; the damping factor first (Bullet would apply its own damping at the same point).
  const int k = opt_.contacts() ? opt_.contact_substeps : 1;
  const btScalar keep = btScalar(1.0 - opt_.damping);
  const btScalar f = btScalar(opt_.force_newtons * k);  // the whole impulse in the first substep
  for (int i = 0; i < n_; ++i) {
    btRigidBody* b = bt_->robots[i].get();
    b->setLinearVelocity(b->getLinearVelocity() * keep);
    static const btScalar kDir[kNumActions][2] = {{0, 0}, {-1, 0}, {1, 0}, {0, -1}, {0, 1}};
    const int a = actions[i];
    if (a != 0) b->applyCentralForce(btVector3(kDir[a][0] * f, kDir[a][1] * f, 0));
  }
  // 2. integrate: exactly one internal Bullet step per stepSimulation call (maxSubSteps = 0).
  std::chrono::steady_clock::time_point t0;
  if (profiling_) t0 = std::chrono::steady_clock::now();
  const btScalar h = btScalar(opt_.dt_s / k);
  for (int s = 0; s < k; ++s) bt_->world.stepSimulation(h, 0);  // clears forces after each call
  if (profiling_)
    bullet_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  readBack();
  // 3. goals teleport (one draw per goal per step, then two for a new position).
  const double hx = opt_.spawn_half_extent_m;
  for (int j = 0; j < n_; ++j) {
    if (rng_.uniform() < opt_.goal_teleport_prob) {
      const double x = rng_.uniform(-hx, hx);
      const double y = rng_.uniform(-hx, hx);
      goal_[j] = Vec2(x, y);
      ++teleports_;
    }
  }
  // 4. rewards: d_i(t-1) is the previous step's distance (old goal), as in the reference.
  double sum = 0.0;
  for (int i = 0; i < n_; ++i) {
    const double d = (pos_[i] - goal_[i]).squaredNorm();
    rewards_[i] = -(d - dist_[i]) - opt_.step_penalty;  // own term, finished below
    dist_[i] = d;
    sum += d;
  }
  const double lam = opt_.reward_own_weight;
  const double team = -sum / n_;
  double mean_r = 0.0;
  for (int i = 0; i < n_; ++i) {
    rewards_[i] = lam * rewards_[i] + (1.0 - lam) * team;
    mean_r += rewards_[i];
  }
  episode_return_ += mean_r / n_;
  // 5. done.
  ++steps_;
  StepResult res;
  res.success = true;
  for (int i = 0; i < n_; ++i) res.success = res.success && atGoal(i);
  res.timeout = !res.success && steps_ >= opt_.max_steps;
  res.done = res.success || res.timeout;
  return res;
}

void writeObservation(int i, int n, const Vec2& position, const Vec2& velocity, const Vec2* goals,
                      float* out) {
  *out++ = float(position.x());
  *out++ = float(position.y());
  *out++ = float(velocity.x());
  *out++ = float(velocity.y());
  for (int j = 0; j < n; ++j) {
    if (j == i) continue;
    *out++ = float(goals[j].x());
    *out++ = float(goals[j].y());
  }
}

void Arena::observation(int i, float* out) const {
  writeObservation(i, n_, pos_[i], vel_[i], goal_.data(), out);
}

void Arena::criticState(int i, float* out) const {
  *out++ = float(pos_[i].x());
  *out++ = float(pos_[i].y());
  *out++ = float(goal_[i].x());
  *out++ = float(goal_[i].y());
  *out++ = float(vel_[i].x());
  *out++ = float(vel_[i].y());
  for (const auto* v : {&pos_, &goal_, &vel_})
    for (int j = 0; j < n_; ++j) {
      *out++ = float((*v)[j].x());
      *out++ = float((*v)[j].y());
    }
}

void Arena::setRobotState(int i, const Vec2& p, const Vec2& v) {
  if (i < 0 || i >= n_)
    throw std::invalid_argument("Arena::setRobotState: robot " + std::to_string(i) +
                                " out of range");
  btRigidBody* b = bt_->robots[i].get();
  // Only the pose and linear velocity: unlike placeRobot, the angular and interpolation
  // velocities, forces and contact manifolds are left as they are.
  setBodyPose(b, p, btVector3(btScalar(v.x()), btScalar(v.y()), 0));
  if (opt_.contacts()) bt_->world.updateSingleAabb(b);
  readBack();
  updateDistances();
}

namespace {
constexpr uint32_t kStateMagic = 0x314E5241;  // "ARN1"

template <typename T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <typename T>
T take(const std::string& in, size_t& at) {
  T v;
  std::memcpy(&v, in.data() + at, sizeof(T));
  at += sizeof(T);
  return v;
}
size_t stateBytes(int n) {
  return 2 * sizeof(uint32_t) + sizeof(uint64_t) * 6 + 2 * sizeof(int32_t) + sizeof(double) +
         size_t(n) * 8 * sizeof(double);
}
}  // namespace

std::string Arena::saveState() const {
  std::string out;
  out.reserve(stateBytes(n_));
  put(out, kStateMagic);
  put(out, uint32_t(n_));
  put(out, seed_);
  put(out, episode_);
  for (int k = 0; k < 4; ++k) put(out, rng_.state()[k]);
  put(out, int32_t(steps_));
  put(out, int32_t(teleports_));
  put(out, episode_return_);
  for (int i = 0; i < n_; ++i) {
    for (double v : {pos_[i].x(), pos_[i].y(), vel_[i].x(), vel_[i].y(), goal_[i].x(), goal_[i].y(),
                     dist_[i], rewards_[i]})
      put(out, v);
  }
  return out;
}

void Arena::restoreState(const std::string& bytes) {
  if (bytes.size() != stateBytes(n_))
    throw std::invalid_argument("Arena::restoreState: " + std::to_string(bytes.size()) +
                                " bytes, a state of " + std::to_string(n_) + " robots has " +
                                std::to_string(stateBytes(n_)));
  size_t at = 0;
  if (take<uint32_t>(bytes, at) != kStateMagic)
    throw std::invalid_argument("Arena::restoreState: not an arena state (bad magic)");
  const uint32_t n = take<uint32_t>(bytes, at);
  if (int(n) != n_)
    throw std::invalid_argument("Arena::restoreState: state of " + std::to_string(n) +
                                " robots, this arena has " + std::to_string(n_));
  seed_ = take<uint64_t>(bytes, at);
  episode_ = take<uint64_t>(bytes, at);
  uint64_t rs[4];
  for (auto& v : rs) v = take<uint64_t>(bytes, at);
  rng_.setState(rs);
  steps_ = take<int32_t>(bytes, at);
  teleports_ = take<int32_t>(bytes, at);
  episode_return_ = take<double>(bytes, at);
  const bool contacts = opt_.contacts();
  for (int i = 0; i < n_; ++i) {
    double v[8];
    for (auto& x : v) x = take<double>(bytes, at);
    // Positions and velocities were read back from Bullet (btScalar): they convert back exactly.
    placeRobot(i, Vec2(v[0], v[1]), Vec2(v[2], v[3]));
    goal_[i] = Vec2(v[4], v[5]);
    dist_[i] = v[6];
    rewards_[i] = v[7];
  }
  if (contacts) bt_->solver.reset();
  readBack();
}

void Arena::setGoal(int i, const Vec2& g) {
  if (i < 0 || i >= n_)
    throw std::invalid_argument("Arena::setGoal: robot " + std::to_string(i) + " out of range");
  goal_[i] = g;
  updateDistances();
}

}  // namespace fcmnet::sim
