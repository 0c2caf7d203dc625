#pragma once
/// @file dynamics.hpp
/// @brief The robot's dynamics on a terrain: the narrow Dynamics interface and its two
/// backends, an ODE rigid body on a heightfield (OdeDynamics, the default) and a planar
/// 3-DOF model of the same robot and forces (PlanarDynamics, for speed).
///
/// Force model shared by both backends (docs/architecture.md, "Simulator"):
///  - Tracks: velocity-driven belts. Each track enforces its no-slip ground speed
///    (TrackCommand::ground_left/right) up to a force limit per side
///    min(mu eta_traction N_side, F_max eta_force), mu the material friction coefficient
///    under the track, eta_traction the mode's multiplier for that ground
///    (ActuationGains::traction_on: firm ground, soil with the fin gain, wet soil),
///    N_side its normal load. Lateral Coulomb friction mu N resists
///    sideways sliding and yawing (the yaw resistance moment M_r = mu N L / 4 for a
///    uniform pressure). Rolling resistance is an implicit Coulomb resistance: each
///    track's f_r N / 2 opposes that track's motion, so it loads surge (both tracks
///    forward), yaw (counter-rotating tracks) or half of each (one track still); it holds
///    a robot whose traction margin is below it.
///  - Buoyancy: rho g times the submerged height (clipped to the hull height) of nine
///    hull-bottom sample points, each with a ninth of the bottom area.
///  - Hydrodynamics (Fossen 3-DOF, REFERENCE.md): on the velocity relative to the water
///    current nu_r = nu - R^T v_c, linear + quadratic damping and added-mass Coriolis
///    terms, all scaled by the immersion iota (submerged volume / displaced volume
///    afloat, clipped to 1). Added mass M_A iota enters as the effective inertia of the
///    hydrodynamic and propulsive forces (they are multiplied by m / (m + iota M_A) per
///    axis); ground contact forces accelerate the rigid mass (exact afloat and on dry
///    ground, an approximation in the shallows).
///  - Swimming: each track's paddles give RobotParams::paddle_thrust(V, u_track) times
///    eta_swim eta_force iota, V the belt speed and u_track the water-relative speed of
///    the track line.
///  - Gravity and buoyancy are vertical; the net (W - B) is resolved along the body.

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "cdhssrl/robot.hpp"
#include "cdhssrl/terrain.hpp"
#include "cdhssrl/vessel.hpp"

namespace cdhssrl {

struct OdeTerrainData;  // the ODE heightfield and obstacle boxes (dynamics_ode.cpp)

/// @brief Read-only per-terrain data both backends share: fast point lookups, material
/// coefficients, an obstacle distance field, and (built on first use) the ODE
/// heightfield samples and obstacle boxes.
///
/// Build one per terrain with get(), which caches by terrain, so every simulator on the
/// same terrain (a BatchSimulator's N, or N independent ones) shares one copy.
/// Thread safety: every method may be called concurrently. The terrain must not be
/// modified while a TerrainModel of it is alive.
class TerrainModel {
 public:
  /// @brief The shared model of a terrain (built on the first call for that terrain).
  static std::shared_ptr<const TerrainModel> get(const std::shared_ptr<const Terrain>& terrain);
  /// @brief Builds a model (prefer get()).
  explicit TerrainModel(std::shared_ptr<const Terrain> terrain);
  ~TerrainModel();
  TerrainModel(const TerrainModel&) = delete;
  TerrainModel& operator=(const TerrainModel&) = delete;

  /// @brief The terrain.
  const Terrain& terrain() const { return *terrain_; }
  /// @brief The terrain as shared.
  const std::shared_ptr<const Terrain>& terrain_ptr() const { return terrain_; }
  /// @brief Grid geometry.
  const GridGeometry& geometry() const { return terrain_->geometry(); }

