// Bindings for cpp/include/cdhssrl/{robot,vessel,dynamics,simulator}.hpp: _core.sim.
#include "pybind_common.hpp"
#include "sim_common.hpp"

#include <memory>

#include "cdhssrl/simulator.hpp"

namespace cdhssrl::bind {

namespace {

// A mode request: None -> -1 (keep), an int in -1..2 or a Mode.
int to_mode_request(const py::handle& obj, const char* name) {
  if (obj.is_none()) return -1;
  if (py::isinstance<Mode>(obj)) return static_cast<int>(obj.cast<Mode>());
  // Python ints and anything with __index__ (numpy integers from a Discrete space).
  if (py::isinstance<py::bool_>(obj) || !PyIndex_Check(obj.ptr()))
    throw std::invalid_argument(std::string(name) + ": expected None, an int in -1..2 or a Mode");
  PyObject* idx = PyNumber_Index(obj.ptr());
  if (!idx) throw py::error_already_set();
  const long long v = py::reinterpret_steal<py::int_>(idx).cast<long long>();
  if (v < -1 || v > 2)
    throw std::invalid_argument(std::string(name) + ": must be -1 (keep), 0 (water), 1 (transition) or 2 (land), got " +
                                std::to_string(v));
  return static_cast<int>(v);
}

Mode to_mode(const py::handle& obj, const char* name) {
  const int m = to_mode_request(obj, name);
  if (m < 0) throw std::invalid_argument(std::string(name) + ": expected a mode 0, 1, 2 or a Mode");
  return static_cast<Mode>(m);
}

double to_finite(const py::handle& obj, const char* name) {
  double v;
  try {
    v = obj.cast<double>();
  } catch (const py::cast_error&) {
    throw std::invalid_argument(std::string(name) + ": expected a real number");
  }
  return v;
}

// A writable C-contiguous float64 array with the given shape (rows < 0: 1-D of cols).
double* out_buffer(const py::handle& obj, const char* name, py::ssize_t rows, py::ssize_t cols) {
  if (!py::isinstance<py::array_t<double>>(obj))
    throw std::invalid_argument(std::string(name) + ": expected a float64 numpy array");
  auto a = py::reinterpret_borrow<py::array>(obj);
  if (!a.dtype().is(py::dtype::of<double>()))
    throw std::invalid_argument(std::string(name) + ": expected dtype float64, got " + std::string(py::str(a.dtype())));
  if (!(a.flags() & py::array::c_style)) throw std::invalid_argument(std::string(name) + ": must be C-contiguous");
  if (!a.writeable()) throw std::invalid_argument(std::string(name) + ": must be writeable");
  const bool ok = rows < 0 ? (a.ndim() == 1 && a.shape(0) == cols)
                           : (a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols);
  if (!ok) {
    const std::string want = rows < 0 ? "(" + std::to_string(cols) + ",)"
                                      : "(" + std::to_string(rows) + ", " + std::to_string(cols) + ")";
    throw std::invalid_argument(std::string(name) + ": expected shape " + want);
  }
  return static_cast<double*>(a.mutable_data());
}

py::array_t<double, py::array::c_style | py::array::forcecast> in_matrix(const py::handle& obj, const char* name,
                                                                            py::ssize_t rows, py::ssize_t cols) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a) throw std::invalid_argument(std::string(name) + ": expected a numeric array of shape (" +
                                      std::to_string(rows) + ", " + std::to_string(cols) + ")");
  if (a.ndim() != 2 || a.shape(0) != rows || a.shape(1) != cols)
    throw std::invalid_argument(std::string(name) + ": expected shape (" + std::to_string(rows) + ", " +
                                std::to_string(cols) + ")");
  const double* d = a.data();
  for (py::ssize_t i = 0; i < a.size(); ++i)
    if (!std::isfinite(d[i])) throw std::invalid_argument(std::string(name) + ": contains NaN or infinite values");
  return a;
}

std::vector<int> in_modes(const py::handle& obj, const char* name, py::ssize_t n, int lo) {
  std::vector<int> out;
  if (obj.is_none()) return out;
  auto a = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a || a.ndim() != 1 || a.shape(0) != n)
    throw std::invalid_argument(std::string(name) + ": expected an integer array of shape (" + std::to_string(n) + ",)");
  out.resize(static_cast<size_t>(n));
  for (py::ssize_t i = 0; i < n; ++i) {
    const long long v = a.data()[i];
    if (v < lo || v > 2)
      throw std::invalid_argument(std::string(name) + ": values must lie in " + std::to_string(lo) + "..2, got " +
                                  std::to_string(v));
    out[static_cast<size_t>(i)] = static_cast<int>(v);
  }
  return out;
}

