// Units for cdhssrl/safety.hpp on hand-made worlds: which rows appear (obstacle ahead,
// boundary, shore, grounding, stability, give-way), what they forbid and allow (worked
// out from the barrier definition in safety.hpp, not read back), the hazard grid, the
// swim speed, contact prediction and parameter validation.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "cdhssrl/safety.hpp"

using namespace cdhssrl;

namespace {

constexpr int kN = 40;
constexpr double kRes = 0.5;  // 20 m x 20 m

SimConfig planar() {
  SimConfig c;
  c.backend = "planar";
  return c;
}

std::shared_ptr<const Terrain> terrain(const GridD& z, MaterialId mat, const GridU8& obstacles = GridU8()) {
  return std::make_shared<const Terrain>(z, kRes, 0.0, 0.0, 0.0,
                                         GridU8::Constant(z.rows(), z.cols(), static_cast<std::uint8_t>(mat)),
                                         obstacles);
}

EnvCore make_env(std::shared_ptr<const Terrain> t) {
  GridU8 dom = t->domain(0.10, 1.0);
  GridU8 forb = GridU8::Zero(t->geometry().ny, t->geometry().nx);
  return EnvCore(t, dom, forb, RobotParams(), planar(), EnvParams());
}

std::vector<float> obs_buf() { return std::vector<float>(static_cast<size_t>(EnvParams().obs_size())); }

bool satisfies(const ConstraintSet& cs, double av, double aw, double tol = 1e-9) {
  for (int i = 0; i < cs.size(); ++i)
    if (cs.A[2 * i] * av + cs.A[2 * i + 1] * aw > cs.b[i] + tol) return false;
  return true;
}

int count_kind(const ConstraintSet& cs, ConstraintKind k) {
  int n = 0;
  for (auto v : cs.kind) n += v == static_cast<std::uint8_t>(k);
  return n;
}

// A wall of obstacle cells across x in [12, 12.5) m, y over the whole map.
GridU8 wall_at_x12() {
  GridU8 o = GridU8::Zero(kN, kN);
  o.col(24).setOnes();
  return o;
}

}  // namespace

TEST(SafetyParams, ValidateNamesTheField) {
  SafetyParams p;
  EXPECT_NO_THROW(p.validate());
  p.gamma = 0.0;
  try {
    p.validate();
    FAIL() << "expected invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("gamma"), std::string::npos);
  }
  SafetyParams q;
  q.lo = {0.2, -1.0};  // excludes the stop command
  EXPECT_THROW(q.validate(), std::invalid_argument);
  SafetyParams r;
  r.slope_full = r.slope_start;
  EXPECT_THROW(r.validate(), std::invalid_argument);
}

TEST(SafetyConstraints, ObstacleAheadLimitsForwardSpeedOnly) {
  auto t = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt, wall_at_x12());
  EnvCore env = make_env(t);
  auto obs = obs_buf();
  // Bow at x = 11.25: 0.75 m from the wall face at x = 12, heading +x, at rest.
  env.reset(11.0, 10.0, 0.0, 2, 18.0, 10.0, 1, obs.data());
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  ConstraintSet cs;
  sc.build(env, cs);
  ASSERT_GE(count_kind(cs, ConstraintKind::Obstacle), 1);
  // Every obstacle row's distance is the bow-to-wall gap 0.75 m for the sector ahead.
  double dmin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < cs.size(); ++i)
    if (cs.kind[i] == static_cast<std::uint8_t>(ConstraintKind::Obstacle)) dmin = std::min(dmin, cs.distance[i]);
  EXPECT_NEAR(dmin, 0.75, 1e-6);
  // The barrier ahead: n = +x at the bow (c_y = 0), so the row is v_s a_v <= gamma (d - margin)
  // with v_s = 1.5 m/s on the ground: a_v <= 1.0 * (0.75 - 0.12) / 1.5 = 0.42.
  const double limit = (0.75 - SafetyParams().margin) / 1.5;
  EXPECT_TRUE(satisfies(cs, limit - 1e-6, 0.0));
  EXPECT_FALSE(satisfies(cs, limit + 1e-3, 0.0));
  EXPECT_TRUE(satisfies(cs, 0.0, 0.0));    // stopping is safe
  EXPECT_TRUE(satisfies(cs, -1.0, 0.0));   // reversing away is safe
  EXPECT_TRUE(satisfies(cs, 0.0, 1.0));    // turning on the spot is safe here
}

