#include "cdhssrl/env_core.hpp"

#include <algorithm>
#include <cmath>

namespace cdhssrl {

namespace {
inline double clip1(double v) { return v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v); }
inline double clip01(double v) { return v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v); }
}  // namespace

void EnvParams::validate() const {
  auto pos = [](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) bad_argument(name, "must be a positive finite number");
  };
  auto nonneg = [](const char* name, double v) {
    if (!(v >= 0.0) || !std::isfinite(v)) bad_argument(name, "must be a finite number >= 0");
  };
  if (lidar_beams < 1 || lidar_beams > 4096) bad_argument("lidar_beams", "must lie in 1..4096");
  pos("lidar_range", lidar_range);
  if (n_waypoints < 1 || n_waypoints > 32) bad_argument("n_waypoints", "must lie in 1..32");
  pos("waypoint_scale", waypoint_scale);
  pos("goal_scale", goal_scale);
  pos("lookahead_near", lookahead_near);
  pos("lookahead_far", lookahead_far);
  pos("depth_scale", depth_scale);
  pos("current_scale", current_scale);
  pos("carrot_near", carrot_near);
  pos("carrot_mid", carrot_mid);
  pos("carrot_far", carrot_far);
  pos("cross_track_scale", cross_track_scale);
  pos("domain_change_scale", domain_change_scale);
  pos("nominal_speed_water", nominal_speed_water);
  pos("nominal_speed_transition", nominal_speed_transition);
  pos("nominal_speed_land", nominal_speed_land);
  nonneg("noise_std", noise_std);
  if (mode_rule < 0 || mode_rule > 1) bad_argument("mode_rule", "must be 0 (domain) or 1 (ground)");
  pos("swim_depth", swim_depth);
  if (!(land_margin >= 0.0) || !(land_margin < M_PI / 2)) bad_argument("land_margin", "must lie in [0, pi/2) rad");
  if (max_steps < 1) bad_argument("max_steps", "must be at least 1");
  nonneg("progress_coef", progress_coef);
  nonneg("time_penalty", time_penalty);
  nonneg("energy_coef", energy_coef);
  nonneg("goal_bonus", goal_bonus);
  nonneg("collision_penalty", collision_penalty);
  nonneg("grounding_penalty", grounding_penalty);
  nonneg("rollover_penalty", rollover_penalty);
  nonneg("violation_penalty", violation_penalty);
}

std::vector<std::pair<std::string, int>> EnvCore::obs_layout(const EnvParams& p) {
  return {
      {"lidar", p.lidar_beams},        // ranges / lidar_range, in [0, 1]
      {"body_velocity", 3},            // u / v_max, v / v_max, r / omega_max
      {"attitude", 2},                 // roll, pitch / (pi / 2)
      {"goal", 3},                     // distance / goal_scale (clipped), cos and sin of bearing
      {"waypoints", 5 * p.n_waypoints},// per waypoint: forward, left / waypoint_scale, domain one-hot
      {"domain", 3},                   // one-hot domain under the robot
      {"terrain", 6},                  // depth, slope here; at lookahead_near; at lookahead_far
      {"mode", 4},                     // one-hot current mode, reconfiguration remaining / reconfig_time
      {"current", 2},                  // water current in the body frame / current_scale
      {"carrots", 6},                  // plan points carrot_near/mid/far ahead, body frame, p / max(|p|, L)
      {"path", 3},                     // signed cross-track / cross_track_scale, cos and sin of heading error
      {"domain_change", 4},            // distance to the next domain change / scale, its domain one-hot
      {"rule_mode", 3},                // one-hot mode the environment's rule picks (EnvParams::mode_rule)
  };
}

int EnvParams::obs_size() const {
  int n = 0;
  for (const auto& f : EnvCore::obs_layout(*this)) n += f.second;
  return n;
}

EnvCore::EnvCore(std::shared_ptr<const Terrain> terrain, const GridU8& domain, const GridU8& forbidden,
                 const RobotParams& robot, const SimConfig& sim, const EnvParams& params)
    : EnvCore(TerrainModel::get(terrain), domain, forbidden, robot, sim, params) {}

