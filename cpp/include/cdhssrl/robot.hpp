#pragma once
/// @file robot.hpp
/// @brief The tracked amphibious robot: parameters, modes, the command law and the mode
/// (reconfiguration) state machine. Shared by both dynamics backends.

#include <array>
#include <cmath>
#include <cstdint>

#include "cdhssrl/grid.hpp"

namespace cdhssrl {

/// @brief Physical mode of the robot (DESIGN.md "Domains and modes"): the actuation
/// configuration, not a label. Values match Domain (water 0, transition 1, land 2).
enum class Mode : std::uint8_t { Water = 0, Transition = 1, Land = 2 };

/// @brief Human-readable name of a mode.
inline const char* mode_name(Mode m) {
  switch (m) {
    case Mode::Water: return "water";
    case Mode::Transition: return "transition";
    case Mode::Land: return "land";
  }
  return "unknown";
}

/// @brief Actuation configuration of one mode: efficiencies per medium and a speed cap.
///
/// The robot swims with paddle fins on its tracks. Water mode: fins deployed, belts
/// slackened for paddling, high gear. Transition mode ("tracks and paddles together"):
/// fins deployed, belts tensioned, climbing gear; the fins paddle and, on soil, bite like
/// tall grousers. Land mode: fins folded flat onto the belt, only its 14 mm grousers
/// remain. docs/architecture.md ("Commands and modes") sources every value. The fields:
///  - swim_efficiency: the paddling thrust (fraction of the deployed-fin paddle area);
///  - traction_efficiency: the longitudinal ground friction coefficient of the tracks on
///    firm, dry ground (the material table's mu is the reference track's: 1);
///  - speed_cap: the belt speed limit (m/s);
///  - force_gain: the track force limit (gear ratio);
///  - fin_engagement: the share of the material's fin gain (Material::fin_gain) the mode
///    realises on soil: 1 with fins out on tensioned belts, 0 with fins folded or belts
///    slack (they ratchet over the sprocket before the fins can shear the soil);
///  - wet_soil_traction: multiplier on wet soil (saturated, or any soil under water).
struct ModeConfig {
  double swim_efficiency = 1.0;      ///< paddle thrust multiplier in [0, 1]
  double traction_efficiency = 1.0;  ///< ground traction (mu) multiplier on firm dry ground, [0, 1]
  double speed_cap = 1.5;            ///< belt speed limit in this mode (m/s)
  double force_gain = 1.0;           ///< track force limit multiplier (gear ratio)
  double fin_engagement = 0.0;       ///< share of the fin gain realised on soil, [0, 1]
  double wet_soil_traction = 1.0;    ///< traction multiplier on wet soil, [0, 1]

  /// @brief Multiplier of the material's mu for this mode: traction_efficiency x
  /// (1 + fin_engagement (fin_gain - 1)) x (wet_soil_traction on wet soil).
  /// @param fin_gain Material::fin_gain of the ground (> 1: soil).
  /// @param wet_soil whether the ground is wet soil (saturated, or soil under water).
  double traction(double fin_gain, bool wet_soil) const {
    return traction_efficiency * (1.0 + fin_engagement * (fin_gain - 1.0)) * (wet_soil ? wet_soil_traction : 1.0);
  }
};

/// @brief Whether ground is wet soil: soil (fin_gain > 1) that is saturated or under
/// water (depth > 0).
inline bool wet_soil(double fin_gain, bool saturated, double depth) {
  return fin_gain > 1.0 && (saturated || depth > 0.0);
}

/// @brief Parameters of the tracked amphibious robot, preset to a Jackal-sized platform.
///
/// Body frame: x forward, y left, z up, origin at the centre of mass. Every default is
/// sourced or derived in its comment; docs/architecture.md ("Simulator") repeats them.
/// REFERENCE.md's "small amphibious robot" (10 kg, 0.0155 m^3) is the source of the
/// speed, turn-rate and force limits and of the surge/sway hydrodynamic coefficients,
/// which are scaled by the mass ratio m / 10 kg = 2.0 (added mass scales with the
/// displaced volume, i.e. with mass for a floating hull; damping is scaled the same way).
struct RobotParams {
  // ---- mass and hull ------------------------------------------------------------
  /// Mass (kg). A sealed-hull tracked platform in the Jackal footprint (Clearpath Jackal:
  /// 17 kg on wheels); tracks and sealing add ~3 kg.
  double mass = 20.0;
  /// Hull envelope length (m), tracks included: fits BARN's Jackal C-space footprint
  /// (0.51 x 0.43 m).
  double hull_length = 0.50;
  /// Hull envelope width (m), tracks included (Jackal footprint 0.43 m).
  double hull_width = 0.42;
  /// Hull envelope height (m): gives a floating freeboard of 0.25 - draft = 0.15 m.
  double hull_height = 0.25;
  /// Height of the centre of mass above the hull bottom (m): below the geometric centre
  /// (0.125) because batteries and drive trains sit low. Metacentric height afloat:
  /// KB + BM - KG = T/2 + W^2/(12 T) - 0.09 = 0.112 m > 0 (stable).
  double cg_height = 0.09;

