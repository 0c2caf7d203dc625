// The ODE 0.16 backend: a rigid body on a dHeightfield (see dynamics.hpp).
#include <ode/ode.h>

#include <algorithm>
#include <atomic>
#include <cstdarg>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>

#include "cdhssrl/dynamics.hpp"
#include "dynamics_common.hpp"

namespace cdhssrl {

// ---------------------------------------------------------------------------------
// Process and thread initialisation

namespace {
std::atomic<long> g_ode_messages{0};
// ODE prints solver messages (e.g. the Dantzig LCP's "s <= 0" on redundant contacts,
// which it recovers from) to stderr; count them instead of flooding training logs.
void count_message(int, const char*, va_list) { g_ode_messages.fetch_add(1, std::memory_order_relaxed); }
}  // namespace

long ode_message_count() { return g_ode_messages.load(); }

void ode_thread_init() {
  static std::once_flag once;
  std::call_once(once, [] {
    dInitODE2(0);
    dSetMessageHandler(count_message);
  });
  thread_local bool allocated = false;
  if (!allocated) {
    dAllocateODEDataForThread(dAllocateMaskAll);
    allocated = true;
  }
}

// ---------------------------------------------------------------------------------
// Shared terrain data: heightfield samples and obstacle boxes

/// @brief ODE view of a terrain, built once and shared read-only by every OdeDynamics
/// on it: the height samples (ODE keeps a pointer to them, copy = 0) and the obstacle
/// boxes. Each OdeDynamics wraps the samples in its own small dHeightfieldData header
/// (make_heightfield_data): ODE's heightfield collider writes a scratch contact buffer
/// inside the data object (dxHeightfieldData::m_contacts), so one shared header is a
/// data race between threads (the batch determinism test caught it).
struct OdeTerrainData {
  /// Height samples, ODE order: sample (i, j) at buf[j nx + i] is cell (ny - 1 - j, i).
  /// ODE heightfields are Y-up; rotated +90 deg about X for Z-up, local z maps to world
  /// -y, so sample row j runs from the top grid row down.
  std::vector<double> samples;
  int nx = 0, ny = 0;
  double width = 0.0, depth = 0.0;
  double centre_x = 0.0, centre_y = 0.0;  ///< heightfield geom position (grid centre)
  double zmin = 0.0, zmax = 0.0;          ///< elevation range
  /// A static obstacle box: a row run of obstacle cells.
  struct Box {
    double cx, cy, cz, lx, ly, lz;
  };
  std::vector<Box> boxes;
  std::vector<int> box_of_cell;  ///< box index per cell, -1 where free

  explicit OdeTerrainData(const Terrain& t) {
    ode_thread_init();
    const GridGeometry& g = t.geometry();
    const GridD& e = t.elevation();
    const int nx = g.nx, ny = g.ny;
    samples.resize(static_cast<size_t>(nx) * static_cast<size_t>(ny));
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) samples[static_cast<size_t>(j * nx + i)] = e(ny - 1 - j, i);
    zmin = e.minCoeff();
    zmax = e.maxCoeff();
    this->nx = nx;
    this->ny = ny;
    width = (nx - 1) * g.resolution;
    depth = (ny - 1) * g.resolution;
    centre_x = 0.5 * (g.cx(0) + g.cx(nx - 1));
    centre_y = 0.5 * (g.cy(0) + g.cy(ny - 1));

    const GridU8& obs = t.obstacles();
    box_of_cell.assign(static_cast<size_t>(g.size()), -1);
    for (int iy = 0; iy < ny; ++iy) {
      int ix = 0;
      while (ix < nx) {
        if (!obs(iy, ix)) {
          ++ix;
          continue;
        }
        const int a = ix;
        double lo = e(iy, ix), hi = e(iy, ix);
        while (ix < nx && obs(iy, ix)) {
          lo = std::min(lo, e(iy, ix));
          hi = std::max(hi, e(iy, ix));
          box_of_cell[static_cast<size_t>(g.index(iy, ix))] = static_cast<int>(boxes.size());
          ++ix;
        }
        const int b = ix - 1;
        // From 1 m below the lowest ground of the run to 2 m above the highest.
        const double z0 = lo - 1.0, z1 = hi + 2.0;
        boxes.push_back(Box{0.5 * (g.cx(a) + g.cx(b)), g.cy(iy), 0.5 * (z0 + z1),
                            (b - a + 1) * g.resolution, g.resolution, z1 - z0});
      }
    }
  }
  /// A heightfield data header over the shared samples (the caller destroys it).
  dHeightfieldDataID make_heightfield_data() const {
    dHeightfieldDataID d = dGeomHeightfieldDataCreate();
    // thickness: the solid extends 1 m below the lowest sample.
    dGeomHeightfieldDataBuildDouble(d, samples.data(), 0, width, depth, nx, ny, 1.0, 0.0, 1.0, 0);
    dGeomHeightfieldDataSetBounds(d, zmin - 1.0, zmax);
    return d;
  }
  OdeTerrainData(const OdeTerrainData&) = delete;
  OdeTerrainData& operator=(const OdeTerrainData&) = delete;
};

