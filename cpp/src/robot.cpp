#include "cdhssrl/robot.hpp"

#include <algorithm>
#include <string>

namespace cdhssrl {

namespace {
void positive(const char* name, double v) {
  if (!(v > 0.0) || !std::isfinite(v)) bad_argument(name, "must be a positive finite number, got " + std::to_string(v));
}
void non_negative(const char* name, double v) {
  if (!(v >= 0.0) || !std::isfinite(v)) bad_argument(name, "must be a non-negative finite number, got " + std::to_string(v));
}
void unit(const char* name, double v) {
  if (!(v >= 0.0 && v <= 1.0)) bad_argument(name, "must lie in [0, 1], got " + std::to_string(v));
}
}  // namespace

void RobotParams::validate() const {
  positive("mass", mass);
  positive("hull_length", hull_length);
  positive("hull_width", hull_width);
  positive("hull_height", hull_height);
  positive("cg_height", cg_height);
  if (cg_height >= hull_height) bad_argument("cg_height", "must lie below the hull top");
  positive("track_gauge", track_gauge);
  positive("track_width", track_width);
  if (track_gauge + track_width > hull_width + 1e-9) bad_argument("track_gauge", "tracks must fit inside hull_width");
  positive("track_contact_length", track_contact_length);
  if (track_contact_length > hull_length + 1e-9) bad_argument("track_contact_length", "must not exceed hull_length");
  non_negative("paddle_height", paddle_height);
  positive("paddle_pitch", paddle_pitch);
  non_negative("paddle_drag_coef", paddle_drag_coef);
  unit("shroud_factor", shroud_factor);
  positive("track_speed_max", track_speed_max);
  positive("turn_rate_max", turn_rate_max);
  positive("track_force_max", track_force_max);
  if (!(skid_expansion >= 1.0) || !std::isfinite(skid_expansion)) bad_argument("skid_expansion", "must be >= 1");
  positive("accel_max", accel_max);
  positive("yaw_accel_max", yaw_accel_max);
  positive("water_density", water_density);
  positive("gravity", gravity);
  non_negative("added_mass_x", added_mass_x);
  non_negative("added_mass_y", added_mass_y);
  non_negative("added_mass_n", added_mass_n);
  non_negative("damping_x", damping_x);
  non_negative("damping_y", damping_y);
  non_negative("damping_n", damping_n);
  non_negative("damping_xx", damping_xx);
  non_negative("damping_yy", damping_yy);
  non_negative("damping_nn", damping_nn);
  non_negative("vertical_damping_ratio", vertical_damping_ratio);
  for (int i = 0; i < 3; ++i) {
    const ModeConfig& c = modes[static_cast<size_t>(i)];
    const std::string n = std::string("modes[") + mode_name(static_cast<Mode>(i)) + "]";
    unit((n + ".swim_efficiency").c_str(), c.swim_efficiency);
    unit((n + ".traction_efficiency").c_str(), c.traction_efficiency);
    positive((n + ".speed_cap").c_str(), c.speed_cap);
    positive((n + ".force_gain").c_str(), c.force_gain);
    unit((n + ".fin_engagement").c_str(), c.fin_engagement);
    unit((n + ".wet_soil_traction").c_str(), c.wet_soil_traction);
  }
  non_negative("reconfig_time", reconfig_time);
  unit("reconfig_thrust", reconfig_thrust);
  non_negative("reconfig_energy", reconfig_energy);
  if (draft() >= hull_height) bad_argument("mass", "the hull cannot float: draft m / (rho L W) exceeds hull_height");
}

double clip_command(double a, const char* name) {
  if (!std::isfinite(a)) bad_argument(name, "must be finite, got " + std::to_string(a));
  return std::clamp(a, -1.0, 1.0);
}

TrackCommand track_speeds(const RobotParams& p, double v, double omega, double speed_cap) {
  TrackCommand c;
  c.v = v;
  c.omega = omega;
  const double cap = std::min(speed_cap, p.track_speed_max);
  const double half = omega * p.skid_expansion * p.track_gauge * 0.5;
  double vl = v - half, vr = v + half;
  const double m = std::max(std::fabs(vl), std::fabs(vr));
  if (m > cap) {
    const double s = cap / m;
    vl *= s;
    vr *= s;
  }
  c.left = vl;
  c.right = vr;
  const double mean = 0.5 * (vl + vr);
  const double half_g = 0.5 * (vr - vl) / p.skid_expansion;
  c.ground_left = mean - half_g;
  c.ground_right = mean + half_g;
  return c;
}

void ModeMachine::reset(Mode m) {
  s_ = ModeState{};
  s_.mode = m;
  s_.target = m;
}

bool ModeMachine::request(Mode m, const RobotParams& p) {
  if (m == s_.target) return false;
  s_.target = m;
  s_.reconfig_remaining = p.reconfig_time;
  s_.switch_count += 1;
  s_.reconfig_energy += p.reconfig_energy;
  if (p.reconfig_time <= 0.0) {
    s_.mode = m;
    s_.reconfig_remaining = 0.0;
  }
  return true;
}

bool ModeMachine::advance(double dt) {
  if (s_.reconfig_remaining <= 0.0) return false;
  s_.reconfig_remaining -= dt;
  // Substeps are fractions of a control step: absorb rounding so that a 1.5 s
  // reconfiguration completes after exactly 1.5 s of steps.
  if (s_.reconfig_remaining <= 1e-9) {
    s_.reconfig_remaining = 0.0;
    s_.mode = s_.target;
    return true;
  }
  return false;
}

ActuationGains ModeMachine::gains(const RobotParams& p) const {
  const ModeConfig& c = p.mode_config(s_.mode);
  ActuationGains g;
  g.swim = c.swim_efficiency;
  g.traction = c.traction_efficiency;
  g.force = c.force_gain;
  g.fin = c.fin_engagement;
  g.wet_soil = c.wet_soil_traction;
  g.speed_cap = std::min(c.speed_cap, p.track_speed_max);
  if (s_.reconfiguring()) {
    g.swim *= p.reconfig_thrust;
    g.force *= p.reconfig_thrust;
    g.speed_cap = std::min(g.speed_cap, p.mode_config(s_.target).speed_cap);
  }
  return g;
}

}  // namespace cdhssrl
