// Unit tests for cdhssrl/guidance.hpp: projection, progress and body-frame waypoints.
#include <gtest/gtest.h>

#include <cmath>

#include "cdhssrl/guidance.hpp"

using namespace cdhssrl;

TEST(PathGuide, ProgressAlongAnLShapedPath) {
  PathGuide g;
  // (0,0) -> (10,0) -> (10,10): length 20.
  g.set_path({0, 0, 10, 0, 10, 10}, {{0, 0, 0}, {10, 0, 1}, {10, 10, 2}});
  EXPECT_DOUBLE_EQ(g.length(), 20.0);
  EXPECT_NEAR(g.update(3.0, 0.5), 3.0, 1e-12);
  EXPECT_NEAR(g.cross_track(), 0.5, 1e-12);
  EXPECT_NEAR(g.update(6.0, -0.2), 3.0, 1e-12);
  EXPECT_NEAR(g.remaining(), 14.0, 1e-12);
  // Going back costs progress.
  EXPECT_NEAR(g.update(5.0, 0.0), -1.0, 1e-12);
  // Around the corner (search window 5 m ahead).
  g.update(9.0, 0.0);
  EXPECT_NEAR(g.update(10.3, 2.0), 3.0, 1e-12);
  EXPECT_NEAR(g.s(), 12.0, 1e-12);
  EXPECT_EQ(g.next_waypoint(), 2);  // waypoint 1 (s = 10) passed
}

TEST(PathGuide, ProgressCannotJumpAcrossAFold) {
  PathGuide g;
  // A hairpin: out along y = 0 and back along y = 1.
  g.set_path({0, 0, 20, 0, 20, 1, 0, 1}, {});
  g.update(2.0, 0.2);
  // A point right next to the return leg but near the start: must stay on the first leg.
  g.update(2.5, 0.8);
  EXPECT_LT(g.s(), 5.0);
}

TEST(PathGuide, WaypointsInTheBodyFrame) {
  PathGuide g;
  g.set_path({0, 0, 10, 0}, {{0, 0, 0}, {10, 0, 2}});
  g.update(0.5, 0.0);
  double out[6];
  // Robot at (0.5, 0) facing +y: the waypoint at (10, 0) is 9.5 m to the right.
  g.next_waypoints_body(0.5, 0.0, M_PI / 2, 2, out);
  EXPECT_NEAR(out[0], 0.0, 1e-12);
  EXPECT_NEAR(out[1], -9.5, 1e-12);
  EXPECT_EQ(out[2], 2.0);
  // Past the last waypoint it repeats.
  EXPECT_NEAR(out[4], -9.5, 1e-12);
  EXPECT_THROW(g.set_path({0.0}, {}), std::invalid_argument);
  EXPECT_THROW(g.set_path({0.0, NAN}, {}), std::invalid_argument);
}

TEST(PathGuide, PointHeadingTimeToGoAndDomainChange) {
  PathGuide g;
  // An L: (0, 0) -> (4, 0) -> (4, 3); waypoints at the corner (land) and the end (water).
  g.set_path({0, 0, 4, 0, 4, 3}, {{4, 0, 2}, {4, 3, 0}});
  double x, y;
  g.point_at(2.0, x, y);
  EXPECT_DOUBLE_EQ(x, 2.0);
  EXPECT_DOUBLE_EQ(y, 0.0);
  g.point_at(5.5, x, y);
  EXPECT_DOUBLE_EQ(x, 4.0);
  EXPECT_DOUBLE_EQ(y, 1.5);
  g.point_at(99.0, x, y);  // clamped to the end
  EXPECT_DOUBLE_EQ(y, 3.0);
  EXPECT_DOUBLE_EQ(g.heading_at(1.0), 0.0);
  EXPECT_DOUBLE_EQ(g.heading_at(6.0), M_PI / 2);
  EXPECT_DOUBLE_EQ(g.time_to_go(1.0), 0.0);  // no segment times yet
  g.set_segment_times({2.0, 6.0});            // 4 m in 2 s, 3 m in 6 s
  EXPECT_DOUBLE_EQ(g.time_to_go(0.0), 8.0);
  EXPECT_DOUBLE_EQ(g.time_to_go(2.0), 7.0);
  EXPECT_DOUBLE_EQ(g.time_to_go(5.5), 3.0);
  EXPECT_DOUBLE_EQ(g.time_to_go(7.0), 0.0);
  EXPECT_THROW(g.set_segment_times({1.0}), std::invalid_argument);
  EXPECT_THROW(g.set_segment_times({1.0, -1.0}), std::invalid_argument);
  // Robot 0.5 m right of the first leg at x = 1: signed cross-track -0.5.
  g.update(1.0, -0.5);
  EXPECT_DOUBLE_EQ(g.signed_cross_track(), -0.5);
  g.update(1.2, 0.25);
  EXPECT_DOUBLE_EQ(g.signed_cross_track(), 0.25);
  // From land: the water waypoint at arc 7, projection at 1.2.
  const auto ch = g.next_domain_change(2);
  EXPECT_NEAR(ch.first, 5.8, 1e-12);
  EXPECT_EQ(ch.second, 0);
  // From water: the land waypoint (the next one) is already a change.
  EXPECT_NEAR(g.next_domain_change(0).first, 2.8, 1e-12);
}