TerrainModel::~TerrainModel() = default;

const OdeTerrainData& TerrainModel::ode_data() const {
  std::call_once(ode_once_, [this] { ode_ = std::make_shared<OdeTerrainData>(*terrain_); });
  return *ode_;
}

// ---------------------------------------------------------------------------------
// OdeDynamics

namespace {

// Collision categories (dGeomSetCategoryBits / dGeomSetCollideBits). Pairs are tested
// directly by the step (no space), these bits document and enforce the pairing.
constexpr unsigned long kCatTrack = 1, kCatHull = 2, kCatBumper = 4, kCatTerrain = 8, kCatObstacle = 16,
                        kCatVessel = 32;

constexpr double kWheelRadius = 0.04;  // road-wheel spheres (m)
constexpr double kIdlerLift = 0.02;    // idlers sit 2 cm above the track bottom (m)
// 3 load-bearing road wheels + 2 idlers per track. An odd count puts a wheel under the
// centre: with an even count Coulomb box friction admits a family of spin centres
// between the middle wheels and ODE's solver drifts among them (the robot then spins
// about a point off its centre). Few wheels keep the Dantzig LCP small (it dominates
// the step's cost).
constexpr int kWheelsPerSide = 5;
constexpr int kLoadWheels = 3;
constexpr int kMaxContacts = 96;
// Contact stiffness and damping per contact (documented in docs/architecture.md): k
// gives ~1 mm static deflection of one of eight road wheels, c about critical for an
// eighth of the mass.
constexpr double kContactK = 5.0e4;    // N/m
constexpr double kContactC = 700.0;    // N s/m
constexpr double kObstacleMu = 0.5;    // hull against obstacles and vessels

void rotation_zyx(double roll, double pitch, double yaw, dMatrix3 R) {
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch),
               cy = std::cos(yaw), sy = std::sin(yaw);
  R[0] = cy * cp; R[1] = cy * sp * sr - sy * cr; R[2] = cy * sp * cr + sy * sr; R[3] = 0;
  R[4] = sy * cp; R[5] = sy * sp * sr + cy * cr; R[6] = sy * sp * cr - cy * sr; R[7] = 0;
  R[8] = -sp;     R[9] = cp * sr;                R[10] = cp * cr;               R[11] = 0;
}

}  // namespace

struct OdeDynamics::Impl {
  std::shared_ptr<const TerrainModel> tm;
  const OdeTerrainData* od = nullptr;
  RobotParams p;
  HullSamples hs;
  double erp = 0.2, cfm = 1e-5;
  double zw = 0, kp = 0, mq = 0;  // heave, roll, pitch damping
  dWorldID world = nullptr;
  dThreadingImplementationID threading = nullptr;
  dJointGroupID group = nullptr;
  dBodyID body = nullptr;
  dHeightfieldDataID hf_data = nullptr;  // this world's header over the shared samples
  dGeomID hf = nullptr, hull = nullptr, proxy = nullptr;
  dGeomID wheels[2 * kWheelsPerSide] = {};
  double wheel_side[2 * kWheelsPerSide] = {};  // 0 left, 1 right
  dGeomID bumpers[4] = {};
  dGeomID ray = nullptr;
  dJointID roll_lin = nullptr, roll_yaw = nullptr;  // rolling resistance as Coulomb motors
  std::vector<dBodyID> vbodies;
  std::vector<dGeomID> vgeoms;
  std::vector<double> vradius;
  // Contact feedback of the last substep (track contacts only).
  dJointFeedback fb[kMaxContacts];
  int fb_side[kMaxContacts] = {};
  double fb_n[kMaxContacts][3] = {};
  double fb_f[kMaxContacts][3] = {};
  double fb_fr[kMaxContacts] = {};
  int nfb = 0;
  double n_prev[2] = {0, 0};   // normal load per track, last substep (N)
  double fr_prev[2] = {0, 0};  // rolling resistance coefficient per track (load-weighted)