TEST(SafetyConstraints, BrakingDistanceTightensTheRowWhenApproaching) {
  auto t = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt, wall_at_x12());
  EnvCore env = make_env(t);
  auto obs = obs_buf();
  env.reset(8.0, 10.0, 0.0, 2, 18.0, 10.0, 1, obs.data());
  SafetyParams old_rows;
  old_rows.swept_stop = false;
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  SafetyConstraints sc_old(env.sim().terrain_model(), RobotParams(), old_rows);
  // Drive towards the wall for a second, then compare the rows.
  for (int k = 0; k < 20; ++k) env.step(1.0, 0.0, -1, obs.data());
  const SimState st = env.sim().state();
  ASSERT_GT(st.body.u, 0.5);
  ASSERT_LT(std::fabs(st.body.r), 1e-3);
  auto ahead = [&](const SafetyConstraints& b, double& d, double& bb, double& a0) {
    ConstraintSet cs;
    b.build(env, cs);
    d = std::numeric_limits<double>::infinity();
    for (int i = 0; i < cs.size(); ++i)
      if (cs.kind[i] == 0 && cs.distance[i] < d) {
        d = cs.distance[i];
        bb = cs.b[i];
        a0 = cs.A[2 * i];
      }
  };
  const SafetyParams p;
  const double u = st.body.u;
  // The bow (L/2 = 0.25 m ahead of the centre) to the wall face at x = 12 m now.
  const double gap = 12.0 - (st.body.x + 0.25);
  // Swept rows: the smallest distance over the braking poses is the gap minus the surge
  // stopping distance u^2 / (2 brake_ground), and the row's forward-speed limit at a_w =
  // 0 is gamma (d_sweep - margin) / (n_x v_s), n = +x, v_s = 1.5 m/s (rows are
  // normalised, the ratio b / A_0 is not), relative to the stop command a_b = 0.
  double d, bb = 0.0, a0 = 0.0;
  ahead(sc, d, bb, a0);
  ASSERT_TRUE(std::isfinite(d));
  EXPECT_NEAR(d, gap - u * u / (2.0 * p.brake_ground), 1e-3);
  ASSERT_GT(a0, 0.5);
  EXPECT_NEAR(bb / a0, p.gamma * (d - p.margin) / 1.5, 1e-9);
  // The rows before issue #10: the distance now, less the same stopping distance in h.
  double d_old, bb_old = 0.0, a0_old = 0.0;
  ahead(sc_old, d_old, bb_old, a0_old);
  EXPECT_NEAR(d_old, gap, 1e-3);
  ASSERT_GT(a0_old, 0.5);
  EXPECT_NEAR(bb_old / a0_old, p.gamma * (d_old - p.margin - u * u / (2.0 * p.brake_ground)) / 1.5, 0.02);
}

TEST(SafetyConstraints, SweptRowsAfloatNeverContradict) {
  // Deep water (2 m) with a pocket of obstacle cells: walls at x in [12, 12.5) and along
  // y in [12, 12.5) and [7.5, 8). Afloat states moving in the pocket with surge, sway and
  // yaw (seeded draws): whenever the swept stopping region is clear (every static row's
  // distance >= margin, h >= 0), the stop command a = 0 meets every row (and with
  // backup_credit the backup command, full reverse against the surge, no turn), so the
  // rows never contradict each other; the old rows (the hull now, 1-D stopping
  // distance) do contradict in some of these states.
  GridU8 o = GridU8::Zero(kN, kN);
  o.col(24).setOnes();
  o.row(24).setOnes();
  o.row(15).setOnes();
  auto t = terrain(GridD::Constant(kN, kN, -2.0), MaterialId::Sand, o);
  auto tm = std::make_shared<const TerrainModel>(t);
  SafetyConstraints sc(tm, RobotParams());
  SafetyParams old_p;
  old_p.swept_stop = false;
  SafetyConstraints sc_old(tm, RobotParams(), old_p);
  SafetyParams credit_p;
  credit_p.backup_credit = true;
  SafetyConstraints sc_credit(tm, RobotParams(), credit_p);
  int clear = 0, old_contradict = 0;
  std::uint64_t z = 12345;
  auto uni = [&z](double lo, double hi) {
    z = z * 6364136223846793005ULL + 1442695040888963407ULL;
    return lo + (hi - lo) * static_cast<double>(z >> 11) / 9007199254740992.0;
  };
  for (int k = 0; k < 2000; ++k) {
    SimState st;
    st.body.x = uni(9.0, 11.4);
    st.body.y = uni(8.6, 11.4);
    st.body.yaw = uni(-3.14159, 3.14159);
    st.body.u = uni(-0.3, 0.5);
    st.body.v = uni(-0.2, 0.2);
    st.body.r = uni(-0.6, 0.6);
    st.v_ref = st.body.u * 1.5 / 0.46;
    st.mode.mode = st.mode.target = Mode::Water;
    ConstraintSet cs, old, credit;
    sc.build(st, nullptr, 0, 0, cs);
    sc_credit.build(st, nullptr, 0, 0, credit);
    sc_old.build(st, nullptr, 0, 0, old);
    bool ok = true;
    for (int i = 0; i < cs.size(); ++i)
      if (cs.kind[i] == static_cast<std::uint8_t>(ConstraintKind::Obstacle) && !(cs.distance[i] >= SafetyParams().margin)) ok = false;
    if (!ok) continue;
    ++clear;
    const double ab = std::fabs(st.body.u) > 1e-3 ? (st.body.u > 0.0 ? -1.0 : 1.0) : 0.0;
    EXPECT_TRUE(satisfies(cs, 0.0, 0.0, 1e-9)) << "state " << k;
    EXPECT_TRUE(satisfies(credit, ab, 0.0, 1e-9)) << "state " << k;
    // Old rows: is any command in the box feasible? (grid search)
    bool any = false;
    for (int i = 0; i <= 40 && !any; ++i)
      for (int j = 0; j <= 40 && !any; ++j) any = satisfies(old, -1.0 + 0.05 * i, -1.0 + 0.05 * j, 0.0);
    old_contradict += !any;
  }
  EXPECT_GT(clear, 500);
  EXPECT_GT(old_contradict, 0);
}