EnvCore::EnvCore(std::shared_ptr<const TerrainModel> model, const GridU8& domain, const GridU8& forbidden,
                 const RobotParams& robot, const SimConfig& sim, const EnvParams& params)
    : model_(model),
      sim_(model, robot, sim),
      params_(params),
      lidar_(LidarParams{params.lidar_beams, params.lidar_range, 2.0 * M_PI}) {
  params_.validate();
  const auto& g = model_->geometry();
  if (domain.rows() != g.ny || domain.cols() != g.nx) bad_argument("domain", "shape does not match the terrain");
  if (forbidden.rows() != g.ny || forbidden.cols() != g.nx)
    bad_argument("forbidden", "shape does not match the terrain");
  if (domain.size() && domain.maxCoeff() > 2) bad_argument("domain", "values must be 0, 1 or 2");
  domain_ = domain;
  forbidden_ = forbidden;
  lidar_map_ = LidarMap(g, lidar_blocking_mask(model_->terrain()));
  slope_ = model_->terrain().slope();
  ranges_.assign(params_.lidar_beams, params_.lidar_range);
  wp_buf_.assign(3 * params_.n_waypoints, 0.0);
}

void EnvCore::set_plan(const std::vector<double>& xy, const std::vector<GuideWaypoint>& waypoints) {
  guide_.set_path(xy, waypoints);
  // Nominal time per segment, at the nominal speed of the domain under its midpoint.
  const size_t n = xy.size() / 2;
  std::vector<double> seg(n > 0 ? n - 1 : 0);
  for (size_t i = 0; i + 1 < n; ++i) {
    const double len = std::hypot(xy[2 * i + 2] - xy[2 * i], xy[2 * i + 3] - xy[2 * i + 1]);
    const double mx = 0.5 * (xy[2 * i] + xy[2 * i + 2]), my = 0.5 * (xy[2 * i + 1] + xy[2 * i + 3]);
    seg[i] = len / nominal_speed(domain_at(mx, my));
  }
  guide_.set_segment_times(seg);
  ++plan_version_;
}

double EnvCore::nominal_speed(int domain) const {
  switch (domain) {
    case 0: return params_.nominal_speed_water;
    case 1: return params_.nominal_speed_transition;
    default: return params_.nominal_speed_land;
  }
}

void EnvCore::update_cells(const std::vector<int>& cells, const std::vector<std::uint8_t>& domain,
                           const std::vector<std::uint8_t>& forbidden) {
  const auto& g = model_->geometry();
  if (domain.size() != cells.size() || forbidden.size() != cells.size())
    bad_argument("cells", "cells, domain and forbidden must have the same length");
  for (size_t k = 0; k < cells.size(); ++k) {
    if (cells[k] < 0 || cells[k] >= g.size()) bad_argument("cells", "cell index outside the grid");
    if (domain[k] > 2) bad_argument("domain", "values must be 0, 1 or 2");
  }
  for (size_t k = 0; k < cells.size(); ++k) {
    domain_.data()[cells[k]] = domain[k];
    forbidden_.data()[cells[k]] = forbidden[k] ? 1 : 0;
  }
}

int EnvCore::domain_at(double x, double y) const {
  const Cell c = model_->clamp_cell(x, y);
  return domain_(c.iy, c.ix);
}

int EnvCore::ground_mode(double x, double y) const {
  const int dom = domain_at(x, y);
  if (params_.mode_rule == 0) return dom;
  const Cell c = model_->clamp_cell(x, y);
  const Terrain& t = model_->terrain();
  const double depth = t.depth_at(c.iy, c.ix);
  if (dom == static_cast<int>(Domain::Water))
    return depth >= params_.swim_depth ? dom : static_cast<int>(Domain::Transition);
  if (dom != static_cast<int>(Domain::Land)) return dom;
  // Dry ground: land mode unless it is near its traction limit here and transition mode
  // is not (the climbable slope atan(mu eta_k - f_r), docs/architecture.md).
  const Material& m = material_table()[t.materials()(c.iy, c.ix)];
  const bool wet = wet_soil(m.fin_gain, m.saturated, depth);
  const auto& modes = sim_.robot().modes;
  auto climbable = [&](Mode k) {
    return std::atan(std::max(0.0, m.friction * modes[static_cast<int>(k)].traction(m.fin_gain, wet) -
                                        m.rolling_resistance));
  };
  const double theta = slope_(c.iy, c.ix);
  if (theta > climbable(Mode::Land) - params_.land_margin && theta < climbable(Mode::Transition))
    return static_cast<int>(Domain::Transition);
  return dom;
}