  Impl(std::shared_ptr<const TerrainModel> t, const RobotParams& rp, double dt) : tm(std::move(t)), p(rp), hs(rp) {
    ode_thread_init();
    p.validate();
    od = &tm->ode_data();
    const double k = kContactK, c = kContactC;
    erp = dt * k / (dt * k + c);
    cfm = 1.0 / (dt * k + c);
    const double zeta = p.vertical_damping_ratio, rg = p.water_density * p.gravity;
    const double L = p.hull_length, W = p.hull_width;
    zw = 2.0 * zeta * std::sqrt(rg * L * W * p.mass);
    kp = 2.0 * zeta * std::sqrt(rg * L * W * W * W / 12.0 * p.inertia_xx());
    mq = 2.0 * zeta * std::sqrt(rg * W * L * L * L / 12.0 * p.inertia_yy());

    world = dWorldCreate();
    // Each world gets its own (self-threaded) threading implementation: the default one
    // is a process-wide object, and worlds stepped from different threads corrupt it.
    threading = dThreadingAllocateSelfThreadedImplementation();
    dWorldSetStepThreadingImplementation(world, dThreadingImplementationGetFunctions(threading), threading);
    dWorldSetGravity(world, 0, 0, -p.gravity);
    dWorldSetERP(world, 0.2);
    dWorldSetCFM(world, 1e-7);
    dWorldSetAutoDisableFlag(world, 0);
    dWorldSetContactSurfaceLayer(world, 0.0005);
    dWorldSetContactMaxCorrectingVel(world, 1.0);
    group = dJointGroupCreate(0);

    body = dBodyCreate(world);
    dMass mass;
    dMassSetParameters(&mass, p.mass, 0, 0, 0, p.inertia_xx(), p.inertia_yy(), p.inertia_zz(), 0, 0, 0);
    dBodySetMass(body, &mass);
    dBodySetAutoDisableFlag(body, 0);

    hf_data = od->make_heightfield_data();
    hf = dCreateHeightfield(nullptr, hf_data, 1);
    dMatrix3 R;
    dRFromAxisAndAngle(R, 1, 0, 0, 0.5 * 3.14159265358979323846);
    dGeomSetRotation(hf, R);
    dGeomSetPosition(hf, od->centre_x, od->centre_y, 0.0);
    dGeomSetCategoryBits(hf, kCatTerrain);
    dGeomSetCollideBits(hf, kCatTrack | kCatBumper);

    const double zb = -p.cg_height;  // hull bottom in the body frame
    hull = dCreateBox(nullptr, p.hull_length, p.hull_width, p.hull_height);
    dGeomSetBody(hull, body);
    dGeomSetOffsetPosition(hull, 0, 0, zb + 0.5 * p.hull_height);
    dGeomSetCategoryBits(hull, kCatHull);
    dGeomSetCollideBits(hull, kCatObstacle | kCatVessel);

    const double lc = p.track_contact_length;
    // Load-bearing wheels at 0 and +-3 L / 8: their mean |x| is L / 4, so the lateral
    // friction's yaw resistance equals M_r = mu N L / 4 of a uniform pressure (as in the
    // planar model); idlers just beyond the ends of the contact length.
    const double xs[kWheelsPerSide] = {-3 * lc / 8, 0.0, 3 * lc / 8, -lc / 2 - 0.01, lc / 2 + 0.01};
    for (int side = 0; side < 2; ++side) {
      const double y = (side == 0 ? 0.5 : -0.5) * p.track_gauge;
      for (int i = 0; i < kWheelsPerSide; ++i) {
        dGeomID g = dCreateSphere(nullptr, kWheelRadius);
        dGeomSetBody(g, body);
        const double lift = i >= kLoadWheels ? kIdlerLift : 0.0;
        dGeomSetOffsetPosition(g, xs[i], y, zb + kWheelRadius + lift);
        dGeomSetCategoryBits(g, kCatTrack);
        dGeomSetCollideBits(g, kCatTerrain);
        wheels[side * kWheelsPerSide + i] = g;
        wheel_side[side * kWheelsPerSide + i] = side;
      }
    }
    for (int i = 0; i < 4; ++i) {
      dGeomID g = dCreateSphere(nullptr, kWheelRadius);
      dGeomSetBody(g, body);
      const double sx = (i & 1) ? 1.0 : -1.0, sy = (i & 2) ? 1.0 : -1.0;
      dGeomSetOffsetPosition(g, sx * (0.5 * p.hull_length - kWheelRadius), sy * (0.5 * p.hull_width - kWheelRadius),
                             zb + p.hull_height - kWheelRadius);
      dGeomSetCategoryBits(g, kCatBumper);
      dGeomSetCollideBits(g, kCatTerrain);
      bumpers[i] = g;
    }
    // Rolling resistance: velocity motors with target 0 and force bound f_r N (surge)
    // and f_r N B / 2 (yaw), i.e. implicit Coulomb resistances, the bound set every
    // substep from the tracks' normal load.
    roll_lin = dJointCreateLMotor(world, nullptr);
    dJointAttach(roll_lin, body, nullptr);
    dJointSetLMotorNumAxes(roll_lin, 1);
    dJointSetLMotorAxis(roll_lin, 0, 1, 1, 0, 0);
    dJointSetLMotorParam(roll_lin, dParamVel, 0.0);
    dJointSetLMotorParam(roll_lin, dParamFMax, 0.0);
    roll_yaw = dJointCreateAMotor(world, nullptr);
    dJointAttach(roll_yaw, body, nullptr);
    dJointSetAMotorMode(roll_yaw, dAMotorUser);
    dJointSetAMotorNumAxes(roll_yaw, 1);
    dJointSetAMotorAxis(roll_yaw, 0, 1, 0, 0, 1);
    dJointSetAMotorParam(roll_yaw, dParamVel, 0.0);
    dJointSetAMotorParam(roll_yaw, dParamFMax, 0.0);
    proxy = dCreateBox(nullptr, 1, 1, 1);
    dGeomSetCategoryBits(proxy, kCatObstacle);
    dGeomSetCollideBits(proxy, kCatHull);
  }