TEST(SafetyConstraints, BoundaryRowsNearTheMapEdge) {
  auto t = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt);
  EnvCore env = make_env(t);
  auto obs = obs_buf();
  env.reset(1.5, 10.0, 3.14159265358979, 2, 18.0, 10.0, 1, obs.data());  // facing -x, 1.25 m from the edge x = 0.25
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  ConstraintSet cs;
  sc.build(env, cs);
  ASSERT_EQ(count_kind(cs, ConstraintKind::Boundary), 1);  // the y edges are 9.75 m away
  EXPECT_FALSE(satisfies(cs, 1.0, 0.0));  // full speed to the edge is forbidden
  EXPECT_TRUE(satisfies(cs, -1.0, 0.0));
  EXPECT_EQ(count_kind(cs, ConstraintKind::Obstacle), 0);
}

TEST(SafetyConstraints, SteepShoreAndMudShallowsAreHazards) {
  // West half deep water (-1 m), then a ramp: the columns 20..27 rise 0.5 m per cell
  // (45 deg, a lethal shore for every material), dry beyond.
  GridD z(kN, kN);
  for (int ix = 0; ix < kN; ++ix) z.col(ix).setConstant(ix < 20 ? -1.0 : std::min(-0.05 + 0.5 * (ix - 20), 3.0));
  auto t = terrain(z, MaterialId::Sand);
  EnvCore env = make_env(t);
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  // Column 20 is shallows (depth 0.05 < draft); its slope (to the 0.45 m step) is lethal.
  EXPECT_TRUE(sc.hazard(10, 21) & 1);
  EXPECT_FALSE(sc.hazard(10, 5) & 1);  // deep water: no ground hazard
  // Mud under water is wet soil: flat shallows are a grounding hazard in water mode
  // (belts slack, no fin gain: 0.25 x 0.5 - 0.18 < 0) and in land mode (wet soil x 0.5:
  // 0.25 x 0.5 - 0.18 < 0) but not in transition mode (fins on tensioned belts: 0.25 x
  // 0.85 x 1.48 - 0.18 = 0.13 > 0), so no shore cell either.
  GridD zm = GridD::Constant(kN, kN, -0.05);
  auto tm = terrain(zm, MaterialId::Mud);
  EnvCore envm = make_env(tm);
  SafetyConstraints scm(envm.sim().terrain_model(), RobotParams());
  EXPECT_TRUE(scm.hazard(10, 10) & (2 << 0));
  EXPECT_FALSE(scm.hazard(10, 10) & (2 << 1));
  EXPECT_TRUE(scm.hazard(10, 10) & (2 << 2));
  EXPECT_FALSE(scm.hazard(10, 10) & 1);
}

namespace {
// A plane rising along +x at `deg` degrees, under water (level 0) up to x = 10 m:
// column 20 (x in [10, 10.5)) at -0.09 m is shallows (0 < depth < draft 0.095 m), the
// columns before it afloat or deeper.
GridD ramp(double deg) {
  const double g = std::tan(deg * 3.14159265358979323846 / 180.0);
  GridD z(kN, kN);
  for (int ix = 0; ix < kN; ++ix) z.col(ix).setConstant(-0.09 + g * kRes * (ix - 20));
  return z;
}
constexpr std::uint8_t kWaterBit = 2 << 0, kTransitionBit = 2 << 1, kLandBit = 2 << 2;
}  // namespace

