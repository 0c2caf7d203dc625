// Bindings for cpp/include/cdhssrl/costmap.hpp.
#include "pybind_common.hpp"

#include "cdhssrl/costmap.hpp"

namespace cdhssrl::bind {

void register_costmap(py::module_& m) {
  py::class_<CostMapParams>(m, "CostMapParams", "Cost-map parameters (see docs/architecture.md)")
      .def(py::init<>())
      .def_readwrite("alpha", &CostMapParams::alpha, "weight of D (water-depth risk)")
      .def_readwrite("beta", &CostMapParams::beta, "weight of S (shoreline slope)")
      .def_readwrite("delta", &CostMapParams::delta, "weight of F (terrain friction)")
      .def_readwrite("eta", &CostMapParams::eta, "weight of O (obstacles)")
      .def_readwrite("float_depth", &CostMapParams::float_depth, "depth (m) at which the hull floats")
      .def_readwrite("shore_band", &CostMapParams::shore_band, "dry band (m) beside water counted as transition")
      .def_readwrite("deep_decay", &CostMapParams::deep_decay, "decay length (m) of D past float_depth")
      .def_readwrite("robot_radius", &CostMapParams::robot_radius, "radius (m) within which cells are lethal (the hull's circumscribed radius)")
      .def_readwrite("inflation_radius", &CostMapParams::inflation_radius, "Nav2 inflation radius (m)")
      .def_readwrite("cost_scaling_factor", &CostMapParams::cost_scaling_factor, "Nav2 decay rate (1/m)")
      .def_readwrite("slope_inflation_radius", &CostMapParams::slope_inflation_radius,
                     "inflation radius around lethal-slope cells (m; 0 = off)")
      .def_readwrite("slope_scaling_factor", &CostMapParams::slope_scaling_factor,
                     "decay rate of the lethal-slope inflation (1/m)")
      .def_readwrite("traction_ref", &CostMapParams::traction_ref, "mu - f_r at which F = 0")
      .def_property(
          "modes",
          [](const CostMapParams& p) { return std::vector<ModeConfig>(p.modes.begin(), p.modes.end()); },
          [](CostMapParams& p, const std::vector<ModeConfig>& v) {
            if (v.size() != 3) throw std::invalid_argument("modes: expected 3 ModeConfig (water, transition, land)");
            for (size_t i = 0; i < 3; ++i) p.modes[i] = v[i];
          },
          "the robot's modes [water, transition, land]; the climbable slope is the best mode's (a copy: assign the whole list)")
      .def("validate", &CostMapParams::validate, "raise ValueError naming the first bad field");

  py::class_<CostMap>(m, "CostMap", "Fused cross-domain cost map G = alpha D + beta S + delta F + eta O")
      .def(py::init<const Terrain&, const CostMapParams&>(), py::arg("terrain"),
           py::arg("params") = CostMapParams(), py::call_guard<py::gil_scoped_release>())
      .def_property_readonly("terrain", &CostMap::terrain, py::return_value_policy::copy)
      .def_property_readonly("params", &CostMap::params, py::return_value_policy::copy)
      .def_property_readonly("geometry", &CostMap::geometry, py::return_value_policy::copy)
      .def_property_readonly("D", &CostMap::depth_risk, py::return_value_policy::copy, "water-depth risk layer")
      .def_property_readonly("S", &CostMap::slope_cost, py::return_value_policy::copy, "shoreline-slope layer")
      .def_property_readonly("F", &CostMap::friction_cost, py::return_value_policy::copy, "terrain-friction layer")
      .def_property_readonly("O", &CostMap::obstacle_cost, py::return_value_policy::copy, "obstacle layer")
      .def_property_readonly("G", &CostMap::fused, py::return_value_policy::copy, "fused cost")
      .def_property_readonly("lethal", &CostMap::lethal, py::return_value_policy::copy, "lethal mask")
      .def_property_readonly("lethal_reasons", &CostMap::lethal_reasons, py::return_value_policy::copy,
                             "bit 1 obstacle/inscribed, bit 2 slope")
      .def_property_readonly("domain", &CostMap::domain, py::return_value_policy::copy,
                             "domain per cell (0 water, 1 transition, 2 land)")
      .def_property_readonly("obstacle_distance", &CostMap::obstacle_distance, py::return_value_policy::copy)
      .def("set_obstacles", [](CostMap& c, const py::object& cells, int value) {
             if (value != 0 && value != 1) throw std::invalid_argument("value: must be 0 or 1");
             auto v = to_cells(cells, c.geometry(), "cells");
             std::vector<int> out;
             {
               py::gil_scoped_release release;
               out = c.set_obstacles(v, static_cast<std::uint8_t>(value));
             }
             return to_numpy(out);
           }, py::arg("cells"), py::arg("value") = 1,
           "add (1) or remove (0) obstacle cells (flat indices); returns the changed cells")
      .def("set_water_level", [](CostMap& c, int iy0, int iy1, int ix0, int ix1, double level) {
             std::vector<int> out;
             {
               py::gil_scoped_release release;
               out = c.set_water_level(iy0, iy1, ix0, ix1, level);
             }
             return to_numpy(out);
           }, py::arg("iy0"), py::arg("iy1"), py::arg("ix0"), py::arg("ix1"), py::arg("level"),
           "set the water surface in [iy0, iy1) x [ix0, ix1); returns the changed cells")
      .def("nav2_costs", &CostMap::nav2_costs, "Nav2 cost values (uint8, 0..254)")
      .def_property_readonly("last_update_cells", &CostMap::last_update_cells,
                             "cells recomputed by the last local update");
}

}  // namespace cdhssrl::bind
