// Units for cdhssrl/env_core.hpp (EnvCore, BatchEnvCore) on hand-made flat worlds with a
// known goal and plan: observation layout and values, reward terms, termination
// precedence, forbidden-zone violation, the automatic mode rule, noise determinism, the
// episode log and the batch. Expected values are worked out here from the documented
// definitions (env_core.hpp, sensors.hpp), not read back from the code under test.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <vector>

#include "cdhssrl/env_core.hpp"

using namespace cdhssrl;

namespace {

constexpr int kN = 40;          // cells per side
constexpr double kRes = 0.5;    // m: a 20 m x 20 m world
constexpr double kLand = 0.5;   // elevation of dry land (m, water level 0)
constexpr double kWater = -2.0; // elevation of the deep-water bed (m)

std::shared_ptr<const Terrain> flat(double z, const GridU8& obstacles = GridU8()) {
  return std::make_shared<const Terrain>(GridD::Constant(kN, kN, z), kRes, 0.0, 0.0, 0.0,
                                         GridU8::Constant(kN, kN, static_cast<std::uint8_t>(MaterialId::Asphalt)),
                                         obstacles);
}

GridU8 domain_of(const Terrain& t) { return t.domain(0.10, 1.0); }  // CostMapParams defaults
GridU8 none() { return GridU8::Zero(kN, kN); }

SimConfig planar() {
  SimConfig c;
  c.backend = "planar";
  return c;
}

struct World {
  std::shared_ptr<const Terrain> terrain;
  GridU8 domain, forbidden;
};

World land(const GridU8& obstacles = GridU8()) {
  World w{flat(kLand, obstacles), {}, none()};
  w.domain = domain_of(*w.terrain);
  return w;
}

World water() {
  World w{flat(kWater), {}, none()};
  w.domain = domain_of(*w.terrain);
  return w;
}

EnvCore make(const World& w, const EnvParams& p = EnvParams(), const SimConfig& sim = planar()) {
  return EnvCore(w.terrain, w.domain, w.forbidden, RobotParams(), sim, p);
}

// Straight plan along +y = 10 from x = 5 to x = 15, waypoints at 10 and 15 (land).
void straight_plan(EnvCore& env, std::uint8_t dom = 2) {
  env.set_plan({5.0, 10.0, 10.0, 10.0, 15.0, 10.0}, {{10.0, 10.0, dom}, {15.0, 10.0, dom}});
}

// Offsets of the observation fields by name.
int offset(const EnvParams& p, const std::string& name) {
  int k = 0;
  for (const auto& f : EnvCore::obs_layout(p)) {
    if (f.first == name) return k;
    k += f.second;
  }
  ADD_FAILURE() << "no field " << name;
  return -1;
}

}  // namespace

TEST(EnvCore, ObsLayoutNamesAndSizes) {
  EnvParams p;
  const auto lay = EnvCore::obs_layout(p);
  const std::vector<std::string> names = {"lidar", "body_velocity", "attitude", "goal", "waypoints",
                                          "domain", "terrain", "mode", "current", "carrots", "path",
                                          "domain_change", "rule_mode"};
  ASSERT_EQ(lay.size(), names.size());
  int total = 0;
  for (size_t i = 0; i < lay.size(); ++i) {
    EXPECT_EQ(lay[i].first, names[i]);
    total += lay[i].second;
  }
  EXPECT_EQ(total, p.obs_size());
  EXPECT_EQ(total, 32 + 3 + 2 + 3 + 15 + 3 + 6 + 4 + 2 + 6 + 3 + 4 + 3);
  p.lidar_beams = 16;
  p.n_waypoints = 2;
  EXPECT_EQ(p.obs_size(), 16 + 3 + 2 + 3 + 10 + 3 + 6 + 4 + 2 + 6 + 3 + 4 + 3);
}

