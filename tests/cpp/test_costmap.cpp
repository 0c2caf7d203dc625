// Unit tests for cdhssrl/costmap.hpp: layer laws, lethal rules and local updates.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "cdhssrl/costmap.hpp"
#include "cdhssrl/robot.hpp"

using namespace cdhssrl;

namespace {
Terrain flat_land(int n, double res, double z = 1.0, MaterialId mat = MaterialId::Asphalt) {
  return Terrain(GridD::Constant(n, n, z), res, 0, 0, 0.0,
                 GridU8::Constant(n, n, static_cast<std::uint8_t>(mat)));
}
}  // namespace

TEST(CostMap, FlatAsphaltIsFree) {
  CostMap cm(flat_land(10, 0.5));
  EXPECT_EQ(cm.lethal().cast<int>().sum(), 0);
  // asphalt: mu - f_r = 0.82 = traction_ref -> F = 0; no slope, no water, no obstacle.
  EXPECT_NEAR(cm.fused().maxCoeff(), 0.0, 1e-12);
}

TEST(CostMap, FrictionLayerLaw) {
  CostMap cm(flat_land(6, 0.5, 1.0, MaterialId::Mud));
  const Material& mud = material_table()[int(MaterialId::Mud)];
  const double expect = 1.0 - (mud.friction - mud.rolling_resistance) / 0.82;
  EXPECT_NEAR(cm.friction_cost()(3, 3), expect, 1e-12);
  EXPECT_NEAR(cm.fused()(3, 3), 0.15 * expect, 1e-12);
}

TEST(CostMap, DepthRiskLaw) {
  // Water depths 0.1 (shallows), 0.25 (float depth), 1.25 (deep) on separate columns.
  GridD e(3, 3);
  for (int iy = 0; iy < 3; ++iy) {
    e(iy, 0) = -0.1;
    e(iy, 1) = -0.25;
    e(iy, 2) = -1.25;
  }
  CostMapParams p;
  p.float_depth = 0.25;
  CostMap cm(Terrain(e, 100.0), p);  // huge cells: slope ~0
  const double t = 0.1 / 0.25;
  EXPECT_NEAR(cm.depth_risk()(1, 0), t * t * (3 - 2 * t), 1e-12);
  EXPECT_NEAR(cm.depth_risk()(1, 1), 1.0, 1e-12);
  EXPECT_NEAR(cm.depth_risk()(1, 2), std::exp(-1.0), 1e-12);
  // Floating cells ignore friction and slope.
  EXPECT_EQ(cm.friction_cost()(1, 2), 0.0);
  EXPECT_EQ(cm.slope_cost()(1, 2), 0.0);
  EXPECT_EQ(cm.domain()(1, 2), uint8_t(Domain::Water));
}

TEST(CostMap, SlopeLethalAboveTractionLimit) {
  // Ramp on sand; sand's theta_max = atan(0.55 - 0.12) ~ 23.3 deg.
  const Material& sand = material_table()[int(MaterialId::Sand)];
  const double tmax = sand.max_slope();
  for (double deg : {10.0, 20.0, 23.0, 24.0, 30.0}) {
    const double g = std::tan(deg * M_PI / 180.0);
    GridD e(5, 5);
    for (int iy = 0; iy < 5; ++iy)
      for (int ix = 0; ix < 5; ++ix) e(iy, ix) = 5.0 + g * ix;
    CostMap cm(Terrain(e, 1.0, 0, 0, 0.0, GridU8::Constant(5, 5, uint8_t(MaterialId::Sand))));
    const double theta = deg * M_PI / 180.0;
    if (theta >= tmax) {
      EXPECT_EQ(cm.lethal()(2, 2), 1) << deg;
      EXPECT_EQ(cm.lethal_reasons()(2, 2) & kLethalSlope, kLethalSlope) << deg;
    } else {
      EXPECT_EQ(cm.lethal()(2, 2), 0) << deg;
      EXPECT_NEAR(cm.slope_cost()(2, 2), (theta / tmax) * (theta / tmax), 1e-9) << deg;
    }
  }
}

