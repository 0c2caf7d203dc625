#include "cdhssrl/safety.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "cdhssrl/costmap.hpp"  // climbable_slope

namespace cdhssrl {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

double wrap(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0.0) a += 2.0 * kPi;
  return a - kPi;
}

void require(bool ok, const char* field, const std::string& what) {
  if (!ok) throw std::invalid_argument(std::string("SafetyParams.") + field + ": " + what);
}

// Pseudo-angle in [0, 4) increasing with the bearing atan2(y, x) from +x, counter-
// clockwise (the "diamond angle"): its quarter points are the true 0, 90, 180 and 270
// deg and its eighths the diagonals, so 8 equal sectors of it are the eight octants.
double diamond_angle(double x, double y) {
  if (y >= 0.0) return x >= 0.0 ? (x + y > 0.0 ? y / (x + y) : 0.0) : 1.0 - x / (-x + y);
  return x < 0.0 ? 2.0 - y / (-x - y) : 3.0 + x / (x - y);
}

double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

// Whether some command in the box meets every row of cs (and a_w <= 0 if port_closed):
// the feasible set is a convex polygon, so it is non-empty iff one of its candidate
// vertices (pairwise intersections of the rows and box edges, the box corners) or the
// hint point meets every row (to 1e-9).
bool feasible_2d(const ConstraintSet& cs, double hint0, double hint1, bool port_closed) {
  std::vector<std::array<double, 3>> R;
  R.reserve(static_cast<size_t>(cs.size() + 5));
  for (int i = 0; i < cs.size(); ++i) R.push_back({cs.A[2 * i], cs.A[2 * i + 1], cs.b[i]});
  R.push_back({1.0, 0.0, cs.hi[0]});
  R.push_back({-1.0, 0.0, -cs.lo[0]});
  R.push_back({0.0, 1.0, port_closed ? std::min(0.0, cs.hi[1]) : cs.hi[1]});
  R.push_back({0.0, -1.0, -cs.lo[1]});
  auto ok = [&R](double x, double y) {
    for (const auto& r : R)
      if (r[0] * x + r[1] * y > r[2] + 1e-9 * (1.0 + std::fabs(r[2]))) return false;
    return true;
  };
  if (ok(hint0, hint1)) return true;
  const size_t n = R.size();
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j) {
      const double det = R[i][0] * R[j][1] - R[i][1] * R[j][0];
      if (std::fabs(det) < 1e-12) continue;
      const double x = (R[i][2] * R[j][1] - R[j][2] * R[i][1]) / det;
      const double y = (R[i][0] * R[j][2] - R[j][0] * R[i][2]) / det;
      if (ok(x, y)) return true;
    }
  return false;
}

}  // namespace

const char* constraint_kind_name(ConstraintKind k) {
  switch (k) {
    case ConstraintKind::Obstacle: return "obstacle";
    case ConstraintKind::Vessel: return "vessel";
    case ConstraintKind::Shore: return "shore";
    case ConstraintKind::Grounding: return "grounding";
    case ConstraintKind::Stability: return "stability";
    case ConstraintKind::GiveWay: return "give_way";
    case ConstraintKind::Boundary: return "boundary";
    case ConstraintKind::Box: return "box";
  }
  return "unknown";
}

void SafetyParams::validate() const {
  auto pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  auto nonneg = [](double v) { return std::isfinite(v) && v >= 0.0; };
  require(pos(gamma), "gamma", "must be finite and > 0");
  require(nonneg(margin), "margin", "must be finite and >= 0");
  require(pos(sense_range), "sense_range", "must be finite and > 0");
  require(sectors >= 1 && sectors <= 64, "sectors", "must be in 1..64");
  require(pos(brake_ground), "brake_ground", "must be finite and > 0");
  require(pos(brake_water), "brake_water", "must be finite and > 0");
  require(std::isfinite(priority_collision) && priority_collision >= 1.0, "priority_collision", "must be >= 1");
  require(std::isfinite(priority_terrain) && priority_terrain >= 1.0, "priority_terrain", "must be >= 1");
  require(std::isfinite(response_ground) && response_ground > 0.0 && response_ground <= 1.0, "response_ground",
          "must be in (0, 1]");
  require(std::isfinite(response_water) && response_water > 0.0 && response_water <= 1.0, "response_water",
          "must be in (0, 1]");
  require(max_vessels >= 0 && max_vessels <= 64, "max_vessels", "must be in 0..64");
  require(nonneg(vessel_range), "vessel_range", "must be finite and >= 0");
  require(nonneg(slope_start) && slope_start < kPi / 2, "slope_start", "must be in [0, pi/2)");
  require(std::isfinite(slope_full) && slope_full > slope_start && slope_full < kPi / 2, "slope_full",
          "must exceed slope_start and be below pi/2");
  require(std::isfinite(slope_speed_min) && slope_speed_min > 0.0 && slope_speed_min <= 1.0, "slope_speed_min",
          "must be in (0, 1]");
  require(std::isfinite(slope_turn_min) && slope_turn_min > 0.0 && slope_turn_min <= 1.0, "slope_turn_min",
          "must be in (0, 1]");
  require(std::isfinite(transition_speed) && transition_speed > 0.0 && transition_speed <= 1.0, "transition_speed",
          "must be in (0, 1]");
  require(std::isfinite(transition_turn) && transition_turn > 0.0 && transition_turn <= 1.0, "transition_turn",
          "must be in (0, 1]");
  require(nonneg(give_way_range), "give_way_range", "must be finite and >= 0");
  require(pos(give_way_tcpa), "give_way_tcpa", "must be finite and > 0");
  require(nonneg(give_way_cpa), "give_way_cpa", "must be finite and >= 0");
  require(pos(give_way_penalty), "give_way_penalty", "must be finite and > 0");
  require(std::isfinite(head_on_angle) && head_on_angle > 0.0 && head_on_angle < kPi / 2, "head_on_angle",
          "must be in (0, pi/2)");
  for (int i = 0; i < 2; ++i) {
    require(std::isfinite(lo[i]) && std::isfinite(hi[i]) && lo[i] <= hi[i] && lo[i] >= -1.0 && hi[i] <= 1.0,
            i == 0 ? "lo/hi[0]" : "lo/hi[1]", "bounds must be finite, lo <= hi, within [-1, 1]");
    require(lo[i] <= 0.0 && hi[i] >= 0.0, i == 0 ? "lo/hi[0]" : "lo/hi[1]",
            "the box must contain 0 (the stop command)");
  }
  require(pos(horizon), "horizon", "must be finite and > 0");
  require(pos(predict_dt) && predict_dt <= horizon, "predict_dt", "must be > 0 and <= horizon");
}