TEST(EnvCore, ObservationValuesOnFlatLand) {
  const EnvParams p;
  World w = land();
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size(), -9.0f);
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  // Lidar: beam i at -pi + 2 pi i / 32 from the heading; the map edge stops beams.
  EXPECT_FLOAT_EQ(obs[0], static_cast<float>(5.0 / 8.0));  // behind: the west edge 5 m away
  EXPECT_FLOAT_EQ(obs[8], 1.0f);                          // right (south): 10 m > range
  EXPECT_FLOAT_EQ(obs[16], 1.0f);                         // ahead: 15 m > range
  EXPECT_FLOAT_EQ(obs[24], 1.0f);                         // left (north)
  int k = offset(p, "body_velocity");
  for (int j = 0; j < 5; ++j) EXPECT_FLOAT_EQ(obs[k + j], 0.0f) << j;  // at rest, level
  k = offset(p, "goal");
  EXPECT_FLOAT_EQ(obs[k], static_cast<float>(10.0 / 50.0));
  EXPECT_FLOAT_EQ(obs[k + 1], 1.0f);
  EXPECT_FLOAT_EQ(obs[k + 2], 0.0f);
  k = offset(p, "waypoints");  // (forward, left) / 10 m and the domain one-hot; the last repeats
  const float want_wp[15] = {0.5f, 0, 0, 0, 1, 1.0f, 0, 0, 0, 1, 1.0f, 0, 0, 0, 1};
  for (int j = 0; j < 15; ++j) EXPECT_FLOAT_EQ(obs[k + j], want_wp[j]) << j;
  k = offset(p, "domain");
  EXPECT_EQ(obs[k], 0.0f);
  EXPECT_EQ(obs[k + 1], 0.0f);
  EXPECT_EQ(obs[k + 2], 1.0f);
  k = offset(p, "terrain");  // depth (water level - elevation) / 1 m and slope, three probes
  for (int j = 0; j < 3; ++j) {
    EXPECT_FLOAT_EQ(obs[k + 2 * j], static_cast<float>(-kLand));
    EXPECT_FLOAT_EQ(obs[k + 2 * j + 1], 0.0f);
  }
  k = offset(p, "mode");
  EXPECT_EQ(obs[k + 2], 1.0f);
  EXPECT_EQ(obs[k] + obs[k + 1] + obs[k + 3], 0.0f);
  k = offset(p, "current");
  EXPECT_EQ(obs[k], 0.0f);
  EXPECT_EQ(obs[k + 1], 0.0f);
  // Carrots 1, 2.5 and 5 m ahead on the straight plan: straight ahead, scaled to unit length.
  k = offset(p, "carrots");
  for (int j = 0; j < 3; ++j) {
    EXPECT_FLOAT_EQ(obs[k + 2 * j], 1.0f) << j;
    EXPECT_FLOAT_EQ(obs[k + 2 * j + 1], 0.0f) << j;
  }
  k = offset(p, "path");  // on the plan, heading along it
  EXPECT_FLOAT_EQ(obs[k], 0.0f);
  EXPECT_FLOAT_EQ(obs[k + 1], 1.0f);
  EXPECT_FLOAT_EQ(obs[k + 2], 0.0f);
  k = offset(p, "domain_change");  // all land: no change ahead, the remaining 10 m / 20 m
  EXPECT_FLOAT_EQ(obs[k], 0.5f);
  EXPECT_EQ(obs[k + 1] + obs[k + 2] + obs[k + 3], 0.0f);
  k = offset(p, "rule_mode");  // flat dry ground all round: the rule picks land mode
  EXPECT_EQ(env.rule_mode(), 2);
  EXPECT_EQ(obs[k], 0.0f);
  EXPECT_EQ(obs[k + 1], 0.0f);
  EXPECT_EQ(obs[k + 2], 1.0f);
  EXPECT_EQ(k + 3, p.obs_size());
}

