#pragma once
// Private to cpp/src: the force laws both dynamics backends share, so that they apply
// the same physics by construction (docs/architecture.md, "Simulator").

#include <cmath>

#include "cdhssrl/dynamics.hpp"

namespace cdhssrl::detail {

/// Hydrodynamic forces in the body frame (Fossen 3-DOF, relative velocity), before the
/// added-mass scaling, and the paddle thrust of each track.
struct Hydro {
  double X = 0, Y = 0, N = 0;  ///< damping + added-mass Coriolis + thrust (N, N m)
  double Tl = 0, Tr = 0;       ///< thrust of the left/right paddles (N)
  double kx = 1, ky = 1, kn = 1;  ///< m / (m + iota M_A) per axis
};

/// iota: immersion; (ur, vr, r): body-frame velocity relative to the water; Vl, Vr: belt
/// speeds; swim_gain: eta_swim x eta_force.
inline Hydro hydro_forces(const RobotParams& p, double iota, double ur, double vr, double r,
                          double Vl, double Vr, double swim_gain, double iz) {
  Hydro h;
  if (iota <= 0.0) return h;
  const double mx = p.added_mass_x * iota, my = p.added_mass_y * iota, mn = p.added_mass_n * iota;
  const double Xd = -(p.damping_x + p.damping_xx * std::fabs(ur)) * ur * iota;
  const double Yd = -(p.damping_y + p.damping_yy * std::fabs(vr)) * vr * iota;
  const double Nd = -(p.damping_n + p.damping_nn * std::fabs(r)) * r * iota;
  // Added-mass Coriolis-centripetal terms -C_A(nu_r) nu_r (Fossen 2011, eq. 6.43,
  // diagonal M_A): X = m_y v r, Y = -m_x u r, N = (m_x - m_y) u v (Munk moment).
  const double Xc = my * vr * r, Yc = -mx * ur * r, Nc = (mx - my) * ur * vr;
  const double half_b = 0.5 * p.track_gauge;
  const double g = swim_gain * iota;
  // Water-relative speed of each track line: u - r y, y = +B/2 on the left.
  h.Tl = g * p.paddle_thrust(Vl, ur - r * half_b);
  h.Tr = g * p.paddle_thrust(Vr, ur + r * half_b);
  h.X = Xd + Xc + h.Tl + h.Tr;
  h.Y = Yd + Yc;
  h.N = Nd + Nc + (h.Tr - h.Tl) * half_b;
  h.kx = p.mass / (p.mass + mx);
  h.ky = p.mass / (p.mass + my);
  h.kn = iz / (iz + mn);
  return h;
}

/// Displaced volume afloat (m^3) as the hull-box column L W draft.
inline double float_volume(const RobotParams& p) { return p.hull_length * p.hull_width * p.draft(); }

/// The mode's multiplier of the track's longitudinal friction coefficient on ground of
/// material `mat` (ModeConfig::traction): firm ground, soil with the fin gain, wet soil
/// (saturated, or under water) with the wet-soil factor. `depth` is the water depth at
/// the robot's centre in both backends (the planar one also takes the material there,
/// ODE the material under each road-wheel contact), so that the two switch between wet
/// and dry ground at the same instant at the waterline.
inline double track_traction(const TerrainModel& tm, const ActuationGains& g, std::uint8_t mat, double depth) {
  const double fg = tm.fin_gain(mat);
  if (!(fg > 1.0)) return g.traction;
  return g.traction_on(fg, tm.saturated(mat) || depth > 0.0);
}

inline double sgn(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }

/// Shares of the tracks' rolling resistance f_r N that act on surge and on yaw.
///
/// Each track's rolling resistance f_r N / 2 opposes that track's motion, so on surge
/// they add as f_r N (s_l + s_r) / 2 and on yaw as f_r N (B / 2) (s_r - s_l) / 2, with s
/// the sign of each track's motion: both tracks forward load surge only, counter-rotating
/// tracks load yaw only, one track still loads each by half. The sign is that of the
/// track's no-slip ground speed command, or of its ground speed when it is commanded to
/// stop; two still tracks hold against both (the resistance then only holds the robot).
struct RollingShares {
  double surge = 1.0;
  double yaw = 1.0;
};
inline RollingShares rolling_shares(double ground_left, double ground_right, double u, double r, double half_b) {
  const double sl = sgn(ground_left != 0.0 ? ground_left : u - r * half_b);
  const double sr = sgn(ground_right != 0.0 ? ground_right : u + r * half_b);
  if (sl == 0.0 && sr == 0.0) return RollingShares{1.0, 1.0};
  return RollingShares{0.5 * std::fabs(sl + sr), 0.5 * std::fabs(sr - sl)};
}

inline double wrap_angle(double a) {
  constexpr double kPi = 3.14159265358979323846;
  if (a > kPi || a <= -kPi) a = std::remainder(a, 2.0 * kPi);
  if (a <= -kPi) a += 2.0 * kPi;
  return a;
}

}  // namespace cdhssrl::detail
