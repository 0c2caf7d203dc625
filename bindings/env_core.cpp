// Bindings for cpp/include/cdhssrl/env_core.hpp.
#include "pybind_common.hpp"
#include "sim_common.hpp"

#include "cdhssrl/env_core.hpp"

namespace cdhssrl::bind {

namespace {

// Columns of BatchEnvCore.step's result array (BATCH_FIELDS names them, in order).
constexpr int kBatchFields = 21;

float* obs_ptr(py::array_t<float, py::array::c_style>& obs, int size, const char* name) {
  if (obs.ndim() != 1 || obs.shape(0) != size)
    throw std::invalid_argument(std::string(name) + ": expected a float32 array of length " + std::to_string(size));
  return obs.mutable_data();
}

std::vector<double> path_xy(const py::object& xy) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(xy);
  if (!a || a.ndim() != 2 || a.shape(1) != 2 || a.shape(0) < 1)
    throw std::invalid_argument("path: expected an (n, 2) array of x, y with n >= 1");
  return std::vector<double>(a.data(), a.data() + a.size());
}

std::vector<GuideWaypoint> waypoints_of(const py::object& w) {
  std::vector<GuideWaypoint> out;
  if (w.is_none()) return out;
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(w);
  if (!a || (a.size() > 0 && (a.ndim() != 2 || a.shape(1) != 3)))
    throw std::invalid_argument("waypoints: expected a (k, 3) array of x, y, domain");
  for (py::ssize_t i = 0; i < (a.size() ? a.shape(0) : 0); ++i) {
    const double d = a.at(i, 2);
    if (!(d == 0 || d == 1 || d == 2)) throw std::invalid_argument("waypoints: domain must be 0, 1 or 2");
    out.push_back(GuideWaypoint{a.at(i, 0), a.at(i, 1), static_cast<std::uint8_t>(d)});
  }
  return out;
}

template <typename T>
py::array_t<T> vec_array(const std::vector<T>& v, py::ssize_t cols = 1) {
  const py::ssize_t rows = static_cast<py::ssize_t>(v.size()) / cols;
  py::array_t<T> a = cols > 1 ? py::array_t<T>(std::vector<py::ssize_t>{rows, cols}) : py::array_t<T>(rows);
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

py::array_t<bool> bool_array(const std::vector<std::uint8_t>& v) {
  py::array_t<bool> a(static_cast<py::ssize_t>(v.size()));
  for (size_t i = 0; i < v.size(); ++i) a.mutable_data()[i] = v[i] != 0;
  return a;
}

std::unique_ptr<EnvCore> make_env(const Terrain& terrain, const py::object& domain, const py::object& forbidden,
                                  const RobotParams& robot, const SimConfig& sim, const EnvParams& params) {
  GridU8 d = to_grid_u8(domain, "domain");
  GridU8 f = to_grid_u8(forbidden, "forbidden");
  return std::make_unique<EnvCore>(std::make_shared<const Terrain>(terrain), d, f, robot, sim, params);
}

}  // namespace

void register_env_core(py::module_& m) {
  py::class_<EnvParams> ep(m, "EnvParams", "Observation and reward settings (see env_core.hpp)");
  ep.def(py::init<>());
#define CDHSSRL_FIELD(name, doc) ep.def_readwrite(#name, &EnvParams::name, doc)
  CDHSSRL_FIELD(lidar_beams, "lidar beams over 360 deg");
  CDHSSRL_FIELD(lidar_range, "lidar range (m)");
  CDHSSRL_FIELD(n_waypoints, "next waypoints in the observation");
  CDHSSRL_FIELD(waypoint_scale, "waypoint offset scale (m)");
  CDHSSRL_FIELD(goal_scale, "goal distance scale (m)");
  CDHSSRL_FIELD(lookahead_near, "first terrain probe ahead (m)");
  CDHSSRL_FIELD(lookahead_far, "second terrain probe ahead (m)");
  CDHSSRL_FIELD(depth_scale, "depth scale (m)");
  CDHSSRL_FIELD(current_scale, "current scale (m/s)");
  CDHSSRL_FIELD(noise_std, "Gaussian noise std on sensed features");
  CDHSSRL_FIELD(auto_mode, "rule-based mode switch");
  CDHSSRL_FIELD(mode_rule, "the rule's basis: 0 = the domain under the robot, 1 = the ground here and ahead");
  CDHSSRL_FIELD(swim_depth, "water at least this deep counts as swimming water (m, mode_rule 1)");
  CDHSSRL_FIELD(land_margin, "climb margin land mode keeps under mode_rule 1 (rad)");
  CDHSSRL_FIELD(max_steps, "time limit (steps)");
  CDHSSRL_FIELD(progress_coef, "reward per nominal second (progress_nominal) or per metre of plan progress");
  CDHSSRL_FIELD(progress_nominal, "progress reward in nominal travel time along the plan (else metres)");
  CDHSSRL_FIELD(nominal_speed_water, "nominal speed in water (m/s)");
  CDHSSRL_FIELD(nominal_speed_transition, "nominal speed in the transition zone (m/s)");
  CDHSSRL_FIELD(nominal_speed_land, "nominal speed on land (m/s)");
  CDHSSRL_FIELD(carrot_near, "first carrot point ahead on the plan (m)");
  CDHSSRL_FIELD(carrot_mid, "second carrot point ahead on the plan (m)");
  CDHSSRL_FIELD(carrot_far, "third carrot point ahead on the plan (m)");
  CDHSSRL_FIELD(cross_track_scale, "cross-track error scale (m)");
  CDHSSRL_FIELD(domain_change_scale, "distance-to-domain-change scale (m)");
  CDHSSRL_FIELD(time_penalty, "reward penalty per step");
  CDHSSRL_FIELD(energy_coef, "reward penalty times |a|^2");
  CDHSSRL_FIELD(goal_bonus, "reward on reaching the goal");
  CDHSSRL_FIELD(collision_penalty, "penalty on collision");
  CDHSSRL_FIELD(grounding_penalty, "penalty on grounding");
  CDHSSRL_FIELD(rollover_penalty, "penalty on rollover");
  CDHSSRL_FIELD(violation_penalty, "penalty per step in a forbidden zone");
#undef CDHSSRL_FIELD
  ep.def("validate", &EnvParams::validate).def_property_readonly("obs_size", &EnvParams::obs_size);

  py::class_<EnvStep> es(m, "EnvStep", "What one environment step produced");
#define CDHSSRL_RO(name) es.def_readonly(#name, &EnvStep::name)
  CDHSSRL_RO(reward); CDHSSRL_RO(terminated); CDHSSRL_RO(truncated); CDHSSRL_RO(termination);
  CDHSSRL_RO(goal); CDHSSRL_RO(collision); CDHSSRL_RO(grounding); CDHSSRL_RO(rollover);
  CDHSSRL_RO(forbidden); CDHSSRL_RO(violation); CDHSSRL_RO(switched); CDHSSRL_RO(out_of_bounds);
  CDHSSRL_RO(mode); CDHSSRL_RO(target_mode); CDHSSRL_RO(domain); CDHSSRL_RO(energy); CDHSSRL_RO(energy_j);
  CDHSSRL_RO(progress_time); CDHSSRL_RO(rule_mode);
  CDHSSRL_RO(distance); CDHSSRL_RO(progress); CDHSSRL_RO(goal_distance); CDHSSRL_RO(action_v);
  CDHSSRL_RO(action_omega);
#undef CDHSSRL_RO

  m.def("obs_layout", &EnvCore::obs_layout, py::arg("params"), "names and sizes of the observation fields");

  py::class_<EnvCore>(m, "EnvCore", "One navigation environment's per-step work in native code")
      .def(py::init(&make_env), py::arg("terrain"), py::arg("domain"), py::arg("forbidden"),
           py::arg("robot") = RobotParams(), py::arg("sim") = SimConfig(), py::arg("params") = EnvParams())
      .def("set_plan", [](EnvCore& e, const py::object& xy, const py::object& w) {
             e.set_plan(path_xy(xy), waypoints_of(w));
           }, py::arg("path"), py::arg("waypoints"), "plan polyline (n, 2) and waypoints (k, 3: x, y, domain)")
      .def("set_vessels", [](EnvCore& e, const py::object& v) { e.set_vessels(to_vessels(v)); }, py::arg("vessels"))
      .def("set_current", &EnvCore::set_current, py::arg("speed"), py::arg("direction"))
      .def("update_cells", [](EnvCore& e, const py::object& cells, const py::object& domain, const py::object& forbidden) {
             auto c = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(cells);
             auto d = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(domain);
             auto f = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(forbidden);
             if (!c || !d || !f) throw std::invalid_argument("cells: expected integer arrays");
             std::vector<int> cv(c.data(), c.data() + c.size());
             e.update_cells(cv, std::vector<std::uint8_t>(d.data(), d.data() + d.size()),
                            std::vector<std::uint8_t>(f.data(), f.data() + f.size()));
           }, py::arg("cells"), py::arg("domain"), py::arg("forbidden"))
      .def("reset", [](EnvCore& e, double x, double y, double yaw, int mode, double gx, double gy, std::uint64_t seed,
                       py::array_t<float, py::array::c_style>& obs) {
             float* p = obs_ptr(obs, e.params().obs_size(), "obs");
             e.reset(x, y, yaw, mode, gx, gy, seed, p);
           }, py::arg("x"), py::arg("y"), py::arg("yaw"), py::arg("mode"), py::arg("goal_x"), py::arg("goal_y"),
           py::arg("seed"), py::arg("obs"), "reset and write the first observation into obs")
      .def("step", [](EnvCore& e, double av, double aw, int mode, py::array_t<float, py::array::c_style>& obs) {
             float* p = obs_ptr(obs, e.params().obs_size(), "obs");
             py::gil_scoped_release release;
             return e.step(av, aw, mode, p);
           }, py::arg("v"), py::arg("omega"), py::arg("mode"), py::arg("obs"),
           "one control step; writes the observation into obs")
      .def("observe", [](EnvCore& e, py::array_t<float, py::array::c_style>& obs) {
             e.observe(obs_ptr(obs, e.params().obs_size(), "obs"));
           }, py::arg("obs"))
      .def_property_readonly("params", &EnvCore::params)
      .def_property_readonly("steps", &EnvCore::steps)
      .def_property_readonly("done", &EnvCore::done)
      .def_property_readonly("ranges", [](const EnvCore& e) { return vec_array(e.ranges()); })
      .def("domain_at", &EnvCore::domain_at, py::arg("x"), py::arg("y"))
      .def("ground_mode", &EnvCore::ground_mode, py::arg("x"), py::arg("y"),
           "the mode the ground under a point suits (EnvParams.mode_rule)")
      .def_property_readonly("rule_mode", &EnvCore::rule_mode, "the rule-based mode at the current state")
      .def_property_readonly("guide_s", [](const EnvCore& e) { return e.guide().s(); })
      .def_property_readonly("guide_remaining", [](const EnvCore& e) { return e.guide().remaining(); })
      .def_property_readonly("cross_track", [](const EnvCore& e) { return e.guide().cross_track(); })
      .def_property_readonly("next_waypoint", [](const EnvCore& e) { return e.guide().next_waypoint(); })
      .def_property_readonly("plan_version", &EnvCore::plan_version, "set_plan calls so far (replans count)")
      .def_property_readonly("time_to_go", [](const EnvCore& e) { return e.guide().time_to_go(e.guide().s()); },
                             "the plan's nominal time to go from the robot's projection (s)")
      .def("state", [](const EnvCore& e) { return e.sim().state(); })
      .def("vessel_states", [](const EnvCore& e) { return vessel_array(e.sim().vessel_states()); })
      .def("log", [](const EnvCore& e) {
             const auto& L = e.log();
             py::dict d;
             d["positions"] = vec_array(L.positions, 2);
             d["domains"] = vec_array(L.domains);
             d["modes"] = vec_array(L.modes);
             d["actions"] = vec_array(L.actions, 2);
             d["switched"] = bool_array(L.switched);
             d["collision"] = bool_array(L.collision);
             d["grounding"] = bool_array(L.grounding);
             d["rollover"] = bool_array(L.rollover);
             d["violation"] = bool_array(L.violation);
             d["rewards"] = vec_array(L.rewards);
             d["costs"] = vec_array(L.costs);
             d["termination"] = L.termination;
             return d;
           }, "the episode log since reset (numpy arrays)");

  py::class_<BatchEnvCore>(m, "BatchEnvCore", "N environments stepped in one call, GIL released")
      .def(py::init<int>(), py::arg("threads") = 2)
      .def("append", [](BatchEnvCore& b, const Terrain& terrain, const py::object& domain, const py::object& forbidden,
                        const RobotParams& robot, const SimConfig& sim, const EnvParams& params) {
             b.set(b.size(), make_env(terrain, domain, forbidden, robot, sim, params));
           }, py::arg("terrain"), py::arg("domain"), py::arg("forbidden"), py::arg("robot") = RobotParams(),
           py::arg("sim") = SimConfig(), py::arg("params") = EnvParams())
      .def("replace", [](BatchEnvCore& b, int i, const Terrain& terrain, const py::object& domain,
                         const py::object& forbidden, const RobotParams& robot, const SimConfig& sim,
                         const EnvParams& params) {
             if (i < 0 || i >= b.size()) throw std::out_of_range("i: environment index out of range");
             b.set(i, make_env(terrain, domain, forbidden, robot, sim, params));
           }, py::arg("i"), py::arg("terrain"), py::arg("domain"), py::arg("forbidden"),
           py::arg("robot") = RobotParams(), py::arg("sim") = SimConfig(), py::arg("params") = EnvParams())
      .def("__len__", &BatchEnvCore::size)
      .def("env", &BatchEnvCore::at, py::arg("i"), py::return_value_policy::reference_internal)
      .def("cross_tracks", [](BatchEnvCore& b) {
             py::array_t<double> out(b.size());
             for (int i = 0; i < b.size(); ++i) out.mutable_data()[i] = b.at(i).guide().cross_track();
             return out;
           }, "every environment's distance from its plan (m), as EnvCore.cross_track, in one call")
      .def("step", [](BatchEnvCore& b, const py::object& actions, const py::object& modes,
                      py::array_t<float, py::array::c_style>& obs, py::array_t<double, py::array::c_style>& out) {
             const int n = b.size();
             auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(actions);
             if (!a || a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 2)
               throw std::invalid_argument("actions: expected an (n, 2) array for " + std::to_string(n) + " environments");
             std::vector<int> mv;
             if (!modes.is_none()) {
               auto mm = py::array_t<int, py::array::c_style | py::array::forcecast>::ensure(modes);
               if (!mm || mm.ndim() != 1 || mm.shape(0) != n) throw std::invalid_argument("modes: expected an (n,) integer array");
               mv.assign(mm.data(), mm.data() + n);
             }
             const int m = n ? b.at(0).params().obs_size() : 0;
             if (obs.ndim() != 2 || obs.shape(0) != n || obs.shape(1) != m)
               throw std::invalid_argument("obs: expected a float32 array of shape (n, obs_size)");
             if (out.ndim() != 2 || out.shape(0) != n || out.shape(1) != kBatchFields)
               throw std::invalid_argument("out: expected a float64 array of shape (n, " +
                                           std::to_string(kBatchFields) + ")");
             std::vector<EnvStep> res(static_cast<size_t>(n));
             const double* ap = a.data();
             float* op = obs.mutable_data();
             {
               py::gil_scoped_release release;
               b.step(ap, mv.empty() ? nullptr : mv.data(), op, res.data());
             }
             double* o = out.mutable_data();
             for (int i = 0; i < n; ++i) {
               const EnvStep& r = res[static_cast<size_t>(i)];
               double* row = o + kBatchFields * i;
               row[0] = r.reward; row[1] = r.terminated; row[2] = r.truncated; row[3] = r.termination;
               row[4] = r.violation; row[5] = r.collision; row[6] = r.grounding; row[7] = r.rollover;
               row[8] = r.switched; row[9] = r.mode; row[10] = r.domain; row[11] = r.energy;
               row[12] = r.distance; row[13] = r.progress; row[14] = r.goal_distance; row[15] = r.energy_j;
               row[16] = r.forbidden; row[17] = r.progress_time;
               const EnvCore& e = b.at(i);
               row[18] = e.guide().next_waypoint(); row[19] = e.plan_version(); row[20] = r.rule_mode;
             }
           }, py::arg("actions"), py::arg("modes"), py::arg("obs"), py::arg("out"),
           "step all: writes observations (n, obs_size) and per-env results (n, 21): reward, terminated, "
           "truncated, termination, violation, collision, grounding, rollover, switched, mode, domain, energy, "
           "distance, progress, goal_distance, energy_j, forbidden, progress_time (the EnvStep fields of the same names), "
           "next_waypoint, plan_version (the environment's guidance after the step), rule_mode (the rule's mode "
           "after the step)");
  m.attr("BATCH_FIELDS") = py::make_tuple("reward", "terminated", "truncated", "termination", "violation",
                                          "collision", "grounding", "rollover", "switched", "mode", "domain",
                                          "energy", "distance", "progress", "goal_distance", "energy_j",
                                          "forbidden", "progress_time", "next_waypoint", "plan_version", "rule_mode");
}

}  // namespace cdhssrl::bind
