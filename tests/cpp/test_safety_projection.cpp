// Units for cdhssrl/safety_projection.hpp (the native projection on embedded OSQP):
// answers worked out by hand (projection onto a line, the intersection of two, the box,
// the closed-form soft QP of contradictory rows), statuses, fallbacks, argument errors,
// independence of cloned workspaces, and the batch against single projectors.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "cdhssrl/safety_projection.hpp"

using namespace cdhssrl;

namespace {

ProjectorSettings settings(int rows, double lam = 1.0) {
  ProjectorSettings s;
  s.max_rows = rows;
  s.lambda_safe = lam;
  return s;
}

}  // namespace

TEST(SafetyProjection, FeasibleIsReturnedBitwiseWithoutSolve) {
  OsqpProjector p(settings(4));
  const double a[2] = {0.1 + 1e-17, -0.3};
  const double A[2] = {1.0, 0.0}, b[1] = {0.5};
  const ProjectionResult r = p.project(a, A, b, 1);
  EXPECT_EQ(r.status, ProjectionStatus::Feasible);
  EXPECT_EQ(r.a[0], a[0]);
  EXPECT_EQ(r.a[1], a[1]);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.solve_time_us, 0.0);
}

TEST(SafetyProjection, ProjectsOntoALineTheIntersectionAndTheBox) {
  OsqpProjector p(settings(4));
  {  // v <= 0.2: (0.5, 0.5) -> (0.2, 0.5)
    const double a[2] = {0.5, 0.5}, A[4] = {1.0, 0.0, 0.0, 1.0}, b[2] = {0.2, 0.9};
    const ProjectionResult r = p.project(a, A, b, 2);
    EXPECT_EQ(r.status, ProjectionStatus::Projected);
    EXPECT_NEAR(r.a[0], 0.2, 1e-12);
    EXPECT_NEAR(r.a[1], 0.5, 1e-12);
  }
  {  // v + w <= 0.1, v - w <= 0.05 from (0.9, 0.9): the corner (0.075, 0.025)
    const double a[2] = {0.9, 0.9}, A[4] = {1.0, 1.0, 1.0, -1.0}, b[2] = {0.1, 0.05};
    const ProjectionResult r = p.project(a, A, b, 2);
    EXPECT_EQ(r.status, ProjectionStatus::Projected);
    // projection onto v + w = 0.1 is (0.05, 0.05), which satisfies v - w <= 0.05
    EXPECT_NEAR(r.a[0], 0.05, 1e-12);
    EXPECT_NEAR(r.a[1], 0.05, 1e-12);
  }
  {  // no rows, outside the box: clipped
    const double a[2] = {2.0, -3.0};
    const ProjectionResult r = p.project(a, nullptr, nullptr, 0);
    EXPECT_EQ(r.status, ProjectionStatus::Projected);
    EXPECT_NEAR(r.a[0], 1.0, 1e-12);
    EXPECT_NEAR(r.a[1], -1.0, 1e-12);
  }
}

TEST(SafetyProjection, ContradictoryRowsGiveTheExactSoftOptimum) {
  // v <= -0.2 and v >= 0.3 from (0.5, 0.5): min (v - .5)^2 + lam (v + .2)^2 when only the
  // first is violated at the optimum, else + lam (.3 - v)^2 too.
  for (double lam : {0.1, 0.5, 1.0, 2.0}) {
    OsqpProjector p(settings(4, lam));
    const double a[2] = {0.5, 0.5}, A[4] = {1.0, 0.0, -1.0, 0.0}, b[2] = {-0.2, -0.3};
    const ProjectionResult r = p.project(a, A, b, 2);
    double v = (0.5 - 0.2 * lam) / (1 + lam);
    if (v < 0.3) v = (0.5 + 0.1 * lam) / (1 + 2 * lam);
    EXPECT_EQ(r.status, ProjectionStatus::Relaxed);
    EXPECT_NEAR(r.a[0], v, 1e-9) << lam;
    EXPECT_NEAR(r.a[1], 0.5, 1e-9);
  }
}

TEST(SafetyProjection, SetLambdaSafeEqualsAFreshProjector) {
  const double a[2] = {0.5, 0.5}, A[4] = {1.0, 0.2, -1.0, 0.1}, b[2] = {-0.2, -0.3};
  OsqpProjector p(settings(4, 1.0));
  p.project(a, A, b, 2);
  p.set_lambda_safe(0.3);
  OsqpProjector q(settings(4, 0.3));
  const ProjectionResult r1 = p.project(a, A, b, 2), r2 = q.project(a, A, b, 2);
  EXPECT_EQ(r1.status, ProjectionStatus::Relaxed);
  EXPECT_NEAR(r1.a[0], r2.a[0], 1e-9);
  EXPECT_NEAR(r1.a[1], r2.a[1], 1e-9);
  EXPECT_THROW(p.set_lambda_safe(0.0), std::invalid_argument);
  EXPECT_THROW(p.set_lambda_safe(std::numeric_limits<double>::quiet_NaN()), std::invalid_argument);
}

