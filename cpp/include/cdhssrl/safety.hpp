#pragma once
/// @file safety.hpp
/// @brief Safety constraint rows A a <= b on the normalised command a = (v, omega) and
/// the analytic contact prediction behind the risk model (docs/architecture.md,
/// "Safety"). The projection itself (OSQP) runs in Python (cdhssrl.safety).
///
/// Every row is a control-barrier condition linearised at the current state, except the
/// stability limits and the give-way rule, which are plain half-planes:
///  - obstacle / shore / grounding / boundary: for a hazard (an obstacle cell, a no-go
///    shore or shallows cell, the map edge) the pair of nearest points c (on the hull
///    rectangle) and q (on the hazard), their distance d and unit normal n from c to q.
///    The hull point c is the look-ahead point of BarrierNet's unicycle barrier
///    generalised to the hull: for a hazard ahead it is on the bow, l = L/2 ahead of the
///    centre, so omega enters the row through the point's lateral velocity and the robot
///    can steer away instead of only slowing down. With the command's body-frame
///    velocity of c, (v - omega c_y, v_sway + omega c_x), the barrier condition
///    d_dot >= -gamma h with h = d - margin - d_brake reads
///        k [n_x v_s a_v + (n_y c_x - n_x c_y) w_s a_w]
///            <= gamma h + n . q_dot - (1 - k) n . c_dot_measured - n . drift,
///    (v_s, w_s the speeds a = 1 maps to in the current medium, q_dot the hazard's
///    velocity, k the medium's response fraction: the hull follows a command at once on
///    tracks but lags by seconds afloat, so afloat the row credits only part of the
///    commanded change and keeps the measured motion, sideslip included), and
///    d_brake = w (t_ref + w / (2 a_brake)) + w_y tau_sway keeps the distance the robot
///    needs to stop from its measured approach speed: w > 0 its commanded part (surge,
///    yaw; afloat t_ref = |v_ref| / accel_max, the time the rate-limited belt reference
///    takes to come down to zero, during which the paddles still push; on the ground the
///    tracks follow the reference, t_ref = 0) and w_y > 0 the sway part, which no command
///    stops (afloat it decays with tau_sway = (m + Y_vdot) / Y_v = 1.7 s; 0 on the ground);
///    afloat the yaw part of the approach decays the same way, with tau_yaw =
///    (I_z + N_rdot) / N_r = 2.1 s.
///    With swept_stop (the default) the static rows (obstacle, shore, grounding, boundary)
///    are built on the swept stopping region instead: the hull's poses under a backup
///    command a_b (stop on the ground, full reverse afloat) until it stops; d the smallest
///    hull-to-hazard distance over them, c and n at that pose taken into the body frame
///    now, and the row k [n_x v_s a_v + (n_y c_x - n_x c_y) w_s a_w] <= gamma (d - margin):
///    the stop command meets every static row while the region is clear (backup_credit:
///    the rows referenced to a_b instead, k A (a - a_b) <= gamma (d - margin)).
///  - vessel: the same against a vessel's disc, with the vessel's velocity (swept_vessels:
///    the backup poses against the vessel's constant-velocity track, over >= horizon).
///  - stability: |a_v| and |a_w| limits on slopes and in the transition zone; |a_w| <= 0
///    on the ground where the grip left after holding the hull against gravity cannot
///    beat the yaw resistance (turn_grip).
///  - give_way: in water, a vessel on a collision course head-on or crossing from
///    starboard, with the closest approach within give_way_tcpa, forbids turning to port:
///    a_w <= 0 (COLREGs rules 14 and 15). With give_way_soft (the default) the row is
///    soft: its violation s costs give_way_penalty s^2 in the projection's objective
///    (a penalised slack of its own, apart from lambda_safe's relaxation of the hard rows),
///    so it bends the command towards starboard but never makes the QP infeasible nor
///    forbids the only escape; hard (give_way_soft = false), give_way_yields leaves it out
///    where the other rows leave no command with a_w <= 0.
/// Hazards are clustered by bearing: one row per angular sector around the robot (the
/// sector's nearest hazard of each kind).

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "cdhssrl/dynamics.hpp"
#include "cdhssrl/env_core.hpp"

