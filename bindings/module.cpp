// The one extension module, cdhssrl._core: it only creates submodules and registers them.
#include "pybind_common.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "cdhssrl native core (private: use the cdhssrl package)";
#ifdef CDHSSRL_VERSION
  m.attr("__version__") = CDHSSRL_VERSION;
#endif
  static py::exception<cdhssrl::CdhssrlError> base(m, "CdhssrlError", PyExc_RuntimeError);
  auto world = m.def_submodule("world", "Terrain and materials");
  auto costmap = m.def_submodule("costmap", "Cross-domain cost map");
  auto planning = m.def_submodule("planning", "D* Lite, A*, waypoints, OMPL");
  auto sensors = m.def_submodule("sensors", "Lidar and terrain probes");
  auto sim = m.def_submodule("sim", "Robot, dynamics (ODE and planar), simulator and batch simulator");
  cdhssrl::bind::register_world(world);
  cdhssrl::bind::register_costmap(costmap);
  cdhssrl::bind::register_planning(planning);
  cdhssrl::bind::register_ompl(planning);
  cdhssrl::bind::register_sensors(sensors);
  cdhssrl::bind::register_sim(sim);
  auto envs = m.def_submodule("envs", "Native per-step environment work (EnvCore, BatchEnvCore)");
  cdhssrl::bind::register_env_core(envs);
  auto safety = m.def_submodule("safety", "Safety constraint rows and contact prediction");
  cdhssrl::bind::register_safety(safety);
}
