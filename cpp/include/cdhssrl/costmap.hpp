#pragma once
/// @file costmap.hpp
/// @brief The cross-domain cost map: layers D, S, F, O, lethal mask and fusion G.

#include <vector>

#include "cdhssrl/cost_values.hpp"
#include "cdhssrl/grid.hpp"
#include "cdhssrl/robot.hpp"
#include "cdhssrl/terrain.hpp"

namespace cdhssrl {

/// @brief Cost-map parameters. Defaults are documented in docs/architecture.md.
struct CostMapParams {
  double alpha = 0.35;   ///< weight of D (water-depth risk)
  double beta = 0.30;    ///< weight of S (shoreline slope)
  double delta = 0.15;   ///< weight of F (terrain friction)
  double eta = 0.20;     ///< weight of O (obstacle inflation)
  /// Depth (m) at which the hull floats: the preset robot's draft, 0.095 m
  /// (RobotParams::float_depth(), robot.hpp), rounded up; a unit test keeps them together.
  double float_depth = 0.10;
  double shore_band = 1.0;     ///< dry band (m, horizontal) beside water counted as transition
  double deep_decay = 1.0;     ///< length (m) over which D falls off past float_depth
  /// Radius (m) within which a cell is lethal: the preset hull's circumscribed radius,
  /// hypot(0.50, 0.42) / 2 = 0.327 m rounded up (robot.hpp), so that paths of a point
  /// planner keep the whole hull off obstacles in any heading. (Nav2 marks the inscribed
  /// radius; with the inscribed 0.21 m, plans passed 0.25 m from pier edges and a
  /// follower's hull hit them.) On BARN's 0.15 m cells this disc lies inside the
  /// challenge's 2-cell C-space dilation, so BARN's reference paths stay free.
  double robot_radius = 0.33;
  double inflation_radius = 0.55;   ///< Nav2 default inflation radius (m)
  double cost_scaling_factor = 10.0;///< Nav2 default exponential decay rate k (1/m)
  /// Inflation of lethal-slope cells (m; 0 = off, the default): cells within this centre
  /// distance d of a cell no mode climbs get O >= exp(-slope_scaling_factor (d -
  /// robot_radius)), Nav2's law as around obstacles, so that plans keep off the banks'
  /// lethal cells. On a bank a tracked hull cannot turn (SafetyParams::turn_grip), so a
  /// plan one cell from a lethal cell pins a follower whose heading is a few degrees off
  /// (docs/benchmarks.md, issue #9).
  double slope_inflation_radius = 0.0;
  double slope_scaling_factor = 3.0;  ///< decay rate k of the lethal-slope inflation (1/m)
  double traction_ref = 0.82;  ///< mu - f_r of the best material (asphalt): F = 0 there
  /// The robot's modes (RobotParams::modes of the preset): a cell's climbable slope is
  /// the best mode's, atan(max_k mu eta_k - f_r) (climbable_slope).
  std::array<ModeConfig, 3> modes = RobotParams().modes;

  /// @brief Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// @brief Steepest slope (rad) some mode climbs on ground of material `m` at water depth
/// `depth` (m; > 0 under water, where soil is wet): atan(max over modes of
/// mu ModeConfig::traction(fin_gain, wet soil) - f_r), 0 when no mode's traction exceeds
/// the rolling resistance. The tan(theta_max) ~= mu - f_r rule of REFERENCE.md
/// ("Tracked vehicles") with each mode's traction multiplier.
double climbable_slope(const Material& m, double depth, const std::array<ModeConfig, 3>& modes);

/// @brief The fused cost map G = alpha D + beta S + delta F + eta O over a terrain.
///
/// Owns a copy of its terrain, so local updates (obstacles, water level) change the
/// map's terrain and recompute only the affected cells.
///
/// Layer definitions (each in [0, 1]):
///  - D(depth) = 0 on dry ground; smoothstep(depth / float_depth) in the shallows,
///    where the tracks lose ground contact before the hull floats; exp(-(depth -
///    float_depth) / deep_decay) once floating.
///  - S = (theta / theta_max)^2 where the robot is on the ground (depth < float_depth),
///    theta_max = climbable_slope(material, depth, modes): the best mode's traction
///    limit on the cell's ground; lethal when theta >= theta_max;
///    0 when floating.
///  - F = clamp(1 - (mu - f_r) / traction_ref, 0, 1) on the ground; 0 when floating.
///  - O = 1 within robot_radius r of an obstacle cell (lethal), exp(-k (d - r))
///    for r < d <= inflation_radius (Nav2's inflation law scaled to [0, 1]), else 0;
///    with slope_inflation_radius > 0, the larger of that and exp(-k_s (d_s - r)) for a
///    cell at d_s < slope_inflation_radius from a lethal-slope cell.
///
/// Thread safety: const methods may run concurrently; updates may not.
class CostMap {
 public:
  /// @brief Builds every layer over the terrain.
  explicit CostMap(const Terrain& terrain, const CostMapParams& params = CostMapParams());

  /// @brief The terrain (with applied updates).
  const Terrain& terrain() const { return terrain_; }
  /// @brief The parameters.
  const CostMapParams& params() const { return params_; }
  /// @brief Geometry shared with the terrain.
  const GridGeometry& geometry() const { return terrain_.geometry(); }

  /// @brief Layer D.
  const GridD& depth_risk() const { return D_; }
  /// @brief Layer S.
  const GridD& slope_cost() const { return S_; }
  /// @brief Layer F.
  const GridD& friction_cost() const { return F_; }
  /// @brief Layer O.
  const GridD& obstacle_cost() const { return O_; }
  /// @brief Fused cost G.
  const GridD& fused() const { return G_; }
  /// @brief Lethal mask (1 = impassable).
  const GridU8& lethal() const { return lethal_; }
  /// @brief Why each lethal cell is lethal (LethalReason bits).
  const GridU8& lethal_reasons() const { return reasons_; }
  /// @brief Domain per cell (Domain values).
  const GridU8& domain() const { return domain_; }
  /// @brief Distance (m) from each cell to the nearest obstacle, capped at inflation_radius.
  const GridD& obstacle_distance() const { return dist_; }

  /// @brief Adds (value 1) or removes (0) obstacle cells; returns the cells whose G or
  /// lethal flag changed (flat indices, sorted).
  std::vector<int> set_obstacles(const std::vector<int>& cells, std::uint8_t value);
  /// @brief Sets the water surface in [iy0, iy1) x [ix0, ix1); returns changed cells.
  std::vector<int> set_water_level(int iy0, int iy1, int ix0, int ix1, double level);

  /// @brief Nav2 cost values: 254 obstacle, 253 inscribed or lethal slope, else
  /// round(252 G). 255 is never produced (every cell is known).
  GridU8 nav2_costs() const;

  /// @brief Number of cells recomputed by the last update (for tests and benchmarks).
  int last_update_cells() const { return last_update_cells_; }

 private:
  /// @brief Recomputes every layer in [iy0, iy1) x [ix0, ix1) (clamped), returns changes.
  std::vector<int> recompute(int iy0, int iy1, int ix0, int ix1, bool collect);
  void compute_distance(int iy0, int iy1, int ix0, int ix1);

  Terrain terrain_;
  CostMapParams params_;
  GridD D_, S_, F_, O_, G_, dist_;
  GridU8 lethal_, reasons_, domain_;
  GridU8 slope_lethal_;  ///< cells no mode climbs (the S layer's lethal cells)
  int last_update_cells_ = 0;
};

}  // namespace cdhssrl