TEST(EnvCore, PlanFeaturesOffThePlan) {
  const EnvParams p;
  World w = land();
  EnvCore env = make(w, p);
  // Plan along +x at y = 10, then the last waypoint labelled water (a domain change at x = 15).
  env.set_plan({5.0, 10.0, 10.0, 10.0, 15.0, 10.0}, {{10.0, 10.0, 2}, {15.0, 10.0, 0}});
  std::vector<float> obs(p.obs_size());
  // 1 m left of the plan (y = 11), facing +y (90 deg left of the path direction).
  env.reset(6.0, 11.0, M_PI / 2, 2, 15.0, 10.0, 1, obs.data());
  int k = offset(p, "path");
  EXPECT_FLOAT_EQ(obs[k], 0.5f);             // +1 m / 2 m: left of the path
  EXPECT_NEAR(obs[k + 1], 0.0f, 1e-6);       // heading error -90 deg
  EXPECT_NEAR(obs[k + 2], -1.0f, 1e-6);
  // Carrot 1 m ahead of the projection (6, 10): (7, 10), i.e. 1 m right and 1 m forward...
  // in the body frame (x forward = +y world, y left = -x world): forward -1, left -1.
  k = offset(p, "carrots");
  EXPECT_NEAR(obs[k], -1.0 / std::sqrt(2.0), 1e-6);
  EXPECT_NEAR(obs[k + 1], -1.0 / std::sqrt(2.0), 1e-6);
  // Carrot 5 m ahead: (11, 10): forward -1, left -5, length sqrt(26) > 5: unit vector.
  EXPECT_NEAR(obs[k + 4], -1.0 / std::sqrt(26.0), 1e-6);
  EXPECT_NEAR(obs[k + 5], -5.0 / std::sqrt(26.0), 1e-6);
  k = offset(p, "domain_change");  // the water waypoint at arc 10 m, projection at 1 m: 9 m
  EXPECT_FLOAT_EQ(obs[k], 9.0f / 20.0f);
  EXPECT_EQ(obs[k + 1], 1.0f);
  EXPECT_EQ(obs[k + 2] + obs[k + 3], 0.0f);
}

TEST(EnvCore, NominalProgressIsTimeToGoOnTheDomainsSpeeds) {
  EnvParams p;
  p.time_penalty = 0.1;
  p.energy_coef = 0.0;
  World w = land();
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  double progress = 0.0, progress_time = 0.0;
  for (int i = 0; i < 30; ++i) {
    const EnvStep r = env.step(0.8, 0.0, -1, obs.data());
    EXPECT_NEAR(r.progress_time, r.progress / p.nominal_speed_land, 1e-12);  // all land
    EXPECT_DOUBLE_EQ(r.reward, p.progress_coef * r.progress_time - 0.1);
    progress += r.progress;
    progress_time += r.progress_time;
  }
  EXPECT_GT(progress, 0.5);
  EXPECT_NEAR(progress_time, progress / 1.5, 1e-9);
  // In water the same metres are worth land/water speed times more.
  World wa = water();
  EnvCore ew = make(wa, p);
  straight_plan(ew, 0);
  ew.reset(5.0, 10.0, 0.0, 0, 15.0, 10.0, 1, obs.data());
  for (int i = 0; i < 30; ++i) {
    const EnvStep r = ew.step(1.0, 0.0, -1, obs.data());
    EXPECT_NEAR(r.progress_time, r.progress / p.nominal_speed_water, 1e-12);
  }
  EXPECT_EQ(ew.plan_version(), 1);
}

TEST(EnvCore, ObservationWaterCurrentAndWaypointsTurnWithTheRobot) {
  const EnvParams p;
  World w = water();
  SimConfig sim = planar();
  sim.current_speed = 0.9;       // towards +x
  EnvCore env = make(w, p, sim);
  straight_plan(env, 0);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, M_PI / 2, 0, 15.0, 10.0, 1, obs.data());  // facing north
  int k = offset(p, "current");  // body frame: +x current is to the robot's right
  EXPECT_NEAR(obs[k], 0.0, 1e-6);
  EXPECT_NEAR(obs[k + 1], -0.9 / 1.5, 1e-6);
  k = offset(p, "waypoints");
  EXPECT_NEAR(obs[k], 0.0, 1e-6);      // (10, 10) is 5 m to the right
  EXPECT_NEAR(obs[k + 1], -0.5, 1e-6);
  EXPECT_EQ(obs[k + 2], 1.0f);         // water
  k = offset(p, "goal");
  EXPECT_NEAR(obs[k + 1], 0.0, 1e-6);  // bearing -90 deg
  EXPECT_NEAR(obs[k + 2], -1.0, 1e-6);
  k = offset(p, "terrain");
  EXPECT_FLOAT_EQ(obs[k], 1.0f);       // 2 m deep, clipped at depth_scale
  k = offset(p, "domain");
  EXPECT_EQ(obs[k], 1.0f);
}

