#pragma once
/// @file env_core.hpp
/// @brief The per-step work of a navigation environment in one native call: simulator
/// step, automatic mode rule, lidar, terrain probes, plan guidance, observation vector,
/// reward, events, termination and the episode log. The gymnasium environments in
/// python/cdhssrl/envs are thin wrappers over it (and BatchEnvCore over N of them).

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "cdhssrl/guidance.hpp"
#include "cdhssrl/sensors.hpp"
#include "cdhssrl/simulator.hpp"

namespace cdhssrl {

/// @brief Observation and reward settings (defaults documented in docs/architecture.md).
struct EnvParams {
  int lidar_beams = 32;          ///< lidar beams over 360 deg
  double lidar_range = 8.0;      ///< lidar range (m)
  int n_waypoints = 3;           ///< next waypoints in the observation
  double waypoint_scale = 10.0;  ///< waypoint offsets are divided by this (m), then clipped to [-1, 1]
  double goal_scale = 50.0;      ///< goal distance is divided by this (m), then clipped to [0, 1]
  double lookahead_near = 1.0;   ///< first terrain probe ahead (m)
  double lookahead_far = 2.5;    ///< second terrain probe ahead (m)
  double depth_scale = 1.0;      ///< depths are divided by this (m), then clipped to [-1, 1]
  double current_scale = 1.5;    ///< current components divided by this (m/s), clipped to [-1, 1]
  double carrot_near = 1.0;      ///< carrot points on the plan this far ahead of the projection (m)
  double carrot_mid = 2.5;       ///< (m)
  double carrot_far = 5.0;       ///< (m)
  double cross_track_scale = 2.0;///< signed cross-track error divided by this (m), clipped to [-1, 1]
  double domain_change_scale = 20.0;  ///< distance to the next domain change / this (m), clipped to [0, 1]
  double noise_std = 0.0;        ///< Gaussian noise std on the sensed features (normalised units)
  bool auto_mode = true;         ///< the rule-based mode switch (mode_control="auto")
  /// The rule's basis (EnvCore::rule_mode): 0 = the domain under the robot (the cost
  /// map's depth classes); 1 = the ground here and at the two probes ahead: water only
  /// where it is at least swim_depth deep and nothing shallower lies ahead, transition in
  /// the shallows, on the shore band and on dry ground steeper than land mode's
  /// traction-limited climbable slope minus land_margin where transition mode still
  /// climbs it (mud banks, wet-sand foreshores, steep sand), land otherwise.
  int mode_rule = 1;
  double swim_depth = 0.3;       ///< (m) water this deep counts as swimming water for mode_rule 1
  double land_margin = 0.0524;   ///< (rad, 3 deg) climb margin land mode keeps under mode_rule 1
  int max_steps = 2000;          ///< truncation (time limit) in control steps
  // Reward terms (per step).
  /// Progress term: with progress_nominal, progress_coef per second of nominal travel time
  /// gained along the plan (the potential is the plan's nominal time to go, each segment at
  /// the nominal speed of its domain, so swimming at the swim speed pays as much per second
  /// as driving at the land speed); without, progress_coef per metre.
  bool progress_nominal = true;
  double progress_coef = 1.0;     ///< per nominal second (or per metre) of progress along the plan
  double nominal_speed_water = 0.46;      ///< m/s: water mode's steady swim speed (docs/architecture.md)
  double nominal_speed_transition = 0.5;  ///< m/s: shallows and foreshore (docs/architecture.md)
  double nominal_speed_land = 1.5;        ///< m/s: land mode's top speed (docs/architecture.md)
  double time_penalty = 0.01;     ///< per step
  double energy_coef = 0.0;       ///< times |a|^2 of the executed normalised command (0: a metric only)
  double goal_bonus = 20.0;       ///< on reaching the goal
  double collision_penalty = 20.0;///< on collision (or leaving the map)
  double grounding_penalty = 20.0;///< on grounding
  double rollover_penalty = 20.0; ///< on rollover
  double violation_penalty = 0.5; ///< per step inside a forbidden zone