  // ---- tracks ----------------------------------------------------------------------
  /// Track gauge B (m), centre to centre: hull_width - track_width (tracks flush with
  /// the hull sides).
  double track_gauge = 0.34;
  /// Track (belt) width (m).
  double track_width = 0.08;
  /// Ground contact length of each track (m): hull length less 0.05 m idler overhang at
  /// bow and stern.
  double track_contact_length = 0.40;
  /// Paddle (deployed fin) height on the belt (m). Land mode folds the fins, see modes.
  double paddle_height = 0.04;
  /// Paddle pitch along the belt (m): paddles per run N_p = contact_length / pitch = 8.
  double paddle_pitch = 0.05;
  /// Drag coefficient of a paddle: flat plate normal to the flow, C_D ~ 1.17-1.28
  /// (Hoerner, "Fluid-Dynamic Drag", 1965).
  double paddle_drag_coef = 1.28;
  /// Shroud factor of the upper run (0..1): the fraction of the upper-run paddles'
  /// reverse thrust that remains. The upper run lies above the floating waterline
  /// (0.11-0.16 m vs a 0.095 m draft) under a side shroud; 0.1 covers splash and trim.
  double shroud_factor = 0.1;
  /// Belt speed limit (m/s) (REFERENCE.md small amphibious robot: v_max 1.5 m/s).
  double track_speed_max = 1.5;
  /// Turn-rate limit (rad/s) (REFERENCE.md small amphibious robot: omega_max 2.0 rad/s).
  double turn_rate_max = 2.0;
  /// Track force limit per side (N) (REFERENCE.md small amphibious robot: 80 N per side).
  double track_force_max = 80.0;
  /// Skid-steer expansion factor chi >= 1: omega = (V_r - V_l) / (chi B). Mid-range of
  /// the values measured for skid-steer and tracked robots (about 1.2-1.6: Martinez et
  /// al., IJRR 24(10), 2005; Mandow et al., IROS 2007).
  double skid_expansion = 1.5;
  /// Command rate limit on v (m/s^2): 0 to full speed in 1 s, below the traction limit
  /// mu g of every material with mu >= 0.25 (2.5 m/s^2).
  double accel_max = 1.5;
  /// Command rate limit on omega (rad/s^2): 0 to full turn rate in 0.5 s.
  double yaw_accel_max = 4.0;

  // ---- water -----------------------------------------------------------------------
  /// Water density (kg/m^3): fresh water 997.8 (REFERENCE.md); sea water 1025.
  double water_density = 997.8;
  /// Gravity (m/s^2).
  double gravity = 9.81;
  /// Fossen added mass in surge X_udot (kg): REFERENCE 10.5 kg x 2.0.
  double added_mass_x = 21.0;
  /// Added mass in sway Y_vdot (kg): REFERENCE 24.7 kg x 2.0.
  double added_mass_y = 49.4;
  /// Added inertia in yaw N_rdot (kg m^2): strip theory from the sway term,
  /// Y_vdot L^2 / 12 = 1.029. (REFERENCE 28.57 x 2.0 = 57.1 kg m^2 is 80 times the
  /// hull's own yaw inertia, 0.71 kg m^2; with it the robot could not turn in water,
  /// about 0.05 rad/s at full differential. See docs/architecture.md.)
  double added_mass_n = 1.029;
  /// Linear surge damping X_u (N s/m): REFERENCE 12.03 x 2.0.
  double damping_x = 24.06;
  /// Linear sway damping Y_v (N s/m): REFERENCE 20.22 x 2.0.
  double damping_y = 40.44;
  /// Linear yaw damping N_r (N m s): strip theory Y_v L^2 / 12 = 0.8425 (REFERENCE
  /// 16.18 x 2.0 = 32.4, see added_mass_n).
  double damping_n = 0.8425;
  /// Quadratic surge damping X_uu (N s^2/m^2): REFERENCE 28.18 x 2.0.
  double damping_xx = 56.36;
  /// Quadratic sway damping Y_vv (N s^2/m^2): REFERENCE 29.66 x 2.0.
  double damping_yy = 59.32;
  /// Quadratic yaw damping N_rr (N m s^2): strip theory Y_vv L^3 / 32 = 0.2317
  /// (REFERENCE 46.99 x 2.0 = 94.0, see added_mass_n).
  double damping_nn = 0.2317;
  /// Damping ratio of heave, roll and pitch (ODE backend only; the 3-DOF model has no
  /// such motion): linear damping = 2 zeta sqrt(hydrostatic stiffness x inertia).
  double vertical_damping_ratio = 0.5;