  /// @brief Cell holding a point, clamped to the grid.
  Cell clamp_cell(double x, double y) const {
    const GridGeometry& g = terrain_->geometry();
    int ix = static_cast<int>(std::floor((x - g.x0) * inv_res_));
    int iy = static_cast<int>(std::floor((y - g.y0) * inv_res_));
    ix = ix < 0 ? 0 : (ix >= g.nx ? g.nx - 1 : ix);
    iy = iy < 0 ? 0 : (iy >= g.ny ? g.ny - 1 : iy);
    return Cell{iy, ix};
  }
  /// @brief Ground elevation (m): ODE's heightfield surface, two triangles per quad of
  /// cell centres (diagonal from (ix, iy) to (ix + 1, iy + 1)), clamped at the border.
  double elevation(double x, double y) const;
  /// @brief Water surface (m) of the cell holding the point.
  double water_surface(double x, double y) const {
    if (uniform_water_) return water_level_;
    const Cell c = clamp_cell(x, y);
    return terrain_->water_surface()(c.iy, c.ix);
  }
  /// @brief Water depth (m) of the cell holding the point (negative on dry ground).
  double depth(double x, double y) const {
    const Cell c = clamp_cell(x, y);
    return terrain_->depth_at(c.iy, c.ix);
  }
  /// @brief Material id of the cell holding the point.
  std::uint8_t material(double x, double y) const {
    const Cell c = clamp_cell(x, y);
    return terrain_->materials()(c.iy, c.ix);
  }
  /// @brief Friction coefficient of a material id.
  double friction(std::uint8_t id) const { return mu_[id]; }
  /// @brief Rolling resistance coefficient of a material id.
  double rolling(std::uint8_t id) const { return fr_[id]; }
  /// @brief Fin (tall-grouser) gain of a material id (Material::fin_gain).
  double fin_gain(std::uint8_t id) const { return fin_[id]; }
  /// @brief Whether a material id is saturated soil (Material::saturated).
  bool saturated(std::uint8_t id) const { return sat_[id] != 0; }
  /// @brief Whether the water surface is one level everywhere.
  bool uniform_water() const { return uniform_water_; }
  /// @brief Whether (x, y) lies within the cell-centre extent (the ODE heightfield).
  bool in_bounds(double x, double y) const {
    const GridGeometry& g = terrain_->geometry();
    return x >= g.cx(0) && x <= g.cx(g.nx - 1) && y >= g.cy(0) && y <= g.cy(g.ny - 1);
  }
  /// @brief Whether any obstacle cell exists.
  bool has_obstacles() const { return has_obstacles_; }
  /// @brief Distance (m) from the centre of the cell holding (x, y) to the nearest
  /// obstacle cell centre (exact Euclidean distance transform); huge if none.
  double obstacle_distance(double x, double y) const {
    const Cell c = clamp_cell(x, y);
    return static_cast<double>(dist_[static_cast<size_t>(geometry().index(c.iy, c.ix))]);
  }
  /// @brief Whether a rectangle (centre, yaw, half length, half width) overlaps an
  /// obstacle cell (separating-axis test against each cell square).
  bool rectangle_hits_obstacle(double x, double y, double yaw, double half_l, double half_w) const;

  /// @brief The ODE heightfield and obstacle boxes, built on first use (thread safe).
  const OdeTerrainData& ode_data() const;

