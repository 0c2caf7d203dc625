// Units for robot.hpp, vessel.hpp, dynamics.hpp and simulator.hpp. Expected values
// come from first principles (Archimedes, the command law, force balances written out
// here), never from the code under test.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "cdhssrl/dynamics.hpp"
#include "cdhssrl/simulator.hpp"

using namespace cdhssrl;

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;
const char* const kBackends[] = {"planar", "ode"};

std::shared_ptr<const Terrain> flat(double z, int n = 60, double res = 0.25, int mat = 3) {
  return std::make_shared<const Terrain>(GridD::Constant(n, n, z), res, 0.0, 0.0, 0.0,
                                         GridU8::Constant(n, n, static_cast<std::uint8_t>(mat)));
}

// Elevation base + tan(deg) * max(0, coordinate - start), along x (or y for a side slope).
std::shared_ptr<const Terrain> ramp(double deg, int mat, double start, double base, bool along_y = false,
                                    int ny = 120, int nx = 120, double res = 0.1) {
  GridD e(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double c = along_y ? (iy + 0.5) * res : (ix + 0.5) * res;
      e(iy, ix) = base + std::tan(deg * kDeg) * std::max(0.0, c - start);
    }
  return std::make_shared<const Terrain>(e, res, 0.0, 0.0, 0.0, GridU8::Constant(ny, nx, static_cast<std::uint8_t>(mat)));
}

SimConfig config(const char* backend) {
  SimConfig c;
  c.backend = backend;
  return c;
}

// Runs n steps with a constant command; returns the last info.
StepInfo run(Simulator& s, double v, double w, int n, int mode = -1) {
  StepInfo info;
  for (int i = 0; i < n; ++i) info = s.step(v, w, i == 0 ? mode : -1);
  return info;
}

}  // namespace

// ---------------------------------------------------------------------------------
// Commands and modes

TEST(Command, ClipsFiniteAndRejectsNonFinite) {
  EXPECT_EQ(clip_command(1.7, "v"), 1.0);
  EXPECT_EQ(clip_command(-3.0, "v"), -1.0);
  EXPECT_EQ(clip_command(0.25, "v"), 0.25);
  EXPECT_THROW(clip_command(std::nan(""), "v"), std::invalid_argument);
  EXPECT_THROW(clip_command(INFINITY, "omega"), std::invalid_argument);
  try {
    clip_command(std::nan(""), "omega");
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("omega"), std::string::npos);
  }
}

TEST(Command, SkidSteerTrackSpeedsAndSaturation) {
  RobotParams p;
  const double chi = p.skid_expansion, B = p.track_gauge;
  // V_l,r = v -/+ omega chi B / 2, below the cap.
  TrackCommand t = track_speeds(p, 0.5, 1.0, 1.5);
  EXPECT_NEAR(t.left, 0.5 - 1.0 * chi * B / 2, 1e-12);
  EXPECT_NEAR(t.right, 0.5 + 1.0 * chi * B / 2, 1e-12);
  // The no-slip ground speeds turn at (V_r - V_l) / (chi B).
  EXPECT_NEAR((t.ground_right - t.ground_left) / B, (t.right - t.left) / (chi * B), 1e-12);
  EXPECT_NEAR(0.5 * (t.ground_left + t.ground_right), 0.5, 1e-12);
  // Above the cap both scale by the same factor (curvature kept).
  TrackCommand s = track_speeds(p, 1.5, 2.0, 1.0);
  const double hi = 1.5 + 2.0 * chi * B / 2, lo = 1.5 - 2.0 * chi * B / 2;
  EXPECT_NEAR(s.right, 1.0, 1e-12);
  EXPECT_NEAR(s.left, lo / hi, 1e-12);
}