TEST(SafetyProjection, BrokenRowsAndStalledSolvesFallBack) {
  ProjectorSettings s = settings(4);
  s.fallback = {5.0, 0.0};
  OsqpProjector p(s);
  const double a[2] = {0.5, 0.5};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double A[2] = {1.0, nan}, b[1] = {0.2};
  ProjectionResult r = p.project(a, A, b, 1);
  EXPECT_EQ(r.status, ProjectionStatus::Fallback);
  EXPECT_EQ(r.reason, "invalid_constraints");
  EXPECT_EQ(r.a[0], 1.0);  // the fallback clipped into the box
  EXPECT_EQ(r.a[1], 0.0);
  // a padded (unused) broken row does not matter
  const std::uint8_t used[1] = {0};
  r = p.project(a, A, b, 1, used);
  EXPECT_EQ(r.status, ProjectionStatus::Feasible);
  // max_iter 1: the hard QP is settled by enumeration, the soft one falls back
  ProjectorSettings s1 = settings(4);
  s1.max_iter = 1;
  OsqpProjector q(s1);
  const double a2[2] = {0.9, 0.9}, A2[4] = {1.0, 1.0, 1.0, -1.0}, b2[2] = {0.1, 0.05};
  r = q.project(a2, A2, b2, 2);
  EXPECT_EQ(r.status, ProjectionStatus::Projected);
  EXPECT_EQ(r.reason.rfind("enumerated after: ", 0), 0u) << r.reason;
  const double A3[4] = {1.0, 0.0, -1.0, 0.0}, b3[2] = {-0.2, -0.3};
  r = q.project(a, A3, b3, 2);
  EXPECT_EQ(r.status, ProjectionStatus::Fallback);
  EXPECT_EQ(r.reason.rfind("solver: ", 0), 0u) << r.reason;
  EXPECT_EQ(r.a[0], 0.0);
}