  ~Impl() {
    ode_thread_init();
    for (dGeomID g : wheels) dGeomDestroy(g);
    for (dGeomID g : bumpers) dGeomDestroy(g);
    for (dGeomID g : vgeoms) dGeomDestroy(g);
    if (ray) dGeomDestroy(ray);
    dGeomDestroy(proxy);
    dGeomDestroy(hull);
    dGeomDestroy(hf);
    dGeomHeightfieldDataDestroy(hf_data);
    dJointGroupDestroy(group);
    dWorldSetStepThreadingImplementation(world, nullptr, nullptr);
    dWorldDestroy(world);  // destroys the bodies
    dThreadingFreeImplementation(threading);
  }

  void sync_vessels(const Surroundings& env) {
    const size_t n = static_cast<size_t>(std::max(0, env.n_vessels));
    bool rebuild = n != vbodies.size();
    for (size_t i = 0; !rebuild && i < n; ++i) rebuild = vradius[i] != env.vessels[i].radius;
    if (rebuild) {
      for (dGeomID g : vgeoms) dGeomDestroy(g);
      for (dBodyID b : vbodies) dBodyDestroy(b);
      vgeoms.clear();
      vbodies.clear();
      vradius.clear();
      for (size_t i = 0; i < n; ++i) {
        dBodyID b = dBodyCreate(world);
        dBodySetKinematic(b);
        dBodySetAutoDisableFlag(b, 0);
        dGeomID g = dCreateCylinder(nullptr, env.vessels[i].radius, 4.0);
        dGeomSetBody(g, b);
        dGeomSetCategoryBits(g, kCatVessel);
        dGeomSetCollideBits(g, kCatHull);
        vbodies.push_back(b);
        vgeoms.push_back(g);
        vradius.push_back(env.vessels[i].radius);
      }
    }
    for (size_t i = 0; i < n; ++i) {
      const VesselState& v = env.vessels[i];
      dBodySetPosition(vbodies[i], v.x, v.y, tm->water_surface(v.x, v.y));
      dBodySetLinearVel(vbodies[i], v.vx, v.vy, 0.0);
      dBodySetAngularVel(vbodies[i], 0, 0, 0);
    }
  }

