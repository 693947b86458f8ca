// Critical-state fits against hand-made points with known lines, and a
// least-squares slope worked out by hand.
#include <frmdem/measure/critical_state.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using namespace frmdem;

TEST(CriticalState, ExactLinesAreRecovered) {
  // q = 1.762 p (the paper's M for unbroken grains) and
  // e = 0.9 - 0.0411 (p / p_a)^0.7, at the paper's five pressures (p = 1.5 sigma_3).
  std::vector<double> p, q, e;
  for (const double s3 : {50e3, 100e3, 500e3, 1e6, 2e6}) {
    p.push_back(1.5 * s3);
    q.push_back(1.762 * 1.5 * s3);
    e.push_back(0.9 - 0.0411 * std::pow(1.5 * s3 / 101325.0, 0.7));
  }
  const CriticalStateFit f = fit_critical_state(p, q, e);
  EXPECT_NEAR(f.M(), 1.762, 1e-12);
  EXPECT_NEAR(f.q_p.r2, 1.0, 1e-12);
  EXPECT_NEAR(f.e_gamma(), 0.9, 1e-12);
  EXPECT_NEAR(f.lambda(), 0.0411, 1e-12);
  EXPECT_NEAR(f.e_p.r2, 1.0, 1e-12);
  EXPECT_EQ(f.q_p.n, 5u);
}

TEST(CriticalState, LeastSquaresByHand) {
  // Through the origin: M = sum(pq) / sum(p^2) = (1*2 + 2*3 + 3*7) / (1 + 4 + 9) = 29 / 14.
  const std::vector<double> x = {1, 2, 3}, y = {2, 3, 7};
  const LineFit o = fit_through_origin(x, y);
  EXPECT_NEAR(o.slope, 29.0 / 14.0, 1e-15);
  // Residuals (28-29, 42-58, 98-87) / 14 -> SS_res = (1 + 256 + 121) / 196; SS_tot about 4: 4 + 1 + 9.
  EXPECT_NEAR(o.r2, 1 - (378.0 / 196.0) / 14.0, 1e-14);
  // Free line: slope = S_xy / S_xx = 5 / 2, intercept = 4 - 2.5 * 2 = -1, SS_res = 1.5.
  const LineFit l = fit_line(x, y);
  EXPECT_NEAR(l.slope, 2.5, 1e-15);
  EXPECT_NEAR(l.intercept, -1.0, 1e-15);
  EXPECT_NEAR(l.r2, 1 - 1.5 / 14.0, 1e-14);
  EXPECT_THROW(fit_line(std::vector<double>{1, 1}, std::vector<double>{1, 2}), std::invalid_argument);
  EXPECT_THROW(fit_through_origin(std::vector<double>{1}, std::vector<double>{1, 2}), std::invalid_argument);
}