std::shared_ptr<const Terrain> share(const Terrain& t) { return std::make_shared<const Terrain>(t); }

py::array_t<double> record_of(const Simulator& s) {
  py::array_t<double> a(static_cast<py::ssize_t>(kRecordSize));
  s.write_record(a.mutable_data());
  return a;
}

}  // namespace

void register_sim(py::module_& m) {
  py::enum_<Mode>(m, "Mode", "Physical mode of the robot (actuation configuration)")
      .value("WATER", Mode::Water)
      .value("TRANSITION", Mode::Transition)
      .value("LAND", Mode::Land);

  py::class_<ModeConfig>(m, "ModeConfig", "Actuation configuration of one mode")
      .def(py::init<>())
      .def(py::init([](double swim, double traction, double cap, double force, double fin, double wet) {
             return ModeConfig{swim, traction, cap, force, fin, wet};
           }),
           py::arg("swim_efficiency"), py::arg("traction_efficiency"), py::arg("speed_cap"), py::arg("force_gain") = 1.0,
           py::arg("fin_engagement") = 0.0, py::arg("wet_soil_traction") = 1.0)
      .def_readwrite("swim_efficiency", &ModeConfig::swim_efficiency, "paddle thrust multiplier [0, 1]")
      .def_readwrite("traction_efficiency", &ModeConfig::traction_efficiency, "ground traction (mu) multiplier on firm dry ground [0, 1]")
      .def_readwrite("fin_engagement", &ModeConfig::fin_engagement, "share of the material's fin gain realised on soil [0, 1]")
      .def_readwrite("wet_soil_traction", &ModeConfig::wet_soil_traction, "traction multiplier on wet soil (saturated or under water) [0, 1]")
      .def("traction", &ModeConfig::traction, py::arg("fin_gain"), py::arg("wet_soil"),
           "mu multiplier on a ground: traction_efficiency (1 + fin_engagement (fin_gain - 1)) (x wet_soil_traction on wet soil)")
      .def_readwrite("speed_cap", &ModeConfig::speed_cap, "belt speed limit (m/s)")
      .def_readwrite("force_gain", &ModeConfig::force_gain, "track force limit multiplier (gear)")
      .def("__repr__", [](const ModeConfig& c) {
        return "ModeConfig(swim_efficiency=" + std::to_string(c.swim_efficiency) +
               ", traction_efficiency=" + std::to_string(c.traction_efficiency) +
               ", speed_cap=" + std::to_string(c.speed_cap) + ", force_gain=" + std::to_string(c.force_gain) +
               ", fin_engagement=" + std::to_string(c.fin_engagement) +
               ", wet_soil_traction=" + std::to_string(c.wet_soil_traction) + ")";
      });

  py::class_<RobotParams> rp(m, "RobotParams", "Tracked amphibious robot parameters (see robot.hpp for sources)");
  rp.def(py::init<>());
#define CDHSSRL_RW(field, doc) rp.def_readwrite(#field, &RobotParams::field, doc)
  CDHSSRL_RW(mass, "mass (kg)");
  CDHSSRL_RW(hull_length, "hull envelope length (m)");
  CDHSSRL_RW(hull_width, "hull envelope width (m)");
  CDHSSRL_RW(hull_height, "hull envelope height (m)");
  CDHSSRL_RW(cg_height, "centre of mass above the hull bottom (m)");
  CDHSSRL_RW(track_gauge, "track gauge B, centre to centre (m)");
  CDHSSRL_RW(track_width, "track belt width (m)");
  CDHSSRL_RW(track_contact_length, "ground contact length per track (m)");
  CDHSSRL_RW(paddle_height, "paddle fin height (m)");
  CDHSSRL_RW(paddle_pitch, "paddle pitch along the belt (m)");
  CDHSSRL_RW(paddle_drag_coef, "paddle drag coefficient C_D");
  CDHSSRL_RW(shroud_factor, "remaining reverse thrust of the upper run (0..1)");
  CDHSSRL_RW(track_speed_max, "belt speed limit v_max (m/s)");
  CDHSSRL_RW(turn_rate_max, "turn-rate limit omega_max (rad/s)");
  CDHSSRL_RW(track_force_max, "track force limit per side (N)");
  CDHSSRL_RW(skid_expansion, "skid-steer expansion factor chi >= 1");
  CDHSSRL_RW(accel_max, "command rate limit on v (m/s^2)");
  CDHSSRL_RW(yaw_accel_max, "command rate limit on omega (rad/s^2)");
  CDHSSRL_RW(water_density, "water density (kg/m^3)");
  CDHSSRL_RW(gravity, "gravity (m/s^2)");
  CDHSSRL_RW(added_mass_x, "added mass X_udot (kg)");
  CDHSSRL_RW(added_mass_y, "added mass Y_vdot (kg)");
  CDHSSRL_RW(added_mass_n, "added inertia N_rdot (kg m^2)");
  CDHSSRL_RW(damping_x, "linear surge damping X_u (N s/m)");
  CDHSSRL_RW(damping_y, "linear sway damping Y_v (N s/m)");
  CDHSSRL_RW(damping_n, "linear yaw damping N_r (N m s)");
  CDHSSRL_RW(damping_xx, "quadratic surge damping X_uu (N s^2/m^2)");
  CDHSSRL_RW(damping_yy, "quadratic sway damping Y_vv (N s^2/m^2)");
  CDHSSRL_RW(damping_nn, "quadratic yaw damping N_rr (N m s^2)");
  CDHSSRL_RW(vertical_damping_ratio, "heave/roll/pitch damping ratio (ODE backend)");
  CDHSSRL_RW(reconfig_time, "mode reconfiguration time (s)");
  CDHSSRL_RW(reconfig_thrust, "thrust and force fraction left while reconfiguring");
  CDHSSRL_RW(reconfig_energy, "energy of one reconfiguration (J)");
#undef CDHSSRL_RW
  rp.def_property(
        "modes",
        [](const RobotParams& p) { return std::vector<ModeConfig>(p.modes.begin(), p.modes.end()); },
        [](RobotParams& p, const std::vector<ModeConfig>& v) {
          if (v.size() != 3) throw std::invalid_argument("modes: expected 3 ModeConfig (water, transition, land)");
          for (size_t i = 0; i < 3; ++i) p.modes[i] = v[i];
        },
        "per-mode actuation [water, transition, land] (a copy: assign the whole list to change it)")
      .def("mode_config", [](const RobotParams& p, const py::object& mode) { return p.mode_config(to_mode(mode, "mode")); },
           py::arg("mode"), "configuration of a mode")
      .def("set_mode_config", [](RobotParams& p, const py::object& mode, const ModeConfig& c) {
             p.modes[static_cast<size_t>(to_mode(mode, "mode"))] = c;
           }, py::arg("mode"), py::arg("config"), "replace one mode's configuration")
      .def("weight", &RobotParams::weight, "m g (N)")
      .def("inertia_xx", &RobotParams::inertia_xx, "box roll inertia (kg m^2)")
      .def("inertia_yy", &RobotParams::inertia_yy, "box pitch inertia (kg m^2)")
      .def("inertia_zz", &RobotParams::inertia_zz, "box yaw inertia (kg m^2)")
      .def("displaced_volume", &RobotParams::displaced_volume, "displaced volume afloat m / rho (m^3)")
      .def("draft", &RobotParams::draft, "draft m / (rho L W) (m)")
      .def("float_depth", &RobotParams::float_depth, "water depth at which the hull floats (m): use as the cost map's float_depth")
      .def("paddles_per_run", &RobotParams::paddles_per_run, "paddles on one track's lower run")
      .def("paddle_coef", &RobotParams::paddle_coef, "1/2 rho C_D A_p N_p of one track (N s^2/m^2)")
      .def("paddle_thrust", &RobotParams::paddle_thrust, py::arg("belt_speed"), py::arg("track_speed"),
           "thrust of one track's paddles (N), fins deployed and immersed")
      .def("yaw_resistance", &RobotParams::yaw_resistance, py::arg("mu_t"), py::arg("normal_load"),
           "M_r = mu_t N L / 4 (N m)")
      .def("validate", &RobotParams::validate, "raise ValueError naming the first bad field")
      .def("copy", [](const RobotParams& p) { return RobotParams(p); }, "a copy");

  py::class_<SimConfig>(m, "SimConfig", "Simulator settings")
      .def(py::init([](const std::string& backend, double control_dt, double physics_dt, double current_speed,
                       double current_direction, double goal_tolerance, double grounding_time, double grounding_speed,
                       double grounding_command, double rollover_limit, std::uint64_t seed) {
             SimConfig c;
             c.backend = backend;
             c.control_dt = control_dt;
             c.physics_dt = physics_dt;
             c.current_speed = current_speed;
             c.current_direction = current_direction;
             c.goal_tolerance = goal_tolerance;
             c.grounding_time = grounding_time;
             c.grounding_speed = grounding_speed;
             c.grounding_command = grounding_command;
             c.rollover_limit = rollover_limit;
             c.seed = seed;
             c.validate();
             return c;
           }),
           py::kw_only(), py::arg("backend") = SimConfig().backend, py::arg("control_dt") = SimConfig().control_dt,
           py::arg("physics_dt") = SimConfig().physics_dt, py::arg("current_speed") = 0.0,
           py::arg("current_direction") = 0.0, py::arg("goal_tolerance") = SimConfig().goal_tolerance,
           py::arg("grounding_time") = SimConfig().grounding_time,
           py::arg("grounding_speed") = SimConfig().grounding_speed,
           py::arg("grounding_command") = SimConfig().grounding_command,
           py::arg("rollover_limit") = SimConfig().rollover_limit, py::arg("seed") = 0,
           "all keyword arguments; ValueError names a bad one")
      .def_readwrite("backend", &SimConfig::backend, "'ode' or 'planar'")
      .def_readwrite("control_dt", &SimConfig::control_dt, "control step (s)")
      .def_readwrite("physics_dt", &SimConfig::physics_dt, "physics substep (s)")
      .def_readwrite("current_speed", &SimConfig::current_speed, "uniform current speed (m/s)")
      .def_readwrite("current_direction", &SimConfig::current_direction, "direction the current flows towards (rad)")
      .def_readwrite("goal_tolerance", &SimConfig::goal_tolerance, "goal radius (m)")
      .def_readwrite("grounding_time", &SimConfig::grounding_time, "immobilised time that counts as grounding (s)")
      .def_readwrite("grounding_speed", &SimConfig::grounding_speed, "immobilised below this speed (m/s)")
      .def_readwrite("grounding_command", &SimConfig::grounding_command, "... with |a_v| at least this")
      .def_readwrite("rollover_limit", &SimConfig::rollover_limit, "roll/pitch limit (rad)")
      .def_readwrite("seed", &SimConfig::seed, "default seed")
      .def_property_readonly("substeps", &SimConfig::substeps, "physics substeps per control step")
      .def("validate", &SimConfig::validate, "raise ValueError naming the first bad field");

  py::enum_<VesselPath>(m, "VesselPath", "Path kind of a vessel")
      .value("LINE", VesselPath::Line)
      .value("TURN", VesselPath::Turn)
      .value("WAYPOINTS", VesselPath::Waypoints);

  py::class_<VesselSpec>(m, "VesselSpec", "A kinematic moving obstacle: a circle on a path")
      .def_static("line", &VesselSpec::line, py::arg("x"), py::arg("y"), py::arg("heading"), py::arg("speed"),
                  py::arg("radius"), "straight line from (x, y) along heading at speed (m/s)")
      .def_static("turn", &VesselSpec::turn, py::arg("x"), py::arg("y"), py::arg("heading"), py::arg("speed"),
                  py::arg("turn_rate"), py::arg("radius"), "constant speed and turn rate (rad/s)")
      .def_static("waypoint_loop", [](const py::object& pts, double speed, double radius) {
                    auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(pts);
                    if (!a || a.ndim() != 2 || a.shape(1) != 2)
                      throw std::invalid_argument("waypoints: expected an array of shape (n, 2)");
                    std::vector<std::array<double, 2>> w(static_cast<size_t>(a.shape(0)));
                    for (py::ssize_t i = 0; i < a.shape(0); ++i) w[static_cast<size_t>(i)] = {a.at(i, 0), a.at(i, 1)};
                    return VesselSpec::waypoint_loop(w, speed, radius);
                  }, py::arg("waypoints"), py::arg("speed"), py::arg("radius"),
                  "closed loop through (n, 2) waypoints at speed (m/s)")
      .def_readonly("path", &VesselSpec::path)
      .def_readonly("radius", &VesselSpec::radius)
      .def_readonly("x", &VesselSpec::x)
      .def_readonly("y", &VesselSpec::y)
      .def_readonly("heading", &VesselSpec::heading)
      .def_readonly("speed", &VesselSpec::speed)
      .def_readonly("turn_rate", &VesselSpec::turn_rate)
      .def_property_readonly("waypoints", [](const VesselSpec& s) {
        py::array_t<double> a({static_cast<py::ssize_t>(s.waypoints.size()), py::ssize_t(2)});
        for (size_t i = 0; i < s.waypoints.size(); ++i) {
          a.mutable_at(static_cast<py::ssize_t>(i), 0) = s.waypoints[i][0];
          a.mutable_at(static_cast<py::ssize_t>(i), 1) = s.waypoints[i][1];
        }
        return a;
      })
      .def("state_at", [](const VesselSpec& s, double t) {
             const VesselState v = Vessel(s).at(t);
             return py::make_tuple(v.x, v.y, v.vx, v.vy, v.heading);
           }, py::arg("t"), "(x, y, vx, vy, heading) at time t (s)");

  py::class_<BodyState>(m, "BodyState", "Pose (ZYX angles, pitch > 0 nose down) and body-frame velocities")
      .def_readonly("x", &BodyState::x).def_readonly("y", &BodyState::y).def_readonly("z", &BodyState::z)
      .def_readonly("roll", &BodyState::roll).def_readonly("pitch", &BodyState::pitch)
      .def_readonly("yaw", &BodyState::yaw)
      .def_readonly("u", &BodyState::u).def_readonly("v", &BodyState::v).def_readonly("w", &BodyState::w)
      .def_readonly("p", &BodyState::p).def_readonly("q", &BodyState::q).def_readonly("r", &BodyState::r)
      .def_readonly("vx", &BodyState::vx).def_readonly("vy", &BodyState::vy);

  py::class_<ModeState>(m, "ModeState", "Mode, target, reconfiguration and switch bookkeeping")
      .def_readonly("mode", &ModeState::mode)
      .def_readonly("target", &ModeState::target)
      .def_readonly("reconfig_remaining", &ModeState::reconfig_remaining)
      .def_readonly("switch_count", &ModeState::switch_count)
      .def_readonly("reconfig_energy", &ModeState::reconfig_energy)
      .def_property_readonly("reconfiguring", &ModeState::reconfiguring);

  py::class_<TrackCommand>(m, "TrackCommand", "Belt and no-slip ground speeds of both tracks")
      .def_readonly("v", &TrackCommand::v).def_readonly("omega", &TrackCommand::omega)
      .def_readonly("left", &TrackCommand::left).def_readonly("right", &TrackCommand::right)
      .def_readonly("ground_left", &TrackCommand::ground_left)
      .def_readonly("ground_right", &TrackCommand::ground_right);
  m.def("track_speeds", &track_speeds, py::arg("robot"), py::arg("v"), py::arg("omega"), py::arg("speed_cap"),
        "skid-steer track speeds of (v, omega), saturated at speed_cap");

  py::class_<SimState>(m, "SimState", "Full simulator state")
      .def_readonly("body", &SimState::body)
      .def_readonly("mode", &SimState::mode)
      .def_readonly("time", &SimState::time)
      .def_readonly("energy", &SimState::energy)
      .def_readonly("distance", &SimState::distance)
      .def_readonly("v_ref", &SimState::v_ref)
      .def_readonly("omega_ref", &SimState::omega_ref)
      .def_readonly("track", &SimState::track)
      .def_readonly("current_x", &SimState::current_x)
      .def_readonly("current_y", &SimState::current_y)
      .def_readonly("grounded_time", &SimState::grounded_time);

  py::class_<StepInfo>(m, "StepInfo", "Events and measurements of one control step")
      .def_readonly("goal_reached", &StepInfo::goal_reached)
      .def_readonly("collision", &StepInfo::collision)
      .def_readonly("grounding", &StepInfo::grounding)
      .def_readonly("rollover", &StepInfo::rollover)
      .def_readonly("out_of_bounds", &StepInfo::out_of_bounds)
      .def_readonly("switched", &StepInfo::switched)
      .def_readonly("mode_changed", &StepInfo::mode_changed)
      .def_readonly("ground_contact", &StepInfo::ground_contact)
      .def_readonly("wet", &StepInfo::wet)
      .def_readonly("energy", &StepInfo::energy)
      .def_readonly("distance", &StepInfo::distance)
      .def_readonly("immersion", &StepInfo::immersion)
      .def_readonly("depth", &StepInfo::depth)
      .def_readonly("slope", &StepInfo::slope)
      .def_readonly("material", &StepInfo::material)
      .def_readonly("goal_distance", &StepInfo::goal_distance);

  {
    py::tuple names(static_cast<size_t>(kRecordSize));
    for (int i = 0; i < kRecordSize; ++i) names[static_cast<size_t>(i)] = record_field_names()[static_cast<size_t>(i)];
    m.attr("RECORD_FIELDS") = names;
    m.attr("RECORD_SIZE") = static_cast<int>(kRecordSize);
  }
  m.def("ode_message_count", &ode_message_count, "ODE solver messages counted (not printed) since start");

  py::class_<Simulator>(m, "Simulator", "One robot on one terrain (see simulator.hpp)")
      .def(py::init([](const Terrain& terrain, const RobotParams& robot, const SimConfig& config) {
             return std::make_unique<Simulator>(share(terrain), robot, config);
           }),
           py::arg("terrain"), py::arg("robot") = RobotParams(), py::arg("config") = SimConfig(),
           "copies the terrain (share one BatchSimulator for many robots on one terrain)")
      .def("reset", [](Simulator& s, double x, double y, double yaw, const py::object& mode, const py::object& seed) {
             const Mode md = to_mode(mode, "mode");
             std::optional<std::uint64_t> sd;
             if (!seed.is_none()) sd = seed.cast<std::uint64_t>();
             s.reset(x, y, yaw, md, sd);
           }, py::arg("x"), py::arg("y"), py::arg("yaw") = 0.0, py::arg("mode") = Mode::Land,
           py::arg("seed") = py::none(), "place the robot at rest; resets time, energy, events")
      .def("set_goal", &Simulator::set_goal, py::arg("x"), py::arg("y"))
      .def("clear_goal", &Simulator::clear_goal)
      .def_property_readonly("has_goal", &Simulator::has_goal)
      .def_property_readonly("goal", [](const Simulator& s) { auto g = s.goal(); return py::make_tuple(g[0], g[1]); })
      .def("set_vessels", [](Simulator& s, const py::object& v) { s.set_vessels(to_vessels(v)); }, py::arg("vessels"),
           "replace the vessels (sequence of VesselSpec)")
      .def("vessel_states", [](const Simulator& s) { return vessel_array(s.vessel_states()); },
           "(M, 6) array of x, y, vx, vy, heading, radius at the current time")
      .def_property_readonly("vessel_count", &Simulator::vessel_count)
      .def("set_current", &Simulator::set_current, py::arg("speed"), py::arg("direction"),
           "uniform current: speed (m/s) and the direction it flows towards (rad)")
      .def("set_current_field", [](Simulator& s, const py::object& vx, const py::object& vy) {
             if (vx.is_none() && vy.is_none()) { s.set_current_field(GridD(), GridD()); return; }
             s.set_current_field(to_grid_d(vx, "current_x"), to_grid_d(vy, "current_y"));
           }, py::arg("current_x"), py::arg("current_y"),
           "add a per-cell current field (ny, nx) x2 (m/s); None, None removes it")
      .def("current_at", [](const Simulator& s, double x, double y) { auto c = s.current_at(x, y); return py::make_tuple(c[0], c[1]); },
           py::arg("x"), py::arg("y"))
      .def("step", [](Simulator& s, const py::object& v, const py::object& omega, const py::object& mode) {
             const double a = to_finite(v, "v"), b = to_finite(omega, "omega");
             const int md = to_mode_request(mode, "mode");
             py::gil_scoped_release release;
             return s.step(a, b, md);
           }, py::arg("v"), py::arg("omega"), py::arg("mode") = py::none(),
           "one control step with the normalised command (v, omega) in [-1, 1]; mode None keeps")
      .def("step_into", [](Simulator& s, const py::object& out, double v, double omega, const py::object& mode) {
             double* o = out_buffer(out, "out", -1, kRecordSize);
             const int md = to_mode_request(mode, "mode");
             py::gil_scoped_release release;
             s.step_into(v, omega, md, o);
           }, py::arg("out"), py::arg("v"), py::arg("omega"), py::arg("mode") = py::none(),
           "step, then write the record (RECORD_FIELDS) into out, a float64 array of RECORD_SIZE")
      .def("record", &record_of, "the current record as a new float64 array")
      .def("state", &Simulator::state)
      .def_property_readonly("last_info", &Simulator::last_info)
      .def_property_readonly("seed", &Simulator::seed)
      .def_property_readonly("robot", &Simulator::robot)
      .def_property_readonly("config", &Simulator::config)
      .def_property_readonly("backend", [](const Simulator& s) { return std::string(s.dynamics().name()); })
      .def_property_readonly("time", [](const Simulator& s) { return s.state().time; });

  py::class_<BatchSimulator>(m, "BatchSimulator", "N simulators on one terrain, stepped on a thread pool")
      .def(py::init([](const Terrain& terrain, int n, const RobotParams& robot, const SimConfig& config, int threads) {
             return std::make_unique<BatchSimulator>(share(terrain), n, robot, config, threads);
           }),
           py::arg("terrain"), py::arg("n"), py::arg("robot") = RobotParams(), py::arg("config") = SimConfig(),
           py::arg("threads") = 2)
      .def("__len__", &BatchSimulator::size)
      .def_property_readonly("size", &BatchSimulator::size)
      .def_property_readonly("threads", &BatchSimulator::threads)
      .def("sim", &BatchSimulator::at, py::arg("i"), py::return_value_policy::reference_internal,
           "the i-th Simulator (for goals, vessels, currents)")
      .def("reset", [](BatchSimulator& b, const py::object& poses, const py::object& modes, const py::object& seeds) {
             const py::ssize_t n = b.size();
             auto p = in_matrix(poses, "poses", n, 3);
             std::vector<int> md = in_modes(modes, "modes", n, 0);
             std::vector<std::uint64_t> sd;
             if (!seeds.is_none()) {
               auto a = py::array_t<std::uint64_t, py::array::c_style | py::array::forcecast>::ensure(seeds);
               if (!a || a.ndim() != 1 || a.shape(0) != n)
                 throw std::invalid_argument("seeds: expected an integer array of shape (" + std::to_string(n) + ",)");
               sd.assign(a.data(), a.data() + n);
             }
             py::gil_scoped_release release;
             b.reset(p.data(), md.empty() ? nullptr : md.data(), sd.empty() ? nullptr : sd.data());
           }, py::arg("poses"), py::arg("modes") = py::none(), py::arg("seeds") = py::none(),
           "reset all: poses (n, 3) x, y, yaw; modes (n,) or None (land); seeds (n,) or None")
      .def("step", [](BatchSimulator& b, const py::object& actions, const py::object& modes) {
             const py::ssize_t n = b.size();
             auto a = in_matrix(actions, "actions", n, 2);
             std::vector<int> md = in_modes(modes, "modes", n, -1);
             py::array_t<double> out({n, static_cast<py::ssize_t>(kRecordSize)});
             double* o = out.mutable_data();
             {
               py::gil_scoped_release release;
               b.step(a.data(), md.empty() ? nullptr : md.data(), o);
             }
             return out;
           }, py::arg("actions"), py::arg("modes") = py::none(),
           "step all with actions (n, 2) and mode requests (n,) (-1 keeps) or None; returns records (n, RECORD_SIZE)")
      .def("step_into", [](BatchSimulator& b, const py::object& out, const py::object& actions, const py::object& modes) {
             const py::ssize_t n = b.size();
             double* o = out_buffer(out, "out", n, kRecordSize);
             auto a = in_matrix(actions, "actions", n, 2);
             std::vector<int> md = in_modes(modes, "modes", n, -1);
             py::gil_scoped_release release;
             b.step(a.data(), md.empty() ? nullptr : md.data(), o);
           }, py::arg("out"), py::arg("actions"), py::arg("modes") = py::none(),
           "step all, writing records into out (n, RECORD_SIZE) float64")
      .def("records", [](const BatchSimulator& b) {
             py::array_t<double> out({static_cast<py::ssize_t>(b.size()), static_cast<py::ssize_t>(kRecordSize)});
             b.records(out.mutable_data());
             return out;
           }, "current records (n, RECORD_SIZE)");
}

}  // namespace cdhssrl::bind
