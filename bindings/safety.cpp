// Bindings for cpp/include/cdhssrl/safety.hpp.
#include "pybind_common.hpp"

#include <cmath>
#include <limits>

#include "cdhssrl/safety.hpp"
#include "cdhssrl/safety_projection.hpp"

namespace cdhssrl::bind {

namespace {

py::dict rows_dict(const ConstraintSet& cs) {
  const py::ssize_t m = cs.size();
  py::array_t<double> A(std::vector<py::ssize_t>{m, 2});
  py::array_t<double> b(m), d(m), w(m);
  py::array_t<std::uint8_t> k(m);
  std::copy(cs.soft.begin(), cs.soft.end(), w.mutable_data());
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
  out["soft"] = w;
  out["lo"] = lo;
  out["hi"] = hi;
  return out;
}


ProjectorSettings make_settings(int max_rows, double lambda_safe, std::array<double, 2> lo, std::array<double, 2> hi,
                                std::array<double, 2> fallback, double eps, int max_iter, double tol,
                                double active_tol, bool exact_hard) {
  ProjectorSettings s;
  s.exact_hard = exact_hard;
  s.max_rows = max_rows;
  s.lambda_safe = lambda_safe;
  s.lo = lo;
  s.hi = hi;
  s.fallback = fallback;
  s.eps = eps;
  s.max_iter = max_iter;
  s.tol = tol;
  s.active_tol = active_tol;
  s.validate();
  return s;
}

using CArr = py::array_t<double, py::array::c_style | py::array::forcecast>;

const double* opt_vec2(const py::object& o, std::array<double, 2>& buf, const char* name) {
  if (o.is_none()) return nullptr;
  auto a = CArr::ensure(o);
  if (!a || a.ndim() != 1 || a.shape(0) != 2) throw std::invalid_argument(std::string(name) + ": expected shape (2,)");
  buf = {a.data()[0], a.data()[1]};
  return buf.data();
}

// An optional float64 array of the given shape (the soft rows' penalties); null when None.
const double* opt_soft(const py::object& o, CArr& keep, py::ssize_t n0, py::ssize_t n1) {
  if (o.is_none()) return nullptr;
  keep = CArr::ensure(o);
  const bool ok = keep && (n1 < 0 ? (keep.ndim() == 1 && keep.shape(0) == n0)
                                  : (keep.ndim() == 2 && keep.shape(0) == n0 && keep.shape(1) == n1));
  if (!ok)
    throw std::invalid_argument("soft: expected shape (" + std::to_string(n0) +
                                (n1 < 0 ? std::string() : ", " + std::to_string(n1)) + ")");
  return keep.data();
}

py::array_t<double> vec2(const std::array<double, 2>& v) {
  py::array_t<double> out(2);
  out.mutable_data()[0] = v[0];
  out.mutable_data()[1] = v[1];
  return out;
}

// One environment's projection: the rows built and projected in one call (what the
// gymnasium wrapper needs per step), and what its record is made of.
struct EnvProjection {
  ConstraintSet rows;
  ProjectionResult res;
  std::array<double, 2> a_raw{};
};

// The kinds of the active rows (in row order) followed by "box" when a bound binds, and
// the largest slack (relaxed only), as projection.py's _record computes them.
py::tuple active_summary(const EnvProjection& ep, double active_tol, const std::vector<py::str>& names) {
  const bool solved = ep.res.status == ProjectionStatus::Projected || ep.res.status == ProjectionStatus::Relaxed;
  py::list kinds;
  double max_slack = 0.0;
  if (solved) {
    const int m = ep.rows.size();
    for (int i = 0; i < m; ++i) {
      const double r = ep.rows.A[2 * i] * ep.res.a[0] + ep.rows.A[2 * i + 1] * ep.res.a[1] - ep.rows.b[i];
      if (!std::isfinite(r)) continue;
      if (r >= -active_tol) kinds.append(names[ep.rows.kind[static_cast<size_t>(i)] & 7]);
      const bool soft = i < static_cast<int>(ep.rows.soft.size()) && ep.rows.soft[static_cast<size_t>(i)] > 0.0;
      if (ep.res.status == ProjectionStatus::Relaxed || soft) max_slack = std::max(max_slack, r);
    }
    bool box = false;
    for (int j = 0; j < 2; ++j)
      box = box || ep.res.a[j] <= ep.rows.lo[j] + active_tol || ep.res.a[j] >= ep.rows.hi[j] - active_tol;
    if (box) kinds.append(names[7]);
  }
  return py::make_tuple(kinds, max_slack);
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
  CDHSSRL_FIELD(swept_stop, "static hazards get rows on the swept stopping region (the hull's poses while it brakes)");
  CDHSSRL_FIELD(swept_vessels, "with swept_stop: vessel rows on the backup poses against each vessel's track");
  CDHSSRL_FIELD(give_way_yields, "leave the (hard) give-way row out where the other rows leave no command with a_w <= 0");
  CDHSSRL_FIELD(give_way_soft, "the give-way row is soft: its violation costs give_way_penalty s^2 in the projection");
  CDHSSRL_FIELD(give_way_penalty, "penalty of the soft give-way row's squared violation (> 0)");
  CDHSSRL_FIELD(backup_credit, "with swept_stop: reference the swept rows to the backup command instead of 0");
  CDHSSRL_FIELD(max_vessels, "nearest vessels that get a row");
  CDHSSRL_FIELD(vessel_range, "vessels farther than this get no row (m)");
  CDHSSRL_FIELD(slope_start, "stability limits start above this slope (rad)");
  CDHSSRL_FIELD(slope_full, "and reach their minimum at this slope (rad)");
  CDHSSRL_FIELD(slope_speed_min, "|a_v| limit at slope_full");
  CDHSSRL_FIELD(slope_turn_min, "|a_w| limit at slope_full");
  CDHSSRL_FIELD(transition_speed, "|a_v| limit in the transition zone");
  CDHSSRL_FIELD(transition_turn, "|a_w| limit in the transition zone");
  CDHSSRL_FIELD(turn_grip, "on the ground |a_w| <= 0 where the grip left after holding the slope cannot beat the yaw resistance");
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


  // ---- the native projection (OSQP embedded)
  m.attr("PROJECTION_CAPACITIES") = OsqpProjector::capacities();
  m.attr("OSQP_VERSION") = std::string(OsqpProjector::osqp_version());
  py::class_<OsqpProjector>(m, "OsqpProjector",
                            "Persistent OSQP safety projection of one environment (embedded OSQP; see "
                            "cdhssrl.safety.SafetyProjector)")
      .def(py::init([](int max_rows, double lambda_safe, std::array<double, 2> lo, std::array<double, 2> hi,
                       std::array<double, 2> fallback, double eps, int max_iter, double tol, double active_tol,
                       bool exact_hard) {
             return std::make_unique<OsqpProjector>(
                 make_settings(max_rows, lambda_safe, lo, hi, fallback, eps, max_iter, tol, active_tol, exact_hard));
           }), py::arg("max_rows") = 32, py::arg("lambda_safe") = 1.0, py::arg("lo") = std::array<double, 2>{-1.0, -1.0},
           py::arg("hi") = std::array<double, 2>{1.0, 1.0}, py::arg("fallback") = std::array<double, 2>{0.0, 0.0},
           py::arg("eps") = 1e-4, py::arg("max_iter") = 4000, py::arg("tol") = 1e-9, py::arg("active_tol") = 1e-6,
           py::arg("exact_hard") = false)
      .def_property_readonly("capacity", &OsqpProjector::capacity)
      .def_property_readonly("max_rows", [](const OsqpProjector& p) { return p.settings().max_rows; })
      .def_property_readonly("lambda_safe", [](const OsqpProjector& p) { return p.settings().lambda_safe; })
      .def("set_lambda_safe", &OsqpProjector::set_lambda_safe, py::arg("lambda_safe"))
      .def("project", [](OsqpProjector& p, const py::object& a_raw, const py::object& A, const py::object& b,
                         const py::object& used, const py::object& lo, const py::object& hi, const py::object& soft) {
             auto a = CArr::ensure(a_raw);
             if (!a || a.ndim() != 1 || a.shape(0) != 2) throw std::invalid_argument("a_raw: expected shape (2,)");
             auto Aa = CArr::ensure(A);
             auto ba = CArr::ensure(b);
             if (!Aa || Aa.ndim() != 2 || Aa.shape(1) != 2) throw std::invalid_argument("A: expected shape (m, 2)");
             const py::ssize_t mm = Aa.shape(0);
             if (!ba || ba.ndim() != 1 || ba.shape(0) != mm) throw std::invalid_argument("b: expected shape (m,)");
             py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast> ua;
             const std::uint8_t* pu = nullptr;
             if (!used.is_none()) {
               ua = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(used);
               if (!ua || ua.ndim() != 1 || ua.shape(0) != mm) throw std::invalid_argument("mask: expected shape (m,)");
               pu = ua.data();
             }
             std::array<double, 2> lb{}, hb{};
             const double* plo = opt_vec2(lo, lb, "lo");
             const double* phi = opt_vec2(hi, hb, "hi");
             const double* pa = a.data();
             const double* pA = Aa.data();
             const double* pb = ba.data();
             CArr wk;
             const double* pw = opt_soft(soft, wk, mm, -1);
             ProjectionResult r;
             {
               py::gil_scoped_release release;
               r = p.project(pa, pA, pb, static_cast<int>(mm), pu, plo, phi, pw);
             }
             return py::make_tuple(vec2(r.a), static_cast<int>(r.status), r.iterations, r.solve_time_us, r.reason);
           }, py::arg("a_raw"), py::arg("A"), py::arg("b"), py::arg("used") = py::none(), py::arg("lo") = py::none(),
           py::arg("hi") = py::none(), py::arg("soft") = py::none(),
           "(a_safe, status code, iterations, solve_time_us, reason); rows where used is 0 are ignored; soft (m,): "
           "0 for a hard row, else a soft row's penalty")
      .def("project_record", [](OsqpProjector& p, const py::object& a_raw, const py::object& A, const py::object& b,
                                const py::object& used, const py::object& lo, const py::object& hi,
                                const py::object& soft) {
             auto a = CArr::ensure(a_raw);
             auto Aa = CArr::ensure(A);
             auto ba = CArr::ensure(b);
             const py::ssize_t mm = Aa.shape(0);
             py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast> ua;
             const std::uint8_t* pu = nullptr;
             if (!used.is_none()) {
               ua = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(used);
               pu = ua.data();
             }
             std::array<double, 2> lb{}, hb{};
             const double* plo = opt_vec2(lo, lb, "lo");
             const double* phi = opt_vec2(hi, hb, "hi");
             if (!plo) plo = p.settings().lo.data();
             if (!phi) phi = p.settings().hi.data();
             const double* pa = a.data();
             const double* pA = Aa.data();
             const double* pb = ba.data();
             CArr wk;
             const double* pw = opt_soft(soft, wk, mm, -1);
             ProjectionResult r;
             {
               py::gil_scoped_release release;
               r = p.project(pa, pA, pb, static_cast<int>(mm), pu, plo, phi, pw);
             }
             // The record's fields, as projection.py's _record computes them (a soft
             // row's violation is its slack, not a violation).
             py::array_t<bool> active(mm), box(2);
             py::array_t<double> slack(mm);
             bool* pact = active.mutable_data();
             double* psl = slack.mutable_data();
             const bool solved = r.status == ProjectionStatus::Projected || r.status == ProjectionStatus::Relaxed;
             const double atol = p.settings().active_tol;
             double mv = -std::numeric_limits<double>::infinity();
             for (py::ssize_t i = 0; i < mm; ++i) {
               const double ri = pA[2 * i] * r.a[0] + pA[2 * i + 1] * r.a[1] - pb[i];
               const bool ok = std::isfinite(ri) && (!pu || pu[i]);
               const double rv = ok ? ri : -std::numeric_limits<double>::infinity();
               const bool sft = pw && pw[i] > 0.0;
               if (!sft) mv = std::max(mv, rv);
               pact[i] = solved && rv >= -atol;
               psl[i] = (r.status == ProjectionStatus::Relaxed || (sft && solved)) ? std::max(rv, 0.0) : 0.0;
             }
             for (int j = 0; j < 2; ++j)
               box.mutable_data()[j] = solved && (r.a[j] <= plo[j] + atol || r.a[j] >= phi[j] - atol);
             const double max_violation = std::isfinite(mv) ? std::max(0.0, mv) : 0.0;
             return py::make_tuple(vec2(r.a), static_cast<int>(r.status), r.iterations, r.solve_time_us, r.reason,
                                   active, slack, max_violation, box);
           }, py::arg("a_raw"), py::arg("A"), py::arg("b"), py::arg("used") = py::none(), py::arg("lo") = py::none(),
           py::arg("hi") = py::none(), py::arg("soft") = py::none(),
           "project plus the record's fields (checked arrays from SafetyProjector.project): (a_safe, status, "
           "iterations, solve_time_us, reason, active, slack, max_violation, box_active)")
      .def("solve", [](OsqpProjector& p, const py::object& a_raw, const py::object& G, const py::object& h,
                       std::array<double, 2> lo, std::array<double, 2> hi, const py::object& soft) {
             auto a = CArr::ensure(a_raw);
             auto Ga = CArr::ensure(G);
             auto ha = CArr::ensure(h);
             if (!a || a.ndim() != 1 || a.shape(0) != 2) throw std::invalid_argument("a_raw: expected shape (2,)");
             if (!Ga || Ga.ndim() != 2 || Ga.shape(1) != 2 || !ha || ha.ndim() != 1 || ha.shape(0) != Ga.shape(0))
               throw std::invalid_argument("G, h: expected shapes (k, 2), (k,)");
             if (Ga.shape(0) > p.settings().max_rows) throw std::invalid_argument("G: more rows than max_rows");
             CArr wk;
             const double* pw = opt_soft(soft, wk, Ga.shape(0), -1);
             if (pw) {
               bool any = false;
               for (py::ssize_t i = 0; i < Ga.shape(0); ++i) {
                 if (!std::isfinite(pw[i]) || pw[i] < 0.0) throw std::invalid_argument("soft: expected finite values >= 0");
                 any = any || pw[i] > 0.0;
               }
               if (!any) pw = nullptr;
             }
             ProjectionResult r;
             {
               py::gil_scoped_release release;
               r = p.solve(a.data(), Ga.data(), ha.data(), static_cast<int>(Ga.shape(0)), lo.data(), hi.data(), pw);
             }
             return py::make_tuple(vec2(r.a), static_cast<int>(r.status), r.reason, r.iterations);
           }, py::arg("a_raw"), py::arg("G"), py::arg("h"), py::arg("lo"), py::arg("hi"), py::arg("soft") = py::none(),
           "steps 2-4 on finite rows with a_raw infeasible: (a, status code, reason, iterations)");

  py::class_<EnvProjection>(m, "EnvProjection", "One environment step's rows and projection result")
      .def_property_readonly("A", [](const EnvProjection& e) {
        py::array_t<double> A(std::vector<py::ssize_t>{e.rows.size(), 2});
        std::copy(e.rows.A.begin(), e.rows.A.end(), A.mutable_data());
        return A;
      })
      .def_property_readonly("b", [](const EnvProjection& e) {
        py::array_t<double> b(e.rows.size());
        std::copy(e.rows.b.begin(), e.rows.b.end(), b.mutable_data());
        return b;
      })
      .def_property_readonly("kind", [](const EnvProjection& e) {
        py::array_t<std::uint8_t> k(e.rows.size());
        std::copy(e.rows.kind.begin(), e.rows.kind.end(), k.mutable_data());
        return k;
      })
      .def_property_readonly("soft", [](const EnvProjection& e) {
        py::array_t<double> w(e.rows.size());
        std::copy(e.rows.soft.begin(), e.rows.soft.end(), w.mutable_data());
        return w;
      })
      .def_property_readonly("a_raw", [](const EnvProjection& e) { return vec2(e.a_raw); })
      .def_property_readonly("a_safe", [](const EnvProjection& e) { return vec2(e.res.a); })
      .def_property_readonly("status", [](const EnvProjection& e) { return static_cast<int>(e.res.status); })
      .def_property_readonly("iterations", [](const EnvProjection& e) { return e.res.iterations; })
      .def_property_readonly("solve_time_us", [](const EnvProjection& e) { return e.res.solve_time_us; })
      .def_property_readonly("reason", [](const EnvProjection& e) { return e.res.reason; });

  m.def("project_env", [](const SafetyConstraints& cons, const EnvCore& env, OsqpProjector& proj, double a0,
                          double a1) {
          if (!std::isfinite(a0) || !std::isfinite(a1))
            throw std::invalid_argument("a_raw: must be finite (a policy bug?)");
          auto ep = std::make_unique<EnvProjection>();
          ep->a_raw = {a0, a1};
          {
            py::gil_scoped_release release;
            cons.build(env, ep->rows);
            if (ep->rows.size() > proj.settings().max_rows)
              throw std::invalid_argument("A: " + std::to_string(ep->rows.size()) + " rows exceed max_rows=" +
                                          std::to_string(proj.settings().max_rows));
            ep->res = proj.project(ep->a_raw.data(), ep->rows);
          }
          static const std::vector<py::str> names = [] {
            std::vector<py::str> v;
            for (int k = 0; k < 8; ++k) v.emplace_back(constraint_kind_name(static_cast<ConstraintKind>(k)));
            return v;
          }();
          py::tuple summ = active_summary(*ep, proj.settings().active_tol, names);
          const int st = static_cast<int>(ep->res.status);
          const double s0 = ep->res.a[0], s1 = ep->res.a[1];
          return py::make_tuple(s0, s1, st, summ[0], summ[1], py::cast(std::move(ep)));
        }, py::arg("constraints"), py::arg("env"), py::arg("projector"), py::arg("a_v"), py::arg("a_omega"),
        "builds the env's rows and projects (a_v, a_omega) in one call (GIL released): "
        "(a_v_safe, a_omega_safe, status code, active kinds, max slack, EnvProjection)");

  py::class_<BatchOsqpProjector>(m, "BatchOsqpProjector",
                                 "n persistent OSQP projections behind one call (GIL released, thread pool)")
      .def(py::init([](int n, int max_rows, double lambda_safe, std::array<double, 2> lo, std::array<double, 2> hi,
                       std::array<double, 2> fallback, double eps, int max_iter, double tol, double active_tol,
                       bool exact_hard, int threads) {
             return std::make_unique<BatchOsqpProjector>(
                 n, make_settings(max_rows, lambda_safe, lo, hi, fallback, eps, max_iter, tol, active_tol, exact_hard),
                 threads);
           }), py::arg("n"), py::arg("max_rows") = 32, py::arg("lambda_safe") = 1.0,
           py::arg("lo") = std::array<double, 2>{-1.0, -1.0}, py::arg("hi") = std::array<double, 2>{1.0, 1.0},
           py::arg("fallback") = std::array<double, 2>{0.0, 0.0}, py::arg("eps") = 1e-4, py::arg("max_iter") = 4000,
           py::arg("tol") = 1e-9, py::arg("active_tol") = 1e-6, py::arg("exact_hard") = false, py::arg("threads") = 1)
      .def_property_readonly("n", &BatchOsqpProjector::size)
      .def("set_lambda_safe", &BatchOsqpProjector::set_lambda_safe, py::arg("lambda_safe"))
      .def("project", [](BatchOsqpProjector& bp, const py::object& a_raw, const py::object& A, const py::object& b,
                         const py::object& used, const py::object& lo, const py::object& hi, const py::object& soft) {
             const py::ssize_t n = bp.size();
             auto a = CArr::ensure(a_raw);
             if (!a || a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 2)
               throw std::invalid_argument("a_raw: expected shape (" + std::to_string(n) + ", 2)");
             auto Aa = CArr::ensure(A);
             if (!Aa || Aa.ndim() != 3 || Aa.shape(0) != n || Aa.shape(2) != 2)
               throw std::invalid_argument("A: expected shape (" + std::to_string(n) + ", M, 2)");
             const py::ssize_t M = Aa.shape(1);
             auto ba = CArr::ensure(b);
             if (!ba || ba.ndim() != 2 || ba.shape(0) != n || ba.shape(1) != M)
               throw std::invalid_argument("b: expected shape (" + std::to_string(n) + ", " + std::to_string(M) + ")");
             py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast> ua;
             const std::uint8_t* pu = nullptr;
             if (!used.is_none()) {
               ua = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(used);
               if (!ua || ua.ndim() != 2 || ua.shape(0) != n || ua.shape(1) != M)
                 throw std::invalid_argument("mask: expected shape (" + std::to_string(n) + ", " + std::to_string(M) + ")");
               pu = ua.data();
             }
             std::array<double, 2> lb{}, hb{};
             const double* plo = opt_vec2(lo, lb, "lo");
             const double* phi = opt_vec2(hi, hb, "hi");
             py::array_t<double> out(std::vector<py::ssize_t>{n, 2});
             py::array_t<std::uint8_t> status(n);
             py::array_t<std::int64_t> iters(n);
             py::array_t<double> times(n);
             std::vector<std::string> reasons;
             const double* pa = a.data();
             const double* pA = Aa.data();
             const double* pb = ba.data();
             double* po = out.mutable_data();
             std::uint8_t* ps = status.mutable_data();
             std::int64_t* pi = iters.mutable_data();
             double* pt = times.mutable_data();
             CArr wk;
             const double* pw = opt_soft(soft, wk, n, M);
             {
               py::gil_scoped_release release;
               bp.project(pa, pA, pb, static_cast<int>(M), pu, plo, phi, po, ps, pi, pt, reasons, pw);
             }
             return py::make_tuple(out, status, iters, times, reasons);
           }, py::arg("a_raw"), py::arg("A"), py::arg("b"), py::arg("used") = py::none(), py::arg("lo") = py::none(),
           py::arg("hi") = py::none(), py::arg("soft") = py::none(),
           "(a_safe (n, 2), status (n,) uint8, iterations (n,), solve_time_us (n,), reasons list)")
      .def("build_and_project", [](BatchOsqpProjector& bp, const std::vector<const SafetyConstraints*>& cons,
                                   const std::vector<const EnvCore*>& envs, const py::object& a_raw,
                                   py::array_t<double, py::array::c_style>& A, py::array_t<double, py::array::c_style>& b,
                                   py::array_t<std::uint8_t, py::array::c_style>& kind,
                                   py::array_t<int, py::array::c_style>& count, const py::object& soft) {
             const py::ssize_t n = bp.size();
             if (static_cast<py::ssize_t>(cons.size()) != n || static_cast<py::ssize_t>(envs.size()) != n)
               throw std::invalid_argument("constraints, envs: expected " + std::to_string(n) + " of each");
             auto a = CArr::ensure(a_raw);
             if (!a || a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 2)
               throw std::invalid_argument("a_raw: expected shape (" + std::to_string(n) + ", 2)");
             if (b.ndim() != 2 || b.shape(0) != n) throw std::invalid_argument("b: expected an (n, M) float64 array");
             const py::ssize_t M = b.shape(1);
             if (A.ndim() != 3 || A.shape(0) != n || A.shape(1) != M || A.shape(2) != 2)
               throw std::invalid_argument("A: expected an (n, M, 2) float64 array");
             if (kind.ndim() != 2 || kind.shape(0) != n || kind.shape(1) != M)
               throw std::invalid_argument("kind: expected an (n, M) uint8 array");
             if (count.ndim() != 1 || count.shape(0) != n) throw std::invalid_argument("count: expected an (n,) int32 array");
             double* pw = nullptr;
             py::array_t<double, py::array::c_style> wa;
             if (!soft.is_none()) {
               wa = soft.cast<py::array_t<double, py::array::c_style>>();
               if (wa.ndim() != 2 || wa.shape(0) != n || wa.shape(1) != M)
                 throw std::invalid_argument("soft: expected an (n, M) float64 array");
               pw = wa.mutable_data();
             }
             py::array_t<double> out(std::vector<py::ssize_t>{n, 2});
             py::array_t<std::uint8_t> status(n);
             py::array_t<std::int64_t> iters(n);
             py::array_t<double> times(n);
             std::vector<std::string> reasons;
             const double* pa = a.data();
             double* pA = A.mutable_data();
             double* pb = b.mutable_data();
             std::uint8_t* pk = kind.mutable_data();
             int* pc = count.mutable_data();
             double* po = out.mutable_data();
             std::uint8_t* ps = status.mutable_data();
             std::int64_t* pi = iters.mutable_data();
             double* pt = times.mutable_data();
             {
               py::gil_scoped_release release;
               bp.build_and_project(cons.data(), envs.data(), pa, static_cast<int>(M), pA, pb, pk, pc, po, ps, pi, pt,
                                    reasons, pw);
             }
             return py::make_tuple(out, status, iters, times, reasons);
           }, py::arg("constraints"), py::arg("envs"), py::arg("a_raw"), py::arg("A"), py::arg("b"), py::arg("kind"),
           py::arg("count"), py::arg("soft") = py::none(),
           "builds every member's rows into A, b, kind, count (and soft, when given) and projects a_raw, in one call on the pool "
           "(GIL released): (a_safe, status, iterations, solve_time_us, reasons)");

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