TEST(EnvCore, RewardTermsAndClipping) {
  EnvParams p;
  p.progress_nominal = false;  // progress in metres
  p.progress_coef = 2.0;
  p.time_penalty = 0.1;
  p.energy_coef = 0.5;
  World w = land();
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  double progress = 0.0;
  for (int i = 0; i < 20; ++i) {
    const EnvStep r = env.step(0.6, 0.0, -1, obs.data());
    EXPECT_DOUBLE_EQ(r.energy, 0.36);
    EXPECT_DOUBLE_EQ(r.reward, 2.0 * r.progress - 0.1 - 0.5 * 0.36);
    EXPECT_FALSE(r.terminated || r.truncated || r.violation);
    progress += r.progress;
  }
  // Straight along the plan: progress is the distance driven along x.
  EXPECT_GT(progress, 0.5);
  EXPECT_NEAR(progress, env.sim().state().body.x - 5.0, 1e-9);
  EXPECT_NEAR(progress, env.guide().s(), 1e-12);
  // Out of range: clipped (executed command and energy), not rejected.
  const EnvStep r = env.step(3.0, -2.0, -1, obs.data());
  EXPECT_EQ(r.action_v, 1.0);
  EXPECT_EQ(r.action_omega, -1.0);
  EXPECT_DOUBLE_EQ(r.energy, 2.0);
  EXPECT_DOUBLE_EQ(r.reward, 2.0 * r.progress - 0.1 - 0.5 * 2.0);
  EXPECT_THROW(env.step(std::nan(""), 0.0, -1, obs.data()), std::invalid_argument);
  EXPECT_THROW(env.step(0.0, INFINITY, -1, obs.data()), std::invalid_argument);
  EXPECT_THROW(env.step(0.0, 0.0, 3, obs.data()), std::invalid_argument);
  EXPECT_EQ(env.steps(), 21);  // rejected steps did not count
}

TEST(EnvCore, GoalBonusAndTermination) {
  EnvParams p;
  p.progress_nominal = false;  // progress in metres
  World w = land();
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 5.3, 10.0, 1, obs.data());  // goal 0.3 m ahead: within tolerance
  const EnvStep r = env.step(0.0, 0.0, -1, obs.data());
  EXPECT_TRUE(r.goal && r.terminated);
  EXPECT_FALSE(r.truncated);
  EXPECT_EQ(r.termination, static_cast<int>(Termination::Goal));
  EXPECT_DOUBLE_EQ(r.reward, p.progress_coef * r.progress - p.time_penalty + p.goal_bonus);
  EXPECT_TRUE(env.done());
  EXPECT_EQ(env.log().termination, static_cast<int>(Termination::Goal));
}

TEST(EnvCore, CollisionTakesPrecedenceOverGoal) {
  GridU8 obstacles = GridU8::Zero(kN, kN);
  obstacles(20, 10) = 1;  // x [5, 5.5], y [10, 10.5]: under the hull's front half
  EnvParams p;
  p.progress_nominal = false;  // progress in metres
  World w = land(obstacles);
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 5.2, 10.0, 1, obs.data());
  const EnvStep r = env.step(0.0, 0.0, -1, obs.data());
  EXPECT_TRUE(r.goal);
  EXPECT_TRUE(r.collision && r.violation && r.terminated);
  EXPECT_EQ(r.termination, static_cast<int>(Termination::Collision));
  EXPECT_DOUBLE_EQ(r.reward, p.progress_coef * r.progress - p.time_penalty - p.collision_penalty);
  EXPECT_EQ(env.log().costs.back(), 1.0);
}

