#pragma once
/// @file safety_projection.hpp
/// @brief The safety projection (paper Eq. 18) in the native core: OSQP's embedded solver
/// (generated at build time from the installed osqp package, embedded mode 2) on the QP
/// that cdhssrl.safety.SafetyProjector (the Python reference) solves, with the same
/// settings, statuses, relaxation, exact 2-D polish and fallback:
///
///     a_safe = argmin |a - a_raw|^2  s.t.  A a <= b,  lo <= a <= hi
///
/// 1. feasible: a_raw satisfies every used row (A a_raw <= b + tol) and the box: returned
///    unchanged (bitwise), no solve.
/// 2. projected: the hard QP solved by OSQP (variables z = (a, s), slack bounds 0), then
///    the exact closed-form active-set polish (2 variables: the optimum is a projection
///    onto one line or the intersection of two); OSQP stalling (maximum iterations) ->
///    exhaustive enumeration, reason "enumerated after: <status>". Soft rows (a penalty
///    w_i > 0 per row, e.g. the give-way rule): their slack is free in this stage too and
///    costs w_i s_i^2 (P's entry of s_i), so they bend the answer but never make the QP
///    infeasible; the polish is then the exact KKT polish of the mixed QP (polish_mixed).
/// 3. relaxed: the hard QP is primal infeasible: the soft QP
///    min |a - a_raw|^2 + lambda_safe |s|^2, A a <= b + s, s >= 0, the box.
/// 4. fallback: non-finite rows (reason "invalid_constraints"), OSQP failing on the soft
///    QP ("solver: <status> (soft QP)") or an OSQP update error ("solver_error: ...")
///    give the fallback command clipped into the box.
/// Caller errors (non-finite a_raw, lambda_safe <= 0, lo > hi, too many rows) throw
/// std::invalid_argument naming the argument.
///
/// Every OsqpProjector owns a private copy of a generated workspace (warm starts per
/// environment), so projectors may run concurrently on different threads.

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace cdhssrl {

struct ConstraintSet;
class ParallelFor;
class SafetyConstraints;
class EnvCore;

/// @brief Projection statuses (codes shared with cdhssrl.safety.STATUSES).
enum class ProjectionStatus : std::uint8_t { Feasible = 0, Projected = 1, Relaxed = 2, Fallback = 3 };

/// @brief Settings of a projector (the arguments of SafetyProjector).
struct ProjectorSettings {
  int max_rows = 32;                        ///< most rows one projection takes
  double lambda_safe = 1.0;                 ///< slack penalty of the relaxed QP (> 0)
  std::array<double, 2> lo = {-1.0, -1.0};  ///< box lower bounds
  std::array<double, 2> hi = {1.0, 1.0};    ///< box upper bounds
  std::array<double, 2> fallback = {0.0, 0.0};  ///< fallback command (clipped into the box)
  /// OSQP eps_abs = eps_rel. The answer is polished to the exact optimum either way;
  /// eps only has to put OSQP's iterate near enough for the polish to pick the active
  /// rows (docs/benchmarks.md, "OSQP settings of the hard QP").
  double eps = 1e-4;
  int max_iter = 4000;                      ///< OSQP max_iter
  int check_termination = 10;               ///< OSQP check_termination (iterations between checks)
  bool adaptive_rho = false;                ///< OSQP adaptive_rho (a rho update refactorises the KKT matrix)
  double rho = 0.3;                         ///< OSQP rho (ADMM step size; set once, osqp_update_rho)
  double tol = 1e-9;                        ///< feasibility tolerance of the fast path
  double active_tol = 1e-6;                 ///< a row is active when A_i a - b_i >= -active_tol
  /// Step 2 by exact enumeration instead of OSQP: with 2 variables the hard QP's optimum
  /// is a_raw's projection onto one row's line or the intersection of two, so the nearest
  /// candidate satisfying every row is the optimum (the answer OSQP's iterate is polished
  /// to), found in O(K^3) flops for K rows + 4 box faces; none means the rows contradict
  /// each other and the soft QP goes to OSQP as before. Same answers and statuses, no
  /// ADMM iterations for the hard QP (iterations counts the soft QP's only).
  bool exact_hard = false;
  /// @brief Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// @brief What one projection did.
struct ProjectionResult {
  std::array<double, 2> a{0.0, 0.0};  ///< the safe command
  ProjectionStatus status = ProjectionStatus::Feasible;
  int iterations = 0;                 ///< OSQP iterations (hard + soft)
  double solve_time_us = 0.0;         ///< wall time of the solve stage (0 when none ran)
  std::string reason;                 ///< why a fallback (or an enumeration) happened
};

/// @brief One environment's persistent, warm-started OSQP projection.
class OsqpProjector {
 public:
  explicit OsqpProjector(const ProjectorSettings& settings);
  ~OsqpProjector();
  OsqpProjector(const OsqpProjector&) = delete;
  OsqpProjector& operator=(const OsqpProjector&) = delete;

  /// @brief Projects a_raw under rows A (m x 2, row-major) a <= b; used (m, nullable):
  /// the rows taken (all when null). lo/hi (nullable): a box for this call. soft (m,
  /// nullable): 0 for a hard row, else the penalty w of a soft row (w max(0, A_i a - b_i)^2
  /// added to the objective; never infeasible); a negative or non-finite w is an invalid
  /// row (fallback "invalid_constraints").
  ProjectionResult project(const double* a_raw, const double* A, const double* b, int m,
                           const std::uint8_t* used = nullptr, const double* lo = nullptr,
                           const double* hi = nullptr, const double* soft = nullptr);
  /// @brief The same for a ConstraintSet (its own box and soft rows).
  ProjectionResult project(const double* a_raw, const ConstraintSet& rows);
  /// @brief Steps 2-4 on rows G (k x 2) a <= h, all finite, a_raw infeasible; w (k,
  /// nullable) the soft rows' penalties (0: hard).
  ProjectionResult solve(const double* a_raw, const double* G, const double* h, int k, const double* lo,
                         const double* hi, const double* w = nullptr);
  /// @brief Changes the soft-QP penalty (updates P in place).
  void set_lambda_safe(double lambda_safe);
  /// @brief The settings.
  const ProjectorSettings& settings() const { return s_; }
  /// @brief Row capacity of the embedded workspace in use (>= max_rows; unused rows padded).
  int capacity() const { return cap_; }

  /// @brief The largest row capacity compiled in (max_rows beyond it are refused).
  static int max_capacity();
  /// @brief The row capacities compiled in.
  static std::vector<int> capacities();
  /// @brief The osqp version the workspaces were generated with.
  static const char* osqp_version();

 private:
  struct Impl;
  ProjectorSettings s_;
  int cap_ = 0;
  std::unique_ptr<Impl> impl_;
  std::vector<double> G_, h_, w_;  // scratch: the used rows
};

/// @brief n projectors behind one call that projects a batch on a thread pool.
class BatchOsqpProjector {
 public:
  BatchOsqpProjector(int n, const ProjectorSettings& settings, int threads = 1);
  ~BatchOsqpProjector();
  /// @brief Projects a_raw (n x 2) under A (n x M x 2) a <= b (n x M); used (n x M,
  /// nullable); lo/hi (nullable) a box for all; soft (n x M, nullable) the soft rows'
  /// penalties (0: hard). Writes out (n x 2), status (n), iterations (n), solve_time_us
  /// (n); reasons (n) are set for non-feasible members.
  void project(const double* a_raw, const double* A, const double* b, int M, const std::uint8_t* used,
               const double* lo, const double* hi, double* out, std::uint8_t* status, std::int64_t* iterations,
               double* solve_time_us, std::vector<std::string>& reasons, const double* soft = nullptr);
  /// @brief Builds the rows of n environments (cons[i] over envs[i]) into A (n x M x 2),
  /// b (n x M), kind (n x M), count (n) (soft (n x M, nullable): the rows' soft
  /// penalties, ConstraintSet::soft) and projects a_raw (n x 2) under them, all on
  /// the pool. A member whose state is not finite gets the fallback command (status
  /// fallback, reason "invalid_state", count 0); more than M rows throw.
  void build_and_project(const SafetyConstraints* const* cons, const EnvCore* const* envs, const double* a_raw,
                         int M, double* A, double* b, std::uint8_t* kind, int* count, double* out,
                         std::uint8_t* status, std::int64_t* iterations, double* solve_time_us,
                         std::vector<std::string>& reasons, double* soft = nullptr);
  /// @brief Member i.
  OsqpProjector& member(int i) { return *members_[static_cast<size_t>(i)]; }
  /// @brief Number of members.
  int size() const { return static_cast<int>(members_.size()); }
  /// @brief Changes every member's soft-QP penalty.
  void set_lambda_safe(double lambda_safe);

 private:
  std::vector<std::unique_ptr<OsqpProjector>> members_;
  std::unique_ptr<ParallelFor> pool_;
};

}  // namespace cdhssrl
