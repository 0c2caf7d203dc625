#include "cdhssrl/costmap.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace cdhssrl {

double climbable_slope(const Material& m, double depth, const std::array<ModeConfig, 3>& modes) {
  const bool wet = wet_soil(m.fin_gain, m.saturated, depth);
  double best = 0.0;
  for (const ModeConfig& c : modes) best = std::max(best, m.friction * c.traction(m.fin_gain, wet) - m.rolling_resistance);
  return std::atan(best);
}

void CostMapParams::validate() const {
  auto nonneg = [](const char* name, double v) {
    if (!(v >= 0.0) || !std::isfinite(v)) bad_argument(name, "must be a finite number >= 0");
  };
  auto pos = [](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) bad_argument(name, "must be a finite number > 0");
  };
  nonneg("alpha", alpha);
  nonneg("beta", beta);
  nonneg("delta", delta);
  nonneg("eta", eta);
  if (alpha + beta + delta + eta > 1.0 + 1e-9)
    bad_argument("alpha+beta+delta+eta", "weights must sum to at most 1 so that G stays in [0, 1]");
  pos("float_depth", float_depth);
  nonneg("shore_band", shore_band);
  pos("deep_decay", deep_decay);
  nonneg("robot_radius", robot_radius);
  pos("inflation_radius", inflation_radius);
  if (inflation_radius < robot_radius)
    bad_argument("inflation_radius", "must be at least robot_radius");
  pos("cost_scaling_factor", cost_scaling_factor);
  nonneg("slope_inflation_radius", slope_inflation_radius);
  pos("slope_scaling_factor", slope_scaling_factor);
  pos("traction_ref", traction_ref);
  RobotParams rp;
  rp.modes = modes;
  rp.validate();  // names the bad modes[...] field
}

CostMap::CostMap(const Terrain& terrain, const CostMapParams& params)
    : terrain_(terrain), params_(params) {
  params_.validate();
  const auto& g = terrain_.geometry();
  D_ = S_ = F_ = O_ = G_ = GridD::Zero(g.ny, g.nx);
  dist_ = GridD::Constant(g.ny, g.nx, params_.inflation_radius);
  lethal_ = reasons_ = domain_ = slope_lethal_ = GridU8::Zero(g.ny, g.nx);
  recompute(0, g.ny, 0, g.nx, false);
}

void CostMap::compute_distance(int iy0, int iy1, int ix0, int ix1) {
  const auto& g = terrain_.geometry();
  const double res = g.resolution;
  const double cap = params_.inflation_radius;
  const int R = static_cast<int>(std::ceil(cap / res));
  // Exact Euclidean distance between cell centres, from squared integer offsets, so that
  // a full build and a local update give bitwise equal values.
  std::vector<int> best(static_cast<size_t>(iy1 - iy0) * (ix1 - ix0), std::numeric_limits<int>::max());
  const int wy = ix1 - ix0;
  const auto& obs = terrain_.obstacles();
  const int sy0 = std::max(0, iy0 - R), sy1 = std::min(g.ny, iy1 + R);
  const int sx0 = std::max(0, ix0 - R), sx1 = std::min(g.nx, ix1 + R);
  for (int oy = sy0; oy < sy1; ++oy) {
    for (int ox = sx0; ox < sx1; ++ox) {
      if (!obs(oy, ox)) continue;
      const int y0 = std::max(iy0, oy - R), y1 = std::min(iy1, oy + R + 1);
      const int x0 = std::max(ix0, ox - R), x1 = std::min(ix1, ox + R + 1);
      for (int y = y0; y < y1; ++y) {
        const int dy = y - oy;
        int* row = &best[static_cast<size_t>(y - iy0) * wy];
        for (int x = x0; x < x1; ++x) {
          const int dx = x - ox;
          const int d2 = dx * dx + dy * dy;
          if (d2 < row[x - ix0]) row[x - ix0] = d2;
        }
      }
    }
  }
  for (int y = iy0; y < iy1; ++y)
    for (int x = ix0; x < ix1; ++x) {
      const int d2 = best[static_cast<size_t>(y - iy0) * wy + (x - ix0)];
      const double d = (d2 == std::numeric_limits<int>::max()) ? cap : std::sqrt(double(d2)) * res;
      dist_(y, x) = std::min(d, cap);
    }
}