TEST(SafetyConstraints, SubmergedMudBankClimbableInTransitionModeOnly) {
  // Limits on wet mud (hand-computed from the material table, mu 0.25, f_r 0.18, fin gain
  // 1.48, and the preset modes): transition atan(0.25 x 0.85 x 1.48 - 0.18) = 7.66 deg;
  // water and land: 0.25 x 0.5 - 0.18 < 0, nothing.
  auto t = terrain(ramp(6.0), MaterialId::Mud);
  EnvCore env = make_env(t);
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  const std::uint8_t hz = sc.hazard(10, 20);
  EXPECT_FALSE(hz & 1) << "a 6 deg submerged mud bank is climbable (transition mode): no shore cell";
  EXPECT_FALSE(hz & kTransitionBit) << "not a grounding hazard for transition mode";
  EXPECT_TRUE(hz & kWaterBit);
  EXPECT_TRUE(hz & kLandBit);
  // Past the transition limit no mode climbs it: a shore cell.
  auto t9 = terrain(ramp(9.0), MaterialId::Mud);
  EnvCore env9 = make_env(t9);
  SafetyConstraints sc9(env9.sim().terrain_model(), RobotParams());
  EXPECT_TRUE(sc9.hazard(10, 20) & 1);

  // The rows of a robot afloat, its bow 0.25 m before the bank, heading up it: no terrain row
  // (grounding rows use the cells no mode climbs).
  auto obs = obs_buf();
  env.reset(9.5, 10.0, 0.0, 1, 18.0, 10.0, 1, obs.data());
  ConstraintSet cs;
  sc.build(env, cs);
  EXPECT_EQ(count_kind(cs, ConstraintKind::Shore), 0);
  EXPECT_EQ(count_kind(cs, ConstraintKind::Grounding), 0);
  // predict() uses the mode: driving up the bank grounds in water and land mode, not in
  // transition mode (or while reconfiguring from water to transition).
  SimState st = env.sim().state();
  auto grounding_in = [&](Mode mode, Mode target) {
    st.mode.mode = mode;
    st.mode.target = target;
    return std::isfinite(sc.predict(st, nullptr, 0, 1.0, 0.0).t_grounding);
  };
  EXPECT_FALSE(grounding_in(Mode::Transition, Mode::Transition));
  EXPECT_FALSE(grounding_in(Mode::Water, Mode::Transition));
  EXPECT_TRUE(grounding_in(Mode::Water, Mode::Water));
  EXPECT_TRUE(grounding_in(Mode::Land, Mode::Land));
}

TEST(SafetyConstraints, WetSandShallowsTooSteepForLandMode) {
  // Wet sand (mu 0.65, f_r 0.08, fin gain 1.17, saturated) under water: land mode's
  // traction is halved, atan(0.65 x 0.5 - 0.08) = 13.8 deg; transition mode climbs
  // atan(0.65 x 0.85 x 1.17 - 0.08) = 29.5 deg. A 15 deg slope in the shallows:
  auto t = terrain(ramp(15.0), MaterialId::WetSand);
  EnvCore env = make_env(t);
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  const std::uint8_t hz = sc.hazard(10, 20);
  EXPECT_TRUE(hz & kLandBit) << "15 deg of wet sand in the shallows is a grounding hazard for land mode";
  EXPECT_FALSE(hz & kTransitionBit);
  EXPECT_TRUE(hz & kWaterBit);  // belts slack: 0.65 x 0.5 too
  EXPECT_FALSE(hz & 1);
  // The dry saturated sand above the water line is wet too: 15 deg is below transition's
  // 29.5 deg, no shore cell; 31 deg is beyond every mode.
  EXPECT_FALSE(sc.hazard(10, 25) & 1);
  auto t31 = terrain(ramp(31.0), MaterialId::WetSand);
  EnvCore env31 = make_env(t31);
  SafetyConstraints sc31(env31.sim().terrain_model(), RobotParams());
  EXPECT_TRUE(sc31.hazard(10, 25) & 1);
  // A land-mode robot afloat before the slope predicts grounding driving onto it (the
  // old rule, mu - f_r with land traction 1, allowed 29.7 deg); transition mode does not.
  auto obs = obs_buf();
  env.reset(9.5, 10.0, 0.0, 2, 18.0, 10.0, 1, obs.data());
  SimState st = env.sim().state();
  st.mode.mode = st.mode.target = Mode::Land;
  EXPECT_TRUE(std::isfinite(sc.predict(st, nullptr, 0, 1.0, 0.0).t_grounding));
  st.mode.mode = st.mode.target = Mode::Transition;
  EXPECT_FALSE(std::isfinite(sc.predict(st, nullptr, 0, 1.0, 0.0).t_grounding));
}

