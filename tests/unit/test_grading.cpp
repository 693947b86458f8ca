// Grading curves by mass and Hardin's relative breakage (Eq. 10): hand sets
// of spheres against hand numbers, and the breakage potential against the
// area it is defined as (between the curve, the 0.074 mm line and 100 %
// passing on a log10 size axis), integrated numerically.
#include <frmdem/measure/measure.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

using namespace frmdem;

namespace {

void add(Particles& p, double d, int n = 1) {
  for (int k = 0; k < n; ++k) {
    ParticleInit s;
    s.radius = 0.5 * d;
    s.density = 2790;
    s.pos = Vec3(0.01 * p.size(), 0, 0);
    p.add(s);
  }
}

double mass_of(double d) { return 2790 * std::numbers::pi / 6 * d * d * d; }

// The potential as the area: integral of (1 - P(x)) dx over x = log10(d) from
// the cutoff up, with P the passing fraction on a fine sieve grid.
double area_potential(const Particles& p, double reference_mass) {
  const double x0 = std::log10(kHardinCutoff), x1 = std::log10(2 * p.max_radius()) + 0.01;
  const int n = 200000;
  std::vector<double> sizes(n + 1);
  for (int k = 0; k <= n; ++k) sizes[k] = std::pow(10.0, x0 + (x1 - x0) * k / n);
  const auto pass = grading_passing(p, sizes, reference_mass);
  double a = 0;
  for (int k = 0; k < n; ++k) a += (1 - 0.5 * (pass[k] + pass[k + 1])) * (x1 - x0) / n;
  return a;
}

}  // namespace

TEST(Grading, PassingByMassAtHandSizes) {
  Particles p;
  add(p, 2e-3);
  add(p, 1e-3, 3);
  add(p, 0.05e-3, 10);
  const double m2 = mass_of(2e-3), m1 = mass_of(1e-3), m0 = mass_of(0.05e-3);
  const double M = m2 + 3 * m1 + 10 * m0;
  const std::vector<double> sieves = {0.01e-3, 0.05e-3, 0.074e-3, 1e-3, 1.5e-3, 2e-3, 3e-3};
  const auto f = grading_passing(p, sieves);
  const std::vector<double> want = {0, 10 * m0 / M, 10 * m0 / M, (10 * m0 + 3 * m1) / M, (10 * m0 + 3 * m1) / M, 1, 1};
  for (std::size_t k = 0; k < sieves.size(); ++k) EXPECT_NEAR(f[k], want[k], 1e-14) << sieves[k];
  // Against a larger reference mass, the difference passes every sieve (fines).
  const double lost = 0.25 * M;
  const auto g = grading_passing(p, sieves, M + lost);
  for (std::size_t k = 0; k < sieves.size(); ++k) EXPECT_NEAR(g[k], (want[k] * M + lost) / (M + lost), 1e-14);
  EXPECT_THROW(grading_passing(p, {1e-3, 0.5e-3}), std::invalid_argument);
}

TEST(Grading, BreakagePotentialIsTheAreaAboveTheCutoff) {
  Particles p;
  add(p, 2e-3);
  add(p, 1e-3, 3);
  add(p, 0.05e-3, 10);  // below the cutoff: no potential
  const double m2 = mass_of(2e-3), m1 = mass_of(1e-3), m0 = mass_of(0.05e-3);
  const double M = m2 + 3 * m1 + 10 * m0;
  const double hand = (m2 * std::log10(2e-3 / 0.074e-3) + 3 * m1 * std::log10(1e-3 / 0.074e-3)) / M;
  EXPECT_NEAR(breakage_potential(p), hand, 1e-14);
  const double area = area_potential(p, 0);
  EXPECT_NEAR(area / hand, 1.0, 1e-4);
  EXPECT_NEAR(breakage_potential(p, 2 * M), hand / 2, 1e-14);
  EXPECT_NEAR(area_potential(p, 2 * M) / (hand / 2), 1.0, 1e-4);
  std::printf("[ measured ] B_p by the sum %.9f, by the area on 2e5 log sieves %.9f\n", hand, area);
}

// One 2 mm grain replaced by the 14 Apollonian daughters (6 of 0.414214 R,
// 8 of 0.230093 R; DESIGN.md): B_r with the lost 47.6 % as fines, and with it
// ignored, by hand.
TEST(Grading, RelativeBreakageOfOneDirectFillingEvent) {
  Particles before, after;
  add(before, 2e-3);
  const double R = 1e-3, a = (std::sqrt(2.0) - 1) * R, b = 0.230093 * R;
  add(after, 2 * a, 6);
  add(after, 2 * b, 8);
  const double M0 = mass_of(2e-3);
  const double bp0 = std::log10(2e-3 / 0.074e-3);
  EXPECT_NEAR(breakage_potential(before), bp0, 1e-14);
  const double fa = 6 * std::pow(a / R, 3), fb = 8 * std::pow(b / R, 3);  // mass fractions kept
  EXPECT_NEAR(fa + fb, 0.52386, 1e-5);
  const double bp_fines = fa * std::log10(2 * a / 0.074e-3) + fb * std::log10(2 * b / 0.074e-3);
  const double br_fines = (bp0 - breakage_potential(after, M0)) / bp0;
  const double br_present = (bp0 - breakage_potential(after)) / bp0;
  EXPECT_NEAR(br_fines, (bp0 - bp_fines) / bp0, 1e-12);
  EXPECT_NEAR(br_present, (bp0 - bp_fines / (fa + fb)) / bp0, 1e-12);
  EXPECT_NEAR(br_fines, 0.63357, 1e-4);
  EXPECT_NEAR(br_present, 0.30051, 1e-4);
  std::printf("[ measured ] one DFM event on a 2 mm grain: B_r %.5f with the lost mass as fines, %.5f without\n",
              br_fines, br_present);
}

TEST(Grading, DefaultSievesSpanTheSizesWithTheCutoff) {
  const auto s = default_sieves(2.7e-3);
  EXPECT_NEAR(s.front(), 1e-5, 1e-18);
  EXPECT_GE(s.back(), 2.7e-3);
  EXPECT_LT(s[s.size() - 2], 2.7e-3);
  EXPECT_TRUE(std::is_sorted(s.begin(), s.end()));
  EXPECT_NE(std::find(s.begin(), s.end(), kHardinCutoff), s.end());
  EXPECT_EQ(s.size(), 27u);  // 0.01 mm ... 3.16 mm at 10 per decade (26 sizes) and 0.074 mm
}