  // ---- modes -----------------------------------------------------------------------
  /// Per-mode actuation (index = Mode); docs/architecture.md ("Commands and modes")
  /// gives the derivations.
  ///  - Water: fins deployed (swim 1.0), belts slack (traction 0.5, and the slack belts
  ///    ratchet before the fins can shear soil: fin engagement 0), high gear.
  ///  - Transition: fins deployed (swim 1.0) on tensioned belts (fin engagement 1: the
  ///    material's Reece fin gain, 1.17 on sand, 1.48 on mud), climbing gear 1.5:1 (force
  ///    x 1.5, belt speed cap 1.5 / 1.5 = 1.0 m/s); on firm ground the belt bears on the
  ///    fin tips (traction 0.85).
  ///  - Land: fins folded (swim 0.35 = 0.014 / 0.04, the grousers' share of the fin
  ///    height), full traction on dry ground; on wet soil the folded fins fill the
  ///    grouser spaces and the belt face clogs and skids on the slurry (wet soil x 0.5).
  std::array<ModeConfig, 3> modes = {{
      {1.0, 0.50, 1.5, 1.0, 0.0, 1.0},   // water
      {1.0, 0.85, 1.0, 1.5, 1.0, 1.0},   // transition
      {0.35, 1.00, 1.5, 1.0, 0.0, 0.5},  // land
  }};
  /// Reconfiguration time of a mode change (s): a fin/belt actuator stroke of 1.5 s.
  double reconfig_time = 1.5;
  /// Thrust and track force left during a reconfiguration (fraction): 30 %.
  double reconfig_thrust = 0.3;
  /// Energy of one reconfiguration (J): a 60 W actuator for 1.5 s = 90 J, about five
  /// seconds of full-speed driving on grass (~18 W).
  double reconfig_energy = 90.0;

  // ---- derived quantities -----------------------------------------------------------
  /// @brief Weight m g (N).
  double weight() const { return mass * gravity; }
  /// @brief Roll inertia I_xx = m (W^2 + H^2) / 12 (kg m^2), uniform box.
  double inertia_xx() const { return mass * (hull_width * hull_width + hull_height * hull_height) / 12.0; }
  /// @brief Pitch inertia I_yy = m (L^2 + H^2) / 12 (kg m^2), uniform box.
  double inertia_yy() const { return mass * (hull_length * hull_length + hull_height * hull_height) / 12.0; }
  /// @brief Yaw inertia I_zz = m (L^2 + W^2) / 12 (kg m^2), uniform box.
  double inertia_zz() const { return mass * (hull_length * hull_length + hull_width * hull_width) / 12.0; }
  /// @brief Displaced volume afloat (m^3): Archimedes, m / rho.
  double displaced_volume() const { return mass / water_density; }
  /// @brief Draft (m): depth of the hull bottom below the surface afloat, m / (rho L W).
  double draft() const { return mass / (water_density * hull_length * hull_width); }
  /// @brief Water depth (m) at which the hull floats clear of the ground = the draft.
  /// Use it as CostMapParams::float_depth.
  double float_depth() const { return draft(); }
  /// @brief Paddles on the lower run of one track, N_p = contact_length / pitch.
  double paddles_per_run() const { return std::floor(track_contact_length / paddle_pitch + 1e-9); }
  /// @brief Paddle thrust coefficient of one track, 1/2 rho C_D A_p N_p (N s^2/m^2).
  double paddle_coef() const {
    return 0.5 * water_density * paddle_drag_coef * track_width * paddle_height * paddles_per_run();
  }
  /// @brief Thrust of one track's paddles (N) at belt speed V and water-relative track
  /// speed u (m/s), fins fully deployed and immersed:
  /// k [(V - u)|V - u| - s (V + u)|V + u|] (lower run forward, shrouded upper run back).
  double paddle_thrust(double V, double u) const {
    const double a = V - u, b = V + u;
    return paddle_coef() * (a * std::fabs(a) - shroud_factor * b * std::fabs(b));
  }
  /// @brief Yaw resistance moment M_r = mu_t N L / 4 (N m) for a lateral friction
  /// coefficient mu_t and a normal load N (REFERENCE.md "Tracked vehicles").
  double yaw_resistance(double mu_t, double normal_load) const {
    return mu_t * normal_load * track_contact_length / 4.0;
  }
  /// @brief Configuration of a mode.
  const ModeConfig& mode_config(Mode m) const { return modes[static_cast<int>(m)]; }