TEST(SafetyProjection, CallerErrorsNameTheArgument) {
  auto msg = [](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(msg([] { OsqpProjector p(settings(4, 0.0)); }).find("lambda_safe"), std::string::npos);
  EXPECT_NE(msg([] { OsqpProjector p(settings(OsqpProjector::max_capacity() + 1)); }).find("max_rows"),
            std::string::npos);
  ProjectorSettings s = settings(4);
  s.lo = {1.0, 0.0};
  s.hi = {0.0, 1.0};
  EXPECT_NE(msg([&] { OsqpProjector p(s); }).find("lo"), std::string::npos);
  OsqpProjector p(settings(2));
  const double a[2] = {std::numeric_limits<double>::infinity(), 0.0}, A[6] = {0}, b[3] = {0};
  EXPECT_NE(msg([&] { p.project(a, A, b, 1); }).find("a_raw"), std::string::npos);
  const double ok[2] = {0.0, 0.0};
  EXPECT_NE(msg([&] { p.project(ok, A, b, 3); }).find("max_rows"), std::string::npos);
}

TEST(SafetyProjection, ClonedWorkspacesAreIndependentAndBatchEqualsSingles) {
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const int n = 24, M = 8;
  std::vector<double> a(2 * n), A(static_cast<size_t>(n) * M * 2, 0.0), b(static_cast<size_t>(n) * M, 1e3);
  for (int i = 0; i < n; ++i) {
    a[2 * i] = 1.2 * U(gen);
    a[2 * i + 1] = 1.2 * U(gen);
    for (int r = 0; r < 5; ++r) {
      const double th = 3.14159 * U(gen);
      A[static_cast<size_t>((i * M + r) * 2)] = std::cos(th);
      A[static_cast<size_t>((i * M + r) * 2 + 1)] = std::sin(th);
      b[static_cast<size_t>(i * M + r)] = 0.3 * U(gen) + (r == 4 && i % 3 == 0 ? -1.5 : 0.2);
    }
  }
  // The batch (2 threads) twice, against n single projectors called in order.
  BatchOsqpProjector bp(n, settings(M), 2);
  std::vector<OsqpProjector*> singles;
  std::vector<std::unique_ptr<OsqpProjector>> own;
  for (int i = 0; i < n; ++i) {
    own.push_back(std::make_unique<OsqpProjector>(settings(M)));
    singles.push_back(own.back().get());
  }
  std::vector<double> out(2 * n), t(n);
  std::vector<std::uint8_t> st(n);
  std::vector<std::int64_t> it(n);
  std::vector<std::string> reasons;
  int solved = 0, relaxed = 0;
  for (int rep = 0; rep < 2; ++rep) {
    bp.project(a.data(), A.data(), b.data(), M, nullptr, nullptr, nullptr, out.data(), st.data(), it.data(), t.data(),
               reasons);
    for (int i = 0; i < n; ++i) {
      const ProjectionResult r = singles[static_cast<size_t>(i)]->project(
          &a[2 * static_cast<size_t>(i)], &A[static_cast<size_t>(i * M * 2)], &b[static_cast<size_t>(i * M)], M);
      EXPECT_EQ(static_cast<int>(st[static_cast<size_t>(i)]), static_cast<int>(r.status));
      EXPECT_EQ(out[2 * static_cast<size_t>(i)], r.a[0]);
      EXPECT_EQ(out[2 * static_cast<size_t>(i) + 1], r.a[1]);
      EXPECT_EQ(it[static_cast<size_t>(i)], r.iterations);
      solved += r.status != ProjectionStatus::Feasible;
      relaxed += r.status == ProjectionStatus::Relaxed;
    }
    for (auto& x : a) x *= 0.9;
  }
  EXPECT_GT(solved, 10);
  EXPECT_GT(relaxed, 2);
}

TEST(SafetyProjection, SoftRowsArePenalisedAndNeverInfeasible) {
  for (bool exact : {false, true}) {
    ProjectorSettings s = settings(4);
    s.exact_hard = exact;
    OsqpProjector p(s);
    {  // a soft row w <= 0 with penalty c, nothing else binds: w = 0.6 / (1 + c)
      for (double c : {0.5, 4.0, 100.0}) {
        const double a[2] = {0.3, 0.6}, A[2] = {0.0, 1.0}, b[1] = {0.0}, w[1] = {c};
        const ProjectionResult r = p.project(a, A, b, 1, nullptr, nullptr, nullptr, w);
        EXPECT_EQ(r.status, ProjectionStatus::Projected);
        EXPECT_NEAR(r.a[0], 0.3, 1e-9);
        EXPECT_NEAR(r.a[1], 0.6 / (1.0 + c), 1e-9) << c << " exact " << exact;
      }
    }
    {  // the soft row w <= 0 against a hard row w >= 0.4: projected (not relaxed), w = 0.4
      const double a[2] = {0.3, 0.6}, A[4] = {0.0, 1.0, 0.0, -1.0}, b[2] = {0.0, -0.4}, w[2] = {10.0, 0.0};
      const ProjectionResult r = p.project(a, A, b, 2, nullptr, nullptr, nullptr, w);
      EXPECT_EQ(r.status, ProjectionStatus::Projected);
      EXPECT_NEAR(r.a[1], 0.4, 1e-9);
      // the same row hard: the rows contradict each other, the relaxed QP
      const double h[2] = {0.0, 0.0};
      EXPECT_EQ(p.project(a, A, b, 2, nullptr, nullptr, nullptr, h).status, ProjectionStatus::Relaxed);
    }
    {  // a hard row v + w <= 0.2 and the soft w <= 0 (c = 1) from (0.5, 0.5):
      // on the line v = 0.2 - w, min (0.3 + w)^2 + (w - 0.5)^2 + w^2 -> w = 0.2 / 3
      const double a[2] = {0.5, 0.5}, A[4] = {1.0, 1.0, 0.0, 1.0}, b[2] = {0.2, 0.0}, w[2] = {0.0, 1.0};
      const ProjectionResult r = p.project(a, A, b, 2, nullptr, nullptr, nullptr, w);
      EXPECT_EQ(r.status, ProjectionStatus::Projected);
      EXPECT_NEAR(r.a[1], 0.2 / 3.0, 1e-9);
      EXPECT_NEAR(r.a[0], 0.2 - 0.2 / 3.0, 1e-9);
    }
    {  // a negative penalty is a broken row
      const double a[2] = {0.3, 0.6}, A[2] = {0.0, 1.0}, b[1] = {0.0}, w[1] = {-1.0};
      const ProjectionResult r = p.project(a, A, b, 1, nullptr, nullptr, nullptr, w);
      EXPECT_EQ(r.status, ProjectionStatus::Fallback);
      EXPECT_EQ(r.reason, "invalid_constraints");
    }
  }
}