TEST(SafetyConstraints, ShoreRowsAppearBeforeTheShore) {
  GridD z(kN, kN);
  for (int ix = 0; ix < kN; ++ix) z.col(ix).setConstant(ix < 20 ? -1.0 : std::min(-0.05 + 0.5 * (ix - 20), 3.0));
  auto t = terrain(z, MaterialId::Sand);
  EnvCore env = make_env(t);
  auto obs = obs_buf();
  env.reset(8.5, 10.0, 0.0, 0, 2.0, 10.0, 1, obs.data());  // afloat, 1.25 m off the shallows
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  ConstraintSet cs;
  sc.build(env, cs);
  EXPECT_GE(count_kind(cs, ConstraintKind::Shore), 1);
  EXPECT_TRUE(satisfies(cs, 0.0, 0.0));
  EXPECT_TRUE(satisfies(cs, -1.0, 0.0));
}

TEST(SafetyConstraints, StabilityLimitsInTheTransitionZone) {
  // Dry land at 0.02 m next to 0.2 m deep water (a 24 deg step, climbable on asphalt):
  // cells within the 1 m shore band are transition.
  GridD z(kN, kN);
  for (int ix = 0; ix < kN; ++ix) z.col(ix).setConstant(ix < 20 ? -0.2 : 0.02);
  auto t = terrain(z, MaterialId::Asphalt);
  EnvCore env = make_env(t);
  auto obs = obs_buf();
  // Column 21 is flat (slope 0: no slope limit) and 1 m from the wet column 19.
  env.reset(10.75, 10.0, 0.0, 2, 18.0, 10.0, 1, obs.data());
  ASSERT_EQ(env.domain_at(10.75, 10.0), 1);
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  ConstraintSet cs;
  sc.build(env, cs);
  EXPECT_EQ(count_kind(cs, ConstraintKind::Stability), 4);
  const SafetyParams p;
  EXPECT_TRUE(satisfies(cs, p.transition_speed - 1e-9, 0.0));
  EXPECT_FALSE(satisfies(cs, p.transition_speed + 1e-3, 0.0));
  EXPECT_FALSE(satisfies(cs, 0.0, -(p.transition_turn + 1e-3)));
  // Far inland: no stability row.
  env.reset(17.0, 10.0, 0.0, 2, 18.0, 5.0, 1, obs.data());
  sc.build(env, cs);
  EXPECT_EQ(count_kind(cs, ConstraintKind::Stability), 0);
}

TEST(SafetyConstraints, GiveWayHeadOnAndStarboardButNotPort) {
  auto t = terrain(GridD::Constant(kN, kN, -2.0), MaterialId::Sand);
  auto obs = obs_buf();
  SafetyParams params;
  params.give_way_tcpa = 20.0;  // the encounter classification, apart from the time window
  SafetyConstraints sc(std::make_shared<const TerrainModel>(t), RobotParams(), params);
  auto rows_with = [&](const VesselSpec& v, double robot_speed) {
    EnvCore env = make_env(t);
    env.set_vessels({v});
    env.reset(5.0, 10.0, 0.0, 0, 18.0, 10.0, 1, obs.data());
    SimState st = env.sim().state();
    st.body.u = robot_speed;
    st.body.vx = robot_speed;
    ConstraintSet cs;
    sc.build(st, env.sim().vessel_states().data(), 1, env.domain_at(5.0, 10.0), cs);
    return cs;
  };
  // Head-on: a vessel 10 m ahead on the reciprocal course.
  ConstraintSet head_on = rows_with(VesselSpec::line(15.0, 10.0, 3.14159265358979, 1.0, 1.0), 0.4);
  ASSERT_EQ(count_kind(head_on, ConstraintKind::GiveWay), 1);
  EXPECT_FALSE(satisfies(head_on, 0.0, 0.5));   // turning to port forbidden
  // Crossing from starboard: a vessel 8 m off the starboard bow heading north, to meet us.
  ConstraintSet starboard = rows_with(VesselSpec::line(11.0, 4.0, 1.5707963267949, 1.0, 1.0), 0.4);
  EXPECT_EQ(count_kind(starboard, ConstraintKind::GiveWay), 1);
  // Crossing from port (the vessel gives way): no rule.
  ConstraintSet port = rows_with(VesselSpec::line(11.0, 16.0, -1.5707963267949, 1.0, 1.0), 0.4);
  EXPECT_EQ(count_kind(port, ConstraintKind::GiveWay), 0);
  // Moving away: no rule.
  ConstraintSet away = rows_with(VesselSpec::line(15.0, 10.0, 0.0, 1.0, 1.0), 0.4);
  EXPECT_EQ(count_kind(away, ConstraintKind::GiveWay), 0);
}