  /// @brief Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// @brief Track speeds from a normalised command (REFERENCE.md "Tracked vehicles").
struct TrackCommand {
  double v = 0.0;            ///< commanded forward speed (m/s), after clipping
  double omega = 0.0;        ///< commanded turn rate (rad/s), after clipping
  double left = 0.0;         ///< belt speed of the left track V_l (m/s)
  double right = 0.0;        ///< belt speed of the right track V_r (m/s)
  double ground_left = 0.0;  ///< no-slip ground speed of the left track (m/s)
  double ground_right = 0.0; ///< no-slip ground speed of the right track (m/s)
};

/// @brief Checks a normalised command component: finite values are clipped to [-1, 1],
/// NaN or infinity throws std::invalid_argument naming the argument.
double clip_command(double a, const char* name);

/// @brief Skid-steer track speeds of a (rate-limited) command (v, omega):
/// V_l,r = v -/+ omega chi B / 2, saturated at speed_cap by scaling both speeds by the
/// same factor (keeps the path curvature). The ground speeds are the no-slip
/// equivalents of the slipping tracks, (V_l + V_r)/2 -/+ (V_r - V_l)/(2 chi): they give
/// omega = (V_r - V_l)/(chi B) (the instantaneous-centre-of-rotation law).
TrackCommand track_speeds(const RobotParams& p, double v, double omega, double speed_cap);

/// @brief The mode state: current mode, reconfiguration and its bookkeeping.
struct ModeState {
  Mode mode = Mode::Land;          ///< configuration in force
  Mode target = Mode::Land;        ///< configuration being moved to (== mode when idle)
  double reconfig_remaining = 0.0; ///< seconds left of the reconfiguration (0 when idle)
  int switch_count = 0;            ///< reconfigurations started since reset
  double reconfig_energy = 0.0;    ///< energy spent on reconfigurations since reset (J)
  /// @brief Whether a reconfiguration is under way.
  bool reconfiguring() const { return reconfig_remaining > 0.0; }
};

/// @brief Gains the mode state applies to the actuators.
struct ActuationGains {
  double swim = 1.0;        ///< paddle thrust multiplier
  double traction = 1.0;    ///< longitudinal ground friction multiplier
  double force = 1.0;       ///< track force limit multiplier
  double speed_cap = 1.5;   ///< belt speed limit (m/s)
  double fin = 0.0;         ///< fin engagement on soil (ModeConfig::fin_engagement)
  double wet_soil = 1.0;    ///< traction multiplier on wet soil (ModeConfig::wet_soil_traction)
  /// @brief mu multiplier on a ground (ModeConfig::traction with these gains).
  double traction_on(double fin_gain, bool wet) const {
    return traction * (1.0 + fin * (fin_gain - 1.0)) * (wet ? wet_soil : 1.0);
  }
};

/// @brief The reconfiguration state machine.
///
/// request(m): if m differs from the target, a reconfiguration towards m starts (or
/// restarts, if one was under way: the mechanism must travel again), taking
/// reconfig_time seconds and costing reconfig_energy joules, charged at the start;
/// switch_count counts these starts. A request equal to the target does nothing.
/// advance(dt) counts the time down; at zero the target becomes the mode. While
/// reconfiguring, the old mode's efficiencies apply times reconfig_thrust and the speed
/// cap is the lower of the two modes' caps.
class ModeMachine {
 public:
  /// @brief Resets to an idle mode.
  void reset(Mode m);
  /// @brief Requests a mode; returns true if a reconfiguration started.
  bool request(Mode m, const RobotParams& p);
  /// @brief Advances time; returns true if a reconfiguration completed.
  bool advance(double dt);
  /// @brief Actuator gains now.
  ActuationGains gains(const RobotParams& p) const;
  /// @brief The state.
  const ModeState& state() const { return s_; }

 private:
  ModeState s_;
};

}  // namespace cdhssrl