std::vector<int> CostMap::recompute(int iy0, int iy1, int ix0, int ix1, bool collect) {
  const auto& g = terrain_.geometry();
  iy0 = std::max(0, iy0);
  ix0 = std::max(0, ix0);
  iy1 = std::min(g.ny, iy1);
  ix1 = std::min(g.nx, ix1);
  std::vector<int> changed;
  if (iy0 >= iy1 || ix0 >= ix1) {
    last_update_cells_ = 0;
    return changed;
  }
  last_update_cells_ = (iy1 - iy0) * (ix1 - ix0);
  compute_distance(iy0, iy1, ix0, ix1);
  const auto& p = params_;
  const auto& mats = material_table();
  // Lethal-slope flags of the region first (a cell's own ground decides them), then the
  // distance of each cell of the region to the nearest flagged cell within
  // slope_inflation_radius (flags outside the region are unchanged and stored).
  for (int y = iy0; y < iy1; ++y)
    for (int x = ix0; x < ix1; ++x) {
      const double depth = terrain_.depth_at(y, x);
      std::uint8_t f = 0;
      if (depth < p.float_depth) {
        const Material& m = mats[terrain_.materials()(y, x)];
        f = terrain_.slope_at(y, x) >= climbable_slope(m, depth, p.modes) ? 1 : 0;
      }
      slope_lethal_(y, x) = f;
    }
  const int RS = p.slope_inflation_radius > 0.0 ? static_cast<int>(std::ceil(p.slope_inflation_radius / g.resolution)) : -1;
  auto slope_inflation = [&](int y, int x) {
    if (RS < 0) return 0.0;
    int best = std::numeric_limits<int>::max();
    for (int oy = std::max(0, y - RS); oy < std::min(g.ny, y + RS + 1); ++oy)
      for (int ox = std::max(0, x - RS); ox < std::min(g.nx, x + RS + 1); ++ox)
        if (slope_lethal_(oy, ox)) best = std::min(best, (oy - y) * (oy - y) + (ox - x) * (ox - x));
    if (best == std::numeric_limits<int>::max()) return 0.0;
    const double d = std::sqrt(double(best)) * g.resolution;
    if (d >= p.slope_inflation_radius) return 0.0;
    return d <= p.robot_radius ? 1.0 : std::exp(-p.slope_scaling_factor * (d - p.robot_radius));
  };
  const auto& obs = terrain_.obstacles();
  for (int y = iy0; y < iy1; ++y) {
    for (int x = ix0; x < ix1; ++x) {
      const double depth = terrain_.depth_at(y, x);
      // D: water-depth risk.
      double D;
      if (depth <= 0.0) {
        D = 0.0;
      } else if (depth < p.float_depth) {
        const double t = depth / p.float_depth;
        D = t * t * (3.0 - 2.0 * t);
      } else {
        D = std::exp(-(depth - p.float_depth) / p.deep_decay);
      }
      // S and F apply where the tracks bear on the ground.
      const bool floating = depth >= p.float_depth;
      const Material& m = mats[terrain_.materials()(y, x)];
      double S = 0.0, F = 0.0;
      std::uint8_t reason = 0;
      if (!floating) {
        const double theta = terrain_.slope_at(y, x);
        const double tmax = climbable_slope(m, depth, p.modes);
        if (slope_lethal_(y, x)) {  // theta >= tmax: the first pass's flag, one rule
          S = 1.0;
          reason |= kLethalSlope;
        } else {
          S = (theta / tmax) * (theta / tmax);
        }
        F = std::clamp(1.0 - (m.friction - m.rolling_resistance) / p.traction_ref, 0.0, 1.0);
      }
      // O: Nav2 inflation scaled to [0, 1].
      const double d = dist_(y, x);
      double O;
      if (obs(y, x) || d <= p.robot_radius) {
        O = 1.0;
        reason |= kLethalObstacle;
      } else if (d < p.inflation_radius) {
        O = std::exp(-p.cost_scaling_factor * (d - p.robot_radius));
      } else {
        O = 0.0;
      }
      if (!(reason & kLethalSlope)) O = std::max(O, slope_inflation(y, x));
      const double G = p.alpha * D + p.beta * S + p.delta * F + p.eta * O;
      const std::uint8_t leth = reason ? 1 : 0;
      if (collect && (G != G_(y, x) || leth != lethal_(y, x))) changed.push_back(g.index(y, x));
      D_(y, x) = D;
      S_(y, x) = S;
      F_(y, x) = F;
      O_(y, x) = O;
      G_(y, x) = G;
      lethal_(y, x) = leth;
      reasons_(y, x) = reason;
      domain_(y, x) = static_cast<std::uint8_t>(terrain_.domain_at(y, x, p.float_depth, p.shore_band));
    }
  }
  return changed;
}

std::vector<int> CostMap::set_obstacles(const std::vector<int>& cells, std::uint8_t value) {
  terrain_.set_obstacles(cells, value);  // validates
  if (cells.empty()) {
    last_update_cells_ = 0;
    return {};
  }
  const auto& g = terrain_.geometry();
  int y0 = g.ny, y1 = -1, x0 = g.nx, x1 = -1;
  for (int c : cells) {
    const Cell cc = g.cell(c);
    y0 = std::min(y0, cc.iy);
    y1 = std::max(y1, cc.iy);
    x0 = std::min(x0, cc.ix);
    x1 = std::max(x1, cc.ix);
  }
  const int R = static_cast<int>(std::ceil(params_.inflation_radius / g.resolution));
  return recompute(y0 - R, y1 + R + 1, x0 - R, x1 + R + 1, true);
}

std::vector<int> CostMap::set_water_level(int iy0, int iy1, int ix0, int ix1, double level) {
  terrain_.set_water_surface(iy0, iy1, ix0, ix1, level);  // validates
  const double res = terrain_.geometry().resolution;
  // the shore band around the change, and the lethal-slope inflation around that
  const int B = static_cast<int>(std::ceil(params_.shore_band / res)) +
                static_cast<int>(std::ceil(params_.slope_inflation_radius / res));
  return recompute(iy0 - B, iy1 + B, ix0 - B, ix1 + B, true);
}

GridU8 CostMap::nav2_costs() const {
  const auto& g = terrain_.geometry();
  GridU8 out(g.ny, g.nx);
  const auto& obs = terrain_.obstacles();
  for (int y = 0; y < g.ny; ++y)
    for (int x = 0; x < g.nx; ++x) {
      if (obs(y, x)) out(y, x) = nav2::kLethal;
      else if (lethal_(y, x)) out(y, x) = nav2::kInscribed;
      else out(y, x) = static_cast<std::uint8_t>(std::lround(std::clamp(G_(y, x), 0.0, 1.0) * nav2::kMaxNonObstacle));
    }
  return out;
}

}  // namespace cdhssrl