SafetyConstraints::SafetyConstraints(std::shared_ptr<const TerrainModel> model, const RobotParams& robot,
                                     const SafetyParams& params)
    : model_(std::move(model)), robot_(robot), params_(params) {
  if (!model_) throw std::invalid_argument("model: expected a terrain model, got None");
  robot_.validate();
  params_.validate();
  const Terrain& t = model_->terrain();
  const GridGeometry& g = t.geometry();
  const GridD slope = t.slope();
  const double df = robot_.float_depth();
  const GridU8& mats = t.materials();
  hazard_ = GridU8::Zero(g.ny, g.nx);
  for (int iy = 0; iy < g.ny; ++iy) {
    for (int ix = 0; ix < g.nx; ++ix) {
      const double depth = t.depth_at(iy, ix);
      if (depth >= df) continue;  // afloat: no ground hazard
      const std::uint8_t m = mats(iy, ix);
      // The cell's ground as the dynamics see it (dynamics_common.hpp, track_traction):
      // mu scaled by each mode's traction on this material, wet soil where the material
      // is saturated or under water (depth > 0 at the cell).
      Material mat;
      mat.friction = model_->friction(m);
      mat.rolling_resistance = model_->rolling(m);
      mat.fin_gain = model_->fin_gain(m);
      mat.saturated = model_->saturated(m);
      const bool wet = wet_soil(mat.fin_gain, mat.saturated, depth);
      const double theta = slope(iy, ix);
      std::uint8_t code = 0;
      // No mode climbs it: the cost map's lethal slope (climbable_slope, the best mode's).
      if (theta >= climbable_slope(mat, depth, robot_.modes)) code |= 1;
      if (depth > 0.0) {
        for (int k = 0; k < 3; ++k) {
          const double margin =
              mat.friction * robot_.modes[static_cast<size_t>(k)].traction(mat.fin_gain, wet) - mat.rolling_resistance;
          if (margin <= 0.0 || theta >= std::atan(margin)) code |= static_cast<std::uint8_t>(2 << k);
        }
      }
      hazard_(iy, ix) = code;
    }
  }
  // Steady swimming speed at full command per mode: 2 T(V, u) = X_u u + X_uu u^2.
  for (int k = 0; k < 3; ++k) {
    const ModeConfig& mc = robot_.modes[static_cast<size_t>(k)];
    const double V = std::min(robot_.track_speed_max, mc.speed_cap);
    const double gain = mc.swim_efficiency * mc.force_gain;
    double lo = 0.0, hi = V;
    for (int it = 0; it < 60; ++it) {
      const double u = 0.5 * (lo + hi);
      const double f = 2.0 * gain * robot_.paddle_thrust(V, u) - (robot_.damping_x + robot_.damping_xx * u) * u;
      (f > 0.0 ? lo : hi) = u;
    }
    swim_speed_[static_cast<size_t>(k)] = std::max(0.5 * (lo + hi), 0.05);
    // Steady yaw rate at full turn command, v = 0: belts at -/+ omega_max chi B / 2
    // (capped), moment (T_r - T_l) B / 2 = N_r r + N_rr r^2.
    const double half_b = 0.5 * robot_.track_gauge;
    const double Vt = std::min(robot_.turn_rate_max * robot_.skid_expansion * half_b, mc.speed_cap);
    double rlo = 0.0, rhi = robot_.turn_rate_max;
    for (int it = 0; it < 60; ++it) {
      const double r = 0.5 * (rlo + rhi);
      const double tr = gain * robot_.paddle_thrust(Vt, r * half_b);
      const double tl = gain * robot_.paddle_thrust(-Vt, -r * half_b);
      const double f = (tr - tl) * half_b - (robot_.damping_n + robot_.damping_nn * r) * r;
      (f > 0.0 ? rlo : rhi) = r;
    }
    swim_turn_[static_cast<size_t>(k)] = std::max(0.5 * (rlo + rhi), 0.05);
  }
}

std::uint8_t SafetyConstraints::grounding_mask(const ModeState& m) const {
  // A cell grounds the robot over the prediction if it grounds both the mode it is in
  // and the mode it is reconfiguring to (the better of the two, per cell: the target's
  // traction arrives within reconfig_time, about the prediction horizon).
  return static_cast<std::uint8_t>(2 << static_cast<int>(m.mode)) |
         static_cast<std::uint8_t>(2 << static_cast<int>(m.target));
}

