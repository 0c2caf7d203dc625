#include "cdhssrl/terrain.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace cdhssrl {

double Material::max_slope() const {
  return std::atan(std::max(0.0, friction - rolling_resistance));
}

const std::vector<Material>& material_table() {
  // Mid-range values of the ranges quoted in terrain.hpp (Wong 2008; REFERENCE.md).
  static const std::vector<Material> table = {
      // fin_gain (Reece, terrain.hpp): 1.17 on frictional soil, 1.48 on cohesive soil.
      {"sand", 0.55, 0.12, 1.17},            // loose dry sand: 0.3-0.6 / 0.1-0.15 -> ~22 deg
      {"wet_sand", 0.65, 0.08, 1.17, true},  // compacted wet sand is firmer than loose sand -> ~29 deg
      {"mud", 0.25, 0.18, 1.48},             // 0.1-0.3 / 0.1-0.25 -> ~4 deg
      {"grass", 0.45, 0.06},    // dry grass 0.35-0.5 / 0.05-0.08 -> ~21 deg
      {"rock", 0.80, 0.03},     // dry rock, close to asphalt -> ~38 deg
      {"wet_rock", 0.20, 0.03}, // wet or algae rock 0.1-0.3 -> ~10 deg
      {"asphalt", 0.85, 0.03},  // dry asphalt 0.7-0.9 / 0.02-0.05 -> ~39 deg
      {"gravel", 0.60, 0.06},   // gravel track -> ~28 deg
  };
  return table;
}

namespace {
void check_shape(const char* name, Eigen::Index rows, Eigen::Index cols, int ny, int nx) {
  if (rows != ny || cols != nx) {
    std::ostringstream os;
    os << "shape (" << rows << ", " << cols << ") does not match elevation (" << ny << ", "
       << nx << ")";
    bad_argument(name, os.str());
  }
}
}  // namespace

Terrain::Terrain(const GridD& elevation, double resolution, double x0, double y0,
                 double water_level, const GridU8& materials, const GridU8& obstacles)
    : elevation_(elevation), water_level_(water_level) {
  if (elevation.rows() < 2 || elevation.cols() < 2) bad_argument("elevation", "needs at least 2x2 cells");
  if (!elevation.allFinite()) bad_argument("elevation", "contains NaN or infinite values");
  if (!(resolution > 0.0) || !std::isfinite(resolution)) bad_argument("resolution", "must be a positive finite number of metres");
  if (!std::isfinite(x0) || !std::isfinite(y0)) bad_argument("origin", "must be finite");
  if (!std::isfinite(water_level)) bad_argument("water_level", "must be finite");
  geom_.ny = static_cast<int>(elevation.rows());
  geom_.nx = static_cast<int>(elevation.cols());
  geom_.resolution = resolution;
  geom_.x0 = x0;
  geom_.y0 = y0;
  water_surface_ = GridD::Constant(geom_.ny, geom_.nx, water_level);
  if (materials.size() == 0) {
    materials_ = GridU8::Constant(geom_.ny, geom_.nx, static_cast<std::uint8_t>(MaterialId::Grass));
  } else {
    check_shape("materials", materials.rows(), materials.cols(), geom_.ny, geom_.nx);
    const auto n = static_cast<int>(material_table().size());
    if (materials.maxCoeff() >= n) {
      bad_argument("materials", "material id " + std::to_string(int(materials.maxCoeff())) +
                                    " is not in the material table (0.." + std::to_string(n - 1) + ")");
    }
    materials_ = materials;
  }
  if (obstacles.size() == 0) {
    obstacles_ = GridU8::Zero(geom_.ny, geom_.nx);
  } else {
    check_shape("obstacles", obstacles.rows(), obstacles.cols(), geom_.ny, geom_.nx);
    if (obstacles.maxCoeff() > 1) bad_argument("obstacles", "must be a 0/1 mask");
    obstacles_ = obstacles;
  }
}

GridD Terrain::depth() const { return water_surface_ - elevation_; }