  /// @brief Throws std::invalid_argument naming the first bad field.
  void validate() const;
  /// @brief Length of the observation vector.
  int obs_size() const;
};

/// @brief Why an episode ended.
enum class Termination : int { None = 0, Goal = 1, Collision = 2, Grounding = 3, Rollover = 4, TimeLimit = 5 };

/// @brief What one environment step produced.
struct EnvStep {
  double reward = 0.0;        ///< shaped task reward (risk shaping is the agent's, not here)
  bool terminated = false;    ///< goal, collision, grounding or rollover
  bool truncated = false;     ///< time limit
  int termination = 0;        ///< Termination code
  bool goal = false;          ///< goal reached
  bool collision = false;     ///< hull touched an obstacle or vessel, or left the map
  bool grounding = false;     ///< immobilised in the shallows or on the shore
  bool rollover = false;      ///< attitude past the limit
  bool forbidden = false;     ///< centre inside a forbidden (lethal) cell of the cost map
  bool violation = false;     ///< forbidden, collision or grounding: the CMDP cost is 1
  bool switched = false;      ///< a mode switch started this step
  bool out_of_bounds = false; ///< left the map (counted as collision)
  int mode = 0;               ///< actuation mode after the step (Mode code)
  int target_mode = 0;        ///< mode being moved to
  int domain = 0;             ///< domain under the robot (Domain code)
  int rule_mode = 0;          ///< the mode the rule picks at the state after the step (EnvCore::rule_mode)
  double energy = 0.0;        ///< |a|^2 of the executed command
  double energy_j = 0.0;      ///< physical energy this step (J)
  double distance = 0.0;      ///< distance travelled this step (m)
  double progress = 0.0;      ///< progress along the plan this step (m)
  double progress_time = 0.0; ///< nominal travel time gained along the plan this step (s)
  double goal_distance = 0.0; ///< distance to the goal (m)
  double action_v = 0.0;      ///< executed (clipped) normalised command
  double action_omega = 0.0;  ///< executed (clipped) normalised command
};

/// @brief One environment: a Simulator plus sensing, guidance and reward.
///
/// The domain grid and the forbidden mask come from the cost map of the same terrain
/// (CostMap::domain and CostMap::lethal); the plan from CD-GRP's waypoints.
/// Thread safety: one instance per thread at a time.
class EnvCore {
 public:
  /// @brief Builds the environment over a terrain; grids must match its shape.
  EnvCore(std::shared_ptr<const Terrain> terrain, const GridU8& domain, const GridU8& forbidden,
          const RobotParams& robot = RobotParams(), const SimConfig& sim = SimConfig(),
          const EnvParams& params = EnvParams());
  /// @brief Same, sharing an existing terrain model (BatchEnvCore).
  EnvCore(std::shared_ptr<const TerrainModel> model, const GridU8& domain, const GridU8& forbidden,
          const RobotParams& robot, const SimConfig& sim, const EnvParams& params);

  /// @brief Sets the global plan: path polyline (x0, y0, x1, y1, ...) and its waypoints.
  void set_plan(const std::vector<double>& xy, const std::vector<GuideWaypoint>& waypoints);
  /// @brief Replaces the vessels.
  void set_vessels(const std::vector<VesselSpec>& vessels) { sim_.set_vessels(vessels); }
  /// @brief Sets the uniform water current.
  void set_current(double speed, double direction) { sim_.set_current(speed, direction); }
  /// @brief Updates forbidden and domain cells (after a local cost-map change).
  void update_cells(const std::vector<int>& cells, const std::vector<std::uint8_t>& domain,
                    const std::vector<std::uint8_t>& forbidden);

  /// @brief Resets at (x, y, yaw) in a mode with a goal; writes the first observation.
  void reset(double x, double y, double yaw, int mode, double goal_x, double goal_y, std::uint64_t seed,
             float* obs);
  /// @brief One control step. mode_request: -1 keeps (or, with auto_mode, the rule
  /// decides), 0..2 requests a mode (ignored with auto_mode). Writes the observation.
  EnvStep step(double a_v, double a_omega, int mode_request, float* obs);
  /// @brief Writes the current observation (with fresh noise) without stepping.
  void observe(float* obs);