std::array<double, 2> SafetyConstraints::command_scale(const SimState& st) const {
  const bool afloat = model_->depth(st.body.x, st.body.y) >= robot_.float_depth();
  if (afloat) return {swim_speed_[static_cast<size_t>(st.mode.mode)], swim_turn_[static_cast<size_t>(st.mode.mode)]};
  return {robot_.track_speed_max, robot_.turn_rate_max};
}

void SafetyConstraints::hull_cell_distance(double px, double py, double c, double s, double qx0, double qy0,
                                           double h, Hit& out) const {
  const double hl = 0.5 * robot_.hull_length, hw = 0.5 * robot_.hull_width;
  double qx = qx0, qy = qy0, cbx = 0.0, cby = 0.0, qbx = 0.0, qby = 0.0;
  // Alternating projections between the hull rectangle and the cell square (both
  // convex): converges to the pair of nearest points when they are apart.
  for (int it = 0; it < 4; ++it) {
    const double dx = qx - px, dy = qy - py;
    qbx = c * dx + s * dy;
    qby = -s * dx + c * dy;
    cbx = clampd(qbx, -hl, hl);
    cby = clampd(qby, -hw, hw);
    const double cwx = px + c * cbx - s * cby, cwy = py + s * cbx + c * cby;
    qx = clampd(cwx, qx0 - h, qx0 + h);
    qy = clampd(cwy, qy0 - h, qy0 + h);
  }
  const double dx = qx - px, dy = qy - py;
  qbx = c * dx + s * dy;
  qby = -s * dx + c * dy;
  cbx = clampd(qbx, -hl, hl);
  cby = clampd(qby, -hw, hw);
  out.d = std::hypot(qbx - cbx, qby - cby);
  out.cx = cbx;
  out.cy = cby;
  out.qx = qbx;
  out.qy = qby;
  if (out.d <= 1e-9) {  // overlapping: push away from the cell centre
    const double ex = qx0 - px, ey = qy0 - py;
    out.qx = c * ex + s * ey;
    out.qy = -s * ex + c * ey;
    out.cx = clampd(out.qx, -hl, hl);
    out.cy = clampd(out.qy, -hw, hw);
    out.d = 0.0;
  }
}

void SafetyConstraints::build(const EnvCore& env, ConstraintSet& out) const {
  const Simulator& sim = env.sim();
  if (sim.terrain_model().get() != model_.get())
    throw std::invalid_argument("env: its simulator runs on a different terrain than this SafetyConstraints");
  const SimState st = sim.state();
  const auto& vs = sim.vessel_states();
  build(st, vs.data(), static_cast<int>(vs.size()), env.domain_at(st.body.x, st.body.y), out);
}

