// The max_contact_force criterion: Weibull strengths (Eq. 8), their size
// effect and seeding, selection against F' = sigma_lim pi R^2 sin^2(theta_0),
// and sigma_lim_0 from sigma_n_0 (Eq. 9) or from kappa / f(chi, nu) (Eqs. 3, 7).
#include "frmdem_test/support.hpp"

#include <frmdem/kernel/random.hpp>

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

// Grains of these radii at the origin (select and the floor look at sizes only).
Particles of_radii(std::initializer_list<double> radii) {
  Particles p;
  for (double r : radii) {
    ParticleInit pi;
    pi.radius = r;
    pi.density = 2790;
    p.add(pi);
  }
  return p;
}

constexpr double kSigma0 = 500e6, kD0 = 2e-3, kM = 10;

}  // namespace

TEST(MaxContactForce, DeclaresItsNeedsAndDefaults) {
  const auto& info = test::registry().find(PluginKind::Criterion, "max_contact_force").info;
  EXPECT_EQ(info.kind, PluginKind::Criterion);
  auto c = make_criterion("{}");
  EXPECT_EQ(c->needs(), kNeedMaxNormalForce);
  auto def = [&](const std::string& name) {
    for (const auto& s : info.params)
      if (s.name == name) return s.default_value.value_or("<required>");
    return std::string("<missing>");
  };
  EXPECT_EQ(def("sigma_lim_0"), "500 MPa");
  EXPECT_EQ(def("sigma_n_0"), "0");
  EXPECT_EQ(def("kappa"), "0");
  EXPECT_EQ(def("chi"), "0");
  EXPECT_EQ(def("poisson"), "0.3");
  EXPECT_EQ(def("theta_0"), "30 deg");
}