TEST(Robot, PresetFitsTheJackalFootprintAndFloats) {
  RobotParams p;
  EXPECT_NO_THROW(p.validate());
  EXPECT_LE(p.hull_length, 0.51);
  EXPECT_LE(p.hull_width, 0.43);
  const double draft = p.mass / (997.8 * p.hull_length * p.hull_width);
  EXPECT_NEAR(p.draft(), draft, 1e-12);
  EXPECT_NEAR(p.float_depth(), draft, 1e-12);
  EXPECT_LT(draft, p.hull_height);
  EXPECT_NEAR(p.inertia_zz(), p.mass * (0.5 * 0.5 + 0.42 * 0.42) / 12.0, 1e-12);
  EXPECT_NEAR(p.yaw_resistance(0.5, 100.0), 0.5 * 100.0 * p.track_contact_length / 4.0, 1e-12);
  EXPECT_GE(p.skid_expansion, 1.0);
  RobotParams bad;
  bad.skid_expansion = 0.9;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = RobotParams();
  bad.mass = 1000.0;  // cannot float
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(Modes, ReconfigurationTakesItsTimeRestartsAndCharges) {
  RobotParams p;
  ModeMachine m;
  m.reset(Mode::Land);
  EXPECT_FALSE(m.request(Mode::Land, p));  // same as target: nothing
  EXPECT_TRUE(m.request(Mode::Water, p));
  EXPECT_EQ(m.state().mode, Mode::Land);
  EXPECT_EQ(m.state().target, Mode::Water);
  EXPECT_DOUBLE_EQ(m.state().reconfig_energy, p.reconfig_energy);
  // Old mode's efficiencies times the reconfiguration thrust fraction.
  const ActuationGains g = m.gains(p);
  EXPECT_DOUBLE_EQ(g.swim, p.modes[2].swim_efficiency * p.reconfig_thrust);
  EXPECT_DOUBLE_EQ(g.force, p.modes[2].force_gain * p.reconfig_thrust);
  for (int i = 0; i < 149; ++i) EXPECT_FALSE(m.advance(0.01));
  EXPECT_EQ(m.state().mode, Mode::Land);
  EXPECT_TRUE(m.advance(0.01));  // 150 x 10 ms = 1.5 s
  EXPECT_EQ(m.state().mode, Mode::Water);
  EXPECT_FALSE(m.state().reconfiguring());
  // A new request during a reconfiguration restarts it.
  m.request(Mode::Transition, p);
  for (int i = 0; i < 100; ++i) m.advance(0.01);
  m.request(Mode::Land, p);
  EXPECT_NEAR(m.state().reconfig_remaining, p.reconfig_time, 1e-12);
  EXPECT_EQ(m.state().switch_count, 3);
  EXPECT_DOUBLE_EQ(m.state().reconfig_energy, 3 * p.reconfig_energy);
}

// ---------------------------------------------------------------------------------
// Vessels

TEST(Vessel, ClosedFormPaths) {
  const Vessel line(VesselSpec::line(1.0, 2.0, 0.5, 2.0, 1.0));
  const VesselState a = line.at(3.0);
  EXPECT_NEAR(a.x, 1.0 + 6.0 * std::cos(0.5), 1e-12);
  EXPECT_NEAR(a.y, 2.0 + 6.0 * std::sin(0.5), 1e-12);
  // A turn at speed v and rate w is a circle of radius v / w: back at the start after 2 pi / w.
  const Vessel turn(VesselSpec::turn(0.0, 0.0, 0.0, 1.0, 0.5, 1.0));
  const VesselState b = turn.at(2 * 3.14159265358979323846 / 0.5);
  EXPECT_NEAR(b.x, 0.0, 1e-9);
  EXPECT_NEAR(b.y, 0.0, 1e-9);
  EXPECT_NEAR(turn.at(3.14159265358979323846 / 0.5).y, 2.0 * 1.0 / 0.5, 1e-9);
  // Square loop of side 2 at 1 m/s: after 5 s, 1 m into the third side.
  const Vessel loop(VesselSpec::waypoint_loop({{0, 0}, {2, 0}, {2, 2}, {0, 2}}, 1.0, 0.5));
  const VesselState c = loop.at(5.0);
  EXPECT_NEAR(c.x, 1.0, 1e-12);
  EXPECT_NEAR(c.y, 2.0, 1e-12);
  EXPECT_NEAR(c.vx, -1.0, 1e-12);
  EXPECT_NEAR(loop.at(13.0).x, 1.0, 1e-9);  // loops (period 8 s)
  EXPECT_THROW(VesselSpec::line(0, 0, 0, 1, -1.0), std::invalid_argument);
  EXPECT_THROW(VesselSpec::waypoint_loop({{0, 0}}, 1.0, 1.0), std::invalid_argument);
}

// ---------------------------------------------------------------------------------
// Heightfield mapping (ODE heightfields are Y-up and mirror rows)

TEST(Heightfield, RayTestMatchesTheTerrainGrid) {
  // Distinct slopes in x and y so that a mirrored or transposed mapping shows.
  const int ny = 30, nx = 40;
  const double res = 0.5, x0 = -3.0, y0 = 7.0;
  GridD e(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) e(iy, ix) = 0.05 * ix - 0.2 * iy + 0.3 * std::sin(0.7 * ix) * std::cos(0.4 * iy);
  auto t = std::make_shared<const Terrain>(e, res, x0, y0);
  auto model = TerrainModel::get(t);
  OdeDynamics ode(model, RobotParams(), 0.01);
  const GridGeometry& g = t->geometry();
  // Border samples lie exactly on the heightfield's edge, where a ray may miss: probe
  // 1e-7 m inside (the height moves by < 1e-6 there).
  auto inside = [](int i, int n) { return i == 0 ? 1e-7 : (i == n - 1 ? -1e-7 : 0.0); };
  for (int iy : {0, 1, 7, 28, 29})
    for (int ix : {0, 3, 20, 39}) {
      const double h = ode.ray_height(g.cx(ix) + inside(ix, nx), g.cy(iy) + inside(iy, ny));
      EXPECT_NEAR(h, e(iy, ix), 1e-6) << "cell (" << iy << ", " << ix << ")";
    }
  // Between samples the planar model's surface is ODE's triangulation.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ux(g.cx(0), g.cx(nx - 1)), uy(g.cy(0), g.cy(ny - 1));
  for (int k = 0; k < 200; ++k) {
    const double x = ux(rng), y = uy(rng);
    EXPECT_NEAR(ode.ray_height(x, y), model->elevation(x, y), 1e-9) << x << ", " << y;
  }
  EXPECT_TRUE(std::isnan(ode.ray_height(x0 - 5.0, y0 + 1.0)));
}

TEST(TerrainModel, SharedPerTerrainAndObstacleDistance) {
  GridU8 obs = GridU8::Zero(20, 20);
  obs(10, 10) = 1;
  auto t = std::make_shared<const Terrain>(GridD::Zero(20, 20), 0.5, 0.0, 0.0, 0.0, GridU8(), obs);
  auto a = TerrainModel::get(t), b = TerrainModel::get(t);
  EXPECT_EQ(a.get(), b.get());
  const GridGeometry& g = t->geometry();
  EXPECT_NEAR(a->obstacle_distance(g.cx(13), g.cy(14)), 0.5 * 5.0, 1e-6);  // 3-4-5 cells
  EXPECT_NEAR(a->obstacle_distance(g.cx(10), g.cy(10)), 0.0, 1e-9);
  // Rectangle 1.0 x 0.4 centred 0.7 m left of the cell centre reaches the cell edge only
  // if 0.5 + 0.25 >= 0.7.
  EXPECT_TRUE(a->rectangle_hits_obstacle(g.cx(10) - 0.7, g.cy(10), 0.0, 0.5, 0.2));
  EXPECT_FALSE(a->rectangle_hits_obstacle(g.cx(10) - 0.8, g.cy(10), 0.0, 0.5, 0.2));
  // Turned by 90 degrees the half length lies along y: no contact at 0.7 in x.
  EXPECT_FALSE(a->rectangle_hits_obstacle(g.cx(10) - 0.7, g.cy(10), 1.5707963267948966, 0.5, 0.2));
}

// ---------------------------------------------------------------------------------
// Physics, both backends

TEST(Physics, FloatsAtTheArchimedesDraft) {
  RobotParams p;
  const double draft = p.mass / (p.water_density * p.hull_length * p.hull_width);
  for (const char* be : kBackends) {
    Simulator s(flat(-2.0), p, config(be));
    s.reset(7.5, 7.5, 0.3, Mode::Water);
    const StepInfo info = run(s, 0.0, 0.0, 60);  // 3 s to settle
    const BodyState b = s.state().body;
    EXPECT_NEAR(b.z, 0.0 - draft + p.cg_height, 1e-3) << be;
    EXPECT_FALSE(info.ground_contact) << be;
    EXPECT_NEAR(info.immersion, 1.0, 1e-3) << be;
    EXPECT_NEAR(b.roll, 0.0, 1e-3) << be;
    EXPECT_NEAR(b.pitch, 0.0, 1e-3) << be;
  }
}

TEST(Physics, DrivesOnFlatLandAtTheCommandedSpeedAndTurnRate) {
  RobotParams p;
  for (const char* be : kBackends) {
    Simulator s(flat(0.5), p, config(be));
    s.reset(7.5, 7.5, 0.0, Mode::Land);
    run(s, 0.6, 0.0, 40);
    EXPECT_NEAR(s.state().body.u, 0.6 * p.track_speed_max, 0.02 * 0.9) << be;
    EXPECT_NEAR(s.state().body.r, 0.0, 1e-3) << be;
    s.reset(7.5, 7.5, 0.0, Mode::Land);
    run(s, 0.3, 0.5, 40);
    EXPECT_NEAR(s.state().body.u, 0.3 * p.track_speed_max, 0.02 * 0.45) << be;
    EXPECT_NEAR(s.state().body.r, 0.5 * p.turn_rate_max, 0.03 * 1.0) << be;
  }
}

TEST(Physics, BackendsAgreeOnSteadySpeedAndTurnRate) {
  struct Case {
    double z;
    Mode mode;
    double v, w;
    int steps;
  };
  const Case cases[] = {
      {0.5, Mode::Land, 1.0, 0.0, 40},     // land straight
      {0.5, Mode::Land, 0.4, 0.6, 40},     // land turn
      {0.5, Mode::Land, 0.0, 1.0, 40},     // land spin
      {-2.0, Mode::Water, 1.0, 0.0, 300},  // water straight (15 s)
      {-2.0, Mode::Water, 0.0, 1.0, 300},  // water spin
      {-2.0, Mode::Water, 1.0, 0.5, 300},  // water turn
  };
  for (const Case& c : cases) {
    double u[2], r[2];
    for (int k = 0; k < 2; ++k) {
      Simulator s(flat(c.z), RobotParams(), config(kBackends[k]));
      s.reset(7.5, 7.5, 0.0, c.mode);
      run(s, c.v, c.w, c.steps);
      u[k] = s.state().body.u;
      r[k] = s.state().body.r;
    }
    const std::string what = std::string(mode_name(c.mode)) + " v=" + std::to_string(c.v) + " w=" + std::to_string(c.w);
    if (std::fabs(u[0]) > 0.05) EXPECT_NEAR(u[1] / u[0], 1.0, 0.10) << what;
    else EXPECT_NEAR(u[1], u[0], 0.01) << what;
    if (std::fabs(r[0]) > 0.05) EXPECT_NEAR(r[1] / r[0], 1.0, 0.10) << what;
    else EXPECT_NEAR(r[1], r[0], 0.01) << what;
  }
}

TEST(Physics, SwimSpeedIsTheThrustDampingEquilibrium) {
  // Steady surge in water mode at full belt speed V: the paddle law of both tracks,
  // 2 k [(V - u)^2 - s (V + u)^2] (k = 1/2 rho C_D A_p N_p), balances the damping
  // X_u u + X_uu u^2. Solved here by bisection from the raw parameters.
  RobotParams p;
  const double k = 0.5 * p.water_density * p.paddle_drag_coef * p.track_width * p.paddle_height *
                   std::floor(p.track_contact_length / p.paddle_pitch + 1e-9);
  const double V = p.track_speed_max, s = p.shroud_factor;
  auto net = [&](double u) {
    return 2 * k * ((V - u) * (V - u) - s * (V + u) * (V + u)) - p.damping_x * u - p.damping_xx * u * u;
  };
  double lo = 0.0, hi = V;
  for (int i = 0; i < 100; ++i) (net(0.5 * (lo + hi)) > 0 ? lo : hi) = 0.5 * (lo + hi);
  for (const char* be : kBackends) {
    Simulator sim(flat(-2.0), p, config(be));
    sim.reset(7.5, 7.5, 0.0, Mode::Water);
    run(sim, 1.0, 0.0, 400);
    EXPECT_NEAR(sim.state().body.u, lo, 0.01 * lo) << be;
  }
}

TEST(Physics, ClimbsSandBelowTheTractionLimitAndStallsAbove) {
  const Material& sand = material_table()[static_cast<int>(MaterialId::Sand)];
  const double limit = std::atan(sand.friction - sand.rolling_resistance) / kDeg;  // ~23.3 deg
  for (const char* be : kBackends) {
    for (double deg : {limit - 8.0, limit + 5.0}) {
      Simulator s(ramp(deg, static_cast<int>(MaterialId::Sand), 0.0, 0.5), RobotParams(), config(be));
      s.reset(3.0, 6.0, 0.0, Mode::Land);
      const double x0 = s.state().body.x;
      run(s, 1.0, 0.0, 100);  // 5 s at full command
      const double dx = s.state().body.x - x0;
      if (deg < limit) {
        // Climbs at the full belt speed (horizontal progress ~ 1.5 m/s cos(theta) after
        // the 1 s ramp-up): at least 80 % of it.
        EXPECT_GT(dx, 0.8 * 1.5 * std::cos(deg * kDeg) * 4.5) << be << " " << deg;
      } else {
        EXPECT_LT(dx, 0.1) << be << " " << deg;  // stalls or slides back
      }
    }
  }
}

namespace {
// Water 0.6 m deep for x < 8 m, then a sand beach rising at `deg`.
std::shared_ptr<const Terrain> beach(double deg) {
  const int ny = 60, nx = 240;
  const double res = 0.1;
  GridD e(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) e(iy, ix) = std::min(1.0, -0.6 + std::tan(deg * kDeg) * std::max(0.0, (ix + 0.5) * res - 8.0));
  return std::make_shared<const Terrain>(e, res, 0.0, 0.0, 0.0, GridU8::Constant(ny, nx, 0));
}
}  // namespace

TEST(Events, GroundsInTheShallowsInWaterAndLandModeButClimbsOutInTransitionMode) {
  // Water mode: traction 0.5 mu = 0.275 < tan(12 deg) + f_r = 0.33, so the tracks cannot
  // climb the beach and the paddles lose immersion: stuck in the shallows. Land mode: the
  // submerged sand is wet soil, 0.5 mu as well. Transition mode: 0.85 x 1.17 (the fin
  // gain on sand) mu - f_r = 0.43 > tan(12 deg): out of the water.
  const double deg = 12.0;
  for (const char* be : kBackends) {
    for (Mode stuck : {Mode::Water, Mode::Land}) {
      Simulator s(beach(deg), RobotParams(), config(be));
      s.reset(6.0, 3.0, 0.0, stuck);
      int grounded_at = -1;
      for (int i = 0; i < 600 && grounded_at < 0; ++i)
        if (s.step(1.0, 0.0).grounding) grounded_at = i;
      ASSERT_GE(grounded_at, 0) << be << " " << mode_name(stuck);
      const StepInfo& info = s.last_info();
      EXPECT_TRUE(info.wet && info.ground_contact) << be;
      EXPECT_LT(std::hypot(s.state().body.vx, s.state().body.vy), 0.05) << be;
      EXPECT_GE(s.state().grounded_time, 2.0 - 1e-9) << be;
    }
    Simulator l(beach(deg), RobotParams(), config(be));
    l.reset(6.0, 3.0, 0.0, Mode::Transition);
    bool grounded = false;
    for (int i = 0; i < 500; ++i) grounded = grounded || l.step(1.0, 0.0).grounding;
    EXPECT_FALSE(grounded) << be;
    EXPECT_FALSE(l.last_info().wet) << be;
    EXPECT_GT(l.state().body.z, 0.5) << be;
  }
}

TEST(Events, CollisionWithAnObstacleCell) {
  GridU8 obs = GridU8::Zero(80, 80);
  obs.block(30, 50, 4, 3).setOnes();  // x 12.5..13.25, y 7.5..8.5
  auto t = std::make_shared<const Terrain>(GridD::Constant(80, 80, 0.5), 0.25, 0.0, 0.0, 0.0,
                                           GridU8::Constant(80, 80, 3), obs);
  const double edge = 12.5 - 0.5 * RobotParams().hull_length;  // robot centre at contact
  for (const char* be : kBackends) {
    Simulator s(t, RobotParams(), config(be));
    s.reset(9.0, 8.0, 0.0, Mode::Land);
    int hit = -1;
    double x_hit = 0.0;
    for (int i = 0; i < 100 && hit < 0; ++i)
      if (s.step(0.6, 0.0).collision) {
        hit = i;
        x_hit = s.state().body.x;
      }
    ASSERT_GE(hit, 0) << be;
    EXPECT_NEAR(x_hit, edge, 0.06) << be;  // within one step of travel (0.045 m) + contact
    // Passing beside it (robot centre 0.6 m off the cell row) does not collide.
    s.reset(9.0, 8.5 + 0.21 + 0.1, 0.0, Mode::Land);
    bool any = false;
    for (int i = 0; i < 100; ++i) any = any || s.step(0.6, 0.0).collision;
    EXPECT_FALSE(any) << be;
  }
}

TEST(Events, CollisionWithAVessel) {
  const double radius = 0.6, half_l = 0.5 * RobotParams().hull_length;
  for (const char* be : kBackends) {
    Simulator s(flat(-2.0, 80), RobotParams(), config(be));
    s.set_vessels({VesselSpec::line(15.0, 10.0, 3.14159265358979323846, 1.0, radius)});
    s.reset(10.0, 10.0, 0.0, Mode::Water);
    int hit = -1;
    for (int i = 0; i < 200 && hit < 0; ++i)
      if (s.step(0.0, 0.0).collision) hit = i;
    ASSERT_GE(hit, 0) << be;
    // The vessel closes at 1 m/s from 5 m: contact when the gap 5 - radius - L/2 is gone.
    const double t_contact = 5.0 - radius - half_l;
    EXPECT_NEAR((hit + 1) * 0.05, t_contact, 0.06) << be;
    ASSERT_EQ(s.vessel_states().size(), 1u);
    EXPECT_NEAR(s.vessel_states()[0].x, 15.0 - (hit + 1) * 0.05, 1e-9) << be;
  }
}

TEST(Events, RolloverOnATooSteepSideSlopeOde) {
  for (double deg : {25.0, 50.0}) {
    // Level for y < 4 m, then a side slope rising in y; the robot drives along x across it.
    Simulator s(ramp(deg, static_cast<int>(MaterialId::Asphalt), 4.0, 0.5, true), RobotParams(), config("ode"));
    s.reset(3.0, 6.0, 0.0, Mode::Land);
    bool rolled = false;
    double max_roll = 0.0;
    for (int i = 0; i < 40; ++i) {
      rolled = rolled || s.step(0.3, 0.0).rollover;
      max_roll = std::max(max_roll, std::fabs(s.state().body.roll));
    }
    if (deg > 40.0) {
      EXPECT_TRUE(rolled) << deg;
      EXPECT_GT(max_roll, 40.0 * kDeg);
    } else {
      EXPECT_FALSE(rolled) << deg;
      EXPECT_NEAR(max_roll, deg * kDeg, 2.0 * kDeg);
    }
  }
}

TEST(Physics, CurrentDriftsAFloatingRobotAtTheCurrentSpeed) {
  const double speed = 0.8, dir = 0.5;
  for (const char* be : kBackends) {
    SimConfig c = config(be);
    c.current_speed = speed;
    c.current_direction = dir;
    Simulator s(flat(-2.0, 120, 0.5), RobotParams(), c);
    s.reset(20.0, 20.0, 0.0, Mode::Water);
    run(s, 0.0, 0.0, 400);  // 20 s
    const BodyState b = s.state().body;
    EXPECT_NEAR(b.vx, speed * std::cos(dir), 0.03 * speed) << be;
    EXPECT_NEAR(b.vy, speed * std::sin(dir), 0.03 * speed) << be;
  }
}

TEST(Modes, SwitchTakesTheReconfigurationTimeAndCostsItsEnergy) {
  RobotParams p;
  for (const char* be : kBackends) {
    Simulator s(flat(0.5), p, config(be));
    s.reset(7.5, 7.5, 0.0, Mode::Land);
    const int steps = static_cast<int>(std::lround(p.reconfig_time / 0.05));  // 30
    StepInfo info = s.step(0.0, 0.0, static_cast<int>(Mode::Water));
    EXPECT_TRUE(info.switched);
    EXPECT_DOUBLE_EQ(info.energy, p.reconfig_energy) << be;  // standing still: no track power
    // Requested at the start of step 1: still land after 29 steps (1.45 s) ...
    for (int i = 1; i < steps - 1; ++i) {
      info = s.step(0.0, 0.0);
      EXPECT_EQ(s.state().mode.mode, Mode::Land);
      EXPECT_FALSE(info.mode_changed);
    }
    EXPECT_NEAR(s.state().mode.reconfig_remaining, 0.05, 1e-9);
    // ... water at the end of step 30, 1.5 s after the request.
    info = s.step(0.0, 0.0);
    EXPECT_TRUE(info.mode_changed) << be;
    EXPECT_EQ(s.state().mode.mode, Mode::Water);
    EXPECT_NEAR(s.state().time, p.reconfig_time, 1e-9);
    EXPECT_DOUBLE_EQ(s.state().energy, p.reconfig_energy) << be;
    EXPECT_EQ(s.state().mode.switch_count, 1);
  }
}

TEST(Modes, ReducedThrustWhileReconfiguring) {
  // Afloat, the paddle thrust during a reconfiguration is reconfig_thrust of the old
  // mode's: the robot accelerates less over the same second.
  RobotParams p;
  Simulator a(flat(-2.0), p, config("planar")), b(flat(-2.0), p, config("planar"));
  a.reset(7.5, 7.5, 0.0, Mode::Water);
  b.reset(7.5, 7.5, 0.0, Mode::Water);
  run(a, 1.0, 0.0, 20);
  b.step(1.0, 0.0, static_cast<int>(Mode::Land));
  run(b, 1.0, 0.0, 19);
  EXPECT_LT(b.state().body.u, 0.6 * a.state().body.u);
  EXPECT_GT(b.state().body.u, 0.0);
}

TEST(Events, GoalReachedWithinTheTolerance) {
  for (const char* be : kBackends) {
    Simulator s(flat(0.5), RobotParams(), config(be));
    s.set_goal(10.0, 7.5);
    s.reset(7.5, 7.5, 0.0, Mode::Land);
    int reached = -1;
    for (int i = 0; i < 100 && reached < 0; ++i)
      if (s.step(0.5, 0.0).goal_reached) reached = i;
    ASSERT_GE(reached, 0);
    EXPECT_LE(s.last_info().goal_distance, s.config().goal_tolerance);
    EXPECT_GT(2.5 - s.state().body.x + 7.5, 0.5 - 0.04);  // just inside 0.5 m
  }
}

// ---------------------------------------------------------------------------------
// Determinism, batch, bad input

namespace {
std::shared_ptr<const Terrain> coast() {
  const int n = 120;
  GridD e(n, n);
  GridU8 m(n, n), o = GridU8::Zero(n, n);
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix) {
      e(iy, ix) = -0.8 + 0.025 * ix + 0.1 * std::sin(0.3 * iy) * std::cos(0.2 * ix);
      m(iy, ix) = static_cast<std::uint8_t>((ix / 10 + iy / 15) % 8);
    }
  o.block(60, 80, 3, 3).setOnes();
  return std::make_shared<const Terrain>(e, 0.25, 0.0, 0.0, 0.0, m, o);
}

std::vector<double> rollout(Simulator& s, std::uint64_t seed, int steps) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.2, 1.2);
  std::uniform_int_distribution<int> md(-1, 2);
  std::vector<double> out(static_cast<size_t>(steps) * kRecordSize);
  for (int i = 0; i < steps; ++i) {
    const double a = u(rng), b = u(rng);
    const int m = i % 7 == 0 ? md(rng) : -1;
    s.step_into(a, b, m, &out[static_cast<size_t>(i) * kRecordSize]);
  }
  return out;
}
}  // namespace