void SafetyConstraints::build(const SimState& st, const VesselState* vessels, int n_vessels, int domain,
                              ConstraintSet& out) const {
  out.clear();
  out.lo = params_.lo;
  out.hi = params_.hi;
  const SafetyParams& P = params_;
  const BodyState& b = st.body;
  if (!std::isfinite(b.x) || !std::isfinite(b.y) || !std::isfinite(b.yaw) || !std::isfinite(b.u) ||
      !std::isfinite(b.v) || !std::isfinite(b.r))
    throw std::invalid_argument("state: non-finite robot pose or velocity");
  const double c = std::cos(b.yaw), s = std::sin(b.yaw);
  const double df = robot_.float_depth();
  const bool afloat = model_->depth(b.x, b.y) >= df;
  const std::array<double, 2> scale = command_scale(st);
  const double vs_ = scale[0], ws_ = scale[1];
  const double brake = afloat ? P.brake_water : P.brake_ground;
  const double kr = afloat ? P.response_water : P.response_ground;
  const double t_ref = afloat ? std::fabs(st.v_ref) / robot_.accel_max : 0.0;
  // Sway decay time afloat, (m + Y_vdot) / Y_v; on the ground lateral friction stops it.
  const double tau_sway = afloat ? (robot_.mass + robot_.added_mass_y) / robot_.damping_y : 0.0;
  // Yaw decay time afloat, (I_z + N_rdot) / N_r.
  const double tau_yaw = afloat ? (robot_.inertia_zz() + robot_.added_mass_n) / robot_.damping_n : 0.0;
  auto priority = [&P](ConstraintKind k) {
    switch (k) {
      case ConstraintKind::Obstacle: case ConstraintKind::Vessel: case ConstraintKind::Boundary:
        return P.priority_collision;
      case ConstraintKind::Shore: case ConstraintKind::Grounding: return P.priority_terrain;
      default: return 1.0;
    }
  };
  // Unit normal from the hull point to the hazard point (body frame); at contact, the
  // direction of the hazard point from the centre.
  auto unit_normal = [](const Hit& hit, double& nx, double& ny) {
    const double ex = hit.qx - hit.cx, ey = hit.qy - hit.cy;
    const double en = std::hypot(ex, ey);
    if (en > 1e-9) {
      nx = ex / en;
      ny = ey / en;
    } else {
      const double r = std::hypot(hit.qx, hit.qy);
      nx = r > 1e-9 ? hit.qx / r : 1.0;
      ny = r > 1e-9 ? hit.qy / r : 0.0;
    }
  };
  auto add_barrier = [&](const Hit& hit, double qdot_bx, double qdot_by, ConstraintKind kind) {
    double nx, ny;
    unit_normal(hit, nx, ny);
    // Measured approach speed of the pair now (hull point velocity from u, v, r), split
    // into the part the command controls (surge and yaw: stopped by braking) and the
    // sway, which no command stops (it decays with the sway time constant afloat).
    // Afloat the yaw part decays like the sway (the paddles turn the hull slowly), so it
    // is kept apart from the surge there; on the ground the tracks stop both at once.
    const double w_surge = nx * b.u - (nx * qdot_bx + ny * qdot_by);
    const double w_yaw = ny * (b.r * hit.cx) - nx * (b.r * hit.cy);
    const double w_sway = ny * b.v;
    const double w_cmd = afloat ? w_surge : w_surge + w_yaw;
    double dbrake = w_cmd > 0.0 ? w_cmd * (t_ref + w_cmd / (2.0 * brake)) : 0.0;
    if (w_sway > 0.0) dbrake += w_sway * tau_sway;
    if (afloat && w_yaw > 0.0) dbrake += w_yaw * tau_yaw;
    const double h = hit.d - P.margin - dbrake;
    // Commanded part (a fraction kr of it takes effect) and measured part of the hull
    // point's velocity; the sway is never commanded, it stays measured.
    const double a0 = kr * nx * vs_;
    const double a1 = kr * (ny * hit.cx - nx * hit.cy) * ws_;
    const double measured = (1.0 - kr) * (nx * (b.u - b.r * hit.cy) + ny * (b.r * hit.cx)) + ny * b.v;
    const double bb = P.gamma * h + nx * qdot_bx + ny * qdot_by - measured;
    out.add(a0, a1, bb, kind, hit.d, priority(kind));
  };

  // ---- the swept stopping region: the hull's poses while it follows the backup command
  // a_b until it stops (P.swept_stop; else only the pose now). Backup: on the ground the
  // stop command (the tracks follow the rate-limited reference: surge decelerates at >=
  // brake_ground, yaw at >= brake_ground / circ); afloat full reverse paddling within
  // the box and the stability limit (surge: the belt reference lag t_ref, then
  // brake_water), the sway and yaw relative to the water decaying with tau_sway and
  // tau_yaw, the water current carrying the hull. The static rows are then
  //   k A_c (a - a_b) <= gamma (d_sweep - margin),
  // d_sweep the smallest hull-to-hazard distance over the poses, A_c the command's
  // effect on the approach speed of the hull point nearest the hazard (at the pose
  // where the smallest distance is), taken rigidly with the hull now: a_b satisfies
  // every static row while the swept region is clear, so these rows never contradict
  // each other, and following a_b keeps the region clear (its poses are the tail of
  // the present ones).
  const Terrain& t = model_->terrain();
  const GridGeometry& g = t.geometry();
  const double res = g.resolution, h = 0.5 * res;
  const double hl = 0.5 * robot_.hull_length, hw = 0.5 * robot_.hull_width;
  const double circ = std::hypot(hl, hw);
  const Cell c_here = model_->clamp_cell(b.x, b.y);
  const double theta_here = afloat ? 0.0 : t.slope_at(c_here.iy, c_here.ix);
  double vlim_stab = 1.0 - (1.0 - P.slope_speed_min) *
                               clampd((theta_here - P.slope_start) / (P.slope_full - P.slope_start), 0.0, 1.0);
  if (domain == static_cast<int>(Domain::Transition)) vlim_stab = std::min(vlim_stab, P.transition_speed);
  struct Pose { double x, y, c, s; };
  constexpr int kMaxPoses = 25;
  std::array<Pose, kMaxPoses> poses;
  int n_poses = 1;
  poses[0] = Pose{b.x, b.y, c, s};
  double a_b0 = 0.0;
  double sweep_ext = 0.0;  // farthest pose centre from the centre now (m)
  double sweep_T = 0.0, sweep_ds = 0.0;  // duration of the sweep and its pose spacing (s)
  if (P.swept_stop) {
    const double cur_x = afloat ? st.current_x : 0.0, cur_y = afloat ? st.current_y : 0.0;
    // Velocities relative to the water afloat (the current carries the hull on top).
    const double u0 = b.u - (c * cur_x + s * cur_y), v0 = afloat ? b.v - (-s * cur_x + c * cur_y) : 0.0;
    const double r0 = b.r;
    const double au = std::fabs(u0), ar = std::fabs(r0), av = std::fabs(v0);
    const double alpha_r = P.brake_ground / circ;
    double T = 0.0;
    if (afloat) {
      if (au > 1e-3) {
        a_b0 = u0 > 0.0 ? -std::min({1.0, -P.lo[0], vlim_stab}) : std::min({1.0, P.hi[0], vlim_stab});
        // (Full reverse decelerates the swimming hull by ~0.5 m/s^2, thrust plus drag:
        // brake_water 0.3 is below it.)
        T = std::max(T, t_ref + au / P.brake_water);
      }
      if (av > 1e-3) T = std::max(T, 3.0 * tau_sway);
      if (ar > 1e-3) T = std::max(T, 3.0 * tau_yaw);
      if (std::hypot(cur_x, cur_y) > 1e-3) T = std::max(T, 1e-3);
    } else {
      T = std::max(au / P.brake_ground, ar / alpha_r);
    }
    T = std::min(T, 8.0);
    if (T > 1e-6) {
      const int n = std::min(kMaxPoses - 1, std::max(1, static_cast<int>(std::ceil(T / 0.1))));
      const double ds = T / n;
      sweep_T = T;
      sweep_ds = ds;
      constexpr int kSub = 4;
      const double dt = ds / kSub;
      double x = b.x, y = b.y, yaw = b.yaw, tt = 0.0;
      auto surge = [&](double tm) {  // water- or ground-relative surge speed at time tm
        if (afloat) {
          if (tm <= t_ref) return u0;
          const double left = au - P.brake_water * (tm - t_ref);
          return left > 0.0 ? std::copysign(left, u0) : 0.0;
        }
        const double left = au - P.brake_ground * tm;
        return left > 0.0 ? std::copysign(left, u0) : 0.0;
      };
      auto yawrate = [&](double tm) {
        if (afloat) return r0 * std::exp(-tm / tau_yaw);
        const double left = ar - alpha_r * tm;
        return left > 0.0 ? std::copysign(left, r0) : 0.0;
      };
      for (int j = 1; j <= n; ++j) {
        for (int q = 0; q < kSub; ++q) {
          const double tm = tt + 0.5 * dt;
          const double uu = surge(tm), vv = afloat ? v0 * std::exp(-tm / tau_sway) : 0.0, rr = yawrate(tm);
          const double ym = yaw + 0.5 * dt * rr;
          const double cm = std::cos(ym), sm = std::sin(ym);
          x += dt * (cm * uu - sm * vv + cur_x);
          y += dt * (sm * uu + cm * vv + cur_y);
          yaw += dt * rr;
          tt += dt;
        }
        poses[static_cast<size_t>(j)] = Pose{x, y, std::cos(yaw), std::sin(yaw)};
        sweep_ext = std::max(sweep_ext, std::hypot(x - b.x, y - b.y));
      }
      n_poses = n + 1;
    }
  }
  const double a_b1 = 0.0;
  // A hit at pose j (its body frame) moved into the body frame now.
  auto to_now = [&](const Hit& hj, int j) {
    if (j == 0) return hj;
    const Pose& pj = poses[static_cast<size_t>(j)];
    auto tr = [&](double px, double py, double& ox, double& oy) {
      const double wx = pj.x + pj.c * px - pj.s * py - b.x, wy = pj.y + pj.s * px + pj.c * py - b.y;
      ox = c * wx + s * wy;
      oy = -s * wx + c * wy;
    };
    Hit o = hj;
    tr(hj.cx, hj.cy, o.cx, o.cy);
    tr(hj.qx, hj.qy, o.qx, o.qy);
    return o;
  };
  // The static row of a hit (already in the body frame now) with its swept distance.
  auto add_static = [&](const Hit& hit, ConstraintKind kind) {
    if (!P.swept_stop) {
      add_barrier(hit, 0.0, 0.0, kind);
      return;
    }
    double nx, ny;
    unit_normal(hit, nx, ny);
    const double a0 = kr * nx * vs_;
    const double a1 = kr * (ny * hit.cx - nx * hit.cy) * ws_;
    const double shift = P.backup_credit ? a0 * a_b0 + a1 * a_b1 : 0.0;
    out.add(a0, a1, P.gamma * (hit.d - P.margin) + shift, kind, hit.d, priority(kind));
  };

  // ---- static hazards in the window: obstacles, shore, grounding (one row per sector)
  const double reach = P.sense_range + circ + h * 1.41422 + sweep_ext;
  const int S = P.sectors;
  // Grounding rows keep the robot out of shallows it cannot climb in ANY mode (every
  // mode's bit set: theta >= climbable_slope, which the shore bit also marks, so in
  // practice these cells get shore rows); shallows only the current mode cannot climb
  // are left to the mode switch and the risk model (predict() uses the current mode),
  // or a robot swimming to a beach it can climb only in transition mode could never
  // reach the shore to switch.
  constexpr std::uint8_t ground_all = 2 | 4 | 8;
  // best[kind][sector], with the pose index of the smallest distance
  std::array<std::array<Hit, 64>, 3> best;
  std::array<std::array<int, 64>, 3> best_pose{};
  for (auto& v : best) v.fill(Hit{kInf, 0, 0, 0, 0});
  const bool obstacles_near = model_->has_obstacles() && model_->obstacle_distance(b.x, b.y) <= reach + res;
  const GridU8& obs = t.obstacles();
  const int ix0 = std::max(0, static_cast<int>(std::floor((b.x - reach - g.x0) / res)));
  const int ix1 = std::min(g.nx - 1, static_cast<int>(std::floor((b.x + reach - g.x0) / res)));
  const int iy0 = std::max(0, static_cast<int>(std::floor((b.y - reach - g.y0) / res)));
  const int iy1 = std::min(g.ny - 1, static_cast<int>(std::floor((b.y + reach - g.y0) / res)));
  const double reach2 = reach * reach;
  const double cell_r = circ + h * 1.41422;
  Hit hit{};
  for (int iy = iy0; iy <= iy1; ++iy) {
    const double cy = g.cy(iy), dy = cy - b.y;
    for (int ix = ix0; ix <= ix1; ++ix) {
      int k;
      if (obstacles_near && obs(iy, ix)) {
        k = 0;
      } else {
        const std::uint8_t hz = hazard_(iy, ix);
        if (hz & 1) k = 1;
        else if ((hz & ground_all) == ground_all) k = 2;
        else continue;
      }
      const double cx = g.cx(ix), dx = cx - b.x;
      if (dx * dx + dy * dy > reach2) continue;
      // Sector by the cell centre's bearing in the body frame.
      const double bx = c * dx + s * dy, by = -s * dx + c * dy;
      int sec = static_cast<int>(diamond_angle(bx, by) * 0.25 * S);
      if (sec >= S) sec = S - 1;
      Hit& bst = best[static_cast<size_t>(k)][static_cast<size_t>(sec)];
      int& bpose = best_pose[static_cast<size_t>(k)][static_cast<size_t>(sec)];
      for (int j = 0; j < n_poses; ++j) {
        const Pose& pj = poses[static_cast<size_t>(j)];
        // Cheap lower bound on the hull-to-cell distance before the exact one.
        const double lb = std::hypot(cx - pj.x, cy - pj.y) - cell_r;
        if (lb >= bst.d) continue;
        hull_cell_distance(pj.x, pj.y, pj.c, pj.s, cx, cy, h, hit);
        if (hit.d < bst.d && (j > 0 || hit.d <= P.sense_range)) {
          bst = hit;
          bpose = j;
        }
      }
    }
  }
  const ConstraintKind kinds[3] = {ConstraintKind::Obstacle, ConstraintKind::Shore, ConstraintKind::Grounding};
  for (int k = 0; k < 3; ++k)
    for (int sec = 0; sec < S; ++sec) {
      const Hit& bst = best[static_cast<size_t>(k)][static_cast<size_t>(sec)];
      if (std::isfinite(bst.d) && bst.d <= P.sense_range)
        add_static(to_now(bst, best_pose[static_cast<size_t>(k)][static_cast<size_t>(sec)]), kinds[k]);
    }

  // ---- vessels: the nearest max_vessels within vessel_range
  if (n_vessels > 0 && P.max_vessels > 0) {
    struct VHit { Hit hit; double vbx, vby; double d_now; };
    std::vector<VHit> vh;
    // Nearest points of the hull at pose (px, py, pc, ps) and a disc at (vx_, vy_) of
    // radius rad, in that pose's body frame.
    auto disc_hit = [&](double px, double py, double pc, double ps, double vx_, double vy_, double rad, Hit& hv) {
      const double dx = vx_ - px, dy = vy_ - py;
      const double bx = pc * dx + ps * dy, by = -ps * dx + pc * dy;
      const double cbx = clampd(bx, -hl, hl), cby = clampd(by, -hw, hw);
      const double dc = std::hypot(bx - cbx, by - cby);
      const double d = dc - rad;
      hv.cx = cbx;
      hv.cy = cby;
      if (dc > 1e-9) {  // nearest point of the disc
        hv.qx = cbx + (bx - cbx) * (1.0 - rad / dc);
        hv.qy = cby + (by - cby) * (1.0 - rad / dc);
        if (d <= 0.0) {  // disc overlaps the hull: keep the normal towards its centre
          hv.qx = bx;
          hv.qy = by;
        }
      } else {
        hv.qx = bx;
        hv.qy = by;
      }
      hv.d = std::max(d, 0.0);
      return d;
    };
    // Swept vessel rows: the hull on its backup poses (held at the last one once it has
    // stopped) against the vessel on its constant-velocity track, over at least the
    // prediction horizon; the vessel's motion is inside the distance then.
    const bool swept_v = P.swept_stop && P.swept_vessels;
    for (int i = 0; i < n_vessels; ++i) {
      const VesselState& v = vessels[i];
      Hit hv{};
      const double d = disc_hit(b.x, b.y, c, s, v.x, v.y, v.radius, hv);
      if (d > P.vessel_range) continue;
      if (swept_v) {
        const int m = static_cast<int>(std::ceil(std::max(sweep_T, P.horizon) / 0.1 - 1e-9));
        int jbest = 0;
        for (int q = 1; q <= m; ++q) {
          const double tq = std::min(q * 0.1, 8.0);
          const int j = sweep_ds > 0.0 ? std::min(n_poses - 1, static_cast<int>(std::lround(tq / sweep_ds))) : 0;
          const Pose& pj = poses[static_cast<size_t>(j)];
          Hit hq{};
          disc_hit(pj.x, pj.y, pj.c, pj.s, v.x + v.vx * tq, v.y + v.vy * tq, v.radius, hq);
          if (hq.d < hv.d) {
            hv = hq;
            jbest = j;
          }
        }
        hv = to_now(hv, jbest);
      }
      vh.push_back(VHit{hv, c * v.vx + s * v.vy, -s * v.vx + c * v.vy, d});
    }
    std::sort(vh.begin(), vh.end(), [](const VHit& a, const VHit& bb) { return a.hit.d < bb.hit.d; });
    const size_t nv = std::min(vh.size(), static_cast<size_t>(P.max_vessels));
    for (size_t i = 0; i < nv; ++i) {
      if (swept_v) add_static(vh[i].hit, ConstraintKind::Vessel);
      else add_barrier(vh[i].hit, vh[i].vbx, vh[i].vby, ConstraintKind::Vessel);
    }
  }

  // ---- map boundary: the centre must stay within the cell-centre extent (the
  // simulator's out-of-bounds test), kept by the two nearest edges in range (over the
  // swept poses).
  {
    const double ex0 = g.cx(0), ex1 = g.cx(g.nx - 1), ey0 = g.cy(0), ey1 = g.cy(g.ny - 1);
    struct Edge { double d, nwx, nwy; int j; };
    Edge edges[4] = {{kInf, -1.0, 0.0, 0}, {kInf, 1.0, 0.0, 0}, {kInf, 0.0, -1.0, 0}, {kInf, 0.0, 1.0, 0}};
    for (int j = 0; j < n_poses; ++j) {
      const Pose& pj = poses[static_cast<size_t>(j)];
      const double de[4] = {pj.x - ex0, ex1 - pj.x, pj.y - ey0, ey1 - pj.y};
      for (int e = 0; e < 4; ++e)
        if (de[e] < edges[e].d) {
          edges[e].d = de[e];
          edges[e].j = j;
        }
    }
    std::sort(edges, edges + 4, [](const Edge& a, const Edge& bb) { return a.d < bb.d; });
    for (int i = 0; i < 2; ++i) {
      if (edges[i].d > P.sense_range) continue;
      Hit he{};
      he.d = std::max(edges[i].d, 0.0);
      const Pose& pj = poses[static_cast<size_t>(edges[i].j)];
      const double wx = pj.x - b.x, wy = pj.y - b.y;
      he.cx = c * wx + s * wy;
      he.cy = -s * wx + c * wy;
      // A point beyond the edge along its outward normal, in the body frame.
      const double nbx = c * edges[i].nwx + s * edges[i].nwy, nby = -s * edges[i].nwx + c * edges[i].nwy;
      he.qx = he.cx + nbx * std::max(he.d, 1e-3);
      he.qy = he.cy + nby * std::max(he.d, 1e-3);
      add_static(he, ConstraintKind::Boundary);
    }
  }

  // ---- shoreline stability
  {
    const Cell cc = model_->clamp_cell(b.x, b.y);
    double theta = 0.0;
    if (!afloat) theta = t.slope_at(cc.iy, cc.ix);
    const double f = clampd((theta - P.slope_start) / (P.slope_full - P.slope_start), 0.0, 1.0);
    double vlim = 1.0 - (1.0 - P.slope_speed_min) * f;
    double wlim = 1.0 - (1.0 - P.slope_turn_min) * f;
    if (domain == static_cast<int>(Domain::Transition)) {
      vlim = std::min(vlim, P.transition_speed);
      wlim = std::min(wlim, P.transition_turn);
    }
    // Turn authority on the ground (P.turn_grip): a skid turn needs the belts' force
    // difference to beat the yaw resistance M_r = mu N L / 4 while their sum holds the
    // hull against gravity along the body, G = W sin(pitch). With each track's grip
    // f = min(mu eta N / 2, track_force_max force_gain) (the mode's traction on the cell,
    // wet soil as the dynamics apply it), the largest moment left is (2 f - |G|) B / 2;
    // where it does not beat M_r the hull cannot turn, and a turn command only
    // unbalances the belts: the gripping one carries the hull at its own speed whatever
    // the surge command (crossdomain adversarial episode 25, planar: 23 deg down a slope,
    // (-0.05, -0.26) projected, the hull creeping forward into an obstacle). There the
    // rows forbid turning (|a_w| <= 0), so the surge rows act on a hull that follows them.
    if (!afloat && P.turn_grip) {
      const std::uint8_t mat = model_->material(b.x, b.y);
      const double fg = model_->fin_gain(mat);
      const bool wet = wet_soil(fg, model_->saturated(mat), model_->depth(b.x, b.y));
      const ModeConfig& mc = robot_.modes[static_cast<size_t>(st.mode.mode)];
      const double mu = model_->friction(mat), mu_t = mu * mc.traction(fg, wet);
      const double N = robot_.weight() * std::cos(b.pitch) * std::cos(b.roll);
      const double grip = std::min(0.5 * mu_t * N, robot_.track_force_max * mc.force_gain);
      const double G = robot_.weight() * std::sin(b.pitch);
      if ((2.0 * grip - std::fabs(G)) * 0.5 * robot_.track_gauge <= robot_.yaw_resistance(mu, N)) wlim = 0.0;
    }
    const double nan = std::numeric_limits<double>::quiet_NaN();
    if (vlim < 1.0) {
      out.add(1.0, 0.0, vlim, ConstraintKind::Stability, nan);
      out.add(-1.0, 0.0, vlim, ConstraintKind::Stability, nan);
    }
    if (wlim < 1.0) {
      out.add(0.0, 1.0, wlim, ConstraintKind::Stability, nan);
      out.add(0.0, -1.0, wlim, ConstraintKind::Stability, nan);
    }
  }

  // ---- give-way (water only): head-on or crossing from starboard -> no turn to port
  if (P.give_way && domain == static_cast<int>(Domain::Water) && afloat) {
    bool give = false;
    for (int i = 0; i < n_vessels && !give; ++i) {
      const VesselState& v = vessels[i];
      const double rx = v.x - b.x, ry = v.y - b.y;
      const double dist = std::hypot(rx, ry);
      if (dist > P.give_way_range) continue;
      const double wx = v.vx - b.vx, wy = v.vy - b.vy;
      const double w2 = wx * wx + wy * wy;
      if (w2 < 1e-8) continue;
      const double tcpa = -(rx * wx + ry * wy) / w2;
      if (tcpa <= 0.0 || tcpa > P.give_way_tcpa) continue;
      const double dcpa = std::hypot(rx + wx * tcpa, ry + wy * tcpa);
      if (dcpa > v.radius + circ + P.give_way_cpa) continue;
      const double bearing = wrap(std::atan2(ry, rx) - b.yaw);  // > 0: to port (left)
      const double course = wrap(v.heading - b.yaw - kPi);      // 0: reciprocal course
      const bool head_on = std::fabs(bearing) < P.head_on_angle && std::fabs(course) < P.head_on_angle;
      const bool starboard = bearing < 0.0 && bearing >= -1.9634954084936207;  // 112.5 deg
      if (head_on || starboard) give = true;
    }
    // The rule yields where it would forbid the only escape: it is kept only if the
    // other rows (and the box) leave a command with a_w <= 0 (P.give_way_yields).
    if (give && P.give_way_yields && !P.give_way_soft &&
        !feasible_2d(out, P.backup_credit ? a_b0 : 0.0, P.backup_credit ? a_b1 : 0.0, true))
      give = false;
    if (give)
      out.add(0.0, 1.0, 0.0, ConstraintKind::GiveWay, std::numeric_limits<double>::quiet_NaN(), 1.0,
              P.give_way_soft ? P.give_way_penalty : 0.0);
  }
}