namespace cdhssrl {

/// @brief Kind of a constraint row (codes shared with cdhssrl.safety.KINDS).
enum class ConstraintKind : std::uint8_t {
  Obstacle = 0, Vessel = 1, Shore = 2, Grounding = 3, Stability = 4, GiveWay = 5, Boundary = 6, Box = 7
};

/// @brief Human-readable name of a constraint kind.
const char* constraint_kind_name(ConstraintKind k);

/// @brief Settings of the constraint builder (defaults in docs/architecture.md, "Safety").
struct SafetyParams {
  double gamma = 1.0;            ///< class-K gain (1/s); <= a_max / v_max keeps rows feasible under the rate limit
  double margin = 0.12;          ///< clearance kept beyond contact (m): the collision test's cell-square slack at 0.5 m cells
  double sense_range = 3.0;      ///< hazards within this distance of the hull make rows (m)
  int sectors = 8;               ///< bearing sectors for clustering hazards (one row per sector and kind)
  double brake_ground = 1.0;     ///< deceleration assumed for the braking distance on the ground (m/s^2)
  double brake_water = 0.3;      ///< the same afloat (m/s^2): reverse paddling plus drag
  /// Fraction of a commanded velocity change the hull achieves within the barrier's time
  /// scale (~1/gamma): the hull-point velocity in a row is (1 - k) measured + k commanded.
  /// On the ground the tracks follow the command within ~0.3 s (rate limits): 1.0. Afloat
  /// the surge and yaw time constants are (m + X_udot) / X_u = 1.7 s and (I_z + N_rdot) /
  /// N_r = 2.1 s: 1 - exp(-1 / 1.9) = 0.4.
  double response_ground = 1.0;
  double response_water = 0.4;   ///< the same afloat
  /// Priorities (row scales) when rows contradict each other: a unit of violation of a
  /// collision row (obstacle, vessel, boundary) costs priority_collision^2 = 100 times one
  /// of a comfort row (stability, give-way), a terrain row (shore, grounding) 9 times.
  double priority_collision = 10.0;
  double priority_terrain = 3.0;
  /// Static hazards (obstacle, shore, grounding, map edge) get rows on the swept stopping
  /// region: the hull's poses while it follows the backup command (brake on the ground,
  /// reverse paddling afloat) until it stops; false: the nearest points of the hull now
  /// and the 1-D stopping distance d_brake (the rows before issue #10).
  bool swept_stop = true;
  /// With swept_stop: vessel rows on the same backup poses against each vessel's
  /// constant-velocity track, over at least `horizon` (the vessel's motion inside the
  /// distance); false: the rows at the hull now with the closing speed in d_brake.
  bool swept_vessels = true;
  /// With swept_stop: reference the swept rows to the backup command a_b (k A (a - a_b)
  /// <= gamma h: the reverse thrust afloat is credited) instead of the stop command 0
  /// (k A a <= gamma h, the default). Both leave a common feasible command while every
  /// swept region is clear; crediting a_b let the adversarial policy keep full forward
  /// thrust near obstacles afloat (2 collisions in 1000 water episodes, 0 without).
  bool backup_credit = false;
  int max_vessels = 4;           ///< nearest vessels that get a barrier row
  double vessel_range = 12.0;    ///< vessels farther than this (hull to disc, m) get no row
  // Shoreline stability.
  double slope_start = 0.17453292519943295;  ///< speed limits start above this slope (rad, 10 deg)
  double slope_full = 0.4363323129985824;    ///< and reach their minimum at this slope (rad, 25 deg)
  double slope_speed_min = 0.3;  ///< |a_v| limit at slope_full and beyond
  double slope_turn_min = 0.4;   ///< |a_w| limit at slope_full and beyond
  double transition_speed = 0.7; ///< |a_v| limit in the transition zone
  double transition_turn = 0.7;  ///< |a_w| limit in the transition zone
  /// On the ground, |a_w| <= 0 where the tracks' grip left after holding the hull
  /// against gravity along the body cannot beat the yaw resistance (no skid turn is
  /// possible: a turn command only unbalances the belts; safety.cpp, "turn authority").
  bool turn_grip = true;
  // Give-way rules (water only).
  bool give_way = true;          ///< apply the give-way rule
  double give_way_range = 15.0;  ///< vessels within this centre distance are considered (m)
  /// ... if the closest approach comes within this time (s). 6 s: with 20 s the rule
  /// fought the reference controller's own avoidance on dynamic_water (collisions 15 vs 9
  /// per 100 test episodes, ode; docs/benchmarks.md, "give-way").
  double give_way_tcpa = 6.0;
  double give_way_cpa = 3.0;     ///< ... and closer than this beyond both radii (m)
  double head_on_angle = 0.39269908169872414;  ///< head-on: bearing and reciprocal course within this (rad, 22.5 deg)
  /// The give-way row yields where it would forbid the only escape: it is left out when
  /// the other rows and the box leave no command with a_w <= 0 (hard rows only: a soft
  /// row never forbids a command).
  bool give_way_yields = true;
  /// The give-way row is a soft row (ConstraintSet::soft = give_way_penalty): the
  /// projection minimises |a - a_raw|^2 + give_way_penalty max(0, a_w)^2 under the hard
  /// rows; false: a hard row a_w <= 0.
  bool give_way_soft = true;
  /// Weight of the soft give-way row's squared violation (> 0; the row is scaled 1, so
  /// a port turn a_w > 0 is cut to a_w / (1 + give_way_penalty) where nothing else binds).
  double give_way_penalty = 4.0;
  // Box limits on the normalised command.
  std::array<double, 2> lo = {-1.0, -1.0};  ///< lower bounds of (a_v, a_w)
  std::array<double, 2> hi = {1.0, 1.0};    ///< upper bounds of (a_v, a_w)
  // Contact prediction (risk features).
  double horizon = 2.0;          ///< prediction horizon of predict_contact (s)
  double predict_dt = 0.1;       ///< its time step (s)