TEST(EnvCore, RolloverTerminatesAndYieldsToCollision) {
  // A 20 deg slope along x; a rollover limit of 10 deg: the first step rolls over.
  GridD e(kN, kN);
  for (int iy = 0; iy < kN; ++iy)
    for (int ix = 0; ix < kN; ++ix) e(iy, ix) = 1.0 + std::tan(20.0 * M_PI / 180.0) * (ix + 0.5) * kRes;
  auto t = std::make_shared<const Terrain>(e, kRes, 0.0, 0.0, 0.0,
                                           GridU8::Constant(kN, kN, static_cast<std::uint8_t>(MaterialId::Asphalt)));
  SimConfig sim = planar();
  sim.rollover_limit = 10.0 * M_PI / 180.0;
  EnvParams p;
  EnvCore env(t, domain_of(*t), none(), RobotParams(), sim, p);
  std::vector<float> obs(p.obs_size());
  env.reset(10.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  EnvStep r = env.step(0.0, 0.0, -1, obs.data());
  EXPECT_TRUE(r.rollover && r.terminated);
  EXPECT_FALSE(r.violation);  // rollover is not a CMDP cost event
  EXPECT_EQ(r.termination, static_cast<int>(Termination::Rollover));
  EXPECT_DOUBLE_EQ(r.reward, -p.time_penalty - p.rollover_penalty);
  EXPECT_GT(std::fabs(obs[offset(p, "attitude") + 1]), 0.2f);  // pitch / (pi / 2)
  // The same with an obstacle under the hull: collision wins.
  GridU8 obstacles = GridU8::Zero(kN, kN);
  obstacles(20, 20) = 1;
  auto t2 = std::make_shared<const Terrain>(e, kRes, 0.0, 0.0, 0.0,
                                            GridU8::Constant(kN, kN, static_cast<std::uint8_t>(MaterialId::Asphalt)),
                                            obstacles);
  EnvCore env2(t2, domain_of(*t2), none(), RobotParams(), sim, p);
  env2.reset(10.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  r = env2.step(0.0, 0.0, -1, obs.data());
  EXPECT_TRUE(r.rollover && r.collision);
  EXPECT_EQ(r.termination, static_cast<int>(Termination::Collision));
}

TEST(EnvCore, ForbiddenZoneIsAViolationNotATermination) {
  EnvParams p;
  p.progress_nominal = false;  // progress in metres
  World w = land();
  w.forbidden.block(0, 12, kN, kN - 12).setOnes();  // x >= 6 m is forbidden
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  int entered = -1;
  for (int i = 0; i < 60; ++i) {
    const EnvStep r = env.step(0.5, 0.0, -1, obs.data());
    const bool inside = env.sim().state().body.x >= 6.0;
    EXPECT_EQ(r.forbidden, inside) << i;
    EXPECT_EQ(r.violation, inside) << i;
    EXPECT_FALSE(r.terminated);
    const double energy = 0.25;
    EXPECT_DOUBLE_EQ(r.reward, p.progress_coef * r.progress - p.time_penalty - p.energy_coef * energy -
                                   (inside ? p.violation_penalty : 0.0));
    EXPECT_EQ(env.log().costs.back(), inside ? 1.0 : 0.0);
    if (inside && entered < 0) entered = i;
  }
  EXPECT_GT(entered, 0);
}

TEST(EnvCore, TimeLimitTruncates) {
  EnvParams p;
  p.max_steps = 3;
  World w = land();
  EnvCore env = make(w, p);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  for (int i = 1; i <= 3; ++i) {
    const EnvStep r = env.step(0.2, 0.0, -1, obs.data());
    EXPECT_FALSE(r.terminated);
    EXPECT_EQ(r.truncated, i == 3);
    EXPECT_EQ(r.termination, i == 3 ? static_cast<int>(Termination::TimeLimit) : 0);
  }
  EXPECT_TRUE(env.done());
}

TEST(EnvCore, LeavingTheMapIsACollision) {
  EnvParams p;
  World w = land();
  EnvCore env = make(w, p);
  std::vector<float> obs(p.obs_size());
  env.reset(0.6, 10.0, M_PI, 2, 15.0, 10.0, 1, obs.data());  // facing the west edge
  EnvStep r;
  int n = 0;
  while (!r.terminated && n < 200) r = env.step(1.0, 0.0, -1, obs.data()), ++n;
  EXPECT_TRUE(r.out_of_bounds && r.collision && r.violation);
  EXPECT_EQ(r.termination, static_cast<int>(Termination::Collision));
}

TEST(EnvCore, AutoModeRuleSwitchesToTheDomainUnderTheRobot) {
  const int n_reconfig = static_cast<int>(std::lround(RobotParams().reconfig_time / SimConfig().control_dt));
  EnvParams p;  // auto_mode on by default
  World w = water();
  EnvCore env = make(w, p);
  std::vector<float> obs(p.obs_size());
  env.reset(10.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());  // land mode afloat
  const int m = offset(p, "mode");
  for (int i = 1; i <= n_reconfig + 2; ++i) {
    const EnvStep r = env.step(0.0, 0.0, 2, obs.data());  // requests are ignored in auto mode
    EXPECT_EQ(r.switched, i == 1) << i;
    EXPECT_EQ(r.target_mode, 0);
    EXPECT_EQ(r.mode, i < n_reconfig ? 2 : 0) << i;
    EXPECT_EQ(obs[m + r.mode], 1.0f);
    EXPECT_NEAR(obs[m + 3], std::max(0.0, double(n_reconfig - i) / n_reconfig), 1e-6) << i;
    EXPECT_EQ(r.domain, 0);
  }
  EXPECT_EQ(env.sim().state().mode.switch_count, 1);
  // Agent mode: -1 keeps, a request switches; nothing switches by itself.
  p.auto_mode = false;
  EnvCore agent = make(w, p);
  agent.reset(10.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  for (int i = 0; i < 5; ++i) EXPECT_FALSE(agent.step(0.0, 0.0, -1, obs.data()).switched);
  EXPECT_EQ(agent.sim().state().mode.mode, Mode::Land);
  EXPECT_TRUE(agent.step(0.0, 0.0, 1, obs.data()).switched);
  EXPECT_EQ(agent.sim().state().mode.target, Mode::Transition);
}

TEST(EnvCore, NoiseIsSeededAndLeavesThePhysicsAlone) {
  EnvParams noisy;
  noisy.noise_std = 0.2;
  World w = land();
  EnvCore a = make(w, noisy), b = make(w, noisy), c = make(w, noisy), clean = make(w);
  for (EnvCore* e : {&a, &b, &c, &clean}) straight_plan(*e);
  const int n = noisy.obs_size();
  std::vector<float> oa(n), ob(n), oc(n), o0(n);
  a.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 7, oa.data());
  b.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 7, ob.data());
  c.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 8, oc.data());
  clean.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 7, o0.data());
  const int m = offset(noisy, "mode"), d = offset(noisy, "domain");
  for (int i = 0; i < 30; ++i) {
    EXPECT_EQ(oa, ob) << i;
    EXPECT_NE(oa, oc) << i;
    EXPECT_NE(oa, o0) << i;
    for (int j = 0; j < n; ++j) EXPECT_LE(std::fabs(oa[j]), 1.0f);
    for (int j = 0; j < noisy.lidar_beams; ++j) EXPECT_GE(oa[j], 0.0f);
    for (int j = 0; j < 3; ++j) EXPECT_EQ(oa[d + j], o0[d + j]);  // categorical: never noisy
    for (int j = 0; j < 4; ++j) EXPECT_EQ(oa[m + j], o0[m + j]);  // internal state: never noisy
    const EnvStep ra = a.step(0.7, 0.3, -1, oa.data());
    b.step(0.7, 0.3, -1, ob.data());
    const EnvStep rc = c.step(0.7, 0.3, -1, oc.data());
    const EnvStep r0 = clean.step(0.7, 0.3, -1, o0.data());
    EXPECT_EQ(ra.reward, r0.reward);
    EXPECT_EQ(rc.reward, r0.reward);
  }
  EXPECT_EQ(a.log().positions, clean.log().positions);
  EXPECT_EQ(c.log().positions, clean.log().positions);
}