TEST(CostMap, ClimbableSlopeIsTheBestModes) {
  // A 3 deg mud bank is beyond the reference track's limit atan(0.25 - 0.18) = 4.0 deg
  // only by a hair; the climbing mode (transition: 0.85 x fin gain 1.48 on mud) climbs
  // atan(0.25 x 1.258 - 0.18) = 7.7 deg, so 6 deg mud is passable and 9 deg lethal. With
  // transition's old configuration (0.85, no fin gain) the best mode on mud is land (4.0):
  // the 6 deg slope becomes lethal. On wet sand (saturated) land keeps only 0.5 mu, so the
  // best mode is transition: atan(0.65 x 0.9945 - 0.08) = 29.5 deg.
  auto slope_map = [](double deg, MaterialId mat, const CostMapParams& p) {
    const double g = std::tan(deg * M_PI / 180.0);
    GridD e(5, 5);
    for (int iy = 0; iy < 5; ++iy)
      for (int ix = 0; ix < 5; ++ix) e(iy, ix) = 5.0 + g * ix;
    return CostMap(Terrain(e, 1.0, 0, 0, 0.0, GridU8::Constant(5, 5, uint8_t(mat))), p);
  };
  const double mud_tmax = std::atan(0.25 * 0.85 * 1.48 - 0.18);
  const double ws_tmax = std::atan(0.65 * 0.85 * 1.17 - 0.08);
  const CostMapParams p;
  EXPECT_NEAR(climbable_slope(material_table()[int(MaterialId::Mud)], -1.0, p.modes), mud_tmax, 1e-12);
  EXPECT_NEAR(climbable_slope(material_table()[int(MaterialId::WetSand)], -1.0, p.modes), ws_tmax, 1e-12);
  EXPECT_EQ(slope_map(6.0, MaterialId::Mud, p).lethal()(2, 2), 0);
  EXPECT_NEAR(slope_map(6.0, MaterialId::Mud, p).slope_cost()(2, 2), std::pow(6.0 * M_PI / 180.0 / mud_tmax, 2), 1e-9);
  EXPECT_EQ(slope_map(9.0, MaterialId::Mud, p).lethal()(2, 2), 1);
  EXPECT_EQ(slope_map(29.0, MaterialId::WetSand, p).lethal()(2, 2), 0);
  EXPECT_EQ(slope_map(30.0, MaterialId::WetSand, p).lethal()(2, 2), 1);
  CostMapParams old = p;
  old.modes[1] = ModeConfig{0.6, 0.85, 1.0, 1.5};  // no fin engagement
  EXPECT_EQ(slope_map(6.0, MaterialId::Mud, old).lethal()(2, 2), 1);
  // A bad mode is named.
  CostMapParams bad = p;
  bad.modes[2].fin_engagement = 2.0;
  EXPECT_THROW(
      {
        try {
          bad.validate();
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("modes[land].fin_engagement"), std::string::npos) << e.what();
          throw;
        }
      },
      std::invalid_argument);
}

TEST(CostMap, ObstacleInflationFollowsNav2Law) {
  const int n = 21;
  const double res = 0.05;
  GridU8 obs = GridU8::Zero(n, n);
  obs(10, 10) = 1;
  Terrain t(GridD::Constant(n, n, 1.0), res, 0, 0, 0.0, GridU8::Constant(n, n, uint8_t(MaterialId::Asphalt)), obs);
  CostMap cm(t);
  const auto& p = cm.params();
  for (int dx = 0; dx <= 10; ++dx) {
    const double d = dx * res;
    const double O = cm.obstacle_cost()(10, 10 + dx);
    if (d <= p.robot_radius) {
      EXPECT_EQ(O, 1.0) << dx;
      EXPECT_EQ(cm.lethal()(10, 10 + dx), 1) << dx;
    } else if (d < p.inflation_radius) {
      EXPECT_NEAR(O, std::exp(-p.cost_scaling_factor * (d - p.robot_radius)), 1e-12) << dx;
      EXPECT_EQ(cm.lethal()(10, 10 + dx), 0) << dx;
    } else {
      EXPECT_EQ(O, 0.0) << dx;
    }
  }
  const GridU8 nav = cm.nav2_costs();
  EXPECT_EQ(nav(10, 10), nav2::kLethal);
  EXPECT_EQ(nav(10, 12), nav2::kInscribed);  // 0.10 m <= robot_radius
  EXPECT_EQ(nav(0, 0), nav2::kFree);
}

TEST(CostMap, RejectsBadParams) {
  CostMapParams p;
  p.alpha = -0.1;
  EXPECT_THROW(CostMap(flat_land(4, 1.0), p), std::invalid_argument);
  p = CostMapParams();
  p.alpha = 0.9;  // sum > 1
  EXPECT_THROW(CostMap(flat_land(4, 1.0), p), std::invalid_argument);
  p = CostMapParams();
  p.inflation_radius = 0.1;  // below inscribed radius
  EXPECT_THROW(CostMap(flat_land(4, 1.0), p), std::invalid_argument);
}