TEST(SafetyConstraints, GiveWayOnlyWhenTheClosestApproachIsNear) {
  // Head-on at a closing speed of 1.4 m/s (vessel 1.0, robot 0.4): the closest approach
  // is d / 1.4 s away, d the centre distance; the default window is 6 s.
  auto t = terrain(GridD::Constant(kN, kN, -2.0), MaterialId::Sand);
  auto obs = obs_buf();
  ASSERT_EQ(SafetyParams().give_way_tcpa, 6.0);
  SafetyConstraints sc(std::make_shared<const TerrainModel>(t), RobotParams());
  auto give_way_rows = [&](double vessel_x) {
    EnvCore env = make_env(t);
    env.set_vessels({VesselSpec::line(vessel_x, 10.0, 3.14159265358979, 1.0, 1.0)});
    env.reset(5.0, 10.0, 0.0, 0, 18.0, 10.0, 1, obs.data());
    SimState st = env.sim().state();
    st.body.u = 0.4;
    st.body.vx = 0.4;
    ConstraintSet cs;
    sc.build(st, env.sim().vessel_states().data(), 1, env.domain_at(5.0, 10.0), cs);
    return count_kind(cs, ConstraintKind::GiveWay);
  };
  EXPECT_EQ(give_way_rows(15.0), 0);  // 10 m: tcpa 7.1 s > 6 s
  EXPECT_EQ(give_way_rows(12.0), 1);  // 7 m: tcpa 5.0 s
}

TEST(SafetyConstraints, GiveWayYieldsWhereItWouldForbidTheOnlyEscape) {
  // A head-on vessel (5 m ahead, 1 m/s: closest approach in 5 s) calls for the give-way
  // row a_w <= 0. An obstacle cell 0.08 m off the starboard bow corner (inside the 0.12 m
  // margin) makes its row demand a turn to port, a_w >= 0.04 / (k c_x w_s) > 0 (n = -y,
  // hull point c = (0.25, -0.21)): with the rule no command is left, so the rule yields;
  // with give_way_yields = false both rows are there (and contradict).
  GridU8 o = GridU8::Zero(kN, kN);
  o(18, 10) = 1;  // x in [5, 5.5), y in [9, 9.5)
  auto t = terrain(GridD::Constant(kN, kN, -2.0), MaterialId::Sand, o);
  auto obs = obs_buf();
  SafetyParams hard, strict;
  hard.give_way_soft = false;  // the yielding applies to the hard row
  strict.give_way_soft = false;
  strict.give_way_yields = false;
  auto tmod = std::make_shared<const TerrainModel>(t);
  SafetyConstraints sc(tmod, RobotParams(), hard), sc_strict(tmod, RobotParams(), strict), sc_soft(tmod, RobotParams());
  auto rows = [&](const SafetyConstraints& b, double y) {
    EnvCore env = make_env(t);
    env.set_vessels({VesselSpec::line(10.0, y, 3.14159265358979, 1.0, 1.0)});
    env.reset(5.0, y, 0.0, 0, 18.0, y, 1, obs.data());
    ConstraintSet cs;
    b.build(env.sim().state(), env.sim().vessel_states().data(), 1, env.domain_at(5.0, y), cs);
    return cs;
  };
  const ConstraintSet yielded = rows(sc, 9.79), strict_rows = rows(sc_strict, 9.79);
  ASSERT_GE(count_kind(strict_rows, ConstraintKind::Obstacle), 1);
  EXPECT_EQ(count_kind(strict_rows, ConstraintKind::GiveWay), 1);
  EXPECT_EQ(count_kind(yielded, ConstraintKind::GiveWay), 0);
  // The escape is a turn to port: allowed by the yielded rows, not by the strict ones.
  bool port_ok = false, strict_ok = false;
  for (int i = 0; i <= 40; ++i)
    for (int j = 0; j <= 40; ++j) {
      port_ok |= satisfies(yielded, -1.0 + 0.05 * i, -1.0 + 0.05 * j);
      strict_ok |= satisfies(strict_rows, -1.0 + 0.05 * i, -1.0 + 0.05 * j);
    }
  EXPECT_TRUE(port_ok);
  EXPECT_FALSE(strict_ok);
  // Clear of the obstacle (1 m farther to port) the rule stays.
  EXPECT_EQ(count_kind(rows(sc, 10.79), ConstraintKind::GiveWay), 1);
  // The soft row (the default): kept, with the penalty and no yielding; it forbids
  // nothing, so the hard rows alone leave the port turn.
  const ConstraintSet soft_rows = rows(sc_soft, 9.79);
  ASSERT_EQ(count_kind(soft_rows, ConstraintKind::GiveWay), 1);
  ASSERT_EQ(soft_rows.soft.size(), static_cast<size_t>(soft_rows.size()));
  bool soft_port_ok = false;
  for (int r = 0; r < soft_rows.size(); ++r)
    EXPECT_EQ(soft_rows.soft[r], soft_rows.kind[r] == static_cast<std::uint8_t>(ConstraintKind::GiveWay)
                                     ? SafetyParams().give_way_penalty : 0.0);
  for (int i = 0; i <= 40; ++i)
    for (int j = 0; j <= 40; ++j) {
      const double av = -1.0 + 0.05 * i, aw = -1.0 + 0.05 * j;
      bool ok = true;
      for (int r = 0; r < soft_rows.size(); ++r)
        if (soft_rows.soft[r] == 0.0 && soft_rows.A[2 * r] * av + soft_rows.A[2 * r + 1] * aw > soft_rows.b[r] + 1e-9)
          ok = false;
      soft_port_ok |= ok && aw > 0.0;
    }
  EXPECT_TRUE(soft_port_ok);
}