TEST(EnvCore, EpisodeLogRecordsEveryStep) {
  EnvParams p;
  World w = land();
  EnvCore env = make(w, p);
  straight_plan(env);
  std::vector<float> obs(p.obs_size());
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  std::vector<double> rewards;
  for (int i = 0; i < 12; ++i) rewards.push_back(env.step(0.5, 0.5, -1, obs.data()).reward);
  const auto& L = env.log();
  ASSERT_EQ(L.positions.size(), 2u * 13);
  EXPECT_EQ(L.positions[0], 5.0);
  EXPECT_EQ(L.positions[1], 10.0);
  EXPECT_EQ(L.positions[24], env.sim().state().body.x);
  EXPECT_EQ(L.domains.size(), 13u);
  EXPECT_EQ(L.modes.size(), 12u);
  EXPECT_EQ(L.actions.size(), 24u);
  EXPECT_EQ(L.actions[22], 0.5);
  EXPECT_EQ(L.rewards, rewards);
  EXPECT_EQ(L.costs, std::vector<double>(12, 0.0));
  EXPECT_EQ(L.termination, 0);
  // A reset clears it.
  env.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data());
  EXPECT_EQ(env.log().positions.size(), 2u);
  EXPECT_EQ(env.log().rewards.size(), 0u);
  EXPECT_EQ(env.steps(), 0);
}