// A local update must give exactly the layers of a fresh build of the updated terrain,
// touch only a bounded window, and report exactly the cells whose cost changed (with and
// without the lethal-slope inflation, whose reach widens the window).
static void check_local_updates(double slope_inflation_radius) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int n = 60;
  GridD e(n, n);
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix)
      e(iy, ix) = 0.6 * std::sin(ix * 0.15) + 0.4 * std::cos(iy * 0.11) + 0.05 * u(rng);
  GridU8 mats(n, n);
  for (int i = 0; i < n * n; ++i) mats.data()[i] = static_cast<std::uint8_t>(rng() % 8);
  CostMapParams params;
  params.slope_inflation_radius = slope_inflation_radius;
  CostMap cm(Terrain(e, 0.2, 0, 0, 0.1, mats), params);
  const int RS = static_cast<int>(std::ceil(slope_inflation_radius / 0.2));
  int slope_lethal = 0;
  for (int step = 0; step < 20; ++step) {
    const GridD G_before = cm.fused();
    const GridU8 L_before = cm.lethal();
    std::vector<int> changed;
    if (step % 2 == 0) {
      std::vector<int> cells;
      const int cy = rng() % n, cx = rng() % n;
      for (int k = 0; k < 6; ++k) cells.push_back(((cy + k) % n) * n + cx);
      changed = cm.set_obstacles(cells, step % 4 == 0 ? 1 : 0);
      EXPECT_LE(cm.last_update_cells(), (6 + 2 * 3) * (1 + 2 * 3));  // bbox + R = ceil(0.55/0.2) = 3
    } else {
      const int y0 = rng() % (n - 10), x0 = rng() % (n - 10);
      changed = cm.set_water_level(y0, y0 + 10, x0, x0 + 10, 0.1 + 0.5 * u(rng));
      EXPECT_LE(cm.last_update_cells(), (10 + 2 * (5 + RS)) * (10 + 2 * (5 + RS)));
    }
    CostMap fresh(cm.terrain(), cm.params());
    EXPECT_TRUE(fresh.fused() == cm.fused()) << "step " << step;
    EXPECT_TRUE(fresh.lethal() == cm.lethal()) << "step " << step;
    EXPECT_TRUE(fresh.domain() == cm.domain()) << "step " << step;
    std::vector<int> expect;
    for (int i = 0; i < n * n; ++i)
      if (G_before.data()[i] != cm.fused().data()[i] || L_before.data()[i] != cm.lethal().data()[i])
        expect.push_back(i);
    std::sort(changed.begin(), changed.end());
    EXPECT_EQ(changed, expect) << "step " << step;
    for (int i = 0; i < n * n; ++i) slope_lethal += (cm.lethal_reasons().data()[i] & kLethalSlope) ? 1 : 0;
  }
  EXPECT_GT(slope_lethal, 0);  // the terrain has lethal slopes for the inflation to act on
}

TEST(CostMap, LocalUpdatesMatchFullRebuild) { check_local_updates(0.0); }

TEST(CostMap, LocalUpdatesMatchFullRebuildWithSlopeInflation) { check_local_updates(0.6); }

// Cells near a lethal slope get Nav2's law from the nearest lethal-slope cell centre (off
// by default); the lethal cells themselves do not change.
TEST(CostMap, SlopeInflationFollowsNav2LawAroundLethalSlopes) {
  const int n = 16;
  const double res = 0.25, deg = 30.0;  // sand climbs 23.3 deg at most
  GridD e(n, n);
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix) e(iy, ix) = 5.0 + (ix < 4 ? std::tan(deg * M_PI / 180.0) * res * ix : std::tan(deg * M_PI / 180.0) * res * 3);
  const Terrain t(e, res, 0, 0, 0.0, GridU8::Constant(n, n, uint8_t(MaterialId::Sand)));
  const CostMap plain(t);
  CostMapParams p;
  p.slope_inflation_radius = 1.0;
  p.slope_scaling_factor = 3.0;
  const CostMap infl(t, p);
  EXPECT_TRUE(plain.lethal() == infl.lethal());
  std::vector<std::pair<int, int>> lethal;
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix)
      if (plain.lethal_reasons()(iy, ix) & kLethalSlope) lethal.emplace_back(iy, ix);
  ASSERT_FALSE(lethal.empty());
  int inflated = 0;
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix) {
      if (plain.lethal()(iy, ix)) continue;
      EXPECT_EQ(plain.obstacle_cost()(iy, ix), 0.0);  // off by default
      double d = 1e9;
      for (const auto& c : lethal) d = std::min(d, res * std::hypot(double(c.first - iy), double(c.second - ix)));
      const double want = d >= p.slope_inflation_radius ? 0.0
                          : d <= p.robot_radius        ? 1.0
                                                       : std::exp(-p.slope_scaling_factor * (d - p.robot_radius));
      EXPECT_NEAR(infl.obstacle_cost()(iy, ix), want, 1e-12) << iy << "," << ix;
      EXPECT_NEAR(infl.fused()(iy, ix), plain.fused()(iy, ix) + p.eta * want, 1e-12) << iy << "," << ix;
      inflated += want > 0.0 ? 1 : 0;
    }
  EXPECT_GT(inflated, n);  // at least a column's worth of cells beside the bank
  p.slope_inflation_radius = -0.5;
  EXPECT_THROW(CostMap(t, p), std::invalid_argument);
  p.slope_inflation_radius = 1.0;
  p.slope_scaling_factor = 0.0;
  EXPECT_THROW(CostMap(t, p), std::invalid_argument);
}

TEST(CostMap, DefaultFloatDepthIsThePresetRobotsDraft) {
  const double robot = RobotParams().float_depth();
  EXPECT_GE(CostMapParams().float_depth, robot);
  EXPECT_LE(CostMapParams().float_depth, robot + 0.01);
}

TEST(CostMap, LethalRadiusCoversThePresetHull) {
  const RobotParams r;
  EXPECT_GE(CostMapParams().robot_radius, 0.5 * std::hypot(r.hull_length, r.hull_width));
}
