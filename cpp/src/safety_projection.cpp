// The native safety projection: OSQP's embedded solver (generated at build time, see
// cmake/osqp_projection_codegen.py) plus the exact 2-D polish of
// python/cdhssrl/safety/projection.py, step for step, so the two backends agree.
#include "cdhssrl/safety_projection.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include "cdhssrl/safety.hpp"
#include "cdhssrl/simulator.hpp"  // ParallelFor

extern "C" {
#include "cdh_qp_shapes.h"
#include "osqp.h"
}

namespace cdhssrl {

namespace {

constexpr double kInf = 1e30;          // OSQP_INFTY, as projection.py's _INF
constexpr double kPolishTol = 1e-9;    // projection.py's _POLISH_TOL
constexpr double kBoxG[4][2] = {{1.0, 0.0}, {0.0, 1.0}, {-1.0, 0.0}, {0.0, -1.0}};

double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

const cdh_qp_shape* shape_for(int rows) {
  const cdh_qp_shape* best = nullptr;
  for (int i = 0; i < cdh_qp_n_shapes; ++i) {
    const cdh_qp_shape* s = cdh_qp_shapes[i];
    if (s->rows >= rows && (!best || s->rows < best->rows)) best = s;
  }
  return best;
}

// A private copy of a generated workspace: every static object copied into one heap
// block, and every pointer-sized word of the struct objects that points into a template
// object redirected to the copy (function pointers and pointers elsewhere are kept).
struct Clone {
  void* block = nullptr;
  OSQPSolver* solver = nullptr;
};

Clone clone_shape(const cdh_qp_shape& sh) {
  const int n = sh.n_objects;
  std::vector<size_t> off(static_cast<size_t>(n));
  size_t total = 0;
  for (int i = 0; i < n; ++i) {
    total = (total + 15) & ~static_cast<size_t>(15);
    off[static_cast<size_t>(i)] = total;
    total += sh.objects[i].size;
  }
  total = (total + 15) & ~static_cast<size_t>(15);
  void* block = std::aligned_alloc(16, std::max<size_t>(total, 16));
  if (!block) throw std::bad_alloc();
  char* base = static_cast<char*>(block);
  for (int i = 0; i < n; ++i)
    std::memcpy(base + off[static_cast<size_t>(i)], sh.objects[i].addr, sh.objects[i].size);
  auto relocate = [&](std::uintptr_t p, std::uintptr_t& out) {
    for (int j = 0; j < n; ++j) {
      const auto a = reinterpret_cast<std::uintptr_t>(sh.objects[j].addr);
      if (p >= a && p < a + sh.objects[j].size) {
        out = reinterpret_cast<std::uintptr_t>(base + off[static_cast<size_t>(j)]) + (p - a);
        return true;
      }
    }
    return false;
  };
  Clone c;
  c.block = block;
  for (int i = 0; i < n; ++i) {
    if (!sh.objects[i].is_struct) continue;
    char* obj = base + off[static_cast<size_t>(i)];
    const size_t words = sh.objects[i].size / sizeof(void*);
    for (size_t w = 0; w < words; ++w) {
      std::uintptr_t p;
      std::memcpy(&p, obj + w * sizeof(void*), sizeof(p));
      if (p == 0) continue;
      std::uintptr_t q;
      if (relocate(p, q)) std::memcpy(obj + w * sizeof(void*), &q, sizeof(q));
    }
    if (sh.objects[i].addr == static_cast<void*>(sh.solver)) c.solver = reinterpret_cast<OSQPSolver*>(obj);
  }
  if (!c.solver) {
    std::free(block);
    throw std::runtime_error("osqp: the generated workspace has no solver object");
  }
  return c;
}

bool solved(const std::string& st) { return st == "solved" || st == "solved inaccurate"; }

// Line projections and pairwise intersections of rows (g0, g1, h) (_small_candidates).
void small_candidates(double a0, double a1, const double* G, const double* h, const int* S, int k,
                      std::vector<std::array<double, 2>>& out) {
  out.clear();
  for (int t = 0; t < k; ++t) {
    const double g0 = G[2 * S[t]], g1 = G[2 * S[t] + 1], hh = h[S[t]];
    const double nn = g0 * g0 + g1 * g1;
    if (nn > 1e-24) {
      const double tt = (g0 * a0 + g1 * a1 - hh) / nn;
      out.push_back({a0 - tt * g0, a1 - tt * g1});
    }
  }
  for (int i = 0; i < k; ++i) {
    const double g0 = G[2 * S[i]], g1 = G[2 * S[i] + 1], hh = h[S[i]];
    for (int j = i + 1; j < k; ++j) {
      const double f0 = G[2 * S[j]], f1 = G[2 * S[j] + 1], ff = h[S[j]];
      const double det = g0 * f1 - g1 * f0;
      if (std::fabs(det) > 1e-12 * std::sqrt((g0 * g0 + g1 * g1) * (f0 * f0 + f1 * f1)))
        out.push_back({(hh * f1 - ff * g1) / det, (g0 * ff - f0 * hh) / det});
    }
  }
}

double max_viol(const std::array<double, 2>& c, const double* G, const double* h, int K) {
  double v = -std::numeric_limits<double>::infinity();
  for (int r = 0; r < K; ++r) v = std::max(v, G[2 * r] * c[0] + G[2 * r + 1] * c[1] - h[r]);
  return v;
}

double max_abs(const double* h, int K) {
  double m = 0.0;
  for (int r = 0; r < K; ++r) m = std::max(m, std::fabs(h[r]));
  return m;
}

// Nearest feasible candidate of all rows (_enumerate_nearest with Gs = G).
bool enumerate_nearest(const double* a, const double* G, const double* h, int K, std::array<double, 2>& best) {
  std::vector<std::array<double, 2>> C;
  C.reserve(static_cast<size_t>(K + K * (K - 1) / 2));
  std::vector<double> nn(static_cast<size_t>(K));
  for (int r = 0; r < K; ++r) {
    nn[static_cast<size_t>(r)] = G[2 * r] * G[2 * r] + G[2 * r + 1] * G[2 * r + 1];
    if (nn[static_cast<size_t>(r)] > 1e-24) {
      const double t = (G[2 * r] * a[0] + G[2 * r + 1] * a[1] - h[r]) / nn[static_cast<size_t>(r)];
      C.push_back({a[0] - t * G[2 * r], a[1] - t * G[2 * r + 1]});
    }
  }
  for (int i = 0; i < K; ++i)
    for (int j = i + 1; j < K; ++j) {
      const double gi0 = G[2 * i], gi1 = G[2 * i + 1], gj0 = G[2 * j], gj1 = G[2 * j + 1];
      const double det = gi0 * gj1 - gi1 * gj0;
      if (std::fabs(det) > 1e-12 * std::sqrt(nn[static_cast<size_t>(i)] * nn[static_cast<size_t>(j)]))
        C.push_back({(h[i] * gj1 - h[j] * gi1) / det, (gi0 * h[j] - gj0 * h[i]) / det});
    }
  if (C.empty()) return false;
  const double ftol = kPolishTol * (1.0 + max_abs(h, K));
  double bd = std::numeric_limits<double>::infinity();
  bool found = false;
  for (const auto& c : C) {
    if (!(max_viol(c, G, h, K) <= ftol)) continue;
    const double d2 = (c[0] - a[0]) * (c[0] - a[0]) + (c[1] - a[1]) * (c[1] - a[1]);
    if (d2 < bd) {
      bd = d2;
      best = c;
      found = true;
    }
  }
  return found;
}

// Exact optimum of the hard 2-D projection from an approximate one x (_polish).
bool polish(const double* a, const double* G, const double* h, int K, const double* x, double guard, double delta,
            std::array<double, 2>& out) {
  int S[6];
  int ns = 0;
  bool many = false;
  for (int r = 0; r < K; ++r)
    if (G[2 * r] * x[0] + G[2 * r + 1] * x[1] - h[r] >= -delta) {
      if (ns < 6) S[ns++] = r;
      else many = true;
    }
  if (ns > 0 && !many) {
    std::vector<std::array<double, 2>> C;
    small_candidates(a[0], a[1], G, h, S, ns, C);
    if (!C.empty()) {
      const double ftol = kPolishTol * (1.0 + max_abs(h, K));
      double bd = std::numeric_limits<double>::infinity();
      int bi = -1;
      for (size_t i = 0; i < C.size(); ++i) {
        if (max_viol(C[i], G, h, K) > ftol) continue;
        const double d2 = (C[i][0] - a[0]) * (C[i][0] - a[0]) + (C[i][1] - a[1]) * (C[i][1] - a[1]);
        if (d2 < bd) {
          bd = d2;
          bi = static_cast<int>(i);
        }
      }
      const double dx = std::hypot(x[0] - a[0], x[1] - a[1]);
      if (bi >= 0 && std::sqrt(bd) <= dx + guard) {
        out = C[static_cast<size_t>(bi)];
        return true;
      }
    }
  }
  return enumerate_nearest(a, G, h, K, out);
}


// Exact optimum of the soft 2-D QP from OSQP's approximate one x:
//   min |a - a_raw|^2 + lambda sum_i max(0, g_i a - h_i)^2  s.t.  lo <= a <= hi.
// The objective is strictly convex and continuously differentiable, so a point that
// meets the box's KKT conditions with the exact gradient is the optimum. Candidates:
// the rows violated at x (r > delta) penalised, every subset of the nearly tight rows
// (|r| <= delta, at most 4) added, each coordinate near a bound free or fixed at it; the
// first candidate that passes the KKT test is returned (projection.py _polish_soft).
bool polish_soft(const double* a_raw, const double* G, const double* h, int k, const double* lo, const double* hi,
                 double lam, const double* x, double delta, std::array<double, 2>& out) {
  int V[64], T[4];
  int nv = 0, nt = 0;
  for (int r = 0; r < k; ++r) {
    const double rr = G[2 * r] * x[0] + G[2 * r + 1] * x[1] - h[r];
    if (rr > delta) {
      if (nv == 64) return false;
      V[nv++] = r;
    } else if (rr >= -delta) {
      if (nt == 4) return false;
      T[nt++] = r;
    }
  }
  // Box options per coordinate: 0 free, 1 at lo, 2 at hi (only those near x).
  int opts[2][3], nopt[2];
  for (int j = 0; j < 2; ++j) {
    nopt[j] = 0;
    opts[j][nopt[j]++] = 0;
    if (x[j] <= lo[j] + delta) opts[j][nopt[j]++] = 1;
    if (x[j] >= hi[j] - delta) opts[j][nopt[j]++] = 2;
  }
  for (int mask = 0; mask < (1 << nt); ++mask) {
    // H = I + lam sum g g^T, rhs = a_raw + lam sum h g over the penalised rows.
    double H00 = 1.0, H01 = 0.0, H11 = 1.0, r0 = a_raw[0], r1 = a_raw[1];
    auto add = [&](int r) {
      const double g0 = G[2 * r], g1 = G[2 * r + 1];
      H00 += lam * g0 * g0;
      H01 += lam * g0 * g1;
      H11 += lam * g1 * g1;
      r0 += lam * h[r] * g0;
      r1 += lam * h[r] * g1;
    };
    for (int t = 0; t < nv; ++t) add(V[t]);
    for (int t = 0; t < nt; ++t)
      if (mask & (1 << t)) add(T[t]);
    for (int o0 = 0; o0 < nopt[0]; ++o0)
      for (int o1 = 0; o1 < nopt[1]; ++o1) {
        const int f0 = opts[0][o0], f1 = opts[1][o1];
        double c0, c1;
        if (f0 && f1) {
          c0 = f0 == 1 ? lo[0] : hi[0];
          c1 = f1 == 1 ? lo[1] : hi[1];
        } else if (f0) {
          c0 = f0 == 1 ? lo[0] : hi[0];
          c1 = (r1 - H01 * c0) / H11;
        } else if (f1) {
          c1 = f1 == 1 ? lo[1] : hi[1];
          c0 = (r0 - H01 * c1) / H00;
        } else {
          const double det = H00 * H11 - H01 * H01;
          c0 = (H11 * r0 - H01 * r1) / det;
          c1 = (H00 * r1 - H01 * r0) / det;
        }
        if (!std::isfinite(c0) || !std::isfinite(c1)) continue;
        if (c0 < lo[0] - 1e-12 || c0 > hi[0] + 1e-12 || c1 < lo[1] - 1e-12 || c1 > hi[1] + 1e-12) continue;
        c0 = clampd(c0, lo[0], hi[0]);
        c1 = clampd(c1, lo[1], hi[1]);
        // Exact half-gradient at the candidate and its scale.
        double d0 = c0 - a_raw[0], d1 = c1 - a_raw[1];
        double sc = 1.0 + std::fabs(d0) + std::fabs(d1);
        for (int r = 0; r < k; ++r) {
          const double rr = G[2 * r] * c0 + G[2 * r + 1] * c1 - h[r];
          if (rr > 0.0) {
            d0 += lam * rr * G[2 * r];
            d1 += lam * rr * G[2 * r + 1];
            sc += lam * rr * (std::fabs(G[2 * r]) + std::fabs(G[2 * r + 1]));
          }
        }
        const double tol = 1e-9 * sc;
        auto kkt = [&](int f, double d) { return f == 0 ? std::fabs(d) <= tol : (f == 1 ? d >= -tol : d <= tol); };
        if (kkt(f0, d0) && kkt(f1, d1)) {
          out = {c0, c1};
          return true;
        }
      }
  }
  return false;
}

// Exact optimum of the mixed 2-D QP over the K rows (G, h, w), the box faces included:
//   min |a - a_raw|^2 + sum_{w_r > 0} w_r max(0, g_r a - h_r)^2  s.t.  g_r a <= h_r (w_r == 0).
// The objective is strictly convex and continuously differentiable, so a point that is
// feasible for the hard rows and meets the KKT conditions with the exact gradient and
// non-negative multipliers of at most two active hard rows is the optimum. Candidates:
// the soft rows penalised (those violated at x, r > delta, plus every subset of the nearly
// tight ones, |r| <= delta, at most 4), the hard rows active (none, one or two of those
// with r >= -delta at x, at most 6). x null: every subset of the soft rows (at most 10)
// and every hard row and pair (exhaustive). The first candidate that passes the KKT test
// is returned (projection.py _polish_mixed, step for step).
bool polish_mixed(const double* a_raw, const double* G, const double* h, const double* w, int K, const double* x,
                  double delta, std::array<double, 2>& out) {
  std::vector<int> V, T, Hs;
  for (int r = 0; r < K; ++r) {
    const double rr = x ? G[2 * r] * x[0] + G[2 * r + 1] * x[1] - h[r] : 0.0;
    if (w[r] > 0.0) {
      if (x && rr > delta) V.push_back(r);
      else if (!x || rr >= -delta) T.push_back(r);
    } else if (!x || rr >= -delta) {
      Hs.push_back(r);
    }
  }
  if (x && (T.size() > 4 || Hs.size() > 6)) return false;
  if (!x && T.size() > 10) return false;
  const double ftol = kPolishTol * (1.0 + max_abs(h, K));
  const int nh = static_cast<int>(Hs.size());
  // Active sets of the hard rows (indices into Hs): none, each one, each pair.
  std::vector<std::pair<int, int>> act;
  act.reserve(static_cast<size_t>(1 + nh + nh * (nh - 1) / 2));
  act.emplace_back(-1, -1);
  for (int i = 0; i < nh; ++i) act.emplace_back(i, -1);
  for (int i = 0; i < nh; ++i)
    for (int j = i + 1; j < nh; ++j) act.emplace_back(i, j);
  for (int mask = 0; mask < (1 << T.size()); ++mask) {
    double H00 = 1.0, H01 = 0.0, H11 = 1.0, r0 = a_raw[0], r1 = a_raw[1];
    auto add = [&](int r) {
      const double g0 = G[2 * r], g1 = G[2 * r + 1], ww = w[r];
      H00 += ww * g0 * g0;
      H01 += ww * g0 * g1;
      H11 += ww * g1 * g1;
      r0 += ww * h[r] * g0;
      r1 += ww * h[r] * g1;
    };
    for (int r : V) add(r);
    for (size_t t = 0; t < T.size(); ++t)
      if (mask & (1 << t)) add(T[t]);
    const double det = H00 * H11 - H01 * H01;
    for (size_t t = 0; t < act.size(); ++t) {
        const int i = act[t].first, jj = act[t].second;
        double c0, c1;
        if (i < 0) {
          c0 = (H11 * r0 - H01 * r1) / det;
          c1 = (H00 * r1 - H01 * r0) / det;
        } else if (jj < 0) {
          const int a = Hs[static_cast<size_t>(i)];
          const double g0 = G[2 * a], g1 = G[2 * a + 1];
          // H^{-1} r and H^{-1} g.
          const double y0 = (H11 * r0 - H01 * r1) / det, y1 = (H00 * r1 - H01 * r0) / det;
          const double z0 = (H11 * g0 - H01 * g1) / det, z1 = (H00 * g1 - H01 * g0) / det;
          const double gz = g0 * z0 + g1 * z1;
          if (!(gz > 1e-24)) continue;
          const double mu = (g0 * y0 + g1 * y1 - h[a]) / gz;
          c0 = y0 - mu * z0;
          c1 = y1 - mu * z1;
        } else {
          const int a = Hs[static_cast<size_t>(i)], bb = Hs[static_cast<size_t>(jj)];
          const double g0 = G[2 * a], g1 = G[2 * a + 1], f0 = G[2 * bb], f1 = G[2 * bb + 1];
          const double dd = g0 * f1 - g1 * f0;
          if (!(std::fabs(dd) > 1e-12 * std::sqrt((g0 * g0 + g1 * g1) * (f0 * f0 + f1 * f1)))) continue;
          c0 = (h[a] * f1 - h[bb] * g1) / dd;
          c1 = (g0 * h[bb] - f0 * h[a]) / dd;
        }
        if (!std::isfinite(c0) || !std::isfinite(c1)) continue;
        // Hard rows feasible; exact half-gradient of the objective and its scale.
        double d0 = c0 - a_raw[0], d1 = c1 - a_raw[1];
        double sc = 1.0 + std::fabs(d0) + std::fabs(d1);
        bool feas = true;
        for (int r = 0; r < K && feas; ++r) {
          const double rr = G[2 * r] * c0 + G[2 * r + 1] * c1 - h[r];
          if (w[r] > 0.0) {
            if (rr > 0.0) {
              const double gn = std::fabs(G[2 * r]) + std::fabs(G[2 * r + 1]);
              d0 += w[r] * rr * G[2 * r];
              d1 += w[r] * rr * G[2 * r + 1];
              // + the rounding of w r: c is solved through I + w g g^T (condition ~ w)
              sc += w[r] * rr * gn + 1e-6 * w[r] * w[r] * gn * gn * (1.0 + std::fabs(c0) + std::fabs(c1) + std::fabs(h[r]));
            }
          } else if (rr > ftol) {
            feas = false;
          }
        }
        if (!feas) continue;
        const double tol = 1e-9 * sc;
        bool ok;
        if (i < 0) {
          ok = std::fabs(d0) <= tol && std::fabs(d1) <= tol;
        } else if (jj < 0) {
          const int a = Hs[static_cast<size_t>(i)];
          const double g0 = G[2 * a], g1 = G[2 * a + 1];
          const double mu = -(d0 * g0 + d1 * g1) / (g0 * g0 + g1 * g1);
          ok = mu >= -tol && std::fabs(d0 + mu * g0) <= tol && std::fabs(d1 + mu * g1) <= tol;
        } else {
          const int a = Hs[static_cast<size_t>(i)], bb = Hs[static_cast<size_t>(jj)];
          const double g0 = G[2 * a], g1 = G[2 * a + 1], f0 = G[2 * bb], f1 = G[2 * bb + 1];
          const double dd = g0 * f1 - g1 * f0;
          // [g f] mu = -d
          const double mu0 = (-d0 * f1 + d1 * f0) / dd, mu1 = (-g0 * d1 + g1 * d0) / dd;
          ok = mu0 >= -tol && mu1 >= -tol;
        }
        if (ok) {
          out = {c0, c1};
          return true;
        }
      }
  }
  return false;
}

}  // namespace

void ProjectorSettings::validate() const {
  if (max_rows < 0) throw std::invalid_argument("max_rows: expected a non-negative int");
  if (!std::isfinite(lambda_safe) || !(lambda_safe > 0.0))
    throw std::invalid_argument("lambda_safe: expected a positive finite number, got " + std::to_string(lambda_safe));
  for (int i = 0; i < 2; ++i) {
    if (!std::isfinite(lo[i]) || !std::isfinite(hi[i])) throw std::invalid_argument("lo/hi: must be finite");
    if (lo[i] > hi[i]) throw std::invalid_argument("lo: must be <= hi componentwise");
    if (!std::isfinite(fallback[i])) throw std::invalid_argument("fallback: must be finite");
  }
  if (!std::isfinite(eps) || !(eps > 0.0)) throw std::invalid_argument("eps: expected a positive number");
  if (max_iter < 1) throw std::invalid_argument("max_iter: expected >= 1");
  if (check_termination < 1) throw std::invalid_argument("check_termination: expected >= 1");
  if (!std::isfinite(rho) || !(rho > 0.0)) throw std::invalid_argument("rho: expected a positive number");
  if (!std::isfinite(tol) || tol < 0.0) throw std::invalid_argument("tol: expected a non-negative number");
  if (!std::isfinite(active_tol) || active_tol < 0.0)
    throw std::invalid_argument("active_tol: expected a non-negative number");
}

struct OsqpProjector::Impl {
  Clone ws;
  std::vector<double> q, l, u, Ax, Px, x0, y0;
  std::array<double, 4> box_key{};
  bool need_reset = false;
  ~Impl() { std::free(ws.block); }
};

int OsqpProjector::max_capacity() {
  int m = 0;
  for (int i = 0; i < cdh_qp_n_shapes; ++i) m = std::max(m, cdh_qp_shapes[i]->rows);
  return m;
}

std::vector<int> OsqpProjector::capacities() {
  std::vector<int> v;
  for (int i = 0; i < cdh_qp_n_shapes; ++i) v.push_back(cdh_qp_shapes[i]->rows);
  std::sort(v.begin(), v.end());
  return v;
}

const char* OsqpProjector::osqp_version() { return cdh_qp_osqp_version; }

OsqpProjector::OsqpProjector(const ProjectorSettings& settings) : s_(settings), impl_(std::make_unique<Impl>()) {
  s_.validate();
  const cdh_qp_shape* sh = shape_for(std::max(s_.max_rows, 1));
  if (!sh)
    throw std::invalid_argument("max_rows: " + std::to_string(s_.max_rows) +
                                " exceeds the largest native row capacity " + std::to_string(max_capacity()) +
                                " (CDHSSRL_OSQP_SHAPES at build time; or use backend='python')");
  cap_ = sh->rows;
  impl_->ws = clone_shape(*sh);
  const int M = cap_, n = 2 + M, m = 2 * M + 2;
  Impl& I = *impl_;
  I.q.assign(static_cast<size_t>(n), 0.0);
  I.l.assign(static_cast<size_t>(m), 0.0);
  I.u.assign(static_cast<size_t>(m), 0.0);
  for (int i = 0; i < M; ++i) {
    I.l[static_cast<size_t>(i)] = -kInf;
    I.u[static_cast<size_t>(i)] = kInf;
  }
  I.l[static_cast<size_t>(M)] = s_.lo[0];
  I.l[static_cast<size_t>(M + 1)] = s_.lo[1];
  I.u[static_cast<size_t>(M)] = s_.hi[0];
  I.u[static_cast<size_t>(M + 1)] = s_.hi[1];
  // A's values in CSC order (the fixed pattern of projection.py): column 0 rows 0..M-1
  // and box row M, column 1 rows 0..M-1 and box row M+1, then (-1, +1) per slack.
  I.Ax.assign(static_cast<size_t>(2 * M + 2 + 2 * M), 0.0);
  I.Ax[static_cast<size_t>(M)] = 1.0;
  I.Ax[static_cast<size_t>(2 * M + 1)] = 1.0;
  for (int i = 0; i < M; ++i) {
    I.Ax[static_cast<size_t>(2 * M + 2 + 2 * i)] = -1.0;
    I.Ax[static_cast<size_t>(2 * M + 3 + 2 * i)] = 1.0;
  }
  I.x0.assign(static_cast<size_t>(n), 0.0);
  I.y0.assign(static_cast<size_t>(m), 0.0);
  I.Px.assign(static_cast<size_t>(n), s_.lambda_safe);
  I.Px[0] = I.Px[1] = 1.0;
  OSQPSolver* S = I.ws.solver;
  OSQPSettings st = *S->settings;
  st.eps_abs = s_.eps;
  st.eps_rel = s_.eps;
  st.max_iter = s_.max_iter;
  st.check_termination = s_.check_termination;
  st.warm_starting = 1;
  st.verbose = 0;
  st.polishing = 0;
  if (osqp_update_settings(S, &st) != 0) throw std::runtime_error("osqp: update_settings failed");
  // osqp_update_settings leaves adaptive_rho alone; the workspace is a private copy.
  if (!s_.adaptive_rho) S->settings->adaptive_rho = 0;
  if (s_.rho != S->settings->rho && osqp_update_rho(S, s_.rho) != 0) throw std::runtime_error("osqp: update_rho failed");
  // The template was generated for the box [-1, 1]^2 and lambda_safe = 1.
  if (s_.lo[0] != -1.0 || s_.lo[1] != -1.0 || s_.hi[0] != 1.0 || s_.hi[1] != 1.0)
    if (osqp_update_data_vec(S, nullptr, I.l.data(), I.u.data()) != 0)
      throw std::runtime_error("osqp: update of the box failed");
  I.box_key = {s_.lo[0], s_.lo[1], s_.hi[0], s_.hi[1]};
  if (s_.lambda_safe != 1.0) {
    std::vector<double> Px(static_cast<size_t>(n), s_.lambda_safe);
    Px[0] = Px[1] = 1.0;
    if (osqp_update_data_mat(S, Px.data(), nullptr, n, nullptr, nullptr, 0) != 0)
      throw std::runtime_error("osqp: update of lambda_safe failed");
  }
  G_.reserve(static_cast<size_t>(2 * (M + 4)));
  h_.reserve(static_cast<size_t>(M + 4));
  w_.reserve(static_cast<size_t>(M + 4));
}

OsqpProjector::~OsqpProjector() = default;

void OsqpProjector::set_lambda_safe(double lam) {
  if (!std::isfinite(lam) || !(lam > 0.0))
    throw std::invalid_argument("lambda_safe: expected a positive finite number, got " + std::to_string(lam));
  if (lam == s_.lambda_safe) return;
  s_.lambda_safe = lam;
  const int n = 2 + cap_;
  std::vector<double>& Px = impl_->Px;
  std::fill(Px.begin(), Px.end(), lam);
  Px[0] = Px[1] = 1.0;
  if (osqp_update_data_mat(impl_->ws.solver, Px.data(), nullptr, n, nullptr, nullptr, 0) != 0)
    throw std::runtime_error("osqp: update of lambda_safe failed");
}

ProjectionResult OsqpProjector::project(const double* a_raw, const ConstraintSet& rows) {
  const bool soft = rows.soft.size() == static_cast<size_t>(rows.size()) && rows.has_soft();
  return project(a_raw, rows.A.data(), rows.b.data(), rows.size(), nullptr, rows.lo.data(), rows.hi.data(),
                 soft ? rows.soft.data() : nullptr);
}

ProjectionResult OsqpProjector::project(const double* a_raw, const double* A, const double* b, int m,
                                        const std::uint8_t* used, const double* lo_in, const double* hi_in,
                                        const double* soft) {
  if (!std::isfinite(a_raw[0]) || !std::isfinite(a_raw[1]))
    throw std::invalid_argument("a_raw: must be finite (a policy bug?)");
  if (m < 0 || m > s_.max_rows)
    throw std::invalid_argument("A: " + std::to_string(m) + " rows exceed max_rows=" + std::to_string(s_.max_rows));
  double lo[2] = {s_.lo[0], s_.lo[1]}, hi[2] = {s_.hi[0], s_.hi[1]};
  if (lo_in) { lo[0] = lo_in[0]; lo[1] = lo_in[1]; }
  if (hi_in) { hi[0] = hi_in[0]; hi[1] = hi_in[1]; }
  for (int i = 0; i < 2; ++i) {
    if (!std::isfinite(lo[i]) || !std::isfinite(hi[i])) throw std::invalid_argument("lo/hi: must be finite");
    if (lo[i] > hi[i]) throw std::invalid_argument("lo: must be <= hi componentwise");
  }
  G_.clear();
  h_.clear();
  w_.clear();
  bool finite = true;
  bool any_soft = false;
  double rmax = -std::numeric_limits<double>::infinity();
  for (int r = 0; r < m; ++r) {
    if (used && !used[r]) continue;
    const double g0 = A[2 * r], g1 = A[2 * r + 1], hh = b[r];
    if (!std::isfinite(g0) || !std::isfinite(g1) || !std::isfinite(hh)) finite = false;
    G_.push_back(g0);
    G_.push_back(g1);
    h_.push_back(hh);
    const double ww = soft ? soft[r] : 0.0;
    if (!std::isfinite(ww) || ww < 0.0) finite = false;
    any_soft = any_soft || ww > 0.0;
    w_.push_back(ww);
    rmax = std::max(rmax, g0 * a_raw[0] + g1 * a_raw[1] - hh);
  }
  ProjectionResult res;
  if (!finite) {
    res.a = {clampd(s_.fallback[0], lo[0], hi[0]), clampd(s_.fallback[1], lo[1], hi[1])};
    res.status = ProjectionStatus::Fallback;
    res.reason = "invalid_constraints";
    return res;
  }
  if (rmax <= s_.tol && lo[0] <= a_raw[0] && a_raw[0] <= hi[0] && lo[1] <= a_raw[1] && a_raw[1] <= hi[1]) {
    res.a = {a_raw[0], a_raw[1]};
    res.status = ProjectionStatus::Feasible;
    return res;
  }
  const auto t0 = std::chrono::steady_clock::now();
  res = solve(a_raw, G_.data(), h_.data(), static_cast<int>(h_.size()), lo, hi, any_soft ? w_.data() : nullptr);
  res.solve_time_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

ProjectionResult OsqpProjector::solve(const double* a_raw, const double* G, const double* h, int k, const double* lo,
                                      const double* hi, const double* w) {
  Impl& I = *impl_;
  OSQPSolver* S = I.ws.solver;
  const int M = cap_;
  ProjectionResult res;
  auto fallback = [&](std::string why) {
    I.need_reset = true;
    res.a = {clampd(s_.fallback[0], lo[0], hi[0]), clampd(s_.fallback[1], lo[1], hi[1])};
    res.status = ProjectionStatus::Fallback;
    res.reason = std::move(why);
    return res;
  };
  const double* l_new = nullptr;
  const std::array<double, 4> key{lo[0], lo[1], hi[0], hi[1]};
  if (key != I.box_key) {
    I.l[static_cast<size_t>(M)] = lo[0];
    I.l[static_cast<size_t>(M + 1)] = lo[1];
    I.u[static_cast<size_t>(M)] = hi[0];
    I.u[static_cast<size_t>(M + 1)] = hi[1];
    l_new = I.l.data();
    I.box_key = key;
  }
  for (int i = 0; i < M; ++i) {
    const bool row = i < k;
    I.Ax[static_cast<size_t>(i)] = row ? G[2 * i] : 0.0;
    I.Ax[static_cast<size_t>(M + 1 + i)] = row ? G[2 * i + 1] : 0.0;
    I.u[static_cast<size_t>(i)] = row ? h[i] : kInf;
    // hard: slack fixed at 0; soft: slack free with its own penalty in P
    const bool sft = w && row && w[i] > 0.0;
    I.u[static_cast<size_t>(M + 2 + i)] = sft ? kInf : 0.0;
  }
  // P = diag(1, 1, p_1 .. p_M): a soft row's penalty, lambda_safe for the others.
  bool p_new = false;
  for (int i = 0; i < M; ++i) {
    const double pv = (w && i < k && w[i] > 0.0) ? w[i] : s_.lambda_safe;
    if (I.Px[static_cast<size_t>(2 + i)] != pv) {
      I.Px[static_cast<size_t>(2 + i)] = pv;
      p_new = true;
    }
  }
  I.q[0] = -a_raw[0];
  I.q[1] = -a_raw[1];
  // The rows with the box (G a <= (h, hi, -lo)) for the polish.
  const int K = k + 4;
  std::vector<double> Gb(static_cast<size_t>(2 * K)), hb(static_cast<size_t>(K));
  std::copy(G, G + 2 * k, Gb.begin());
  std::copy(h, h + k, hb.begin());
  for (int j = 0; j < 4; ++j) {
    Gb[static_cast<size_t>(2 * (k + j))] = kBoxG[j][0];
    Gb[static_cast<size_t>(2 * (k + j) + 1)] = kBoxG[j][1];
  }
  hb[static_cast<size_t>(k)] = hi[0];
  hb[static_cast<size_t>(k + 1)] = hi[1];
  hb[static_cast<size_t>(k + 2)] = -lo[0];
  hb[static_cast<size_t>(k + 3)] = -lo[1];
  // Penalties of the rows with the box (0: hard) for the mixed polish.
  std::vector<double> wb;
  if (w) {
    wb.assign(static_cast<size_t>(K), 0.0);
    std::copy(w, w + k, wb.begin());
  }

  if (s_.exact_hard && w) {
    std::array<double, 2> c;
    if (polish_mixed(a_raw, Gb.data(), hb.data(), wb.data(), K, nullptr, 0.0, c)) {
      res.a = {clampd(c[0], lo[0], hi[0]), clampd(c[1], lo[1], hi[1])};
      res.status = ProjectionStatus::Projected;
      return res;
    }
  } else if (s_.exact_hard) {
    std::array<double, 2> c;
    if (enumerate_nearest(a_raw, Gb.data(), hb.data(), K, c)) {
      res.a = {clampd(c[0], lo[0], hi[0]), clampd(c[1], lo[1], hi[1])};
      res.status = ProjectionStatus::Projected;
      return res;
    }
    // Contradictory rows: the soft QP below, after the data update.
  }
  int rc = osqp_update_data_vec(S, I.q.data(), l_new, I.u.data());
  if (rc == 0)
    rc = osqp_update_data_mat(S, p_new ? I.Px.data() : nullptr, nullptr, p_new ? static_cast<OSQPInt>(I.Px.size()) : 0,
                              I.Ax.data(), nullptr, static_cast<OSQPInt>(I.Ax.size()));
  if (rc != 0) return fallback("solver_error: osqp update returned " + std::to_string(rc));
  std::string status;
  if (s_.exact_hard) {
    status = "primal infeasible";
    goto soft;
  }
  if (I.need_reset) {
    std::fill(I.x0.begin(), I.x0.end(), 0.0);
    I.x0[0] = clampd(a_raw[0], lo[0], hi[0]);
    I.x0[1] = clampd(a_raw[1], lo[1], hi[1]);
    osqp_warm_start(S, I.x0.data(), I.y0.data());
    I.need_reset = false;
  }
  osqp_solve(S);
  status = S->info->status;
  res.iterations += static_cast<int>(S->info->iter);
  if (solved(status)) {
    const double* x = S->solution->x;
    std::array<double, 2> a{clampd(x[0], lo[0], hi[0]), clampd(x[1], lo[1], hi[1])};
    std::array<double, 2> c;
    const bool ok = w ? (polish_mixed(a_raw, Gb.data(), hb.data(), wb.data(), K, a.data(),
                                      std::max(1e-3, 100.0 * s_.eps), c) ||
                         polish_mixed(a_raw, Gb.data(), hb.data(), wb.data(), K, nullptr, 0.0, c))
                      : polish(a_raw, Gb.data(), hb.data(), K, a.data(), 100.0 * s_.eps + 1e-9,
                               std::max(1e-3, 100.0 * s_.eps), c);
    if (ok) {
      res.a = {clampd(c[0], lo[0], hi[0]), clampd(c[1], lo[1], hi[1])};
      res.status = ProjectionStatus::Projected;
      return res;
    }
    double viol = 0.0;  // over the hard rows
    for (int r = 0; r < k; ++r)
      if (!(w && w[r] > 0.0)) viol = std::max(viol, G[2 * r] * a[0] + G[2 * r + 1] * a[1] - h[r]);
    // No exact candidate: without soft rows the enumeration was exhaustive, so the hard
    // rows contradict each other (to 1e-9) whatever OSQP's verdict at its tolerance: the
    // relaxed QP. With soft rows (the mixed polish may miss on extreme penalties) an
    // iterate that meets the hard rows to 10 eps is kept.
    if (w && (status == "solved" || viol <= 10.0 * s_.eps)) {
      res.a = a;
      res.status = ProjectionStatus::Projected;
      return res;
    }
    status = "primal infeasible";
  }
  if (status != "primal infeasible" && status != "primal infeasible inaccurate") {
    I.need_reset = true;
    std::array<double, 2> c;
    if (w ? polish_mixed(a_raw, Gb.data(), hb.data(), wb.data(), K, nullptr, 0.0, c)
          : enumerate_nearest(a_raw, Gb.data(), hb.data(), K, c)) {
      res.a = {clampd(c[0], lo[0], hi[0]), clampd(c[1], lo[1], hi[1])};
      res.status = ProjectionStatus::Projected;
      res.reason = "enumerated after: " + status;
      return res;
    }
  }
soft:
  // Soft QP: the same problem with the slack upper bounds +inf.
  for (int i = 0; i < M; ++i) I.u[static_cast<size_t>(M + 2 + i)] = kInf;
  rc = osqp_update_data_vec(S, nullptr, nullptr, I.u.data());
  if (rc != 0) return fallback("solver_error: osqp update returned " + std::to_string(rc));
  std::fill(I.x0.begin(), I.x0.end(), 0.0);
  const double a0 = clampd(a_raw[0], lo[0], hi[0]), a1 = clampd(a_raw[1], lo[1], hi[1]);
  I.x0[0] = a0;
  I.x0[1] = a1;
  for (int r = 0; r < k; ++r) I.x0[static_cast<size_t>(2 + r)] = std::max(G[2 * r] * a0 + G[2 * r + 1] * a1 - h[r], 0.0);
  osqp_warm_start(S, I.x0.data(), I.y0.data());
  osqp_solve(S);
  status = S->info->status;
  res.iterations += static_cast<int>(S->info->iter);
  const double* x = S->solution->x;
  if (solved(status) && std::isfinite(x[0]) && std::isfinite(x[1])) {
    res.a = {clampd(x[0], lo[0], hi[0]), clampd(x[1], lo[1], hi[1])};
    std::array<double, 2> c;
    if (w) {
      // Every row penalised: the soft rows by their own weight, the others by lambda_safe.
      for (int r = 0; r < k; ++r) wb[static_cast<size_t>(r)] = w[r] > 0.0 ? w[r] : s_.lambda_safe;
      if (polish_mixed(a_raw, Gb.data(), hb.data(), wb.data(), K, res.a.data(), std::max(1e-3, 100.0 * s_.eps), c))
        res.a = {clampd(c[0], lo[0], hi[0]), clampd(c[1], lo[1], hi[1])};
    } else if (polish_soft(a_raw, G, h, k, lo, hi, s_.lambda_safe, res.a.data(), std::max(1e-3, 100.0 * s_.eps), c)) {
      res.a = c;
    }
    res.status = ProjectionStatus::Relaxed;
    return res;
  }
  const int it = res.iterations;
  fallback("solver: " + status + " (soft QP)");
  res.iterations = it;
  return res;
}

BatchOsqpProjector::BatchOsqpProjector(int n, const ProjectorSettings& settings, int threads) {
  if (n < 1) throw std::invalid_argument("n: expected a positive int");
  if (threads < 1) throw std::invalid_argument("threads: expected >= 1");
  members_.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) members_.push_back(std::make_unique<OsqpProjector>(settings));
  pool_ = std::make_unique<ParallelFor>(std::min(threads, n));
}

BatchOsqpProjector::~BatchOsqpProjector() = default;

void BatchOsqpProjector::set_lambda_safe(double lam) {
  for (auto& p : members_) p->set_lambda_safe(lam);
}

void BatchOsqpProjector::project(const double* a_raw, const double* A, const double* b, int M,
                                 const std::uint8_t* used, const double* lo, const double* hi, double* out,
                                 std::uint8_t* status, std::int64_t* iterations, double* solve_time_us,
                                 std::vector<std::string>& reasons, const double* soft) {
  const int n = size();
  reasons.assign(static_cast<size_t>(n), std::string());
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(a_raw[2 * i]) || !std::isfinite(a_raw[2 * i + 1]))
      throw std::invalid_argument("a_raw: non-finite action at member " + std::to_string(i) + " (a policy bug?)");
  pool_->run(n, [&](int i0, int i1) {
    for (int i = i0; i < i1; ++i) {
      const ProjectionResult r = members_[static_cast<size_t>(i)]->project(
          a_raw + 2 * i, A + static_cast<size_t>(i) * M * 2, b + static_cast<size_t>(i) * M, M,
          used ? used + static_cast<size_t>(i) * M : nullptr, lo, hi,
          soft ? soft + static_cast<size_t>(i) * M : nullptr);
      out[2 * i] = r.a[0];
      out[2 * i + 1] = r.a[1];
      status[i] = static_cast<std::uint8_t>(r.status);
      iterations[i] = r.iterations;
      solve_time_us[i] = r.solve_time_us;
      if (!r.reason.empty()) reasons[static_cast<size_t>(i)] = r.reason;
    }
  });
}

