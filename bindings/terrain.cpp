// Bindings for cpp/include/cdhssrl/terrain.hpp.
#include "pybind_common.hpp"

#include "cdhssrl/costmap.hpp"
#include "cdhssrl/terrain.hpp"

namespace cdhssrl::bind {

void register_world(py::module_& m) {
  py::enum_<Domain>(m, "Domain", "Domain of a cell for a robot")
      .value("WATER", Domain::Water)
      .value("TRANSITION", Domain::Transition)
      .value("LAND", Domain::Land);

  py::class_<Material>(m, "Material", "A ground material and its traction")
      .def_readonly("name", &Material::name, "short name")
      .def_readonly("friction", &Material::friction, "friction coefficient mu")
      .def_readonly("rolling_resistance", &Material::rolling_resistance, "rolling resistance f_r")
      .def_readonly("fin_gain", &Material::fin_gain, "thrust gain of the deployed fins over the grousers (> 1: soil)")
      .def_readonly("saturated", &Material::saturated, "saturated soil (wet above the water line)")
      .def_property_readonly("max_slope", &Material::max_slope,
                             "reference track's climbable slope (rad): atan(mu - f_r); the cost map uses climbable_slope")
      .def("__repr__", [](const Material& m) {
        return "Material(name='" + m.name + "', friction=" + std::to_string(m.friction) +
               ", rolling_resistance=" + std::to_string(m.rolling_resistance) +
               ", fin_gain=" + std::to_string(m.fin_gain) + ", saturated=" + (m.saturated ? "True" : "False") + ")";
      });
  m.def("material_table", &material_table, "The documented material table (id -> Material)");
  m.def("climbable_slope", [](const Material& mat, double depth, const std::vector<ModeConfig>& modes) {
          if (modes.size() != 3) throw std::invalid_argument("modes: expected 3 ModeConfig (water, transition, land)");
          return climbable_slope(mat, depth, {modes[0], modes[1], modes[2]});
        }, py::arg("material"), py::arg("depth"), py::arg("modes"),
        "steepest slope (rad) the best of the modes climbs on this ground at this water depth (m)");

  py::class_<GridGeometry>(m, "GridGeometry", "Grid shape, resolution and origin")
      .def_readonly("ny", &GridGeometry::ny)
      .def_readonly("nx", &GridGeometry::nx)
      .def_readonly("resolution", &GridGeometry::resolution)
      .def_readonly("x0", &GridGeometry::x0)
      .def_readonly("y0", &GridGeometry::y0);

  py::class_<Terrain>(m, "Terrain", "Elevation grid with water surface, materials and obstacles")
      .def(py::init([](const py::object& elevation, double resolution, py::object origin,
                       double water_level, const py::object& materials, const py::object& obstacles) {
             GridD e = to_grid_d(elevation, "elevation");
             auto o = origin.cast<std::pair<double, double>>();
             GridU8 mats = to_grid_u8(materials, "materials");
             GridU8 obs = to_grid_u8(obstacles, "obstacles");
             return Terrain(e, resolution, o.first, o.second, water_level, mats, obs);
           }),
           py::arg("elevation"), py::arg("resolution"), py::arg("origin") = py::make_tuple(0.0, 0.0),
           py::arg("water_level") = 0.0, py::arg("materials") = py::none(),
           py::arg("obstacles") = py::none(),
           "elevation (ny, nx) m; resolution m per cell; origin (x0, y0) of the lower-left corner")
      .def_property_readonly("shape", [](const Terrain& t) {
        return py::make_tuple(t.geometry().ny, t.geometry().nx);
      })
      .def_property_readonly("resolution", [](const Terrain& t) { return t.geometry().resolution; })
      .def_property_readonly("origin", [](const Terrain& t) {
        return py::make_tuple(t.geometry().x0, t.geometry().y0);
      })
      .def_property_readonly("geometry", &Terrain::geometry)
      .def_property_readonly("water_level", &Terrain::water_level)
      .def_property_readonly("elevation", &Terrain::elevation, py::return_value_policy::copy)
      .def_property_readonly("water_surface", &Terrain::water_surface, py::return_value_policy::copy)
      .def_property_readonly("materials", &Terrain::materials, py::return_value_policy::copy)
      .def_property_readonly("obstacles", &Terrain::obstacles, py::return_value_policy::copy)
      .def_property_readonly("depth", &Terrain::depth, "water depth (m), negative on dry ground")
      .def_property_readonly("slope", &Terrain::slope, "ground slope (rad)")
      .def("domain", &Terrain::domain, py::arg("float_depth") = CostMapParams().float_depth, py::arg("shore_band") = 1.0,
           "domain per cell (0 water, 1 transition, 2 land) for a robot's float depth and shore band (m)")
      .def("set_obstacles", [](Terrain& t, const py::object& cells, int value) {
             if (value != 0 && value != 1) throw std::invalid_argument("value: must be 0 or 1");
             t.set_obstacles(to_cells(cells, t.geometry(), "cells"), static_cast<std::uint8_t>(value));
           }, py::arg("cells"), py::arg("value") = 1, "set obstacle cells (flat indices) to 0 or 1")
      .def("set_water_surface", &Terrain::set_water_surface, py::arg("iy0"), py::arg("iy1"),
           py::arg("ix0"), py::arg("ix1"), py::arg("level"),
           "set the water surface (m) in cells [iy0, iy1) x [ix0, ix1)")
      .def("world_to_cell", [](const Terrain& t, double x, double y) {
             const Cell c = t.geometry().world_to_cell(x, y);
             return py::make_tuple(c.iy, c.ix);
           }, py::arg("x"), py::arg("y"), "(iy, ix) of the cell holding a world point (may be off the grid)")
      .def("cell_to_world", [](const Terrain& t, int iy, int ix) {
             return py::make_tuple(t.geometry().cx(ix), t.geometry().cy(iy));
           }, py::arg("iy"), py::arg("ix"), "(x, y) of a cell centre")
      .def(py::pickle(
          [](const Terrain& t) {
            const auto& g = t.geometry();
            return py::make_tuple(t.elevation(), g.resolution, py::make_tuple(g.x0, g.y0),
                                  t.water_level(), t.materials(), t.obstacles(), t.water_surface());
          },
          [](const py::tuple& s) {
            Terrain t(s[0].cast<GridD>(), s[1].cast<double>(), s[2].cast<py::tuple>()[0].cast<double>(),
                      s[2].cast<py::tuple>()[1].cast<double>(), s[3].cast<double>(), s[4].cast<GridU8>(),
                      s[5].cast<GridU8>());
            GridD ws = s[6].cast<GridD>();
            for (int iy = 0; iy < t.geometry().ny; ++iy)
              for (int ix = 0; ix < t.geometry().nx; ++ix)
                if (ws(iy, ix) != t.water_level()) t.set_water_surface(iy, iy + 1, ix, ix + 1, ws(iy, ix));
            return t;
          }));
}

}  // namespace cdhssrl::bind