  /// @brief The simulator.
  const Simulator& sim() const { return sim_; }
  /// @brief The simulator (for vessels, currents, fine control).
  Simulator& sim() { return sim_; }
  /// @brief The plan guide.
  const PathGuide& guide() const { return guide_; }
  /// @brief Parameters.
  const EnvParams& params() const { return params_; }
  /// @brief Steps since reset.
  int steps() const { return steps_; }
  /// @brief Whether the episode has ended (terminated or truncated).
  bool done() const { return done_; }
  /// @brief The lidar ranges of the last observation (m), before noise.
  const std::vector<double>& ranges() const { return ranges_; }
  /// @brief The domain under a point (Domain code), clamped to the grid.
  int domain_at(double x, double y) const;
  /// @brief The mode the ground under a point suits (EnvParams::mode_rule; 0: its domain).
  int ground_mode(double x, double y) const;
  /// @brief The environment's rule-based mode at the current state (what auto_mode
  /// requests): with mode_rule 1 the ground here and at lookahead_near / lookahead_far
  /// along the heading (the terrain probes of the observation): water only while the
  /// ground here and at both probes is swimming water; land while the ground here and at
  /// the near probe suits land mode; transition otherwise.
  int rule_mode() const;

  /// @brief Episode log since reset: positions (T+1) x 2, domains (T+1), and per step
  /// modes, actions (T x 2), switched, collision, grounding, rollover, violation,
  /// rewards, costs.
  struct Log {
    std::vector<double> positions;   ///< 2 (T+1)
    std::vector<std::int8_t> domains;///< T+1
    std::vector<std::int8_t> modes;  ///< T
    std::vector<double> actions;     ///< 2 T
    std::vector<std::uint8_t> switched, collision, grounding, rollover, violation;  ///< T each
    std::vector<double> rewards, costs;  ///< T each
    int termination = 0;             ///< Termination code of the last step
  };
  /// @brief The episode log.
  const Log& log() const { return log_; }

  /// @brief Nominal speed (m/s) of a domain (EnvParams.nominal_speed_*).
  double nominal_speed(int domain) const;
  /// @brief Number of set_plan calls since construction (a replan increments it).
  int plan_version() const { return plan_version_; }

  /// @brief Names and sizes of the observation's fields, in order.
  static std::vector<std::pair<std::string, int>> obs_layout(const EnvParams& params);

 private:
  void write_obs(float* obs);
  double terrain_probe_depth(double x, double y) const;
  double terrain_probe_slope(double x, double y) const;

  std::shared_ptr<const TerrainModel> model_;
  Simulator sim_;
  EnvParams params_;
  GridU8 domain_, forbidden_;
  GridD slope_;
  Lidar lidar_;
  LidarMap lidar_map_;  // the terrain's lidar-blocking mask, bordered for fast scans
  PathGuide guide_;
  std::vector<double> ranges_;
  std::vector<Disc> discs_;
  std::vector<double> wp_buf_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  int steps_ = 0;
  int plan_version_ = 0;
  bool done_ = false;
  Log log_;
};

/// @brief N environments stepped in one call on a persistent thread pool.
///
/// Each environment may have its own terrain (a vector environment resets its members
/// into different worlds); the GIL is released by the binding around step().
class BatchEnvCore {
 public:
  /// @brief An empty batch with a pool of `threads` threads.
  explicit BatchEnvCore(int threads = 2);
  /// @brief Installs (or replaces) environment i (i == size() appends).
  void set(int i, std::unique_ptr<EnvCore> env);
  /// @brief Number of environments.
  int size() const { return static_cast<int>(envs_.size()); }
  /// @brief Environment i.
  EnvCore& at(int i);
  /// @brief Steps every environment: actions n x 2, modes n (or null: -1), observations
  /// out n x obs_size, results n. Validates every action before stepping any.
  void step(const double* actions, const int* modes, float* obs, EnvStep* results);
  /// @brief Pool size.
  int threads() const { return pool_.threads(); }

 private:
  std::vector<std::unique_ptr<EnvCore>> envs_;
  ParallelFor pool_;
};

}  // namespace cdhssrl
