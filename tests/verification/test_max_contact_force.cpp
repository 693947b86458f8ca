// The max_contact_force criterion: Weibull strengths (Eq. 8), their size
// effect and seeding, and selection against F' = sigma_lim pi R^2 sin^2(theta_0).
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <vector>

using namespace frmdem;

namespace {

std::shared_ptr<Criterion> make_criterion(const std::string& yaml) {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Criterion, "max_contact_force").info;
  return reg.make_criterion("max_contact_force",
                            config::validate(YAML::Load(yaml), info.params, "<test>", "max_contact_force"));
}

Particles spheres(std::size_t n, double d) {
  Particles p;
  p.reserve(n);
  for (std::size_t k = 0; k < n; ++k) {
    ParticleInit pi;
    pi.radius = d / 2;
    pi.density = 2790;
    pi.pos = Vec3(0, 0, 0.01 * static_cast<double>(k));
    p.add(pi);
  }
  return p;
}

std::vector<Index> all(const Particles& p) {
  std::vector<Index> v(p.size());
  std::iota(v.begin(), v.end(), Index{0});
  return v;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

constexpr double kSigma0 = 500e6, kD0 = 2e-3, kM = 10;

}  // namespace

TEST(MaxContactForce, DeclaresItsNeedsAndDefaults) {
  const auto& info = test::registry().find(PluginKind::Criterion, "max_contact_force").info;
  EXPECT_EQ(info.kind, PluginKind::Criterion);
  auto c = make_criterion("{}");
  EXPECT_EQ(c->needs(), kNeedMaxNormalForce);
}

TEST(MaxContactForce, WeibullSurvivalAndModulusAtD0) {
  auto c = make_criterion("{}");
  Particles p = spheres(20000, kD0);
  const auto idx = all(p);
  c->assign_strength(p, idx, 42);

  const double above = static_cast<double>(std::count_if(p.strength.begin(), p.strength.end(),
                                                         [](double s) { return s > kSigma0; })) /
                       static_cast<double>(p.size());
  EXPECT_NEAR(above, std::exp(-1.0), 0.01);

  // Fit ln(-ln P_s) against ln sigma; P_s from the median rank.
  std::vector<double> s = p.strength;
  std::sort(s.begin(), s.end());
  const double n = static_cast<double>(s.size());
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double ps = 1.0 - (static_cast<double>(k) + 0.7) / (n + 0.4);
    const double x = std::log(s[k]), y = std::log(-std::log(ps));
    sx += x, sy += y, sxx += x * x, sxy += x * y;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  EXPECT_NEAR(slope, kM, 0.05 * kM);
  // The intercept gives the characteristic strength back: ln(-ln P_s) = m ln(sigma / sigma_c).
  const double sigma_c = std::exp(-(sy - slope * sx) / n / slope);
  EXPECT_NEAR(sigma_c / kSigma0, 1.0, 0.02);
}

TEST(MaxContactForce, SizeEffectOfTheMedianStrength) {
  auto c = make_criterion("{}");
  Particles big = spheres(20000, kD0);
  Particles small = spheres(20000, kD0 / 2);
  c->assign_strength(big, all(big), 7);
  c->assign_strength(small, all(small), 8);
  const double ratio = median(small.strength) / median(big.strength);
  EXPECT_NEAR(ratio / std::pow(2.0, 3.0 / kM), 1.0, 0.02);
}

TEST(MaxContactForce, StrengthDependsOnlyOnSeedAndId) {
  auto c1 = make_criterion("{}");
  auto c2 = make_criterion("{}");
  Particles a = spheres(100, kD0);
  Particles b = spheres(100, kD0);
  c1->assign_strength(a, all(a), 123);
  // Same ids, assigned in another order and in pieces, by another instance.
  std::vector<Index> rev = all(b);
  std::reverse(rev.begin(), rev.end());
  c2->assign_strength(b, std::span<const Index>(rev).subspan(0, 50), 123);
  c2->assign_strength(b, std::span<const Index>(rev).subspan(50), 123);
  for (Index i = 0; i < a.size(); ++i) EXPECT_EQ(a.strength[i], b.strength[i]) << i;

  Particles d = spheres(100, kD0);
  c1->assign_strength(d, all(d), 124);
  int differ = 0;
  for (Index i = 0; i < a.size(); ++i) differ += a.strength[i] != d.strength[i];
  EXPECT_EQ(differ, 100);
  // Different ids under one seed differ too.
  EXPECT_NE(a.strength[0], a.strength[1]);
}

TEST(MaxContactForce, SelectsAtSigmaLimTimesContactArea) {
  auto c = make_criterion("{theta_0: 20 deg, d_lim: 0.5 mm}");
  Particles p;
  const double radii[] = {1e-3, 1e-3, 0.6e-3, 0.6e-3, 0.2e-3, 1e-3};
  for (double r : radii) {
    ParticleInit pi;
    pi.radius = r;
    pi.density = 2790;
    p.add(pi);
  }
  p.flags[5] |= kFlagUnbreakable;
  c->assign_strength(p, all(p), 99);

  const double s2 = std::pow(std::sin(20.0 * std::numbers::pi / 180.0), 2);
  std::vector<double> thr(p.size()), f(p.size());
  for (Index i = 0; i < p.size(); ++i) {
    ASSERT_GT(p.strength[i], 0);
    thr[i] = p.strength[i] * std::numbers::pi * p.radius[i] * p.radius[i] * s2;
  }
  // 0, 2 just below; 1, 3 just above; 4 (d < d_lim) and 5 (unbreakable) far above.
  f[0] = thr[0] * (1 - 1e-9);
  f[1] = thr[1] * (1 + 1e-9);
  f[2] = thr[2] * (1 - 1e-9);
  f[3] = thr[3] * (1 + 1e-9);
  f[4] = thr[4] * 1e3;
  f[5] = thr[5] * 1e3;

  BreakageView view{p, f, {}, 0.0};
  std::vector<FailingParticle> out;
  c->select(view, out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].index, 1u);
  EXPECT_EQ(out[1].index, 3u);
  for (const auto& fp : out) {
    EXPECT_DOUBLE_EQ(fp.value, f[fp.index]);
    EXPECT_NEAR(fp.threshold / thr[fp.index], 1.0, 1e-12);
  }
}

TEST(MaxContactForce, DefaultDlimIsAFractionOfTheSmallestInitialDiameter) {
  auto c = make_criterion("{}");  // d_lim 0: 0.25 x smallest diameter at the first assignment
  Particles p;
  for (double r : {1e-3, 0.5e-3}) {
    ParticleInit pi;
    pi.radius = r;
    pi.density = 2790;
    p.add(pi);
  }
  c->assign_strength(p, all(p), 1);  // d_min = 1 mm -> d_lim = 0.25 mm
  // Later fragments: one just above, one just below 0.25 mm.
  for (double r : {0.13e-3, 0.12e-3}) {
    ParticleInit pi;
    pi.radius = r;
    pi.density = 2790;
    p.add(pi);
  }
  const std::vector<Index> fresh{2, 3};
  c->assign_strength(p, fresh, 1);
  std::vector<double> f(p.size(), 1e9);  // far above every threshold
  BreakageView view{p, f, {}, 0.0};
  std::vector<FailingParticle> out;
  c->select(view, out);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[0].index, 0u);
  EXPECT_EQ(out[1].index, 1u);
  EXPECT_EQ(out[2].index, 2u);
}