TEST(Determinism, SameSeedAndActionsGiveBitwiseEqualTrajectories) {
  auto t = coast();
  for (const char* be : kBackends) {
    Simulator a(t, RobotParams(), config(be)), b(t, RobotParams(), config(be));
    a.set_vessels({VesselSpec::turn(12.0, 14.0, 0.0, 0.8, 0.2, 0.7)});
    b.set_vessels({VesselSpec::turn(12.0, 14.0, 0.0, 0.8, 0.2, 0.7)});
    a.reset(8.0, 15.0, 0.4, Mode::Water, 11);
    b.reset(8.0, 15.0, 0.4, Mode::Water, 11);
    const auto ra = rollout(a, 5, 200), rb = rollout(b, 5, 200);
    EXPECT_EQ(0, std::memcmp(ra.data(), rb.data(), ra.size() * sizeof(double))) << be;
    // And after a reset, the same simulator repeats itself.
    a.reset(8.0, 15.0, 0.4, Mode::Water, 11);
    const auto rc = rollout(a, 5, 200);
    EXPECT_EQ(0, std::memcmp(ra.data(), rc.data(), ra.size() * sizeof(double))) << be;
  }
}

TEST(Batch, EqualsIndependentSimulatorsBitwise) {
  auto t = coast();
  const int n = 8, steps = 120;
  for (const char* be : kBackends) {
    BatchSimulator batch(t, n, RobotParams(), config(be), 2);
    std::vector<double> poses(3 * n);
    std::vector<int> modes(n);
    std::vector<std::uint64_t> seeds(n);
    for (int i = 0; i < n; ++i) {
      poses[3 * i] = 5.0 + 2.5 * i;
      poses[3 * i + 1] = 10.0 + 1.5 * i;
      poses[3 * i + 2] = 0.3 * i;
      modes[i] = i % 3;
      seeds[i] = 100 + i;
    }
    batch.reset(poses.data(), modes.data(), seeds.data());
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<double> actions(static_cast<size_t>(steps) * 2 * n);
    for (double& a : actions) a = u(rng);
    std::vector<double> rec(static_cast<size_t>(steps) * n * kRecordSize);
    for (int k = 0; k < steps; ++k)
      batch.step(&actions[static_cast<size_t>(k) * 2 * n], nullptr, &rec[static_cast<size_t>(k) * n * kRecordSize]);
    for (int i = 0; i < n; ++i) {
      Simulator s(t, RobotParams(), config(be));
      s.reset(poses[3 * i], poses[3 * i + 1], poses[3 * i + 2], static_cast<Mode>(modes[i]), seeds[i]);
      for (int k = 0; k < steps; ++k) {
        double r[kRecordSize];
        const double* a = &actions[static_cast<size_t>(k) * 2 * n + 2 * i];
        s.step_into(a[0], a[1], -1, r);
        ASSERT_EQ(0, std::memcmp(r, &rec[(static_cast<size_t>(k) * n + i) * kRecordSize], sizeof(r)))
            << be << " sim " << i << " step " << k;
      }
    }
  }
}