// Strengths and thresholds printed by version 1.0.0 (before the shared
// Weibull model) for ids 0-5 at seed 20240607: the move must not change a bit.
TEST(MaxContactForce, StrengthsAreBitForBitThoseOfVersion1) {
  struct Golden {
    const char* yaml;
    double strength[6], threshold[6];
  };
  const Golden golden[] = {
      {"{}",
       {0x1.d4bb80279853ap+28, 0x1.75ec504fa7012p+28, 0x1.eb3fd0a1aaf5ep+28, 0x1.5e7a2cfcd7353p+28,
        0x1.cee8f3dd9c21ap+28, 0x1.016983cb1076ep+30},
       {0x1.8206411819b0fp+8, 0x1.33f1b9f8ce332p+6, 0x1.949174143ef6ap+4, 0x1.20a2aaf064089p+10,
        0x1.759ad1d6f13f3p+7, 0x1.0f59710a90e2p+3}},
      {"{weibull_modulus: 5, sigma_lim_0: 123 MPa, d_0: 1 mm, theta_0: 20 deg}",
       {0x1.2b20c1b6a850dp+26, 0x1.7cb766b7856f5p+25, 0x1.488e9e36e89cdp+26, 0x1.4e7838940fc4dp+25,
        0x1.23be2540b1601p+26, 0x1.68d944521e9c9p+28},
       {0x1.cd12d009b9563p+4, 0x1.256aa9539cb06p+2, 0x1.fa6f728cfe465p+0, 0x1.01c6406a370f6p+6,
        0x1.b8b23a03385cap+3, 0x1.63f95747f1c96p+0}},
  };
  for (const auto& g : golden) {
    SCOPED_TRACE(g.yaml);
    auto c = make_criterion(g.yaml);
    Particles p;
    for (double r : {1e-3, 0.5e-3, 0.25e-3, 2e-3, 0.7e-3, 0.1e-3}) {
      ParticleInit pi;
      pi.radius = r;
      pi.density = 2790;
      p.add(pi);
    }
    c->assign_strength(p, all(p), 20240607);
    std::vector<double> f(p.size(), 1e9);
    BreakageView view{p, f, {}, 0.0};
    std::vector<FailingParticle> out;
    c->select(view, out);
    ASSERT_EQ(out.size(), 6u);
    for (Index i = 0; i < 6; ++i) {
      EXPECT_EQ(p.strength[i], g.strength[i]) << i;
      EXPECT_EQ(out[i].threshold, g.threshold[i]) << i;
    }
  }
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
  Particles p = of_radii({1e-3, 1e-3, 0.6e-3, 0.6e-3, 0.2e-3, 1e-3});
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

// The force floor is the weakest eligible grain's F' (not the smaller one
// below d_lim, not the unbreakable one): no grain fails under it, and the
// weakest fails at it, bit for bit as select decides.
TEST(MaxContactForce, ForceFloorIsTheWeakestEligibleGrainsLimit) {
  auto c = make_criterion("{theta_0: 20 deg, d_lim: 0.5 mm}");
  Particles p = of_radii({1e-3, 0.8e-3, 0.6e-3, 0.6e-3, 0.2e-3, 1e-3, 0.9e-3});
  p.flags[5] |= kFlagUnbreakable;
  c->assign_strength(p, all(p), 5);
  p.strength[5] = 1;  // unbreakable: its tiny limit must not count

  const double s2 = std::pow(std::sin(20.0 * std::numbers::pi / 180.0), 2);
  double weakest = 1e300;
  Index which = kNoIndex;
  for (Index i = 0; i < p.size(); ++i) {
    if (i == 4 || i == 5) continue;  // below d_lim, unbreakable
    const double t = p.strength[i] * std::numbers::pi * p.radius[i] * p.radius[i] * s2;
    if (t < weakest) weakest = t, which = i;
  }
  const double floor = c->force_floor(p);
  EXPECT_NEAR(floor / weakest, 1.0, 1e-12);

  std::vector<double> f(p.size(), std::nextafter(floor, 0.0));
  std::vector<FailingParticle> out;
  c->select(BreakageView{p, f, {}, 0.0}, out);
  EXPECT_TRUE(out.empty()) << "a grain failed under the floor";
  f.assign(p.size(), floor);
  c->select(BreakageView{p, f, {}, 0.0}, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].index, which);

  // No eligible grain: nothing can fail, the floor is infinite.
  for (Index i = 0; i < p.size(); ++i) p.flags[i] |= kFlagUnbreakable;
  EXPECT_TRUE(std::isinf(c->force_floor(p)));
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

namespace {

// The U that CounterRng(seed, id) gives the Weibull draw, to compute strengths by hand.
double weibull_u(std::uint64_t seed, Id id) {
  CounterRng rng(seed, id);
  return (static_cast<double>(rng.next() >> 11) + 0.5) * 0x1.0p-53;
}

std::string error_of(const std::string& yaml) {
  try {
    make_criterion(yaml);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(MaxContactForce, SigmaN0GivesTheLimitStrengthByEq9) {
  auto ref = make_criterion("{}");
  auto c = make_criterion("{sigma_n_0: 400 MPa}");
  Particles a = spheres(50, kD0), b = spheres(50, 1.3e-3);
  Particles a2 = a, b2 = b;
  ref->assign_strength(a, all(a), 3);
  ref->assign_strength(b, all(b), 3);
  c->assign_strength(a2, all(a2), 3);
  c->assign_strength(b2, all(b2), 3);
  // sigma_lim_0 = 0.9 x 400 MPa = 360 MPa instead of 500 MPa, at every size.
  for (Index i = 0; i < 50; ++i) {
    EXPECT_NEAR(a2.strength[i] / a.strength[i], 0.72, 1e-14);
    EXPECT_NEAR(b2.strength[i] / b.strength[i], 0.72, 1e-14);
  }
}

// f(chi, nu) by hand, the bracket 3/32 + sqrt2/24 + (sqrt2/12 - 1/4) nu + (1/2 - sqrt2/3) nu^2
// and the prefactor sqrt3 (1 + chi^2) / (chi (2 - sqrt2) (1 + nu)):
//   chi = 10, nu = 0.3: bracket = 0.0937500 + 0.0589256 - 0.0396447 + 0.0025736 = 0.1156045,
//     prefactor = 1.7320508 x 101 / (10 x 0.5857864 x 1.3) = 22.972028, f = 2.6556697;
//   chi = 2, nu = 0.2: bracket = 0.1526756 - 0.0264298 + 0.0011438 = 0.1273896,
//     prefactor = 1.7320508 x 5 / (2 x 0.5857864 x 1.2) = 6.1599910, f = 0.7847189.
TEST(MaxContactForce, KappaAndChiGiveTheLimitStrengthByEq7) {
  struct Case {
    std::string yaml;
    double f;
  };
  const Case cases[] = {{"{kappa: 1 GPa, chi: 10}", 2.6556697448},  // poisson defaults to 0.3
                        {"{kappa: 1 GPa, chi: 10, poisson: 0.3}", 2.6556697448},
                        {"{kappa: 300 MPa, chi: 2, poisson: 0.2}", 0.7847188527}};
  const double kappa[] = {1e9, 1e9, 300e6};
  const double theta = 25 * std::numbers::pi / 180;
  for (std::size_t k = 0; k < 3; ++k) {
    SCOPED_TRACE(cases[k].yaml);
    std::string yaml = cases[k].yaml;
    yaml.insert(yaml.size() - 1, ", theta_0: 25 deg");
    auto c = make_criterion(yaml);
    Particles p = spheres(4, kD0);  // at d_0: strength = sigma_lim_0 (-ln U)^(1/m)
    c->assign_strength(p, all(p), 11);
    std::vector<double> thr(4), f(4);
    for (Index i = 0; i < 4; ++i) {
      const double sigma_lim = kappa[k] / cases[k].f * std::pow(-std::log(weibull_u(11, p.id[i])), 1 / kM);
      EXPECT_NEAR(p.strength[i] / sigma_lim, 1.0, 1e-10) << i;
      thr[i] = sigma_lim * std::numbers::pi * 1e-6 * std::pow(std::sin(theta), 2);
      f[i] = thr[i] * (i % 2 ? 1 + 1e-9 : 1 - 1e-9);
    }
    BreakageView view{p, f, {}, 0.0};
    std::vector<FailingParticle> out;
    c->select(view, out);
    ASSERT_EQ(out.size(), 2u);
    EXPECT_EQ(out[0].index, 1u);
    EXPECT_EQ(out[1].index, 3u);
    for (const auto& fp : out) EXPECT_NEAR(fp.threshold / thr[fp.index], 1.0, 1e-10);
  }
}

TEST(MaxContactForce, RefusesMoreThanOneSourceOfTheLimitStrength) {
  struct Case {
    std::string yaml;
    std::vector<std::string> names;  // the message must name all of these
  };
  const Case bad[] = {
      {"{sigma_n_0: 300 MPa, kappa: 1 GPa, chi: 10}", {"sigma_n_0", "kappa", "give only one"}},
      {"{sigma_lim_0: 400 MPa, sigma_n_0: 300 MPa}", {"sigma_lim_0", "sigma_n_0", "give only one"}},
      {"{sigma_lim_0: 400 MPa, kappa: 1 GPa, chi: 10}", {"sigma_lim_0", "kappa", "give only one"}},
      {"{kappa: 1 GPa}", {"kappa", "needs chi"}},
      {"{chi: 10}", {"chi", "only with kappa"}},
      {"{poisson: 0.2}", {"poisson", "only with kappa"}},
  };
  for (const auto& b : bad) {
    const std::string msg = error_of(b.yaml);
    SCOPED_TRACE(b.yaml + " -> " + msg);
    ASSERT_FALSE(msg.empty());
    for (const auto& n : b.names) EXPECT_NE(msg.find(n), std::string::npos) << n;
  }
  for (const char* ok : {"{sigma_lim_0: 400 MPa}", "{sigma_n_0: 300 MPa}", "{kappa: 1 GPa, chi: 10}",
                         "{kappa: 1 GPa, chi: 10, poisson: 0.25}", "{sigma_n_0: 0, kappa: 0}"})
    EXPECT_EQ(error_of(ok), "") << ok;
}