void BatchOsqpProjector::build_and_project(const SafetyConstraints* const* cons, const EnvCore* const* envs,
                                           const double* a_raw, int M, double* A, double* b, std::uint8_t* kind,
                                           int* count, double* out, std::uint8_t* status, std::int64_t* iterations,
                                           double* solve_time_us, std::vector<std::string>& reasons, double* soft) {
  const int n = size();
  reasons.assign(static_cast<size_t>(n), std::string());
  for (int i = 0; i < n; ++i) {
    if (!cons[i] || !envs[i]) throw std::invalid_argument("constraints, envs: None entries");
    if (!std::isfinite(a_raw[2 * i]) || !std::isfinite(a_raw[2 * i + 1]))
      throw std::invalid_argument("a_raw: non-finite action at member " + std::to_string(i) + " (a policy bug?)");
  }
  std::vector<int> overflow(static_cast<size_t>(n), 0);
  pool_->run(n, [&](int i0, int i1) {
    ConstraintSet cs;
    for (int i = i0; i < i1; ++i) {
      OsqpProjector& p = *members_[static_cast<size_t>(i)];
      ProjectionResult r;
      bool ok = true;
      try {
        cons[i]->build(*envs[i], cs);
      } catch (const std::invalid_argument& e) {
        if (std::strncmp(e.what(), "state:", 6) != 0) throw;
        ok = false;
      }
      if (!ok) {
        count[i] = 0;
        r.a = {clampd(p.settings().fallback[0], p.settings().lo[0], p.settings().hi[0]),
               clampd(p.settings().fallback[1], p.settings().lo[1], p.settings().hi[1])};
        r.status = ProjectionStatus::Fallback;
        r.reason = "invalid_state";
      } else {
        const int m = cs.size();
        if (m > M || m > p.settings().max_rows) {
          overflow[static_cast<size_t>(i)] = m;
          count[i] = 0;
          continue;
        }
        std::copy(cs.A.begin(), cs.A.end(), A + static_cast<size_t>(i) * M * 2);
        std::copy(cs.b.begin(), cs.b.end(), b + static_cast<size_t>(i) * M);
        std::copy(cs.kind.begin(), cs.kind.end(), kind + static_cast<size_t>(i) * M);
        if (soft) std::copy(cs.soft.begin(), cs.soft.end(), soft + static_cast<size_t>(i) * M);
        count[i] = m;
        r = p.project(a_raw + 2 * i, cs);
      }
      out[2 * i] = r.a[0];
      out[2 * i + 1] = r.a[1];
      status[i] = static_cast<std::uint8_t>(r.status);
      iterations[i] = r.iterations;
      solve_time_us[i] = r.solve_time_us;
      if (!r.reason.empty()) reasons[static_cast<size_t>(i)] = r.reason;
    }
  });
  for (int i = 0; i < n; ++i)
    if (overflow[static_cast<size_t>(i)])
      throw std::invalid_argument("A, b: " + std::to_string(overflow[static_cast<size_t>(i)]) +
                                  " rows of environment " + std::to_string(i) + " exceed M = " + std::to_string(M));
}

}  // namespace cdhssrl