  dJointID add_contact(const dContactGeom& cg, int mode, double mu, double mu2, const double* fdir, double motion,
                       dBodyID other) {
    dContact c;
    std::memset(&c, 0, sizeof(c));
    c.geom = cg;
    c.surface.mode = mode | dContactApprox1 | dContactSoftERP | dContactSoftCFM;
    c.surface.mu = mu;
    c.surface.mu2 = mu2;
    c.surface.soft_erp = erp;
    c.surface.soft_cfm = cfm;
    if (fdir) {
      c.fdir1[0] = fdir[0];
      c.fdir1[1] = fdir[1];
      c.fdir1[2] = fdir[2];
      c.surface.motion1 = motion;
    }
    dJointID j = dJointCreateContact(world, group, &c);
    dJointAttach(j, body, other);
    return j;
  }
};

OdeDynamics::OdeDynamics(std::shared_ptr<const TerrainModel> terrain, const RobotParams& robot, double physics_dt) {
  if (!terrain) bad_argument("terrain", "must not be null");
  if (!(physics_dt > 0.0)) bad_argument("physics_dt", "must be positive");
  impl_ = std::make_unique<Impl>(std::move(terrain), robot, physics_dt);
}

OdeDynamics::~OdeDynamics() = default;

void OdeDynamics::on_reset(const Pose2D& pose) {
  ode_thread_init();
  Impl& m = *impl_;
  const RobotParams& p = m.p;
  const TerrainModel& tm = *m.tm;
  // Same placement as the planar model: resting on the ground plane under the tracks
  // (four track-end samples), or level afloat if the water there carries the weight.
  const double yaw = detail::wrap_angle(pose.yaw);
  const double c = std::cos(yaw), s = std::sin(yaw);
  const double hl = 0.5 * p.track_contact_length, hb = 0.5 * p.track_gauge;
  const double zf = tm.elevation(pose.x + hl * c, pose.y + hl * s);
  const double zb = tm.elevation(pose.x - hl * c, pose.y - hl * s);
  const double zl = tm.elevation(pose.x - hb * s, pose.y + hb * c);
  const double zr = tm.elevation(pose.x + hb * s, pose.y - hb * c);
  const double a = (zf - zb) / p.track_contact_length, b = (zl - zr) / p.track_gauge;
  const double zc = 0.25 * (zf + zb + zl + zr);
  double sub = 0.0;
  for (int k = 0; k < 9; ++k) {
    const double px = pose.x + c * m.hs.x[k] - s * m.hs.y[k], py = pose.y + s * m.hs.x[k] + c * m.hs.y[k];
    const double h = tm.water_surface(px, py) - (zc + a * m.hs.x[k] + b * m.hs.y[k]);
    sub += std::clamp(h, 0.0, p.hull_height);
  }
  const double B = p.water_density * p.gravity * m.hs.area * sub;
  const double sa = std::sqrt(1.0 + a * a + b * b);
  double roll = 0.0, pitch = 0.0, z;
  if (p.weight() > B) {
    pitch = -std::atan(a);
    roll = std::asin(b / sa);
    z = zc + p.cg_height / sa - 0.0005;  // start at about the static contact deflection
    m.n_prev[0] = m.n_prev[1] = 0.5 * (p.weight() - B) / sa;
  } else {
    z = tm.water_surface(pose.x, pose.y) - p.draft() + p.cg_height;
    m.n_prev[0] = m.n_prev[1] = 0.0;
  }
  const std::uint8_t mat = tm.material(pose.x, pose.y);
  m.fr_prev[0] = m.fr_prev[1] = tm.rolling(mat);
  dMatrix3 R;
  rotation_zyx(roll, pitch, yaw, R);
  dBodySetPosition(m.body, pose.x, pose.y, z);
  dBodySetRotation(m.body, R);
  dBodySetLinearVel(m.body, 0, 0, 0);
  dBodySetAngularVel(m.body, 0, 0, 0);
  dBodySetForce(m.body, 0, 0, 0);
  dBodySetTorque(m.body, 0, 0, 0);
  dJointGroupEmpty(m.group);
  m.nfb = 0;
  s_ = BodyState{};
  s_.x = pose.x;
  s_.y = pose.y;
  s_.z = z;
  s_.roll = roll;
  s_.pitch = pitch;
  s_.yaw = yaw;
}

