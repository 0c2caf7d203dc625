#pragma once
/// @file terrain.hpp
/// @brief The amphibious world: elevation, water surface, materials and static obstacles.

#include <string>
#include <vector>

#include "cdhssrl/grid.hpp"

namespace cdhssrl {

/// @brief A ground material: traction parameters of the tracks on it.
///
/// Values are mid-range figures from vehicle-terrain literature (Wong, "Theory of
/// Ground Vehicles", 4th ed., tables 1.2-1.4; see docs/architecture.md): dry asphalt
/// mu 0.7-0.9 f_r 0.02-0.05, dry grass 0.35-0.5 / 0.05-0.08, loose sand 0.3-0.6 /
/// 0.1-0.15, mud 0.1-0.3 / 0.1-0.25, wet or algae-covered rock 0.1-0.3.
struct Material {
  std::string name;            ///< short name
  double friction = 0.6;       ///< Coulomb friction coefficient mu of track on ground
  double rolling_resistance = 0.05;  ///< rolling resistance coefficient f_r
  /// Thrust gain of tall grousers (the deployed paddle fins, 40 mm) over the belt's
  /// 14 mm grousers on this ground: 1 on surfaces the fins cannot dig into; > 1 on soil,
  /// from Reece's grouser formula (Wong, "Theory of Ground Vehicles", ch. 2): frictional
  /// soil (sand) 1 + 0.64 (h/b) acot(h/b) -> 1.354 / 1.157 = 1.17, cohesive soil (mud)
  /// 1 + 2 h / b -> 2.0 / 1.35 = 1.48, b = 0.08 m track width. A value > 1 marks soil.
  double fin_gain = 1.0;
  /// Saturated soil (the swash zone's wet sand): wet even above the water line. Any soil
  /// (fin_gain > 1) under water is wet too; see ModeConfig::wet_soil_traction.
  bool saturated = false;
  /// @brief Traction-limited climbable slope (rad) of the reference track (traction
  /// efficiency 1): tan(theta_max) ~= mu - f_r. A mode's own limit scales mu by its
  /// traction (ModeConfig::traction); the cost map uses the best mode's.
  double max_slope() const;
  /// @brief Whether the fins dig into it (soil: fin_gain > 1).
  bool soil() const { return fin_gain > 1.0; }
};

/// @brief Material ids used across the project (index into material_table()).
enum class MaterialId : std::uint8_t {
  Sand = 0,      ///< dry loose sand (beaches)
  WetSand = 1,   ///< wet, compacted sand (swash zone)
  Mud = 2,       ///< mud / silt (lagoon shores, river banks)
  Grass = 3,     ///< dry grass and soil
  Rock = 4,      ///< dry rock
  WetRock = 5,   ///< wet or algae-covered rock
  Asphalt = 6,   ///< paved surfaces, slipways, quays
  Gravel = 7,    ///< gravel tracks
};

/// @brief The documented material table (id -> Material).
const std::vector<Material>& material_table();

/// @brief Elevation grid with water surface, materials and obstacles.
///
/// Depth is water surface minus elevation (positive under water). The water surface
/// is a grid so that a local change of water level (tide, flood) can be applied to a
/// region; it starts uniform at the constructor's water level.
///
/// Thread safety: const methods may be called concurrently; mutators may not.
class Terrain {
 public:
  /// @brief Builds a terrain; validates shapes, finiteness and the resolution.
  /// @param elevation (ny, nx) metres, finite
  /// @param resolution cell edge in metres, > 0
  /// @param x0, y0 lower-left corner of the grid (m)
  /// @param water_level initial water surface (m), finite
  /// @param materials (ny, nx) material ids, or empty for all Grass
  /// @param obstacles (ny, nx) 0/1 mask, or empty for none
  Terrain(const GridD& elevation, double resolution, double x0 = 0.0, double y0 = 0.0,
          double water_level = 0.0, const GridU8& materials = GridU8(),
          const GridU8& obstacles = GridU8());

  /// @brief Geometry (shape, resolution, origin).
  const GridGeometry& geometry() const { return geom_; }
  /// @brief Elevation (m).
  const GridD& elevation() const { return elevation_; }
  /// @brief Water surface height per cell (m).
  const GridD& water_surface() const { return water_surface_; }
  /// @brief Material ids.
  const GridU8& materials() const { return materials_; }
  /// @brief Static obstacle mask (1 = obstacle).
  const GridU8& obstacles() const { return obstacles_; }
  /// @brief The water level given at construction (m).
  double water_level() const { return water_level_; }

  /// @brief Water depth per cell (m); negative on dry ground.
  GridD depth() const;
  /// @brief Depth of one cell.
  double depth_at(int iy, int ix) const {
    return water_surface_(iy, ix) - elevation_(iy, ix);
  }
  /// @brief Ground slope per cell (rad): the larger of the central-difference gradient
  /// (one-sided at the border) and the steepest step to an 8-neighbour (see slope_at).
  GridD slope() const;
  /// @brief Slope of one cell (rad).
  double slope_at(int iy, int ix) const;
  /// @brief Domain per cell for a robot (see domain_at).
  GridU8 domain(double float_depth, double shore_band) const;
  /// @brief Domain of one cell.
  ///
  /// Water: depth >= float_depth (the hull floats). Transition: 0 < depth < float_depth
  /// (shallows), or dry ground within shore_band metres (horizontal) of a wet cell.
  /// Land: everything else.
  Domain domain_at(int iy, int ix, double float_depth, double shore_band) const;

  /// @brief Sets obstacle cells to a value (0 or 1); cells as flat indices.
  void set_obstacles(const std::vector<int>& cells, std::uint8_t value);
  /// @brief Sets the water surface in the cell rectangle [iy0, iy1) x [ix0, ix1).
  void set_water_surface(int iy0, int iy1, int ix0, int ix1, double level);
  /// @brief Replaces material ids in a rectangle.
  void set_material(int iy0, int iy1, int ix0, int ix1, std::uint8_t id);

 private:
  GridGeometry geom_;
  GridD elevation_;
  GridD water_surface_;
  GridU8 materials_;
  GridU8 obstacles_;
  double water_level_ = 0.0;
};

}  // namespace cdhssrl
