#pragma once
/// @file guidance.hpp
/// @brief Waypoint guidance along a global plan: progress, remaining length and the
/// next waypoints in the robot's body frame.

#include <cstdint>
#include <utility>
#include <vector>

namespace cdhssrl {

/// @brief A guidance waypoint: position and the domain it belongs to.
struct GuideWaypoint {
  double x = 0.0;            ///< world x (m)
  double y = 0.0;            ///< world y (m)
  std::uint8_t domain = 0;   ///< Domain code (0 water, 1 transition, 2 land)
};

/// @brief Follows a global path (a polyline) and reports progress along it.
///
/// The robot's position is projected onto the polyline; the projection's arc length s
/// only searches a window around the previous projection (forward up to
/// `search_ahead` metres, backward up to `search_behind`), so a path that folds back
/// near itself cannot make progress jump. Progress per update is the change of s.
///
/// Thread safety: none (one guide per environment).
class PathGuide {
 public:
  /// @brief Empty guide: no path.
  PathGuide() = default;
  /// @brief Sets the path (n >= 1 points) and its waypoints; resets progress to 0.
  void set_path(const std::vector<double>& xy, const std::vector<GuideWaypoint>& waypoints);
  /// @brief Whether a path is set.
  bool has_path() const { return !cum_.empty(); }
  /// @brief Total path length (m).
  double length() const { return cum_.empty() ? 0.0 : cum_.back(); }
  /// @brief Arc length of the current projection (m).
  double s() const { return s_; }
  /// @brief Remaining path length from the projection (m).
  double remaining() const { return length() - s_; }
  /// @brief Distance from the robot to its projection at the last update (m).
  double cross_track() const { return cross_; }
  /// @brief Projects (x, y); returns the change of s (m) since the last update.
  double update(double x, double y);
  /// @brief Index of the next waypoint not yet passed (by arc length).
  int next_waypoint() const { return next_wp_; }
  /// @brief Writes the next k waypoints relative to the pose as (forward, left, domain)
  /// triples; past the last waypoint the last one repeats.
  void next_waypoints_body(double x, double y, double yaw, int k, double* out) const;
  /// @brief The waypoints.
  const std::vector<GuideWaypoint>& waypoints() const { return wps_; }
  /// @brief The point at arc length s (clamped to [0, length]).
  void point_at(double s, double& x, double& y) const;
  /// @brief The path's heading (rad) at arc length s (of the segment holding s).
  double heading_at(double s) const;
  /// @brief Signed cross-track error at the last update: positive when the robot is left
  /// of the path's direction (m).
  double signed_cross_track() const { return signed_cross_; }
  /// @brief Sets the nominal time to traverse each segment (s); `seg_time` has n - 1
  /// entries for an n-point path. Enables time_to_go().
  void set_segment_times(const std::vector<double>& seg_time);
  /// @brief Nominal time to go from arc length s to the end (s), from the segment times
  /// (linear within a segment); 0 without segment times.
  double time_to_go(double s) const;
  /// @brief Arc length from the projection to the first waypoint at or after the next
  /// one whose domain differs from `domain`, and that waypoint's domain; (remaining(), -1)
  /// when no such waypoint is left.
  std::pair<double, int> next_domain_change(int domain) const;

  double search_ahead = 5.0;   ///< forward search window (m)
  double search_behind = 2.0;  ///< backward search window (m)
  double reach_radius = 1.0;   ///< a waypoint within this distance counts as reached (m)

 private:
  std::vector<double> xy_;      // 2n
  std::vector<double> cum_;     // n: arc length at each vertex
  std::vector<GuideWaypoint> wps_;
  std::vector<double> wp_s_;    // arc length of each waypoint's projection
  double s_ = 0.0;
  double cross_ = 0.0;
  double signed_cross_ = 0.0;
  std::vector<double> ttg_;     // n: nominal time to go at each vertex
  int seg_ = 0;
  int next_wp_ = 0;
};

}  // namespace cdhssrl