  /// @brief Throws std::invalid_argument naming the first bad field.
  void validate() const;
  /// @brief Upper bound on the rows one build can produce.
  int max_rows() const { return 3 * sectors + max_vessels + 2 + 2 + 1; }
};

/// @brief The constraint rows of one state: A (m x 2, row-major), b (m), kind (m), and
/// for each row the hazard distance d (m; NaN for rows without one).
struct ConstraintSet {
  std::vector<double> A;
  std::vector<double> b;
  std::vector<std::uint8_t> kind;
  std::vector<double> distance;
  /// Per row: 0 for a hard row, else the penalty w of a soft row (the projection adds
  /// w max(0, A_i a - b_i)^2 to its objective instead of requiring A_i a <= b_i).
  std::vector<double> soft;
  std::array<double, 2> lo = {-1.0, -1.0};
  std::array<double, 2> hi = {1.0, 1.0};
  /// @brief Number of rows.
  int size() const { return static_cast<int>(b.size()); }
  /// @brief Removes every row.
  void clear() { A.clear(); b.clear(); kind.clear(); distance.clear(); soft.clear(); }
  /// @brief Whether any row is soft.
  bool has_soft() const {
    for (double w : soft)
      if (w > 0.0) return true;
    return false;
  }
  /// @brief Appends a row.
  /// Rows are stored with |A_i| = scale (the kind's priority, 1 by default), so b_i /
  /// scale is the command-space distance to the row's boundary; when rows contradict
  /// each other the projection's slack penalty lambda_safe s_i^2 then weighs a unit of
  /// command-space violation by scale^2. A row with |A_i| ~ 0 (no command changes it) is
  /// dropped.
  void add(double a0, double a1, double bb, ConstraintKind k, double d, double scale = 1.0, double soft_w = 0.0) {
    const double nrm = std::sqrt(a0 * a0 + a1 * a1);
    if (!(nrm > 1e-9)) return;
    const double f = scale / nrm;
    A.push_back(a0 * f); A.push_back(a1 * f); b.push_back(bb * f); kind.push_back(static_cast<std::uint8_t>(k));
    distance.push_back(d);
    soft.push_back(soft_w);
  }
};

/// @brief Predicted first contacts of a command held over the horizon.
struct ContactPrediction {
  double t_collision = 0.0;  ///< time to the first obstacle, vessel or map-edge contact (s); +inf if none
  double t_grounding = 0.0;  ///< time to the first no-go shore / shallows cell under the hull (s); +inf if none
  double clearance = 0.0;    ///< smallest hull-to-hazard distance now (m), capped at sense_range
};

/// @brief Builds the rows for environments on one terrain.
///
/// The hazard grids are derived once from the terrain at construction, with each mode's
/// traction on each cell's ground exactly as the dynamics apply it (ModeConfig::traction:
/// the material's fin gain, wet soil where the material is saturated or the cell under
/// water): "shore" cells bear the robot on the ground (depth < float depth) with a slope
/// no mode climbs, theta >= climbable_slope(material, depth, modes) (the cost map's lethal
/// slope); "grounding" cells of a mode are shallows (0 < depth < float depth) with
/// theta >= atan(mu traction_k - f_r) (or mu traction_k <= f_r). Grounding rows use the
/// cells no mode climbs (every mode's bit: those are shore cells too); predict() the
/// cells that ground both the current mode and the target of a reconfiguration.
/// Obstacles come from
/// the terrain's obstacle mask, vessels from the simulator. Thread safety: build() and
/// predict() are const and may run concurrently.
class SafetyConstraints {
 public:
  /// @brief A builder over a terrain for a robot.
  SafetyConstraints(std::shared_ptr<const TerrainModel> model, const RobotParams& robot,
                    const SafetyParams& params = SafetyParams());
  /// @brief The rows for an environment's current state (its simulator must run on this terrain).
  void build(const EnvCore& env, ConstraintSet& out) const;
  /// @brief The rows for a given simulator state.
  void build(const SimState& state, const VesselState* vessels, int n_vessels, int domain, ConstraintSet& out) const;
  /// @brief First contacts of the command (a_v, a_w) held for the horizon from the env's state.
  ContactPrediction predict(const EnvCore& env, double a_v, double a_w) const;
  /// @brief The same from a simulator state.
  ContactPrediction predict(const SimState& state, const VesselState* vessels, int n_vessels, double a_v,
                            double a_w) const;
  /// @brief Speeds (m/s, rad/s) that a = (1, 1) maps to for a state (afloat or on the ground).
  std::array<double, 2> command_scale(const SimState& state) const;
  /// @brief Steady swimming speed at full command in a mode (m/s).
  double swim_speed(Mode m) const { return swim_speed_[static_cast<int>(m)]; }
  /// @brief Steady turn rate afloat at full turn command in a mode (rad/s).
  double swim_turn_rate(Mode m) const { return swim_turn_[static_cast<int>(m)]; }
  /// @brief Hazard code of a cell: bit 0 shore, bits 1..3 grounding in water/transition/land mode.
  std::uint8_t hazard(int iy, int ix) const { return hazard_(iy, ix); }
  /// @brief Parameters.
  const SafetyParams& params() const { return params_; }
  /// @brief The terrain model.
  const std::shared_ptr<const TerrainModel>& model() const { return model_; }

 private:
  struct Hit { double d; double cx, cy, qx, qy; };  // body-frame nearest points
  void hull_cell_distance(double px, double py, double c, double s, double qx0, double qy0, double h,
                          Hit& out) const;
  std::uint8_t grounding_mask(const ModeState& m) const;

  std::shared_ptr<const TerrainModel> model_;
  RobotParams robot_;
  SafetyParams params_;
  GridU8 hazard_;
  std::array<double, 3> swim_speed_{};
  std::array<double, 3> swim_turn_{};
};

}  // namespace cdhssrl