TEST(BadInput, ErrorsNameTheArgument) {
  auto t = flat(0.0, 20);
  SimConfig c;
  c.backend = "bullet";
  try {
    Simulator s(t, RobotParams(), c);
    FAIL() << "unknown backend accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("backend"), std::string::npos);
  }
  c = SimConfig();
  c.physics_dt = 0.03;  // does not divide 0.05
  EXPECT_THROW(Simulator(t, RobotParams(), c), std::invalid_argument);
  Simulator s(t, RobotParams(), config("planar"));
  EXPECT_THROW(s.step(std::nan(""), 0.0), std::invalid_argument);
  EXPECT_THROW(s.step(0.0, 0.0, 3), std::invalid_argument);
  EXPECT_THROW(s.reset(std::nan(""), 0.0, 0.0), std::invalid_argument);
  EXPECT_NO_THROW(s.step(5.0, -5.0));  // clipped
  EXPECT_DOUBLE_EQ(s.state().v_ref, RobotParams().accel_max * 0.05);
  BatchSimulator b(t, 2, RobotParams(), config("planar"), 2);
  double actions[4] = {0.0, 0.0, INFINITY, 0.0};
  double out[2 * kRecordSize];
  EXPECT_THROW(b.step(actions, nullptr, out), std::invalid_argument);
  EXPECT_THROW(b.at(2), std::out_of_range);
}