TEST(EnvCore, RejectsBadConstruction) {
  World w = land();
  EnvParams p;
  EXPECT_THROW(EnvCore(w.terrain, GridU8::Zero(kN, kN - 1), w.forbidden, RobotParams(), planar(), p),
               std::invalid_argument);
  EXPECT_THROW(EnvCore(w.terrain, GridU8::Constant(kN, kN, 3), w.forbidden, RobotParams(), planar(), p),
               std::invalid_argument);
  EXPECT_THROW(EnvCore(w.terrain, w.domain, GridU8::Zero(2, 2), RobotParams(), planar(), p), std::invalid_argument);
  p.lidar_beams = 0;
  EXPECT_THROW(p.validate(), std::invalid_argument);
  p = EnvParams();
  p.noise_std = -0.1;
  EXPECT_THROW(p.validate(), std::invalid_argument);
  p = EnvParams();
  p.max_steps = 0;
  EXPECT_THROW(EnvCore(w.terrain, w.domain, w.forbidden, RobotParams(), planar(), p), std::invalid_argument);
  EnvCore env = make(w);
  std::vector<float> obs(EnvParams().obs_size());
  EXPECT_THROW(env.reset(5.0, 10.0, 0.0, 3, 15.0, 10.0, 1, obs.data()), std::invalid_argument);
  EXPECT_THROW(env.reset(NAN, 10.0, 0.0, 2, 15.0, 10.0, 1, obs.data()), std::invalid_argument);
}

TEST(BatchEnvCore, MatchesSingleEnvironmentsBitwise) {
  EnvParams p;
  World a = land(), b = water();
  for (const char* backend : {"planar", "ode"}) {
    SimConfig sim = planar();
    sim.backend = backend;
    BatchEnvCore batch(2);
    batch.set(0, std::make_unique<EnvCore>(a.terrain, a.domain, a.forbidden, RobotParams(), sim, p));
    batch.set(1, std::make_unique<EnvCore>(b.terrain, b.domain, b.forbidden, RobotParams(), sim, p));
    EnvCore s0 = make(a, p, sim), s1 = make(b, p, sim);
    const int n = p.obs_size();
    std::vector<float> obs(2 * n), o0(n), o1(n);
    batch.at(0).reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 3, obs.data());
    batch.at(1).reset(5.0, 10.0, 0.0, 0, 15.0, 10.0, 4, obs.data() + n);
    s0.reset(5.0, 10.0, 0.0, 2, 15.0, 10.0, 3, o0.data());
    s1.reset(5.0, 10.0, 0.0, 0, 15.0, 10.0, 4, o1.data());
    std::vector<EnvStep> res(2);
    for (int i = 0; i < 25; ++i) {
      const double act[4] = {0.8, 0.1 * i - 1.0, 0.6, 0.5};
      batch.step(act, nullptr, obs.data(), res.data());
      const EnvStep r0 = s0.step(act[0], act[1], -1, o0.data());
      const EnvStep r1 = s1.step(act[2], act[3], -1, o1.data());
      EXPECT_EQ(std::vector<float>(obs.begin(), obs.begin() + n), o0) << backend << i;
      EXPECT_EQ(std::vector<float>(obs.begin() + n, obs.end()), o1) << backend << i;
      EXPECT_EQ(res[0].reward, r0.reward);
      EXPECT_EQ(res[1].reward, r1.reward);
    }
    // A bad action anywhere rejects the whole call before stepping any member.
    const double bad[4] = {0.1, 0.1, NAN, 0.0};
    EXPECT_THROW(batch.step(bad, nullptr, obs.data(), res.data()), std::invalid_argument);
    EXPECT_EQ(batch.at(0).steps(), 25);
    const int bad_modes[2] = {0, 5};
    const double ok[4] = {0.0, 0.0, 0.0, 0.0};
    EXPECT_THROW(batch.step(ok, bad_modes, obs.data(), res.data()), std::invalid_argument);
    EXPECT_EQ(batch.at(1).steps(), 25);
  }
  BatchEnvCore batch(1);
  EnvParams other;
  other.lidar_beams = 8;
  batch.set(0, std::make_unique<EnvCore>(a.terrain, a.domain, a.forbidden, RobotParams(), planar(), p));
  EXPECT_THROW(batch.set(1, std::make_unique<EnvCore>(a.terrain, a.domain, a.forbidden, RobotParams(), planar(), other)),
               std::invalid_argument);
  EXPECT_THROW(batch.set(3, std::make_unique<EnvCore>(a.terrain, a.domain, a.forbidden, RobotParams(), planar(), p)),
               std::invalid_argument);
  EXPECT_THROW(batch.at(1), std::out_of_range);
}
