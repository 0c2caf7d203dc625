// TerrainModel (shared lookups), the backend factory and the planar 3-DOF backend.
#include "cdhssrl/dynamics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dynamics_common.hpp"

namespace cdhssrl {

// ---------------------------------------------------------------------------------
// TerrainModel

namespace {

// 1-D squared Euclidean distance transform (Felzenszwalb and Huttenlocher, "Distance
// Transforms of Sampled Functions", Theory of Computing 8, 2012) of f (n samples, unit
// spacing) into d; v and z are scratch of n and n + 1.
void edt_1d(const double* f, int n, double* d, int* v, double* z) {
  const double inf = std::numeric_limits<double>::infinity();
  int k = 0;
  v[0] = 0;
  z[0] = -inf;
  z[1] = inf;
  for (int q = 1; q < n; ++q) {
    double s = ((f[q] + double(q) * q) - (f[v[k]] + double(v[k]) * v[k])) / (2.0 * q - 2.0 * v[k]);
    while (s <= z[k]) {
      --k;
      s = ((f[q] + double(q) * q) - (f[v[k]] + double(v[k]) * v[k])) / (2.0 * q - 2.0 * v[k]);
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = inf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q) ++k;
    d[q] = (double(q) - v[k]) * (double(q) - v[k]) + f[v[k]];
  }
}

}  // namespace

std::shared_ptr<const TerrainModel> TerrainModel::get(const std::shared_ptr<const Terrain>& terrain) {
  if (!terrain) bad_argument("terrain", "must not be null");
  static std::mutex mtx;
  static std::vector<std::pair<std::weak_ptr<const Terrain>, std::weak_ptr<const TerrainModel>>> cache;
  std::lock_guard<std::mutex> lock(mtx);
  cache.erase(std::remove_if(cache.begin(), cache.end(),
                             [](const auto& e) { return e.first.expired() || e.second.expired(); }),
              cache.end());
  for (const auto& e : cache) {
    auto t = e.first.lock();
    if (t.get() == terrain.get()) {
      if (auto m = e.second.lock()) return m;
    }
  }
  auto m = std::make_shared<const TerrainModel>(terrain);
  cache.emplace_back(terrain, m);
  return m;
}

TerrainModel::TerrainModel(std::shared_ptr<const Terrain> terrain) : terrain_(std::move(terrain)) {
  if (!terrain_) bad_argument("terrain", "must not be null");
  const Terrain& t = *terrain_;
  const GridGeometry& g = t.geometry();
  inv_res_ = 1.0 / g.resolution;
  const GridD& ws = t.water_surface();
  water_level_ = ws(0, 0);
  uniform_water_ = (ws.array() == water_level_).all();
  for (const Material& m : material_table()) {
    mu_.push_back(m.friction);
    fr_.push_back(m.rolling_resistance);
    fin_.push_back(m.fin_gain);
    sat_.push_back(m.saturated ? 1 : 0);
  }
  mu_.resize(256, mu_.back());
  fr_.resize(256, fr_.back());
  fin_.resize(256, fin_.back());
  sat_.resize(256, sat_.back());

  // Exact Euclidean distance (cell units, then metres) from every cell centre to the
  // nearest obstacle cell centre: two separable 1-D passes.
  const int ny = g.ny, nx = g.nx, n = std::max(ny, nx);
  const GridU8& obs = t.obstacles();
  has_obstacles_ = obs.maxCoeff() > 0;
  dist_.assign(static_cast<size_t>(g.size()), 1e30f);
  if (has_obstacles_) {
    const double big = 1e20;
    std::vector<double> grid(static_cast<size_t>(g.size()));
    for (int i = 0; i < g.size(); ++i) grid[static_cast<size_t>(i)] = obs.data()[i] ? 0.0 : big;
    std::vector<double> f(static_cast<size_t>(n)), d(static_cast<size_t>(n)), z(static_cast<size_t>(n) + 1);
    std::vector<int> v(static_cast<size_t>(n));
    for (int ix = 0; ix < nx; ++ix) {
      for (int iy = 0; iy < ny; ++iy) f[static_cast<size_t>(iy)] = grid[static_cast<size_t>(iy * nx + ix)];
      edt_1d(f.data(), ny, d.data(), v.data(), z.data());
      for (int iy = 0; iy < ny; ++iy) grid[static_cast<size_t>(iy * nx + ix)] = d[static_cast<size_t>(iy)];
    }
    for (int iy = 0; iy < ny; ++iy) {
      edt_1d(&grid[static_cast<size_t>(iy * nx)], nx, d.data(), v.data(), z.data());
      for (int ix = 0; ix < nx; ++ix)
        dist_[static_cast<size_t>(iy * nx + ix)] = static_cast<float>(std::sqrt(d[static_cast<size_t>(ix)]) * g.resolution);
    }
  }
}

double TerrainModel::elevation(double x, double y) const {
  // The surface ODE's heightfield triangulates between the cell-centre samples: in each
  // quad the diagonal joins (ix0, iy0) and (ix0 + 1, iy0 + 1) (see OdeTerrainData for the
  // sample order; the heightfield mapping test checks the two agree).
  const GridGeometry& g = terrain_->geometry();
  const GridD& e = terrain_->elevation();
  double fx = (x - g.x0) * inv_res_ - 0.5;
  double fy = (y - g.y0) * inv_res_ - 0.5;
  fx = std::clamp(fx, 0.0, double(g.nx - 1));
  fy = std::clamp(fy, 0.0, double(g.ny - 1));
  int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  if (ix > g.nx - 2) ix = g.nx - 2;
  if (iy > g.ny - 2) iy = g.ny - 2;
  const double tx = fx - ix, ty = fy - iy;
  const double z00 = e(iy, ix), z10 = e(iy, ix + 1), z01 = e(iy + 1, ix), z11 = e(iy + 1, ix + 1);
  if (tx <= ty) return z01 + (z11 - z01) * tx + (z00 - z01) * (1.0 - ty);
  return z10 + (z11 - z10) * ty + (z00 - z10) * (1.0 - tx);
}

bool TerrainModel::rectangle_hits_obstacle(double x, double y, double yaw, double half_l,
                                           double half_w) const {
  if (!has_obstacles_) return false;
  const GridGeometry& g = terrain_->geometry();
  const double res = g.resolution;
  const double h = 0.5 * res;
  const double circ = std::sqrt(half_l * half_l + half_w * half_w);
  if (obstacle_distance(x, y) > circ + res * 1.4143) return false;
  const double c = std::cos(yaw), s = std::sin(yaw);
  const double ac = std::fabs(c), as = std::fabs(s);
  const double ex = ac * half_l + as * half_w, ey = as * half_l + ac * half_w;
  const int ix0 = std::max(0, static_cast<int>(std::floor((x - ex - g.x0) * inv_res_)));
  const int ix1 = std::min(g.nx - 1, static_cast<int>(std::floor((x + ex - g.x0) * inv_res_)));
  const int iy0 = std::max(0, static_cast<int>(std::floor((y - ey - g.y0) * inv_res_)));
  const int iy1 = std::min(g.ny - 1, static_cast<int>(std::floor((y + ey - g.y0) * inv_res_)));
  const GridU8& obs = terrain_->obstacles();
  const double hr = h * (ac + as);  // cell square's radius along a body axis
  for (int iy = iy0; iy <= iy1; ++iy) {
    for (int ix = ix0; ix <= ix1; ++ix) {
      if (!obs(iy, ix)) continue;
      const double dx = g.cx(ix) - x, dy = g.cy(iy) - y;
      if (std::fabs(dx) > ex + h || std::fabs(dy) > ey + h) continue;
      const double bx = c * dx + s * dy, by = -s * dx + c * dy;
      if (std::fabs(bx) <= half_l + hr && std::fabs(by) <= half_w + hr) return true;
    }
  }
  return false;
}

// ---------------------------------------------------------------------------------
// Shared pieces

HullSamples::HullSamples(const RobotParams& p) {
  const double L = p.hull_length, W = p.hull_width;
  int k = 0;
  for (int i = -1; i <= 1; ++i)
    for (int j = -1; j <= 1; ++j, ++k) {
      x[k] = i * L / 3.0;
      y[k] = j * W / 3.0;
    }
  area = L * W / 9.0;
}

std::unique_ptr<Dynamics> make_dynamics(const std::string& backend, std::shared_ptr<const TerrainModel> terrain,
                                        const RobotParams& robot, double physics_dt) {
  if (backend == "planar") return std::make_unique<PlanarDynamics>(std::move(terrain), robot);
  if (backend == "ode") return std::make_unique<OdeDynamics>(std::move(terrain), robot, physics_dt);
  bad_argument("backend", "unknown dynamics backend '" + backend + "' (expected 'ode' or 'planar')");
}

// ---------------------------------------------------------------------------------
// PlanarDynamics

PlanarDynamics::PlanarDynamics(std::shared_ptr<const TerrainModel> terrain, const RobotParams& robot)
    : tm_(std::move(terrain)), p_(robot), hs_(robot) {
  if (!tm_) bad_argument("terrain", "must not be null");
  p_.validate();
  iz_ = p_.inertia_zz();
}

void PlanarDynamics::ground_at(double x, double y, double c, double s, Ground& g) const {
  const double hl = 0.5 * p_.track_contact_length, hb = 0.5 * p_.track_gauge;
  const double zf = tm_->elevation(x + hl * c, y + hl * s);
  const double zb = tm_->elevation(x - hl * c, y - hl * s);
  const double zl = tm_->elevation(x - hb * s, y + hb * c);
  const double zr = tm_->elevation(x + hb * s, y - hb * c);
  g.a = (zf - zb) / p_.track_contact_length;
  g.b = (zl - zr) / p_.track_gauge;
  g.zc = 0.25 * (zf + zb + zl + zr);
  const double H = p_.hull_height;
  double sum = 0.0;
  if (tm_->uniform_water()) {
    const double ws = tm_->water_surface(x, y);
    g.ws = ws;
    const double base = ws - g.zc;
    if (base + std::fabs(g.a) * p_.hull_length + std::fabs(g.b) * p_.hull_width > 0.0) {
      for (int k = 0; k < 9; ++k) {
        const double hk = base - g.a * hs_.x[k] - g.b * hs_.y[k];
        sum += hk < 0.0 ? 0.0 : (hk > H ? H : hk);
      }
    }
  } else {
    g.ws = tm_->water_surface(x, y);
    for (int k = 0; k < 9; ++k) {
      const double px = x + c * hs_.x[k] - s * hs_.y[k];
      const double py = y + s * hs_.x[k] + c * hs_.y[k];
      const double hk = tm_->water_surface(px, py) - (g.zc + g.a * hs_.x[k] + g.b * hs_.y[k]);
      sum += hk < 0.0 ? 0.0 : (hk > H ? H : hk);
    }
  }
  g.sub_sum = sum;
}

void PlanarDynamics::on_reset(const Pose2D& pose) {
  s_ = BodyState{};
  s_.x = pose.x;
  s_.y = pose.y;
  s_.yaw = detail::wrap_angle(pose.yaw);
  ground_at(s_.x, s_.y, std::cos(s_.yaw), std::sin(s_.yaw), g_);
  update_vertical(g_, normal_, iota_);
}

void PlanarDynamics::update_vertical(const Ground& g, double& normal, double& immersion) {
  const double W = p_.weight();
  const double B = p_.water_density * p_.gravity * hs_.area * g.sub_sum;
  const double sa = std::sqrt(1.0 + g.a * g.a + g.b * g.b);
  normal = (W - B) / sa;  // (W - B) cos(pitch) cos(roll)
  if (normal > 0.0) {
    s_.pitch = -std::atan(g.a);
    s_.roll = std::asin(g.b / sa);
    s_.z = g.zc + p_.cg_height / sa;
    immersion = std::min(1.0, hs_.area * g.sub_sum / detail::float_volume(p_));
  } else {
    normal = 0.0;
    s_.pitch = 0.0;
    s_.roll = 0.0;
    s_.z = g.ws - p_.draft() + p_.cg_height;
    immersion = 1.0;
  }
}

void PlanarDynamics::step(const Actuation& act, const Surroundings& env, double dt, SubstepReport& out) {
  const RobotParams& p = p_;
  const double c = std::cos(s_.yaw), s = std::sin(s_.yaw);
  // Ground, buoyancy and attitude at the current pose (evaluated at the end of the
  // previous substep or by the reset).
  const Ground& g = g_;
  const double normal = normal_, iota = iota_;
  const bool grounded = normal > 0.0;

  const double m = p.mass, iz = iz_;
  const double u = s_.u, v = s_.v, r = s_.r;
  // Net vertical load (W - B) resolved along the body axes (zero afloat).
  double gx = 0.0, gy = 0.0;
  if (grounded) {
    const double net = normal * std::sqrt(1.0 + g.a * g.a + g.b * g.b);  // W - B
    gx = net * std::sin(s_.pitch);
    gy = -net * std::cos(s_.pitch) * std::sin(s_.roll);
  }
  // Water-relative body velocity.
  const double cxb = c * env.current_x + s * env.current_y;
  const double cyb = -s * env.current_x + c * env.current_y;
  const double ur = u - cxb, vr = v - cyb;
  const double Vl = act.track.left, Vr = act.track.right;
  const detail::Hydro h =
      detail::hydro_forces(p, iota, ur, vr, r, Vl, Vr, act.gains.swim * act.gains.force, iz);

  // Accelerations without the track constraint forces and ground friction.
  const double ax = h.kx * (v * r + h.X / m) + gx / m;
  const double ay = h.ky * (-u * r + h.Y / m) + gy / m;
  const double an = h.kn * h.N / iz;

  double u_new, v_new, r_new, Fl = 0.0, Fr = 0.0;
  const double half_b = 0.5 * p.track_gauge;
  if (grounded) {
    const std::uint8_t mat = tm_->material(s_.x, s_.y);
    const double mu = tm_->friction(mat), fr = tm_->rolling(mat);
    const double nside = 0.5 * normal;
    const double u_free = u + dt * ax, v_free = v + dt * ay, r_free = r + dt * an;
    // Implicit Coulomb windows (velocity change one substep of the resistance can
    // absorb): the tracks' rolling resistance f_r N split between surge and yaw by how
    // the tracks move (rolling_shares); yaw resistance M_r = mu N L / 4; lateral
    // friction mu N on sway.
    const double gl = act.track.ground_left, gr = act.track.ground_right;
    const detail::RollingShares rs = detail::rolling_shares(gl, gr, u, r, half_b);
    const double wu = dt * fr * normal * rs.surge / m;
    const double wr = dt * (p.yaw_resistance(mu, normal) + fr * normal * half_b * rs.yaw) / iz;
    const double wv = dt * mu * normal / m;
    const double rstar = (gr - gl) / p.track_gauge, ustar = 0.5 * (gl + gr);
    // Track force sum and moment that bring (u, r) to the no-slip targets after the
    // Coulomb resistances: sliding against them when the target moves, only what they
    // cannot hold when it is zero.
    const double fsum = ustar != 0.0 ? m * (ustar - u_free + detail::sgn(ustar) * wu) / dt
                                     : (std::fabs(u_free) <= wu ? 0.0 : -m * (u_free - detail::sgn(u_free) * wu) / dt);
    const double mt = rstar != 0.0 ? iz * (rstar - r_free + detail::sgn(rstar) * wr) / dt
                                   : (std::fabs(r_free) <= wr ? 0.0 : -iz * (r_free - detail::sgn(r_free) * wr) / dt);
    const double fdiff = mt / half_b;
    const double eta = detail::track_traction(*tm_, act.gains, mat, tm_->depth(s_.x, s_.y));
    const double flim = std::min(mu * eta * nside, p.track_force_max * act.gains.force);
    Fl = std::clamp(0.5 * (fsum - fdiff), -flim, flim);
    Fr = std::clamp(0.5 * (fsum + fdiff), -flim, flim);
    const double u_pre = u_free + dt * (Fl + Fr) / m;
    u_new = std::fabs(u_pre) <= wu ? 0.0 : u_pre - detail::sgn(u_pre) * wu;
    const double r_pre = r_free + dt * (Fr - Fl) * half_b / iz;
    r_new = std::fabs(r_pre) <= wr ? 0.0 : r_pre - detail::sgn(r_pre) * wr;
    v_new = std::fabs(v_free) <= wv ? 0.0 : v_free - detail::sgn(v_free) * wv;
  } else {
    u_new = u + dt * ax;
    v_new = v + dt * ay;
    r_new = r + dt * an;
  }
  out.power = std::fabs((Fl + h.Tl) * Vl) + std::fabs((Fr + h.Tr) * Vr);
  out.ground_contact = grounded;
  out.immersion = iota;

  s_.u = u_new;
  s_.v = v_new;
  s_.r = r_new;
  const double uh = u_new * std::cos(s_.pitch), vh = v_new * std::cos(s_.roll);
  s_.vx = uh * c - vh * s;
  s_.vy = uh * s + vh * c;
  s_.x += dt * s_.vx;
  s_.y += dt * s_.vy;
  s_.yaw = detail::wrap_angle(s_.yaw + dt * r_new);
  ground_at(s_.x, s_.y, std::cos(s_.yaw), std::sin(s_.yaw), g_);
  update_vertical(g_, normal_, iota_);

  // Collisions: hull rectangle against obstacle cells and vessel circles.
  const double hl = 0.5 * p.hull_length, hw = 0.5 * p.hull_width;
  bool hit = tm_->rectangle_hits_obstacle(s_.x, s_.y, s_.yaw, hl, hw);
  if (!hit && env.n_vessels > 0) {
    const double c2 = std::cos(s_.yaw), s2 = std::sin(s_.yaw);
    for (int i = 0; i < env.n_vessels && !hit; ++i) {
      const VesselState& vs = env.vessels[i];
      const double dx = vs.x - s_.x, dy = vs.y - s_.y;
      const double bx = c2 * dx + s2 * dy, by = -s2 * dx + c2 * dy;
      const double qx = std::clamp(bx, -hl, hl), qy = std::clamp(by, -hw, hw);
      hit = (bx - qx) * (bx - qx) + (by - qy) * (by - qy) <= vs.radius * vs.radius;
    }
  }
  out.collision = hit;
}

}  // namespace cdhssrl