// ---------------------------------------------------------------------------------
// Canonical patches: each mode wins in its own domain (DESIGN.md "Domains and modes";
// docs/architecture.md, "Commands and modes", the canonical-patch table).

namespace {
// A shore along x: the bed at -0.6 m for x < 8 m, then rising at `deg` to `top`; `lower`
// below the swash height 0.25 m (the generator's wet band), `upper` above it.
std::shared_ptr<const Terrain> shore(double deg, MaterialId lower, MaterialId upper, double top, double res, int nx) {
  const int ny = 40;
  GridD e(ny, nx);
  GridU8 m(ny, nx);
  for (int iy = 0; iy < ny; ++iy)
    for (int ix = 0; ix < nx; ++ix) {
      const double z = std::min(top, -0.6 + std::tan(deg * kDeg) * std::max(0.0, (ix + 0.5) * res - 8.0));
      e(iy, ix) = z;
      m(iy, ix) = static_cast<std::uint8_t>(z < 0.25 ? lower : upper);
    }
  return std::make_shared<const Terrain>(e, res, 0.0, 0.0, 0.0, m);
}

struct PatchRun {
  double dx = 0.0;        // progress along +x (m)
  double z = 0.0;         // final height of the centre of mass (m)
  double speed = 0.0;     // final horizontal speed (m/s)
  double energy = 0.0;    // track energy (J)
  bool grounded = false;  // a grounding event occurred
};

// Full forward command for n control steps in a fixed mode (no switching).
PatchRun drive_patch(std::shared_ptr<const Terrain> t, const char* be, Mode mode, double x0, double y0, int n) {
  Simulator s(std::move(t), RobotParams(), config(be));
  s.reset(x0, y0, 0.0, mode);
  PatchRun r;
  for (int i = 0; i < n; ++i) r.grounded = s.step(1.0, 0.0).grounding || r.grounded;
  const SimState st = s.state();
  r.dx = st.body.x - x0;
  r.z = st.body.z;
  r.speed = std::hypot(st.body.vx, st.body.vy);
  r.energy = st.energy;
  return r;
}

// First-principles traction limits: tan(theta_max) = mu eta - f_r with the mode's mu
// multiplier eta written out from the documented preset (architecture.md): water 0.5 on
// every ground; transition 0.85 x the Reece fin gain (1.17 sand, 1.48 mud), land 1.0, x 0.5
// on wet soil.
double limit_deg(double mu, double eta, double fr) { return std::atan(std::max(0.0, mu * eta - fr)) / kDeg; }
}  // namespace