int EnvCore::rule_mode() const {
  const auto& b = sim_.state().body;
  const int here = ground_mode(b.x, b.y);
  if (params_.mode_rule == 0) return here;
  const double c = std::cos(b.yaw), sn = std::sin(b.yaw);
  const int near = ground_mode(b.x + c * params_.lookahead_near, b.y + sn * params_.lookahead_near);
  const int water = static_cast<int>(Domain::Water), land = static_cast<int>(Domain::Land);
  if (here == water) {
    const int far = ground_mode(b.x + c * params_.lookahead_far, b.y + sn * params_.lookahead_far);
    return near == water && far == water ? water : static_cast<int>(Domain::Transition);
  }
  if (here == land && near != land) return static_cast<int>(Domain::Transition);
  return here;
}

double EnvCore::terrain_probe_depth(double x, double y) const { return model_->depth(x, y); }

double EnvCore::terrain_probe_slope(double x, double y) const {
  const Cell c = model_->clamp_cell(x, y);
  return slope_(c.iy, c.ix);
}

void EnvCore::reset(double x, double y, double yaw, int mode, double goal_x, double goal_y, std::uint64_t seed,
                    float* obs) {
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(yaw)) bad_argument("pose", "must be finite");
  if (!std::isfinite(goal_x) || !std::isfinite(goal_y)) bad_argument("goal", "must be finite");
  if (mode < 0 || mode > 2) bad_argument("mode", "must be 0 (water), 1 (transition) or 2 (land)");
  sim_.set_goal(goal_x, goal_y);
  sim_.reset(x, y, yaw, static_cast<Mode>(mode), seed);
  rng_.seed(seed ^ 0x9E3779B97F4A7C15ULL);
  normal_.reset();
  steps_ = 0;
  done_ = false;
  if (guide_.has_path()) guide_.update(x, y);
  log_ = Log();
  log_.positions = {x, y};
  log_.domains = {static_cast<std::int8_t>(domain_at(x, y))};
  write_obs(obs);
}

EnvStep EnvCore::step(double a_v, double a_omega, int mode_request, float* obs) {
  if (!std::isfinite(a_v) || !std::isfinite(a_omega)) bad_argument("action", "contains NaN or infinite values");
  if (mode_request < -1 || mode_request > 2) bad_argument("mode", "must be -1 (keep), 0, 1 or 2");
  EnvStep out;
  const double v = clip1(a_v), w = clip1(a_omega);
  out.action_v = v;
  out.action_omega = w;
  const SimState before = sim_.state();
  int request = mode_request;
  if (params_.auto_mode) {
    // The rule-based switch (EnvParams::mode_rule) at the state before the step.
    request = rule_mode();
  }
  const StepInfo& info = sim_.step(v, w, request);
  const SimState s = sim_.state();
  ++steps_;
  out.switched = info.switched;
  out.mode = static_cast<int>(s.mode.mode);
  out.target_mode = static_cast<int>(s.mode.target);
  out.domain = domain_at(s.body.x, s.body.y);
  out.rule_mode = rule_mode();
  out.energy = v * v + w * w;
  out.energy_j = info.energy;
  out.distance = info.distance;
  out.out_of_bounds = info.out_of_bounds;
  out.collision = info.collision || info.out_of_bounds;
  out.grounding = info.grounding;
  out.rollover = info.rollover;
  out.goal = info.goal_reached;
  {
    const Cell c = model_->clamp_cell(s.body.x, s.body.y);
    out.forbidden = forbidden_(c.iy, c.ix) != 0;
  }
  out.violation = out.forbidden || out.collision || out.grounding;
  if (guide_.has_path()) {
    const double t0 = guide_.time_to_go(guide_.s());
    out.progress = guide_.update(s.body.x, s.body.y);
    out.progress_time = t0 - guide_.time_to_go(guide_.s());
  }
  out.goal_distance = info.goal_distance;
  const auto& p = params_;
  double r = p.progress_coef * (p.progress_nominal ? out.progress_time : out.progress) - p.time_penalty -
             p.energy_coef * out.energy;
  if (out.forbidden) r -= p.violation_penalty;
  // Events in order of precedence: a collision on the step that reaches the goal is a collision.
  if (out.collision) {
    r -= p.collision_penalty;
    out.termination = static_cast<int>(Termination::Collision);
  } else if (out.grounding) {
    r -= p.grounding_penalty;
    out.termination = static_cast<int>(Termination::Grounding);
  } else if (out.rollover) {
    r -= p.rollover_penalty;
    out.termination = static_cast<int>(Termination::Rollover);
  } else if (out.goal) {
    r += p.goal_bonus;
    out.termination = static_cast<int>(Termination::Goal);
  }
  out.terminated = out.termination != 0;
  if (!out.terminated && steps_ >= p.max_steps) {
    out.truncated = true;
    out.termination = static_cast<int>(Termination::TimeLimit);
  }
  out.reward = r;
  done_ = out.terminated || out.truncated;
  // Episode log.
  log_.positions.push_back(s.body.x);
  log_.positions.push_back(s.body.y);
  log_.domains.push_back(static_cast<std::int8_t>(out.domain));
  log_.modes.push_back(static_cast<std::int8_t>(out.mode));
  log_.actions.push_back(v);
  log_.actions.push_back(w);
  log_.switched.push_back(out.switched);
  log_.collision.push_back(out.collision);
  log_.grounding.push_back(out.grounding);
  log_.rollover.push_back(out.rollover);
  log_.violation.push_back(out.violation);
  log_.rewards.push_back(r);
  log_.costs.push_back(out.violation ? 1.0 : 0.0);
  log_.termination = out.termination;
  write_obs(obs);
  return out;
}