double Terrain::slope_at(int iy, int ix) const {
  const int ny = geom_.ny, nx = geom_.nx;
  const double r = geom_.resolution;
  const int xa = std::max(ix - 1, 0), xb = std::min(ix + 1, nx - 1);
  const int ya = std::max(iy - 1, 0), yb = std::min(iy + 1, ny - 1);
  const double gx = (elevation_(iy, xb) - elevation_(iy, xa)) / (r * (xb - xa));
  const double gy = (elevation_(yb, ix) - elevation_(ya, ix)) / (r * (yb - ya));
  double g2 = gx * gx + gy * gy;
  // Central differences average a step between two cells away (a 1 m quay edge on 1 m
  // cells reads as half its height); the steepest one-sided rise or fall to an
  // 8-neighbour catches it. For a plane the central difference is exact and the
  // neighbour slopes are no steeper, so planes keep their exact slope.
  const double z = elevation_(iy, ix);
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int y = iy + dy, x = ix + dx;
      if ((dx == 0 && dy == 0) || y < 0 || x < 0 || y >= ny || x >= nx) continue;
      const double dz = elevation_(y, x) - z;
      const double s2 = dz * dz / (r * r * (dx * dx + dy * dy));
      if (s2 > g2) g2 = s2;
    }
  return std::atan(std::sqrt(g2));
}

GridD Terrain::slope() const {
  GridD out(geom_.ny, geom_.nx);
  for (int iy = 0; iy < geom_.ny; ++iy)
    for (int ix = 0; ix < geom_.nx; ++ix) out(iy, ix) = slope_at(iy, ix);
  return out;
}

Domain Terrain::domain_at(int iy, int ix, double float_depth, double shore_band) const {
  const double d = depth_at(iy, ix);
  if (d >= float_depth) return Domain::Water;
  if (d > 0.0) return Domain::Transition;
  const double res = geom_.resolution;
  const int r = static_cast<int>(std::floor(shore_band / res));
  const double r2 = (shore_band / res) * (shore_band / res);
  for (int dy = -r; dy <= r; ++dy) {
    const int y = iy + dy;
    if (y < 0 || y >= geom_.ny) continue;
    for (int dx = -r; dx <= r; ++dx) {
      const int x = ix + dx;
      if (x < 0 || x >= geom_.nx || double(dx * dx + dy * dy) > r2) continue;
      if (depth_at(y, x) > 0.0) return Domain::Transition;
    }
  }
  return Domain::Land;
}

GridU8 Terrain::domain(double float_depth, double shore_band) const {
  if (!(float_depth > 0.0)) bad_argument("float_depth", "must be positive");
  if (!(shore_band >= 0.0)) bad_argument("shore_band", "must be non-negative");
  GridU8 out(geom_.ny, geom_.nx);
  for (int iy = 0; iy < geom_.ny; ++iy)
    for (int ix = 0; ix < geom_.nx; ++ix)
      out(iy, ix) = static_cast<std::uint8_t>(domain_at(iy, ix, float_depth, shore_band));
  return out;
}

void Terrain::set_obstacles(const std::vector<int>& cells, std::uint8_t value) {
  if (value > 1) bad_argument("value", "obstacle value must be 0 or 1");
  for (int c : cells)
    if (c < 0 || c >= geom_.size()) bad_argument("cells", "cell index " + std::to_string(c) + " outside the grid");
  for (int c : cells) obstacles_.data()[c] = value;
}

namespace {
void check_rect(const GridGeometry& g, int iy0, int iy1, int ix0, int ix1) {
  if (iy0 < 0 || ix0 < 0 || iy1 > g.ny || ix1 > g.nx || iy0 >= iy1 || ix0 >= ix1)
    bad_argument("region", "rectangle [" + std::to_string(iy0) + ":" + std::to_string(iy1) + ", " +
                               std::to_string(ix0) + ":" + std::to_string(ix1) +
                               ") is empty or outside the grid");
}
}  // namespace

void Terrain::set_water_surface(int iy0, int iy1, int ix0, int ix1, double level) {
  check_rect(geom_, iy0, iy1, ix0, ix1);
  if (!std::isfinite(level)) bad_argument("level", "must be finite");
  water_surface_.block(iy0, ix0, iy1 - iy0, ix1 - ix0).setConstant(level);
}

void Terrain::set_material(int iy0, int iy1, int ix0, int ix1, std::uint8_t id) {
  check_rect(geom_, iy0, iy1, ix0, ix1);
  if (id >= material_table().size()) bad_argument("id", "material id not in the table");
  materials_.block(iy0, ix0, iy1 - iy0, ix1 - ix0).setConstant(id);
}

}  // namespace cdhssrl