TEST(CanonicalPatches, WaterModeSwimsFastest) {
  for (const char* be : kBackends) {
    double dx[3];
    for (int k = 0; k < 3; ++k) dx[k] = drive_patch(flat(-2.0, 100), be, static_cast<Mode>(k), 3.0, 7.5, 600).dx;  // 30 s
    // Swim speeds are the thrust/damping equilibria (water 0.46, transition 0.32, land
    // 0.31 m/s): water clearly first, transition (fins out, 1.0 m/s belts, 1.5 gear)
    // ahead of land (fins folded, 0.35 of the thrust).
    EXPECT_GT(dx[0], 1.25 * dx[1]) << be;
    EXPECT_GT(dx[1], 1.03 * dx[2]) << be;
  }
}

TEST(CanonicalPatches, TransitionModeClimbsTheWetSandForeshore) {
  const Material& ws = material_table()[static_cast<int>(MaterialId::WetSand)];
  // Water and land: 0.5 mu on wet sand -> 13.8 deg; transition 0.85 x 1.17 -> 29.5 deg.
  ASSERT_LT(limit_deg(ws.friction, 0.5, ws.rolling_resistance), 15.0);
  ASSERT_GT(limit_deg(ws.friction, 0.85 * 1.17, ws.rolling_resistance), 25.0);
  for (const char* be : kBackends) {
    for (double deg : {15.0, 20.0}) {
      auto t = shore(deg, MaterialId::WetSand, MaterialId::Sand, 1.0, 0.1, 300);
      // 25 s from afloat 2 m off the toe of the foreshore.
      const PatchRun tr = drive_patch(t, be, Mode::Transition, 6.0, 2.0, 500);
      EXPECT_GT(tr.z, 0.9) << be << " " << deg;  // on the berm (top 1.0 m)
      for (Mode m : {Mode::Water, Mode::Land}) {
        const PatchRun o = drive_patch(t, be, m, 6.0, 2.0, 500);
        EXPECT_LT(o.z, 0.25 + 0.09) << be << " " << deg << " " << mode_name(m);  // still on the wet sand
        EXPECT_LT(o.speed, 0.05) << be << " " << deg << " " << mode_name(m);    // stalled
        EXPECT_LT(o.dx, 0.5 * tr.dx) << be << " " << deg << " " << mode_name(m);
      }
    }
  }
}