void EnvCore::observe(float* obs) { write_obs(obs); }

void EnvCore::write_obs(float* obs) {
  const SimState s = sim_.state();
  const auto& b = s.body;
  const auto& p = params_;
  const RobotParams& rp = sim_.robot();
  const bool noisy = p.noise_std > 0.0;
  auto noise = [&]() { return noisy ? p.noise_std * normal_(rng_) : 0.0; };
  int k = 0;
  // Lidar.
  const auto& vs = sim_.vessel_states();
  discs_.resize(vs.size());
  for (size_t i = 0; i < vs.size(); ++i) discs_[i] = Disc{vs[i].x, vs[i].y, vs[i].radius};
  lidar_.scan(lidar_map_, b.x, b.y, b.yaw, discs_, ranges_.data());
  for (int i = 0; i < p.lidar_beams; ++i) obs[k++] = static_cast<float>(clip01(ranges_[i] / p.lidar_range + noise()));
  // Body velocity and attitude.
  obs[k++] = static_cast<float>(clip1(b.u / rp.track_speed_max + noise()));
  obs[k++] = static_cast<float>(clip1(b.v / rp.track_speed_max + noise()));
  obs[k++] = static_cast<float>(clip1(b.r / rp.turn_rate_max + noise()));
  obs[k++] = static_cast<float>(clip1(b.roll / (M_PI / 2) + noise()));
  obs[k++] = static_cast<float>(clip1(b.pitch / (M_PI / 2) + noise()));
  // Goal.
  const auto goal = sim_.goal();
  const double gx = goal[0] - b.x, gy = goal[1] - b.y;
  const double gd = std::hypot(gx, gy);
  const double bearing = std::atan2(gy, gx) - b.yaw;
  obs[k++] = static_cast<float>(clip01(gd / p.goal_scale + noise()));
  obs[k++] = static_cast<float>(clip1(std::cos(bearing) + noise()));
  obs[k++] = static_cast<float>(clip1(std::sin(bearing) + noise()));
  // Waypoints.
  if (guide_.has_path()) {
    guide_.next_waypoints_body(b.x, b.y, b.yaw, p.n_waypoints, wp_buf_.data());
  } else {
    // No plan: the goal is the only waypoint.
    const double c = std::cos(b.yaw), sn = std::sin(b.yaw);
    for (int j = 0; j < p.n_waypoints; ++j) {
      wp_buf_[3 * j] = c * gx + sn * gy;
      wp_buf_[3 * j + 1] = -sn * gx + c * gy;
      wp_buf_[3 * j + 2] = domain_at(goal[0], goal[1]);
    }
  }
  for (int j = 0; j < p.n_waypoints; ++j) {
    obs[k++] = static_cast<float>(clip1(wp_buf_[3 * j] / p.waypoint_scale + noise()));
    obs[k++] = static_cast<float>(clip1(wp_buf_[3 * j + 1] / p.waypoint_scale + noise()));
    const int d = static_cast<int>(wp_buf_[3 * j + 2]);
    for (int q = 0; q < 3; ++q) obs[k++] = d == q ? 1.0f : 0.0f;
  }
  // Domain under the robot.
  const int dom = domain_at(b.x, b.y);
  for (int q = 0; q < 3; ++q) obs[k++] = dom == q ? 1.0f : 0.0f;
  // Terrain probes: here, and ahead along the heading.
  const double c = std::cos(b.yaw), sn = std::sin(b.yaw);
  const double px[3] = {b.x, b.x + c * p.lookahead_near, b.x + c * p.lookahead_far};
  const double py[3] = {b.y, b.y + sn * p.lookahead_near, b.y + sn * p.lookahead_far};
  for (int j = 0; j < 3; ++j) {
    obs[k++] = static_cast<float>(clip1(terrain_probe_depth(px[j], py[j]) / p.depth_scale + noise()));
    obs[k++] = static_cast<float>(clip1(terrain_probe_slope(px[j], py[j]) / (M_PI / 4) + noise()));
  }
  // Mode state (internal: no noise).
  const int mode = static_cast<int>(s.mode.mode);
  for (int q = 0; q < 3; ++q) obs[k++] = mode == q ? 1.0f : 0.0f;
  const double rt = rp.reconfig_time;
  obs[k++] = static_cast<float>(rt > 0 ? clip01(s.mode.reconfig_remaining / rt) : 0.0);
  // Current in the body frame.
  obs[k++] = static_cast<float>(clip1((c * s.current_x + sn * s.current_y) / p.current_scale + noise()));
  obs[k++] = static_cast<float>(clip1((-sn * s.current_x + c * s.current_y) / p.current_scale + noise()));
  // Carrot points along the plan (or the goal without a plan), scaled by range: p / max(|p|, L)
  // keeps the direction exactly and the distance up to L.
  const double Ls[3] = {p.carrot_near, p.carrot_mid, p.carrot_far};
  for (int j = 0; j < 3; ++j) {
    double qx = goal[0], qy = goal[1];
    if (guide_.has_path()) guide_.point_at(guide_.s() + Ls[j], qx, qy);
    const double dx = qx - b.x, dy = qy - b.y;
    const double fx = c * dx + sn * dy, fy = -sn * dx + c * dy;
    const double scale = std::max(std::hypot(fx, fy), Ls[j]);
    obs[k++] = static_cast<float>(clip1(fx / scale + noise()));
    obs[k++] = static_cast<float>(clip1(fy / scale + noise()));
  }
  // Path errors: signed cross-track, heading error (path heading minus yaw).
  const double herr = guide_.has_path() ? guide_.heading_at(guide_.s()) - b.yaw : bearing;
  obs[k++] = static_cast<float>(clip1(guide_.signed_cross_track() / p.cross_track_scale + noise()));
  obs[k++] = static_cast<float>(clip1(std::cos(herr) + noise()));
  obs[k++] = static_cast<float>(clip1(std::sin(herr) + noise()));
  // Next domain change along the plan.
  const auto change = guide_.has_path() ? guide_.next_domain_change(dom) : std::pair<double, int>{gd, -1};
  obs[k++] = static_cast<float>(clip01(change.first / p.domain_change_scale + noise()));
  for (int q = 0; q < 3; ++q) obs[k++] = change.second == q ? 1.0f : 0.0f;
  // The rule's mode for the ground here and ahead (from the same probes; no noise added:
  // a class, like the domain one-hot).
  const int rule = rule_mode();
  for (int q = 0; q < 3; ++q) obs[k++] = rule == q ? 1.0f : 0.0f;
}