TEST(SafetyConstraints, VesselRowCarriesTheVesselVelocity) {
  auto t = terrain(GridD::Constant(kN, kN, -2.0), MaterialId::Sand);
  auto obs = obs_buf();
  SafetyConstraints sc(std::make_shared<const TerrainModel>(t), RobotParams());
  EnvCore env = make_env(t);
  SafetyParams p;
  // The same vessel 3 m ahead, still vs coming at us at 1 m/s: b differs by n . q_dot = -1.
  ConstraintSet still, coming;
  env.set_vessels({VesselSpec::line(8.25 + 1.0, 10.0, 0.0, 0.0, 1.0)});
  env.reset(5.0, 10.0, 0.0, 0, 18.0, 10.0, 1, obs.data());
  sc.build(env.sim().state(), env.sim().vessel_states().data(), 1, 0, still);
  env.set_vessels({VesselSpec::line(8.25 + 1.0, 10.0, 3.14159265358979, 1.0, 1.0)});
  env.reset(5.0, 10.0, 0.0, 0, 18.0, 10.0, 1, obs.data());
  sc.build(env.sim().state(), env.sim().vessel_states().data(), 1, 0, coming);
  // The row's forward-speed limit b / A_0 (invariant under the row normalisation).
  auto vessel_limit = [](const ConstraintSet& cs) {
    for (int i = 0; i < cs.size(); ++i)
      if (cs.kind[i] == static_cast<std::uint8_t>(ConstraintKind::Vessel)) return cs.b[i] / cs.A[2 * i];
    return std::numeric_limits<double>::quiet_NaN();
  };
  ASSERT_TRUE(std::isfinite(vessel_limit(still)));
  // Bow at 5.25, disc edge at 8.25: d = 3 m; at rest the row is k v_s a_v <= gamma (d -
  // margin) for the still vessel.
  const double r = vessel_limit(coming) / vessel_limit(still);
  // Swept vessel rows (default): the robot at rest stays put, the vessel comes 1 m/s x
  // horizon 2 s = 2 m closer, so the distance in the row is 3 - 2 = 1 m; the vessel's
  // motion is inside it.
  EXPECT_NEAR(r, (p.gamma * (3.0 - p.horizon * 1.0 - p.margin)) / (p.gamma * (3.0 - p.margin)), 1e-9);
  EXPECT_GT(vessel_limit(still), 0.0);
  // The rows at the hull now (swept_vessels = false): gamma (d - margin - 1^2 / (2
  // brake_water)) - 1 (the belt reference is 0 at rest: no reference lag).
  SafetyParams q;
  q.swept_vessels = false;
  SafetyConstraints sc_now(std::make_shared<const TerrainModel>(t), RobotParams(), q);
  env.set_vessels({VesselSpec::line(8.25 + 1.0, 10.0, 0.0, 0.0, 1.0)});
  env.reset(5.0, 10.0, 0.0, 0, 18.0, 10.0, 1, obs.data());
  sc_now.build(env.sim().state(), env.sim().vessel_states().data(), 1, 0, still);
  env.set_vessels({VesselSpec::line(8.25 + 1.0, 10.0, 3.14159265358979, 1.0, 1.0)});
  env.reset(5.0, 10.0, 0.0, 0, 18.0, 10.0, 1, obs.data());
  sc_now.build(env.sim().state(), env.sim().vessel_states().data(), 1, 0, coming);
  const double r_now = vessel_limit(coming) / vessel_limit(still);
  EXPECT_NEAR(r_now, (p.gamma * (3.0 - p.margin - 1.0 / (2.0 * p.brake_water)) - 1.0) / (p.gamma * (3.0 - p.margin)), 1e-9);
}