TEST(CanonicalPatches, TransitionModeClimbsTheMudBankOutOfTheWater) {
  const Material& mud = material_table()[static_cast<int>(MaterialId::Mud)];
  // Under water the mud is wet soil: land 0.5 mu and water 0.5 mu fall below f_r (no
  // traction margin at all); transition 0.85 x 1.48 climbs 7.7 deg.
  ASSERT_EQ(limit_deg(mud.friction, 0.5, mud.rolling_resistance), 0.0);
  ASSERT_GT(limit_deg(mud.friction, 0.85 * 1.48, mud.rolling_resistance), 6.0);
  for (const char* be : kBackends) {
    // A 3 deg mud bank from 0.6 m deep to 0.4 m above the water (the generator's river
    // and lagoon banks, mud up to the top); 50 s from afloat.
    auto t = shore(3.0, MaterialId::Mud, MaterialId::Mud, 0.4, 0.2, 250);
    const PatchRun tr = drive_patch(t, be, Mode::Transition, 6.0, 4.0, 1000);
    EXPECT_GT(tr.z, 0.4) << be;  // over the top of the bank
    EXPECT_FALSE(tr.grounded) << be;
    for (Mode m : {Mode::Water, Mode::Land}) {
      const PatchRun o = drive_patch(t, be, m, 6.0, 4.0, 1000);
      EXPECT_TRUE(o.grounded) << be << " " << mode_name(m);  // stuck in the shallows
      EXPECT_LT(o.z, 0.1) << be << " " << mode_name(m);
      // They swim up the shallows to where the hull grounds (depth ~ the draft, ~10 m up
      // the bank) and stop; transition mode goes on over the 7.6 m of dry bank.
      EXPECT_GT(tr.dx, o.dx + 5.0) << be << " " << mode_name(m);
    }
  }
}