 private:
  std::shared_ptr<const Terrain> terrain_;
  double inv_res_ = 1.0;
  bool uniform_water_ = true;
  double water_level_ = 0.0;
  bool has_obstacles_ = false;
  std::vector<double> mu_, fr_, fin_;
  std::vector<std::uint8_t> sat_;
  std::vector<float> dist_;
  mutable std::once_flag ode_once_;
  mutable std::shared_ptr<OdeTerrainData> ode_;
};

/// @brief A pose to reset to.
struct Pose2D {
  double x = 0.0;    ///< m
  double y = 0.0;    ///< m
  double yaw = 0.0;  ///< rad, ENU, counter-clockwise from +x
};

/// @brief Full body state. Angles ZYX (yaw, pitch, roll); body frame x forward, y left.
struct BodyState {
  double x = 0, y = 0, z = 0;              ///< centre of mass position (m)
  double roll = 0, pitch = 0, yaw = 0;     ///< attitude (rad); pitch > 0 is nose down
  double u = 0, v = 0, w = 0;              ///< body-frame linear velocity (m/s)
  double p = 0, q = 0, r = 0;              ///< body-frame angular velocity (rad/s)
  double vx = 0, vy = 0;                   ///< world-frame horizontal velocity (m/s)
};

/// @brief What the actuators are told for one substep.
struct Actuation {
  TrackCommand track;     ///< belt and no-slip ground speeds
  ActuationGains gains;   ///< mode efficiencies and caps
};

/// @brief The surroundings for one substep.
struct Surroundings {
  double current_x = 0.0;               ///< water current at the robot, x (m/s)
  double current_y = 0.0;               ///< water current at the robot, y (m/s)
  const VesselState* vessels = nullptr; ///< vessel states at this substep
  int n_vessels = 0;                    ///< number of vessels
};

/// @brief What one substep produced.
struct SubstepReport {
  double power = 0.0;          ///< track power sum |F V| over both tracks (W)
  bool collision = false;      ///< hull touched an obstacle or vessel
  bool ground_contact = false; ///< tracks bear on the ground (not floating)
  double immersion = 0.0;      ///< submerged volume / displaced volume afloat, in [0, 1]
};

/// @brief Optional capabilities of a backend (in the spirit of OMPL's PlannerSpecs).
struct DynamicsSpecs {
  bool six_dof = false;              ///< heave, roll and pitch are simulated
  bool physical_collisions = false;  ///< obstacles and vessels push the robot back
};

/// @brief The narrow dynamics interface (the shape of Nav2's costmap Layer): a few
/// pure virtuals, a non-virtual reset() that calls the protected on_reset() hook.
///
/// Thread safety: one instance must not be used by two threads at once; distinct
/// instances may step concurrently (each ODE backend owns its world).
class Dynamics {
 public:
  virtual ~Dynamics() = default;
  /// @brief Places the robot at rest at a pose: on the ground, or afloat level if the
  /// water there carries it.
  void reset(const Pose2D& pose) { on_reset(pose); }
  /// @brief Advances one physics substep of dt seconds.
  virtual void step(const Actuation& act, const Surroundings& env, double dt, SubstepReport& out) = 0;
  /// @brief The body state after the last substep (or the reset).
  virtual const BodyState& state() const = 0;
  /// @brief Backend name ("ode" or "planar").
  virtual const char* name() const = 0;
  /// @brief Capabilities.
  virtual DynamicsSpecs specs() const = 0;

 protected:
  /// @brief Reset hook.
  virtual void on_reset(const Pose2D& pose) = 0;
};

/// @brief Creates a backend by name: "ode" or "planar" (std::invalid_argument otherwise).
/// physics_dt is the substep the backend will be stepped with (ODE sizes its contact
/// softness from it).
std::unique_ptr<Dynamics> make_dynamics(const std::string& backend,
                                        std::shared_ptr<const TerrainModel> terrain,
                                        const RobotParams& robot, double physics_dt);

/// @brief Hull-bottom buoyancy sample points (body frame x, y; 3 x 3 over the bottom).
struct HullSamples {
  double x[9];  ///< body-frame x (m)
  double y[9];  ///< body-frame y (m)
  double area;  ///< area share of each point (m^2)
  /// @brief The 3 x 3 grid of centres of equal bottom patches.
  explicit HullSamples(const RobotParams& p);
};

/// @brief Planar 3-DOF model (x, y, yaw; u, v, r) of the robot with terrain lookups.
///
/// Per substep (no allocation): the ground plane under the footprint from four
/// elevation samples (front, back, left, right track points) gives pitch, roll and the
/// slope; buoyancy of the nine hull samples resting on that plane decides between
/// bearing on the ground (normal load N = (W - B) cos(pitch) cos(roll) > 0) and afloat
/// (level at the water surface minus the draft). The tracks act as velocity
/// constraints solved per substep like ODE's contact rows: the force each track needs
/// to reach its no-slip ground speed, clipped to its limit; lateral sliding and yawing
/// are resisted by implicit Coulomb friction (mu N and M_r = mu N L/4), surge and yaw
/// also by the rolling resistance (split between surge and yaw by the tracks' motion). Collisions are
/// detected (hull rectangle against obstacle cells and vessel circles) but do not push
/// the robot back.
class PlanarDynamics final : public Dynamics {
 public:
  /// @brief Builds the model.
  PlanarDynamics(std::shared_ptr<const TerrainModel> terrain, const RobotParams& robot);
  void step(const Actuation& act, const Surroundings& env, double dt, SubstepReport& out) override;
  const BodyState& state() const override { return s_; }
  const char* name() const override { return "planar"; }
  DynamicsSpecs specs() const override { return DynamicsSpecs{false, false}; }