BatchEnvCore::BatchEnvCore(int threads) : pool_(threads) {}

void BatchEnvCore::set(int i, std::unique_ptr<EnvCore> env) {
  if (!env) bad_argument("env", "must not be null");
  if (i < 0 || i > size()) bad_argument("i", "index out of range");
  if (size() > 0 && env->params().obs_size() != envs_[0]->params().obs_size())
    bad_argument("env", "all environments of a batch must have the same observation size");
  if (i == size()) envs_.push_back(std::move(env));
  else envs_[static_cast<size_t>(i)] = std::move(env);
}

EnvCore& BatchEnvCore::at(int i) {
  if (i < 0 || i >= size()) throw std::out_of_range("environment index out of range");
  return *envs_[static_cast<size_t>(i)];
}

void BatchEnvCore::step(const double* actions, const int* modes, float* obs, EnvStep* results) {
  const int n = size();
  for (int i = 0; i < 2 * n; ++i)
    if (!std::isfinite(actions[i])) bad_argument("actions", "contain NaN or infinite values");
  if (modes)
    for (int i = 0; i < n; ++i)
      if (modes[i] < -1 || modes[i] > 2) bad_argument("modes", "must be -1 (keep), 0, 1 or 2");
  if (n == 0) return;
  const int m = envs_[0]->params().obs_size();
  pool_.run(n, [&](int b, int e) {
    for (int i = b; i < e; ++i)
      results[i] = envs_[static_cast<size_t>(i)]->step(actions[2 * i], actions[2 * i + 1], modes ? modes[i] : -1,
                                                        obs + static_cast<size_t>(i) * m);
  });
}

}  // namespace cdhssrl