TEST(CanonicalPatches, LandModeIsFastestOnDryGrassAndClimbsItBest) {
  const Material& grass = material_table()[static_cast<int>(MaterialId::Grass)];
  // Grass is firm ground (no fin gain): land 1.0 mu -> 21.3 deg, transition 0.85 -> 17.9,
  // water 0.5 -> 9.4.
  ASSERT_LT(limit_deg(grass.friction, 0.5, grass.rolling_resistance), 12.0);
  ASSERT_GT(limit_deg(grass.friction, 0.85, grass.rolling_resistance), 12.0);
  for (const char* be : kBackends) {
    // Flat dry grass, 10 s: land at its 1.5 m/s belt cap; transition's climbing gear caps
    // it at 1.0 m/s; water mode's belts run at 1.5 m/s too (a tie on the flat).
    PatchRun f[3];
    for (int k = 0; k < 3; ++k) f[k] = drive_patch(flat(0.5, 80), be, static_cast<Mode>(k), 3.0, 10.0, 200);
    EXPECT_NEAR(f[2].speed, 1.5, 0.03) << be;
    EXPECT_GT(f[2].dx, 1.3 * f[1].dx) << be;
    EXPECT_GE(f[2].dx, 0.99 * f[0].dx) << be;
    // A 12 deg dry grass slope, 10 s: land fastest, transition slower, water stalls.
    auto t = ramp(12.0, static_cast<int>(MaterialId::Grass), 4.0, 0.5, false, 40, 300);
    PatchRun r[3];
    for (int k = 0; k < 3; ++k) r[k] = drive_patch(t, be, static_cast<Mode>(k), 3.0, 2.0, 200);
    EXPECT_GT(r[2].dx, 1.3 * r[1].dx) << be;
    EXPECT_GT(r[1].dx, 2.0 * r[0].dx) << be;
    EXPECT_LT(r[0].speed, 0.05) << be;
  }
}