 protected:
  void on_reset(const Pose2D& pose) override;

 private:
  struct Ground {
    double zc, a, b;      // plane z = zc + a x_b + b y_b (body-aligned horizontal axes)
    double sub_sum;       // sum of submerged heights over the samples (m)
    double ws;            // water surface at the centre
  };
  void ground_at(double x, double y, double c, double s, Ground& g) const;
  void update_vertical(const Ground& g, double& normal, double& immersion);

  std::shared_ptr<const TerrainModel> tm_;
  RobotParams p_;
  HullSamples hs_;
  BodyState s_;
  Ground g_{};                          // ground under the current pose
  double normal_ = 0.0, iota_ = 0.0;    // its normal load and immersion
  double iz_ = 0.0;                     // rigid yaw inertia
};

/// @brief ODE 0.16 rigid body of the robot on a dHeightfield built from the terrain.
///
/// Geometry: three load-bearing spheres ("road wheels") per track at the bottom of the
/// track line, one raised idler sphere at each end of each track, and four bumper
/// spheres at the top corners: these collide with the heightfield only. A hull box (the
/// envelope) collides with obstacle boxes and vessels only (category/collide bits;
/// pairs are tested directly, no broad phase over the heightfield). Tracks drive
/// through contact surface motion (dContactFDir1 | dContactMotion1 along the body's
/// forward axis projected on the contact plane, the track's no-slip ground speed, left
/// or right by the contact point's body-frame y); friction per contact is the material
/// under the contact point as a coefficient (dContactApprox1), the longitudinal one
/// times eta_traction and capped by the track force limit divided by the track's normal
/// load of the previous substep. Buoyancy, damping, added mass, thrust and rolling
/// resistance are added every substep (ODE clears forces). Static obstacle cells are
/// boxes merged per row run; vessels are kinematic cylinders. dWorldStep, auto-disable
/// off: bitwise reproducible. The heightfield samples are shared with every other
/// OdeDynamics on the terrain; the small dHeightfieldData header is per instance (ODE
/// writes scratch contacts into it). Each world has its own self-threaded threading
/// implementation (ODE's default one is process-wide and breaks under threads).
class OdeDynamics final : public Dynamics {
 public:
  /// @brief Builds the world (shares the terrain's heightfield data read-only).
  OdeDynamics(std::shared_ptr<const TerrainModel> terrain, const RobotParams& robot, double physics_dt);
  ~OdeDynamics() override;
  OdeDynamics(const OdeDynamics&) = delete;
  OdeDynamics& operator=(const OdeDynamics&) = delete;
  void step(const Actuation& act, const Surroundings& env, double dt, SubstepReport& out) override;
  const BodyState& state() const override { return s_; }
  const char* name() const override { return "ode"; }
  DynamicsSpecs specs() const override { return DynamicsSpecs{true, true}; }

  /// @brief Casts a vertical ray down at (x, y) against the heightfield; returns the
  /// hit height (m) or NaN if no hit (for the mapping test).
  double ray_height(double x, double y) const;

 protected:
  void on_reset(const Pose2D& pose) override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  BodyState s_;
};

/// @brief Makes sure ODE is initialised for the process and the calling thread
/// (dInitODE2 once, dAllocateODEDataForThread once per thread). Cheap after the first
/// call in a thread.
void ode_thread_init();

/// @brief Number of ODE solver messages since process start. ODE reports recoverable
/// solver conditions (the Dantzig LCP's "s <= 0" on redundant contacts) as messages;
/// they are counted here instead of printed.
long ode_message_count();

}  // namespace cdhssrl