ContactPrediction SafetyConstraints::predict(const EnvCore& env, double a_v, double a_w) const {
  const Simulator& sim = env.sim();
  if (sim.terrain_model().get() != model_.get())
    throw std::invalid_argument("env: its simulator runs on a different terrain than this SafetyConstraints");
  const auto& vs = sim.vessel_states();
  return predict(sim.state(), vs.data(), static_cast<int>(vs.size()), a_v, a_w);
}

ContactPrediction SafetyConstraints::predict(const SimState& st, const VesselState* vessels, int n_vessels,
                                             double a_v, double a_w) const {
  if (!std::isfinite(a_v)) throw std::invalid_argument("a_v: must be finite");
  if (!std::isfinite(a_w)) throw std::invalid_argument("a_w: must be finite");
  const BodyState& b = st.body;
  if (!std::isfinite(b.x) || !std::isfinite(b.y) || !std::isfinite(b.yaw))
    throw std::invalid_argument("state: non-finite robot pose");
  a_v = clampd(a_v, -1.0, 1.0);
  a_w = clampd(a_w, -1.0, 1.0);
  const std::array<double, 2> scale = command_scale(st);
  const double hl = 0.5 * robot_.hull_length, hw = 0.5 * robot_.hull_width;
  const Terrain& t = model_->terrain();
  const GridGeometry& g = t.geometry();
  const double res = g.resolution;
  const bool afloat = model_->depth(b.x, b.y) >= robot_.float_depth();
  const double dvx = afloat ? st.current_x : 0.0, dvy = afloat ? st.current_y : 0.0;
  const std::uint8_t ground_mask = grounding_mask(st.mode);
  ContactPrediction out;
  out.t_collision = kInf;
  out.t_grounding = kInf;
  out.clearance = std::min(params_.sense_range,
                           std::max(0.0, model_->obstacle_distance(b.x, b.y) - std::hypot(hl, hw) - 0.5 * res * 1.41422));
  // Velocity: from the measured one towards the command at the rate limits.
  double v = b.u, w = b.r;
  const double v_cmd = a_v * scale[0], w_cmd = a_w * scale[1];
  double x = b.x, y = b.y, yaw = b.yaw;
  const double dt = params_.predict_dt;
  const int n = static_cast<int>(std::ceil(params_.horizon / dt - 1e-9));
  auto hazard_under = [&](double px, double py) {
    const Cell cc = model_->clamp_cell(px, py);
    const std::uint8_t hz = hazard_(cc.iy, cc.ix);
    return (hz & 1) || (hz & ground_mask) == ground_mask;
  };
  for (int k = 1; k <= n; ++k) {
    const double tk = k * dt;
    const double dv = clampd(v_cmd - v, -robot_.accel_max * dt, robot_.accel_max * dt);
    const double dw = clampd(w_cmd - w, -robot_.yaw_accel_max * dt, robot_.yaw_accel_max * dt);
    v += dv;
    w += dw;
    const double c = std::cos(yaw + 0.5 * w * dt), s = std::sin(yaw + 0.5 * w * dt);
    x += dt * (v * c + dvx);
    y += dt * (v * s + dvy);
    yaw += dt * w;
    if (!std::isfinite(out.t_collision)) {
      bool hit = !model_->in_bounds(x, y) || model_->rectangle_hits_obstacle(x, y, yaw, hl, hw);
      const double cy2 = std::cos(yaw), sy2 = std::sin(yaw);
      for (int i = 0; i < n_vessels && !hit; ++i) {
        const VesselState& vs = vessels[i];
        const double dx = vs.x + vs.vx * tk - x, dy = vs.y + vs.vy * tk - y;
        const double bx = cy2 * dx + sy2 * dy, by = -sy2 * dx + cy2 * dy;
        const double qx = clampd(bx, -hl, hl), qy = clampd(by, -hw, hw);
        hit = (bx - qx) * (bx - qx) + (by - qy) * (by - qy) <= vs.radius * vs.radius;
      }
      if (hit) out.t_collision = tk;
    }
    if (!std::isfinite(out.t_grounding)) {
      const double cy2 = std::cos(yaw), sy2 = std::sin(yaw);
      // The centre and the two bow corners: the hull bears on what it drives onto.
      if (hazard_under(x, y) || hazard_under(x + cy2 * hl - sy2 * hw, y + sy2 * hl + cy2 * hw) ||
          hazard_under(x + cy2 * hl + sy2 * hw, y + sy2 * hl - cy2 * hw))
        out.t_grounding = tk;
    }
    if (std::isfinite(out.t_collision) && std::isfinite(out.t_grounding)) break;
  }
  return out;
}

}  // namespace cdhssrl
