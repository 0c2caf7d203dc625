#include "cdhssrl/guidance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "cdhssrl/grid.hpp"

namespace cdhssrl {

namespace {
// Projection of p on segment a-b: returns (t in [0,1], squared distance).
inline void project(double px, double py, double ax, double ay, double bx, double by, double& t, double& d2) {
  const double dx = bx - ax, dy = by - ay;
  const double L2 = dx * dx + dy * dy;
  t = L2 > 0.0 ? std::clamp(((px - ax) * dx + (py - ay) * dy) / L2, 0.0, 1.0) : 0.0;
  const double qx = ax + t * dx - px, qy = ay + t * dy - py;
  d2 = qx * qx + qy * qy;
}
}  // namespace

void PathGuide::set_path(const std::vector<double>& xy, const std::vector<GuideWaypoint>& waypoints) {
  if (xy.size() < 2 || xy.size() % 2) bad_argument("path", "needs at least one (x, y) point");
  for (double v : xy)
    if (!std::isfinite(v)) bad_argument("path", "contains NaN or infinite coordinates");
  xy_ = xy;
  const size_t n = xy.size() / 2;
  cum_.assign(n, 0.0);
  for (size_t i = 1; i < n; ++i)
    cum_[i] = cum_[i - 1] + std::hypot(xy[2 * i] - xy[2 * i - 2], xy[2 * i + 1] - xy[2 * i - 1]);
  wps_ = waypoints;
  wp_s_.clear();
  // Waypoint arc lengths: nearest vertex by a global search (waypoints lie on the path).
  for (const auto& w : wps_) {
    double best = std::numeric_limits<double>::infinity(), bs = 0.0;
    for (size_t i = 0; i + 1 < n; ++i) {
      double t, d2;
      project(w.x, w.y, xy[2 * i], xy[2 * i + 1], xy[2 * i + 2], xy[2 * i + 3], t, d2);
      if (d2 < best - 1e-12) {
        best = d2;
        bs = cum_[i] + t * (cum_[i + 1] - cum_[i]);
      }
    }
    if (n == 1) bs = 0.0;
    if (!wp_s_.empty()) bs = std::max(bs, wp_s_.back());  // keep order monotone
    wp_s_.push_back(bs);
  }
  s_ = 0.0;
  cross_ = 0.0;
  signed_cross_ = 0.0;
  ttg_.clear();
  seg_ = 0;
  next_wp_ = 0;
}

void PathGuide::set_segment_times(const std::vector<double>& seg_time) {
  const size_t n = cum_.size();
  if (n == 0) bad_argument("seg_time", "set a path first");
  if (seg_time.size() + 1 != n) bad_argument("seg_time", "needs one entry per path segment");
  for (double t : seg_time)
    if (!(t >= 0.0) || !std::isfinite(t)) bad_argument("seg_time", "entries must be finite and >= 0");
  ttg_.assign(n, 0.0);
  for (size_t i = n - 1; i-- > 0;) ttg_[i] = ttg_[i + 1] + seg_time[i];
}

double PathGuide::time_to_go(double s) const {
  const int n = static_cast<int>(cum_.size());
  if (ttg_.empty() || n == 0) return 0.0;
  if (n == 1 || s <= 0.0) return ttg_[0];
  if (s >= cum_.back()) return 0.0;
  const int i = static_cast<int>(std::upper_bound(cum_.begin(), cum_.end(), s) - cum_.begin()) - 1;
  const double L = cum_[i + 1] - cum_[i];
  const double t = L > 0.0 ? (s - cum_[i]) / L : 0.0;
  return ttg_[i] + t * (ttg_[i + 1] - ttg_[i]);
}

void PathGuide::point_at(double s, double& x, double& y) const {
  const int n = static_cast<int>(cum_.size());
  if (n == 0) {
    x = y = 0.0;
    return;
  }
  if (n == 1 || s <= 0.0) {
    x = xy_[0];
    y = xy_[1];
    return;
  }
  if (s >= cum_.back()) {
    x = xy_[2 * n - 2];
    y = xy_[2 * n - 1];
    return;
  }
  const int i = static_cast<int>(std::upper_bound(cum_.begin(), cum_.end(), s) - cum_.begin()) - 1;
  const double L = cum_[i + 1] - cum_[i];
  const double t = L > 0.0 ? (s - cum_[i]) / L : 0.0;
  x = xy_[2 * i] + t * (xy_[2 * i + 2] - xy_[2 * i]);
  y = xy_[2 * i + 1] + t * (xy_[2 * i + 3] - xy_[2 * i + 1]);
}

double PathGuide::heading_at(double s) const {
  const int n = static_cast<int>(cum_.size());
  if (n < 2) return 0.0;
  int i = static_cast<int>(std::upper_bound(cum_.begin(), cum_.end(), std::clamp(s, 0.0, cum_.back())) -
                           cum_.begin()) - 1;
  i = std::clamp(i, 0, n - 2);
  // Skip zero-length segments (repeated points) forwards, then backwards.
  int j = i;
  while (j < n - 2 && cum_[j + 1] - cum_[j] <= 0.0) ++j;
  while (j > 0 && cum_[j + 1] - cum_[j] <= 0.0) --j;
  return std::atan2(xy_[2 * j + 3] - xy_[2 * j + 1], xy_[2 * j + 2] - xy_[2 * j]);
}

std::pair<double, int> PathGuide::next_domain_change(int domain) const {
  const int nw = static_cast<int>(wps_.size());
  for (int j = next_wp_; j < nw; ++j)
    if (static_cast<int>(wps_[j].domain) != domain) return {std::max(0.0, wp_s_[j] - s_), wps_[j].domain};
  return {remaining(), -1};
}

double PathGuide::update(double x, double y) {
  if (cum_.empty()) return 0.0;
  const int n = static_cast<int>(cum_.size());
  if (n == 1) {
    cross_ = std::hypot(x - xy_[0], y - xy_[1]);
    return 0.0;
  }
  // Search segments whose arc range meets [s - behind, s + ahead].
  const double lo = s_ - search_behind, hi = s_ + search_ahead;
  int i0 = seg_;
  while (i0 > 0 && cum_[i0] > lo) --i0;
  double best = std::numeric_limits<double>::infinity(), bs = s_;
  int bseg = seg_;
  for (int i = i0; i + 1 < n && cum_[i] <= hi; ++i) {
    double t, d2;
    project(x, y, xy_[2 * i], xy_[2 * i + 1], xy_[2 * i + 2], xy_[2 * i + 3], t, d2);
    const double si = cum_[i] + t * (cum_[i + 1] - cum_[i]);
    if (si < lo || si > hi) continue;
    if (d2 < best) {
      best = d2;
      bs = si;
      bseg = i;
    }
  }
  const double ds = bs - s_;
  if (std::isfinite(best)) {
    s_ = bs;
    seg_ = bseg;
    cross_ = std::sqrt(best);
    const double dx = xy_[2 * bseg + 2] - xy_[2 * bseg], dy = xy_[2 * bseg + 3] - xy_[2 * bseg + 1];
    const double side = dx * (y - xy_[2 * bseg + 1]) - dy * (x - xy_[2 * bseg]);
    signed_cross_ = side >= 0.0 ? cross_ : -cross_;
  }
  const int nw = static_cast<int>(wps_.size());
  while (next_wp_ < nw &&
         (wp_s_[next_wp_] <= s_ + 1e-9 ||
          std::hypot(wps_[next_wp_].x - x, wps_[next_wp_].y - y) <= reach_radius) &&
         next_wp_ + 1 < nw)
    ++next_wp_;
  return ds;
}

void PathGuide::next_waypoints_body(double x, double y, double yaw, int k, double* out) const {
  const double c = std::cos(yaw), s = std::sin(yaw);
  const int nw = static_cast<int>(wps_.size());
  for (int j = 0; j < k; ++j) {
    if (nw == 0) {
      out[3 * j] = out[3 * j + 1] = 0.0;
      out[3 * j + 2] = 0.0;
      continue;
    }
    const auto& w = wps_[std::min(next_wp_ + j, nw - 1)];
    const double dx = w.x - x, dy = w.y - y;
    out[3 * j] = c * dx + s * dy;
    out[3 * j + 1] = -s * dx + c * dy;
    out[3 * j + 2] = w.domain;
  }
}

}  // namespace cdhssrl