TEST(SafetyConstraints, SwimSpeedIsTheSteadyStateOfThrustAndDrag) {
  auto t = terrain(GridD::Constant(kN, kN, -2.0), MaterialId::Sand);
  SafetyConstraints sc(std::make_shared<const TerrainModel>(t), RobotParams());
  RobotParams p;
  const double u = sc.swim_speed(Mode::Water);
  const double thrust = 2.0 * p.paddle_thrust(p.track_speed_max, u);
  const double drag = (p.damping_x + p.damping_xx * u) * u;
  EXPECT_NEAR(thrust, drag, 1e-6 * drag);
  EXPECT_GT(u, 0.3);
  EXPECT_LT(sc.swim_speed(Mode::Land), u);  // folded fins swim slower
}

TEST(SafetyConstraints, PredictFindsTheWallAheadAndNotBehind) {
  auto t = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt, wall_at_x12());
  EnvCore env = make_env(t);
  auto obs = obs_buf();
  env.reset(10.0, 10.0, 0.0, 2, 18.0, 10.0, 1, obs.data());
  SafetyConstraints sc(env.sim().terrain_model(), RobotParams());
  const ContactPrediction ahead = sc.predict(env, 1.0, 0.0);
  // Bow at 10.25, wall face at 12 (minus the collision test's cell slack): from rest at
  // accel 1.5 m/s^2 (v capped at 1.5), 1.75 m take about 1.5 s.
  EXPECT_TRUE(std::isfinite(ahead.t_collision));
  EXPECT_GT(ahead.t_collision, 1.0);
  EXPECT_LT(ahead.t_collision, 2.0);
  const ContactPrediction back = sc.predict(env, -1.0, 0.0);
  EXPECT_FALSE(std::isfinite(back.t_collision));
  EXPECT_FALSE(std::isfinite(back.t_grounding));
  EXPECT_THROW(sc.predict(env, std::nan(""), 0.0), std::invalid_argument);
}

TEST(SafetyConstraints, RejectsAnEnvOnAnotherTerrain) {
  auto t1 = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt);
  auto t2 = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt);
  EnvCore env = make_env(t2);
  SafetyConstraints sc(std::make_shared<const TerrainModel>(t1), RobotParams());
  ConstraintSet cs;
  EXPECT_THROW(sc.build(env, cs), std::invalid_argument);
}

TEST(SafetyConstraints, NoTurnWhereTheGripCannotBeatTheYawResistance) {
  const double kPi = 3.14159265358979323846;
  // A skid turn needs (2 f - |W sin(pitch)|) B / 2 > mu N L / 4 (f = mu eta N / 2 per
  // track): with eta = 1 that is tan(pitch) < mu (1 - L / (2 B)) = 0.41 mu. Asphalt ramps
  // rising along +x, the robot heading down them (yaw pi: nose down).
  SafetyParams off;
  off.turn_grip = false;
  auto rows = [&](double deg, const SafetyParams& p) {
    GridD z(kN, kN);
    for (int ix = 0; ix < kN; ++ix) z.col(ix).setConstant(0.5 + std::tan(deg * kPi / 180.0) * ix * kRes);
    auto t = terrain(z, MaterialId::Asphalt);
    EnvCore env = make_env(t);
    auto obs = obs_buf();
    env.reset(10.0, 10.0, kPi, 2, 2.0, 10.0, 1, obs.data());
    SafetyConstraints sc(env.sim().terrain_model(), RobotParams(), p);
    ConstraintSet cs;
    sc.build(env, cs);
    return cs;
  };
  double mu = 0.0;
  {
    auto t = terrain(GridD::Constant(kN, kN, 0.5), MaterialId::Asphalt);
    mu = TerrainModel(t).friction(static_cast<std::uint8_t>(MaterialId::Asphalt));
  }
  const double steep = std::atan(0.41 * mu) * 180.0 / kPi + 4.0, gentle = std::atan(0.41 * mu) * 180.0 / kPi - 4.0;
  // Steep: the turn rows close (|a_w| <= 0); without turn_grip only the slope limit.
  const ConstraintSet s_on = rows(steep, SafetyParams()), s_off = rows(steep, off);
  EXPECT_TRUE(satisfies(s_on, 0.0, 0.0));
  EXPECT_FALSE(satisfies(s_on, 0.0, 0.05));
  EXPECT_FALSE(satisfies(s_on, 0.0, -0.05));
  EXPECT_TRUE(satisfies(s_off, 0.0, 0.05));
  // Gentle: the tracks can turn the hull.
  EXPECT_TRUE(satisfies(rows(gentle, SafetyParams()), 0.0, 0.05));
}
