// Bindings for cpp/include/cdhssrl/safety.hpp.
#include "pybind_common.hpp"

#include <cmath>
#include <limits>

#include "cdhssrl/safety.hpp"

namespace cdhssrl::bind {

namespace {

py::dict rows_dict(const ConstraintSet& cs) {
  const py::ssize_t m = cs.size();
  py::array_t<double> A(std::vector<py::ssize_t>{m, 2});
  py::array_t<double> b(m), d(m);
  py::array_t<std::uint8_t> k(m);
  std::copy(cs.A.begin(), cs.A.end(), A.mutable_data());
  std::copy(cs.b.begin(), cs.b.end(), b.mutable_data());
  std::copy(cs.distance.begin(), cs.distance.end(), d.mutable_data());
  std::copy(cs.kind.begin(), cs.kind.end(), k.mutable_data());
  py::array_t<double> lo(2), hi(2);
  lo.mutable_data()[0] = cs.lo[0];
  lo.mutable_data()[1] = cs.lo[1];
  hi.mutable_data()[0] = cs.hi[0];
  hi.mutable_data()[1] = cs.hi[1];
  py::dict out;
  out["A"] = A;
  out["b"] = b;
  out["kind"] = k;
  out["distance"] = d;
  out["lo"] = lo;
  out["hi"] = hi;
  return out;
}

}  // namespace

void register_safety(py::module_& m) {
  py::enum_<ConstraintKind>(m, "ConstraintKind", "Kind of a safety constraint row")
      .value("obstacle", ConstraintKind::Obstacle)
      .value("vessel", ConstraintKind::Vessel)
      .value("shore", ConstraintKind::Shore)
      .value("grounding", ConstraintKind::Grounding)
      .value("stability", ConstraintKind::Stability)
      .value("give_way", ConstraintKind::GiveWay)
      .value("boundary", ConstraintKind::Boundary)
      .value("box", ConstraintKind::Box);

  py::class_<SafetyParams> sp(m, "SafetyParams", "Settings of the safety constraint builder (see safety.hpp)");
  sp.def(py::init<>());
#define CDHSSRL_FIELD(name, doc) sp.def_readwrite(#name, &SafetyParams::name, doc)
  CDHSSRL_FIELD(gamma, "class-K gain of the barrier rows (1/s)");
  CDHSSRL_FIELD(margin, "clearance kept beyond contact (m)");
  CDHSSRL_FIELD(sense_range, "hazards within this distance of the hull make rows (m)");
  CDHSSRL_FIELD(sectors, "bearing sectors for clustering hazards");
  CDHSSRL_FIELD(brake_ground, "deceleration for the braking distance on the ground (m/s^2)");
  CDHSSRL_FIELD(brake_water, "deceleration for the braking distance afloat (m/s^2)");
  CDHSSRL_FIELD(response_ground, "fraction of a commanded velocity change credited on the ground");
  CDHSSRL_FIELD(response_water, "fraction of a commanded velocity change credited afloat");
  CDHSSRL_FIELD(priority_collision, "row scale of obstacle, vessel and boundary rows (slack weight squared)");
  CDHSSRL_FIELD(priority_terrain, "row scale of shore and grounding rows");
  CDHSSRL_FIELD(max_vessels, "nearest vessels that get a row");
  CDHSSRL_FIELD(vessel_range, "vessels farther than this get no row (m)");
  CDHSSRL_FIELD(slope_start, "stability limits start above this slope (rad)");
  CDHSSRL_FIELD(slope_full, "and reach their minimum at this slope (rad)");
  CDHSSRL_FIELD(slope_speed_min, "|a_v| limit at slope_full");
  CDHSSRL_FIELD(slope_turn_min, "|a_w| limit at slope_full");
  CDHSSRL_FIELD(transition_speed, "|a_v| limit in the transition zone");
  CDHSSRL_FIELD(transition_turn, "|a_w| limit in the transition zone");
  CDHSSRL_FIELD(give_way, "apply the give-way rule in water");
  CDHSSRL_FIELD(give_way_range, "vessels within this distance are considered (m)");
  CDHSSRL_FIELD(give_way_tcpa, "closest approach within this time (s)");
  CDHSSRL_FIELD(give_way_cpa, "closest approach distance beyond both radii (m)");
  CDHSSRL_FIELD(head_on_angle, "head-on tolerance of bearing and course (rad)");
  CDHSSRL_FIELD(horizon, "contact prediction horizon (s)");
  CDHSSRL_FIELD(predict_dt, "contact prediction time step (s)");
#undef CDHSSRL_FIELD
  sp.def_property("lo", [](const SafetyParams& p) { return py::make_tuple(p.lo[0], p.lo[1]); },
                  [](SafetyParams& p, std::array<double, 2> v) { p.lo = v; }, "lower box bounds of (a_v, a_w)");
  sp.def_property("hi", [](const SafetyParams& p) { return py::make_tuple(p.hi[0], p.hi[1]); },
                  [](SafetyParams& p, std::array<double, 2> v) { p.hi = v; }, "upper box bounds of (a_v, a_w)");
  sp.def("validate", &SafetyParams::validate);
  sp.def_property_readonly("max_rows", &SafetyParams::max_rows);

  py::class_<ContactPrediction>(m, "ContactPrediction", "First contacts of a command held over the horizon")
      .def_readonly("t_collision", &ContactPrediction::t_collision)
      .def_readonly("t_grounding", &ContactPrediction::t_grounding)
      .def_readonly("clearance", &ContactPrediction::clearance);

  py::class_<SafetyConstraints>(m, "SafetyConstraints", "Safety constraint rows A a <= b for one terrain")
      .def(py::init([](const EnvCore& env, const SafetyParams& params) {
             return std::make_unique<SafetyConstraints>(env.sim().terrain_model(), env.sim().robot(), params);
           }), py::arg("env"), py::arg("params") = SafetyParams(),
           "a builder over an EnvCore's terrain and robot")
      .def_property_readonly("params", &SafetyConstraints::params)
      .def("build", [](const SafetyConstraints& s, const EnvCore& env) {
             ConstraintSet cs;
             s.build(env, cs);
             return rows_dict(cs);
           }, py::arg("env"), "the rows for the env's current state: dict A (m, 2), b, kind, distance, lo, hi")
      .def("build_into", [](const SafetyConstraints& s, const EnvCore& env, py::array_t<double, py::array::c_style>& A,
                            py::array_t<double, py::array::c_style>& b, py::array_t<std::uint8_t, py::array::c_style>& kind) {
             const py::ssize_t M = b.ndim() == 1 ? b.shape(0) : -1;
             if (M < 0 || A.ndim() != 2 || A.shape(0) != M || A.shape(1) != 2 || kind.ndim() != 1 || kind.shape(0) != M)
               throw std::invalid_argument("A, b, kind: expected arrays of shapes (M, 2), (M,), (M,)");
             double* pa = A.mutable_data();
             double* pb = b.mutable_data();
             std::uint8_t* pk = kind.mutable_data();
             int m;
             {
               py::gil_scoped_release release;
               thread_local ConstraintSet cs;
               s.build(env, cs);
               m = cs.size();
               if (m <= M) {
                 std::copy(cs.A.begin(), cs.A.end(), pa);
                 std::copy(cs.b.begin(), cs.b.end(), pb);
                 std::copy(cs.kind.begin(), cs.kind.end(), pk);
               }
             }
             if (m > M) throw std::invalid_argument("A, b, kind: " + std::to_string(m) + " rows do not fit in M = " + std::to_string(M));
             return m;
           }, py::arg("env"), py::arg("A"), py::arg("b"), py::arg("kind"),
           "writes the rows into preallocated arrays (rows beyond the count untouched); returns the count")
      .def("predict", [](const SafetyConstraints& s, const EnvCore& env, double av, double aw) {
             return s.predict(env, av, aw);
           }, py::arg("env"), py::arg("a_v"), py::arg("a_omega"),
           "first predicted contacts of the command held for the horizon")
      .def("predict_many", [](const SafetyConstraints& s, const EnvCore& env, const py::object& actions) {
             auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(actions);
             if (!a || a.ndim() != 2 || a.shape(1) != 2) throw std::invalid_argument("actions: expected an (k, 2) array");
             const py::ssize_t k = a.shape(0);
             py::array_t<double> out(std::vector<py::ssize_t>{k, 3});
             const double* pa = a.data();
             double* po = out.mutable_data();
             for (py::ssize_t i = 0; i < k; ++i)
               if (!std::isfinite(pa[2 * i]) || !std::isfinite(pa[2 * i + 1]))
                 throw std::invalid_argument("actions: row " + std::to_string(i) + " is not finite");
             {
               py::gil_scoped_release release;
               for (py::ssize_t i = 0; i < k; ++i) {
                 const ContactPrediction c = s.predict(env, pa[2 * i], pa[2 * i + 1]);
                 po[3 * i] = c.t_collision;
                 po[3 * i + 1] = c.t_grounding;
                 po[3 * i + 2] = c.clearance;
               }
             }
             return out;
           }, py::arg("env"), py::arg("actions"),
           "predict for k commands: (k, 3) array of t_collision, t_grounding, clearance")
      .def("command_scale", [](const SafetyConstraints& s, const EnvCore& env) {
             const auto sc = s.command_scale(env.sim().state());
             return py::make_tuple(sc[0], sc[1]);
           }, py::arg("env"), "speeds (m/s, rad/s) that a = (1, 1) maps to now")
      .def("swim_speed", [](const SafetyConstraints& s, int mode) {
             if (mode < 0 || mode > 2) throw std::invalid_argument("mode: expected 0, 1 or 2");
             return s.swim_speed(static_cast<Mode>(mode));
           }, py::arg("mode"))
      .def("swim_turn_rate", [](const SafetyConstraints& s, int mode) {
             if (mode < 0 || mode > 2) throw std::invalid_argument("mode: expected 0, 1 or 2");
             return s.swim_turn_rate(static_cast<Mode>(mode));
           }, py::arg("mode"))
      .def("hazard_grid", [](const SafetyConstraints& s) {
             const GridGeometry& g = s.model()->geometry();
             py::array_t<std::uint8_t> out(std::vector<py::ssize_t>{g.ny, g.nx});
             for (int iy = 0; iy < g.ny; ++iy)
               for (int ix = 0; ix < g.nx; ++ix) out.mutable_data()[iy * g.nx + ix] = s.hazard(iy, ix);
             return out;
           }, "hazard code per cell: bit 0 shore, bits 1..3 grounding in water/transition/land mode");

  m.def("build_many", [](const std::vector<const SafetyConstraints*>& cons, const std::vector<const EnvCore*>& envs,
                         py::array_t<double, py::array::c_style>& A, py::array_t<double, py::array::c_style>& b,
                         py::array_t<std::uint8_t, py::array::c_style>& kind, py::array_t<int, py::array::c_style>& count) {
          const py::ssize_t n = static_cast<py::ssize_t>(envs.size());
          if (static_cast<py::ssize_t>(cons.size()) != n)
            throw std::invalid_argument("constraints: expected one per environment");
          if (b.ndim() != 2 || b.shape(0) != n) throw std::invalid_argument("b: expected an (n, M) float64 array");
          const py::ssize_t M = b.shape(1);
          if (A.ndim() != 3 || A.shape(0) != n || A.shape(1) != M || A.shape(2) != 2)
            throw std::invalid_argument("A: expected an (n, M, 2) float64 array");
          if (kind.ndim() != 2 || kind.shape(0) != n || kind.shape(1) != M)
            throw std::invalid_argument("kind: expected an (n, M) uint8 array");
          if (count.ndim() != 1 || count.shape(0) != n) throw std::invalid_argument("count: expected an (n,) int32 array");
          for (py::ssize_t i = 0; i < n; ++i)
            if (!cons[static_cast<size_t>(i)] || !envs[static_cast<size_t>(i)])
              throw std::invalid_argument("constraints, envs: None entries");
          double* pa = A.mutable_data();
          double* pb = b.mutable_data();
          std::uint8_t* pk = kind.mutable_data();
          int* pc = count.mutable_data();
          py::ssize_t overflow = -1;
          {
            py::gil_scoped_release release;
            ConstraintSet cs;
            for (py::ssize_t i = 0; i < n && overflow < 0; ++i) {
              cons[static_cast<size_t>(i)]->build(*envs[static_cast<size_t>(i)], cs);
              const int m = cs.size();
              if (m > M) { overflow = i; break; }
              std::copy(cs.A.begin(), cs.A.end(), pa + i * M * 2);
              std::copy(cs.b.begin(), cs.b.end(), pb + i * M);
              std::copy(cs.kind.begin(), cs.kind.end(), pk + i * M);
              pc[i] = m;
            }
          }
          if (overflow >= 0) throw std::invalid_argument("A, b: rows of environment " + std::to_string(overflow) +
                                                         " exceed M = " + std::to_string(M));
        }, py::arg("constraints"), py::arg("envs"), py::arg("A"), py::arg("b"), py::arg("kind"), py::arg("count"),
        "builds the rows of n environments into padded arrays (GIL released)");
}

}  // namespace cdhssrl::bind