void OdeDynamics::step(const Actuation& act, const Surroundings& env, double dt, SubstepReport& out) {
  ode_thread_init();
  Impl& m = *impl_;
  const RobotParams& p = m.p;
  const TerrainModel& tm = *m.tm;
  m.sync_vessels(env);

  const dReal* pos = dBodyGetPosition(m.body);
  const dReal* R = dBodyGetRotation(m.body);
  const dReal* lv = dBodyGetLinearVel(m.body);
  const dReal* av = dBodyGetAngularVel(m.body);
  // Body axes in the world (columns of R).
  const double ex[3] = {R[0], R[4], R[8]};
  // Body-frame velocities.
  const double u = R[0] * lv[0] + R[4] * lv[1] + R[8] * lv[2];
  const double v = R[1] * lv[0] + R[5] * lv[1] + R[9] * lv[2];
  const double w = R[2] * lv[0] + R[6] * lv[1] + R[10] * lv[2];
  const double pr = R[0] * av[0] + R[4] * av[1] + R[8] * av[2];
  const double qr = R[1] * av[0] + R[5] * av[1] + R[9] * av[2];
  const double r = R[2] * av[0] + R[6] * av[1] + R[10] * av[2];
  // Current in the body frame.
  const double cxb = R[0] * env.current_x + R[4] * env.current_y;
  const double cyb = R[1] * env.current_x + R[5] * env.current_y;
  const double czb = R[2] * env.current_x + R[6] * env.current_y;

  // ---- contacts ----
  const double gl = act.track.ground_left, gr = act.track.ground_right;
  const double cap_force = p.track_force_max * act.gains.force;
  double cap[2];
  for (int side = 0; side < 2; ++side)
    cap[side] = m.n_prev[side] > 1e-6 ? cap_force / m.n_prev[side] : std::numeric_limits<double>::infinity();
  m.nfb = 0;
  bool ground = false;
  const double depth_c = tm.depth(pos[0], pos[1]);  // wet soil: water at the centre
  dContactGeom cgs[4];
  for (int i = 0; i < 2 * kWheelsPerSide; ++i) {
    const int n = dCollide(m.wheels[i], m.hf, 1, cgs, sizeof(dContactGeom));
    for (int k = 0; k < n && m.nfb < kMaxContacts; ++k) {
      const dContactGeom& cg = cgs[k];
      const std::uint8_t mat = tm.material(cg.pos[0], cg.pos[1]);
      const double mu = tm.friction(mat);
      const int side = static_cast<int>(m.wheel_side[i]);
      // Friction direction 1: the body's forward axis in the contact plane.
      const double* nrm = cg.normal;
      const double dn = ex[0] * nrm[0] + ex[1] * nrm[1] + ex[2] * nrm[2];
      double f[3] = {ex[0] - dn * nrm[0], ex[1] - dn * nrm[1], ex[2] - dn * nrm[2]};
      const double fl = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
      if (fl < 1e-9) continue;
      f[0] /= fl;
      f[1] /= fl;
      f[2] /= fl;
      const double mu1 = std::min(mu * detail::track_traction(tm, act.gains, mat, depth_c), cap[side]);
      dJointID j = m.add_contact(cg, dContactFDir1 | dContactMotion1 | dContactMu2, mu1, mu, f,
                                 side == 0 ? gl : gr, nullptr);
      const int idx = m.nfb++;
      dJointSetFeedback(j, &m.fb[idx]);
      m.fb_side[idx] = side;
      for (int d = 0; d < 3; ++d) {
        m.fb_n[idx][d] = nrm[d];
        m.fb_f[idx][d] = f[d];
      }
      m.fb_fr[idx] = tm.rolling(mat);
      ground = true;
    }
  }
  for (dGeomID b : m.bumpers) {
    const int n = dCollide(b, m.hf, 1, cgs, sizeof(dContactGeom));
    for (int k = 0; k < n; ++k) {
      m.add_contact(cgs[k], 0, tm.friction(tm.material(cgs[k].pos[0], cgs[k].pos[1])), 0.0, nullptr, 0.0, nullptr);
      ground = true;
    }
  }
  bool hit = false;
  // Hull against obstacle boxes: candidate boxes from the cells under the hull's AABB.
  if (tm.has_obstacles() &&
      tm.obstacle_distance(pos[0], pos[1]) <=
          0.5 * std::sqrt(p.hull_length * p.hull_length + p.hull_width * p.hull_width + p.hull_height * p.hull_height) +
              1.4143 * tm.geometry().resolution) {
    dReal aabb[6];
    dGeomGetAABB(m.hull, aabb);
    const GridGeometry& g = tm.geometry();
    const int ix0 = std::max(0, static_cast<int>(std::floor((aabb[0] - g.x0) / g.resolution)));
    const int ix1 = std::min(g.nx - 1, static_cast<int>(std::floor((aabb[1] - g.x0) / g.resolution)));
    const int iy0 = std::max(0, static_cast<int>(std::floor((aabb[2] - g.y0) / g.resolution)));
    const int iy1 = std::min(g.ny - 1, static_cast<int>(std::floor((aabb[3] - g.y0) / g.resolution)));
    int seen[32];
    int nseen = 0;
    for (int iy = iy0; iy <= iy1; ++iy) {
      for (int ix = ix0; ix <= ix1; ++ix) {
        const int id = m.od->box_of_cell[static_cast<size_t>(g.index(iy, ix))];
        if (id < 0) continue;
        bool dup = false;
        for (int q = 0; q < nseen && !dup; ++q) dup = seen[q] == id;
        if (dup) continue;
        if (nseen < 32) seen[nseen++] = id;
        const OdeTerrainData::Box& bx = m.od->boxes[static_cast<size_t>(id)];
        dGeomBoxSetLengths(m.proxy, bx.lx, bx.ly, bx.lz);
        dGeomSetPosition(m.proxy, bx.cx, bx.cy, bx.cz);
        const int n = dCollide(m.hull, m.proxy, 4, cgs, sizeof(dContactGeom));
        for (int k = 0; k < n; ++k) m.add_contact(cgs[k], 0, kObstacleMu, 0.0, nullptr, 0.0, nullptr);
        hit = hit || n > 0;
      }
    }
  }
  for (size_t i = 0; i < m.vgeoms.size(); ++i) {
    const int n = dCollide(m.hull, m.vgeoms[i], 4, cgs, sizeof(dContactGeom));
    for (int k = 0; k < n; ++k) m.add_contact(cgs[k], 0, kObstacleMu, 0.0, nullptr, 0.0, m.vbodies[i]);
    hit = hit || n > 0;
  }

  // ---- buoyancy ----
  double sub = 0.0;
  const double H = p.hull_height, rga = p.water_density * p.gravity * m.hs.area;
  const double zb = -p.cg_height;
  for (int k = 0; k < 9; ++k) {
    const double bx = m.hs.x[k], by = m.hs.y[k];
    const double px = pos[0] + R[0] * bx + R[1] * by + R[2] * zb;
    const double py = pos[1] + R[4] * bx + R[5] * by + R[6] * zb;
    const double pz = pos[2] + R[8] * bx + R[9] * by + R[10] * zb;
    const double h = std::clamp(tm.water_surface(px, py) - pz, 0.0, H);
    if (h <= 0.0) continue;
    sub += h;
    // At the centroid of the submerged column (half way up it along the body's z).
    dBodyAddForceAtPos(m.body, 0, 0, rga * h, px + R[2] * 0.5 * h, py + R[6] * 0.5 * h, pz + R[10] * 0.5 * h);
  }
  const double iota = std::min(1.0, m.hs.area * sub / detail::float_volume(p));

  // ---- hydrodynamics, thrust, rolling resistance (body frame) ----
  const double iz = p.inertia_zz();
  const double Vl = act.track.left, Vr = act.track.right;
  const double ur = u - cxb, vr = v - cyb, wr = w - czb;
  const detail::Hydro h = detail::hydro_forces(p, iota, ur, vr, r, Vl, Vr, act.gains.swim * act.gains.force, iz);
  // Effective inertia m + iota M_A for the hydrodynamic forces; ODE integrates the rigid
  // mass with its own Coriolis terms, so the share (1 - k) of those is taken back.
  const double fx = h.kx * h.X - (1.0 - h.kx) * p.mass * v * r;
  const double fy = h.ky * h.Y + (1.0 - h.ky) * p.mass * u * r;
  const double nz = h.kn * h.N;
  const double fz = -m.zw * iota * wr;
  const double kx = -m.kp * iota * pr, my = -m.mq * iota * qr;
  const double roll_f = m.fr_prev[0] * m.n_prev[0] + m.fr_prev[1] * m.n_prev[1];
  const detail::RollingShares rs =
      detail::rolling_shares(act.track.ground_left, act.track.ground_right, u, r, 0.5 * p.track_gauge);
  dJointSetLMotorParam(m.roll_lin, dParamFMax, roll_f * rs.surge);
  dJointSetAMotorParam(m.roll_yaw, dParamFMax, roll_f * 0.5 * p.track_gauge * rs.yaw);
  dBodyAddRelForce(m.body, fx, fy, fz);
  dBodyAddRelTorque(m.body, kx, my, nz);

  dWorldStep(m.world, dt);

  // ---- contact feedback: normal loads, track forces, power ----
  double nsum[2] = {0, 0}, fsum[2] = {0, 0}, frw[2] = {0, 0};
  for (int i = 0; i < m.nfb; ++i) {
    const dJointFeedback& f = m.fb[i];
    const int side = m.fb_side[i];
    const double fn = f.f1[0] * m.fb_n[i][0] + f.f1[1] * m.fb_n[i][1] + f.f1[2] * m.fb_n[i][2];
    const double ft = f.f1[0] * m.fb_f[i][0] + f.f1[1] * m.fb_f[i][1] + f.f1[2] * m.fb_f[i][2];
    nsum[side] += std::max(0.0, fn);
    fsum[side] += ft;
    frw[side] += std::max(0.0, fn) * m.fb_fr[i];
  }
  for (int side = 0; side < 2; ++side) {
    m.n_prev[side] = nsum[side];
    if (nsum[side] > 1e-9) m.fr_prev[side] = frw[side] / nsum[side];
  }
  dJointGroupEmpty(m.group);
  out.power = std::fabs((fsum[0] + h.Tl) * Vl) + std::fabs((fsum[1] + h.Tr) * Vr);
  out.collision = hit;
  out.ground_contact = ground;
  out.immersion = iota;

  // ---- state ----
  const dReal* P = dBodyGetPosition(m.body);
  const dReal* Q = dBodyGetRotation(m.body);
  const dReal* L = dBodyGetLinearVel(m.body);
  const dReal* A = dBodyGetAngularVel(m.body);
  s_.x = P[0];
  s_.y = P[1];
  s_.z = P[2];
  s_.yaw = std::atan2(Q[4], Q[0]);
  s_.pitch = std::asin(std::clamp(-Q[8], -1.0, 1.0));
  s_.roll = std::atan2(Q[9], Q[10]);
  s_.u = Q[0] * L[0] + Q[4] * L[1] + Q[8] * L[2];
  s_.v = Q[1] * L[0] + Q[5] * L[1] + Q[9] * L[2];
  s_.w = Q[2] * L[0] + Q[6] * L[1] + Q[10] * L[2];
  s_.p = Q[0] * A[0] + Q[4] * A[1] + Q[8] * A[2];
  s_.q = Q[1] * A[0] + Q[5] * A[1] + Q[9] * A[2];
  s_.r = Q[2] * A[0] + Q[6] * A[1] + Q[10] * A[2];
  s_.vx = L[0];
  s_.vy = L[1];
}

double OdeDynamics::ray_height(double x, double y) const {
  ode_thread_init();
  Impl& m = *impl_;
  if (!m.ray) m.ray = dCreateRay(nullptr, 1.0);
  const double top = m.od->zmax + 10.0;
  const double len = top - (m.od->zmin - 10.0);
  dGeomRaySetLength(m.ray, len);
  dGeomRaySet(m.ray, x, y, top, 0, 0, -1);
  dContactGeom cg;
  const int n = dCollide(m.ray, m.hf, 1, &cg, sizeof(dContactGeom));
  return n > 0 ? cg.pos[2] : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace cdhssrl
