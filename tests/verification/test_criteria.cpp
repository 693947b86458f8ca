// The breakage criteria: the shared Weibull strength model (Eq. 8) checked
// statistically for every criterion, the comminution limit and unbreakable
// flag, and the failure surfaces of von_mises, mohr_coulomb and
// drucker_prager on hand-built average stresses (Eq. 6, compression positive).
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <string>
#include <tuple>
#include <vector>

using namespace frmdem;

namespace {

const std::vector<std::string> kCriteria = {"max_contact_force", "von_mises", "mohr_coulomb", "drucker_prager"};

std::shared_ptr<Criterion> make(const std::string& name, const std::string& yaml) {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Criterion, name).info;
  return reg.make_criterion(name, config::validate(YAML::Load(yaml), info.params, "<test>", name));
}

// The name of a criterion's characteristic value at d_0.
std::string characteristic_param(const std::string& name) {
  return name == "max_contact_force" ? "sigma_lim_0" : "sigma_0";
}

void add(Particles& p, std::size_t n, double d) {
  for (std::size_t k = 0; k < n; ++k) {
    ParticleInit pi;
    pi.radius = d / 2;
    pi.density = 2790;
    p.add(pi);
  }
}

std::vector<Index> range(Index from, Index to) {
  std::vector<Index> v(to - from);
  std::iota(v.begin(), v.end(), from);
  return v;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Kolmogorov-Smirnov distance of a sample from the Weibull CDF 1 - exp(-(s/sc)^m).
double ks_distance(std::vector<double> s, double sc, double m) {
  std::sort(s.begin(), s.end());
  const double n = static_cast<double>(s.size());
  double d = 0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double F = 1 - std::exp(-std::pow(s[k] / sc, m));
    d = std::max({d, (static_cast<double>(k) + 1) / n - F, F - static_cast<double>(k) / n});
  }
  return d;
}

Mat3 diag(double a, double b, double c) { return Vec3(a, b, c).asDiagonal(); }

// A fixed, general rotation: no principal axis stays on a coordinate axis.
Mat3 rotation() { return Eigen::AngleAxisd(0.83, Vec3(1, -2, 0.5).normalized()).toRotationMatrix(); }

Mat3 rotated(const Mat3& s) {
  const Mat3 r = rotation();
  return r * s * r.transpose();
}

// Antisymmetric part of the size of the stress: must be ignored by every criterion.
Mat3 with_spin(const Mat3& s, double w) {
  Mat3 a = Mat3::Zero();
  a(0, 1) = w, a(1, 0) = -w;
  a(1, 2) = 0.5 * w, a(2, 1) = -0.5 * w;
  return s + a;
}

struct Bench {
  Particles p;
  std::vector<double> force;
  std::vector<Mat3> stress;
  std::vector<FailingParticle> out;
};

// n particles of diameter d with strengths, and empty force/stress arrays to fill.
Bench particles(Criterion& c, std::size_t n, double d = 2e-3, std::uint64_t seed = 17) {
  Bench r;
  add(r.p, n, d);
  const auto idx = range(0, static_cast<Index>(n));
  c.assign_strength(r.p, idx, seed);
  r.force.assign(n, 0.0);
  r.stress.assign(n, Mat3::Zero());
  return r;
}

std::vector<FailingParticle> select(Criterion& c, Bench& r) {
  BreakageView view{r.p, r.force, r.stress, 0.0};
  std::vector<FailingParticle> out;
  c.select(view, out);
  return out;
}

std::vector<Index> indices(const std::vector<FailingParticle>& out) {
  std::vector<Index> v;
  for (const auto& f : out) v.push_back(f.index);
  return v;
}

constexpr double kEps = 1e-9;  // relative step either side of a failure surface

}  // namespace

// ---- Declarations ---------------------------------------------------------

TEST(Criteria, DeclareTheSharedWeibullParametersAndTheirNeeds) {
  struct Expect {
    std::string name, sigma;
    std::uint32_t needs;
  };
  const Expect all[] = {{"max_contact_force", "500 MPa", kNeedMaxNormalForce},
                        {"von_mises", "50 MPa", kNeedParticleStress},
                        {"mohr_coulomb", "14.43 MPa", kNeedParticleStress},
                        {"drucker_prager", "18.87 MPa", kNeedParticleStress}};
  for (const auto& e : all) {
    SCOPED_TRACE(e.name);
    const auto& info = test::registry().find(PluginKind::Criterion, e.name).info;
    EXPECT_EQ(info.kind, PluginKind::Criterion);
    auto def = [&](const std::string& param) -> std::string {
      for (const auto& s : info.params)
        if (s.name == param) return s.default_value.value_or("<required>");
      return "<missing>";
    };
    EXPECT_EQ(def("weibull_modulus"), "10");
    EXPECT_EQ(def("d_0"), "2 mm");
    EXPECT_EQ(def("d_lim"), "0");
    EXPECT_EQ(def("d_lim_fraction"), "0.25");
    EXPECT_EQ(def(characteristic_param(e.name)), e.sigma);
    EXPECT_EQ(make(e.name, "{}")->needs(), e.needs);
  }
  auto def_of = [](const std::string& name, const std::string& param) {
    for (const auto& s : test::registry().find(PluginKind::Criterion, name).info.params)
      if (s.name == param) return s.default_value.value_or("");
    return std::string("<missing>");
  };
  EXPECT_EQ(def_of("mohr_coulomb", "friction_angle"), "30 deg");
  EXPECT_EQ(def_of("mohr_coulomb", "tension_cutoff_ratio"), "0.1");
  EXPECT_EQ(def_of("drucker_prager", "alpha"), "0.2");
}

// The stress-criterion defaults all reach their strength at the same uniaxial
// average stress at d_0 (50 MPa), so swapping criteria keeps the scale.
TEST(Criteria, StressCriterionDefaultsAgreeInUniaxialCompression) {
  const double sc_vm = 50e6;
  const double sc_mc = 14.43e6, sc_dp = 18.87e6;
  const double phi = std::numbers::pi / 6;
  // Within the rounding of the defaults to four digits.
  EXPECT_NEAR(2 * sc_mc * std::cos(phi) / (1 - std::sin(phi)) / sc_vm, 1.0, 4e-4);
  EXPECT_NEAR(sc_dp / (1 / std::numbers::sqrt3 - 0.2) / sc_vm, 1.0, 4e-4);
  // ... and so their strengths at one seed are those of von_mises, scaled.
  for (const std::string name : {"mohr_coulomb", "drucker_prager"}) {
    auto vm = make("von_mises", "{}");
    auto c = make(name, "{}");
    Bench a = particles(*vm, 50), b = particles(*c, 50);
    const double ratio = (name == "mohr_coulomb" ? sc_mc : sc_dp) / sc_vm;
    for (Index i = 0; i < 50; ++i) EXPECT_NEAR(b.p.strength[i] / a.p.strength[i], ratio, 1e-12) << name;
  }
}

// ---- The Weibull strength model, for every criterion ----------------------

class WeibullSampling : public ::testing::TestWithParam<std::tuple<std::string, double>> {
 protected:
  std::string name() const { return std::get<0>(GetParam()); }
  double m() const { return std::get<1>(GetParam()); }
  // A sample of its own per case (the plugins share one model, so one seed
  // would give them identical samples).
  std::uint64_t seed() const {
    const auto k = std::find(kCriteria.begin(), kCriteria.end(), name()) - kCriteria.begin();
    return 100 * static_cast<std::uint64_t>(k) + static_cast<std::uint64_t>(m());
  }
  std::shared_ptr<Criterion> criterion(double sigma_c) const {
    return make(name(), fmt::format("{{{}: {} Pa, weibull_modulus: {}}}", characteristic_param(name()), sigma_c, m()));
  }
};

TEST_P(WeibullSampling, KolmogorovSmirnovAndSurvivalAtTheCharacteristicStrength) {
  const double sc = 100e6;
  auto c = criterion(sc);
  const std::size_t n = 10000;
  Bench r = particles(*c, n, 2e-3, seed());  // d = d_0: sigma_c is sigma_0 itself

  const double dn = ks_distance(r.p.strength, sc, m());
  const double crit = 1.628 / std::sqrt(static_cast<double>(n));
  const double survive = static_cast<double>(std::count_if(r.p.strength.begin(), r.p.strength.end(),
                                                           [&](double s) { return s > sc; })) /
                         static_cast<double>(n);
  fmt::print("[ measured ] {} m={}: KS D_n = {:.5f} (1 % critical {:.5f}), survival at sigma_c = {:.4f}\n", name(), m(),
             dn, crit, survive);
  EXPECT_LT(dn, crit);
  EXPECT_NEAR(survive, std::exp(-1.0), 0.015);
  // The same test rejects a 3 % error in sigma_c or a 10 % error in m.
  EXPECT_GT(ks_distance(r.p.strength, 1.03 * sc, m()), crit);
  EXPECT_GT(ks_distance(r.p.strength, sc, 1.1 * m()), crit);
}

TEST_P(WeibullSampling, MedianStrengthScalesAsDiameterToMinusThreeOverM) {
  auto c = criterion(100e6);
  const double ds[] = {0.5e-3, 1e-3, 2e-3, 4e-3};
  const std::size_t n = 10000;
  Particles p;
  for (double d : ds) add(p, n, d);  // one container: all ids distinct
  c->assign_strength(p, range(0, static_cast<Index>(p.size())), seed());

  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t k = 0; k < 4; ++k) {
    std::vector<double> s(p.strength.begin() + static_cast<std::ptrdiff_t>(k * n),
                          p.strength.begin() + static_cast<std::ptrdiff_t>((k + 1) * n));
    const double x = std::log(ds[k]), y = std::log(median(s));
    sx += x, sy += y, sxx += x * x, sxy += x * y;
  }
  const double slope = (4 * sxy - sx * sy) / (4 * sxx - sx * sx);
  fmt::print("[ measured ] {} m={}: d(ln median)/d(ln d) = {:.5f} (expected {:.5f})\n", name(), m(), slope, -3 / m());
  EXPECT_NEAR(slope / (-3 / m()), 1.0, 0.02);
  // Sensitivity: a -2/m size effect would be outside the tolerance.
  EXPECT_GT(std::abs(slope / (-2 / m()) - 1.0), 0.02);
}

INSTANTIATE_TEST_SUITE_P(Criteria, WeibullSampling,
                         ::testing::Combine(::testing::ValuesIn(kCriteria), ::testing::Values(10.0, 5.0)),
                         [](const auto& info) {
                           return std::get<0>(info.param) + "_m" +
                                  std::to_string(static_cast<int>(std::get<1>(info.param)));
                         });

// Every criterion draws the same strength for the same characteristic value,
// seed and id: they share one model, not four copies of it.
TEST(Criteria, AllDrawIdenticalStrengths) {
  auto ref = make("max_contact_force", "{sigma_lim_0: 70 MPa, weibull_modulus: 7, d_0: 1 mm}");
  Particles a;
  add(a, 100, 1.3e-3);
  ref->assign_strength(a, range(0, 100), 5);
  for (const std::string name : {"von_mises", "mohr_coulomb", "drucker_prager"}) {
    auto c = make(name, "{sigma_0: 70 MPa, weibull_modulus: 7, d_0: 1 mm}");
    Particles b;
    add(b, 100, 1.3e-3);
    c->assign_strength(b, range(0, 100), 5);
    for (Index i = 0; i < 100; ++i) ASSERT_EQ(a.strength[i], b.strength[i]) << name << " " << i;
  }
}

// ---- Which particles may be selected ---------------------------------------

class Eligibility : public ::testing::TestWithParam<std::string> {};

// Far beyond every threshold: 1 MN on the particle, and a uniaxial 1 TPa.
void overload(Bench& r) {
  std::fill(r.force.begin(), r.force.end(), 1e6);
  std::fill(r.stress.begin(), r.stress.end(), diag(0, 0, 1e12));
}

TEST_P(Eligibility, NeitherBelowDlimNorUnbreakableNorWithoutStrength) {
  auto c = make(GetParam(), "{d_lim: 0.5 mm}");
  Bench r;
  for (double d : {2e-3, 0.6e-3, 0.4e-3, 2e-3, 0.5e-3}) add(r.p, 1, d);
  r.p.flags[3] |= kFlagUnbreakable;
  c->assign_strength(r.p, range(0, 5), 3);
  add(r.p, 1, 2e-3);  // index 5: never given a strength
  r.force.resize(6), r.stress.resize(6);
  overload(r);
  // 2 is below d_lim, 3 is flagged, 5 has no strength; 4 is exactly at d_lim.
  EXPECT_EQ(indices(select(*c, r)), (std::vector<Index>{0, 1, 4}));
}

TEST_P(Eligibility, DefaultDlimIsFixedByTheFirstAssignment) {
  auto c = make(GetParam(), "{}");
  Bench r;
  add(r.p, 1, 2e-3);
  add(r.p, 1, 1e-3);
  add(r.p, 1, 0.1e-3);
  r.p.flags[2] |= kFlagFixed;               // a boundary piece: not material, never a grain
  c->assign_strength(r.p, range(0, 3), 1);  // d_lim = 0.25 x 1 mm
  add(r.p, 1, 0.26e-3);
  add(r.p, 1, 0.24e-3);
  add(r.p, 1, 0.05e-3);
  c->assign_strength(r.p, range(3, 6), 1);  // fragments: must not lower d_lim
  r.force.resize(6), r.stress.resize(6);
  overload(r);
  EXPECT_EQ(indices(select(*c, r)), (std::vector<Index>{0, 1, 3}));
}

TEST_P(Eligibility, NothingWhenTheKernelDidNotAccumulateWhatItNeeds) {
  auto c = make(GetParam(), "{}");
  Bench r = particles(*c, 4);
  overload(r);
  const bool stress = c->needs() & kNeedParticleStress;
  BreakageView view{r.p, stress ? std::span<const double>(r.force) : std::span<const double>(),
                    stress ? std::span<const Mat3>() : std::span<const Mat3>(r.stress), 0.0};
  std::vector<FailingParticle> out;
  c->select(view, out);
  EXPECT_TRUE(out.empty());
  // Too short counts as missing too.
  BreakageView shorter{r.p, std::span<const double>(r.force).first(3), std::span<const Mat3>(r.stress).first(3), 0.0};
  c->select(shorter, out);
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(select(*c, r).size(), 4u);  // and with everything given, all four fail
}

INSTANTIATE_TEST_SUITE_P(Criteria, Eligibility, ::testing::ValuesIn(kCriteria));

// ---- von Mises -------------------------------------------------------------

TEST(VonMises, EquivalentStressOfUniaxialShearAndHydrostaticStates) {
  auto c = make("von_mises", "{}");
  Bench r = particles(*c, 10);
  const auto& s = r.p.strength;
  const double lo = 1 - kEps, hi = 1 + kEps, sqrt3 = std::numbers::sqrt3;
  struct Case {
    Mat3 stress;
    double q;  // expected sqrt(3 J2)
    bool fails;
  };
  auto shear = [](double t) {
    Mat3 m = Mat3::Zero();
    m(0, 2) = m(2, 0) = t;
    return m;
  };
  const Case cases[] = {
      {diag(0, 0, s[0] * lo), s[0] * lo, false},                        // uniaxial: q = sigma
      {diag(0, 0, s[1] * hi), s[1] * hi, true},                         //
      {rotated(diag(-s[2] * hi, 0, 0)), s[2] * hi, true},               // uniaxial tension, any axis
      {shear(s[3] / sqrt3 * lo), s[3] * lo, false},                     // pure shear: q = sqrt3 tau
      {rotated(shear(s[4] / sqrt3 * hi)), s[4] * hi, true},             //
      {diag(1e12, 1e12, 1e12), 0.0, false},                             // hydrostatic: q = 0
      {rotated(diag(-3e9, -3e9, -3e9)), 0.0, false},                    // however large, either sign
      {diag(2e8, 2e8, 2e8 + s[7] * hi), s[7] * hi, true},               // pressure does not matter
      {with_spin(diag(0, s[8] * hi, 0), s[8]), s[8] * hi, true},        // spin part ignored
      {with_spin(shear(s[9] / sqrt3 * lo), 2 * s[9]), s[9] * lo, false},
  };
  for (Index i = 0; i < 10; ++i) r.stress[i] = cases[i].stress;
  const auto out = select(*c, r);
  std::vector<Index> expect;
  for (Index i = 0; i < 10; ++i)
    if (cases[i].fails) expect.push_back(i);
  EXPECT_EQ(indices(out), expect);
  for (const auto& f : out) {
    EXPECT_NEAR(f.value / cases[f.index].q, 1.0, 1e-12) << f.index;
    EXPECT_EQ(f.threshold, s[f.index]) << f.index;
  }
  // q of the states that did not fail, through a lowered strength: the
  // hydrostatic ones still do not fail at a strength of 1 mPa.
  auto weak = make("von_mises", "{sigma_0: 1e-3 Pa}");
  Bench w = particles(*weak, 10);
  for (Index i = 0; i < 10; ++i) w.stress[i] = cases[i].stress;
  EXPECT_EQ(indices(select(*weak, w)), (std::vector<Index>{0, 1, 2, 3, 4, 7, 8, 9}));
}

// ---- Mohr-Coulomb ----------------------------------------------------------

namespace {

// Shear limit of Mohr-Coulomb at friction angle phi.
double mc_limit(double c, double s1, double s3, double phi) {
  return 2 * c * std::cos(phi) + (s1 + s3) * std::sin(phi);
}

// In-plane tensor with hand-computed principal values: [[50, 15], [15, 10]]
// has centre 30 and radius sqrt(20^2 + 15^2) = 25, so 55 and 5; the third is
// -1. s1 = 55, s3 = -1: s1 - s3 = 56, s1 + s3 = 54.
Mat3 hand_tensor() {
  Mat3 m;
  m << 50, 15, 0,  //
      15, 10, 0,   //
      0, 0, -1;
  return m;
}

}  // namespace

TEST(MohrCoulomb, ShearLineWithHandComputedPrincipalStresses) {
  auto c = make("mohr_coulomb", "{}");  // phi = 30 deg, cutoff 0.1 c
  Bench r = particles(*c, 8);
  const auto& s = r.p.strength;
  const double phi = std::numbers::pi / 6, sn = std::sin(phi);
  // On the line when (s1 - s3) - (s1 + s3) sin(phi) = 2 c cos(phi).
  // lambda puts lambda * hand_tensor() there: lambda (56 - 54 sin(phi)) = 2 c cos(phi).
  auto lambda = [&](Index i) { return 2 * s[i] * std::cos(phi) / (56 - 54 * sn); };
  // For a given s3 (in units of c), the s1 on the line.
  auto s1_on_line = [&](double s3) { return (2 * std::cos(phi) + s3 * (1 + sn)) / (1 - sn); };
  std::vector<double> p1(8), p3(8);  // expected principal stresses
  auto hand = [&](Index i, double f, double spin) {
    r.stress[i] = with_spin(lambda(i) * f * hand_tensor(), spin * lambda(i));
    p1[i] = 55 * lambda(i) * f, p3[i] = -lambda(i) * f;
  };
  hand(0, 1 - kEps, 0);
  hand(1, 1 + kEps, 0);
  hand(2, 1 + kEps, 20);  // the spin part is ignored
  // Fully 3-D: a diagonal state rotated off every axis; s2 anywhere in [s3, s1].
  const double t3 = -0.05, t1 = s1_on_line(t3);  // s3 inside the tension cutoff
  r.stress[3] = rotated(s[3] * (1 - kEps) * diag(t1, 0.2 * t1, t3));
  r.stress[4] = rotated(s[4] * (1 + kEps) * diag(t3, t1, 0.9 * t1));
  r.stress[5] = rotated(s[5] * (1 + kEps) * diag(t3, t3, t1));
  for (Index i : {3, 4, 5}) p1[i] = s[i] * (i == 3 ? 1 - kEps : 1 + kEps) * t1, p3[i] = s[i] * (1 + kEps) * t3;
  // Triaxial compression at s3 = 10 c: confinement raises the limit to s1 = 33.5 c.
  const double c1 = s1_on_line(10);
  r.stress[6] = diag(10 * s[6], 10 * s[6], s[6] * c1 * (1 - kEps));
  r.stress[7] = rotated(diag(10 * s[7], s[7] * c1 * (1 + kEps), 10 * s[7]));
  p1[7] = s[7] * c1 * (1 + kEps), p3[7] = 10 * s[7];
  EXPECT_NEAR(c1, 33.4641016, 1e-6);

  const auto out = select(*c, r);
  EXPECT_EQ(indices(out), (std::vector<Index>{1, 2, 4, 5, 7}));
  for (const auto& f : out) {
    const Index i = f.index;
    EXPECT_NEAR(f.value / (p1[i] - p3[i]), 1.0, 1e-12) << i;
    EXPECT_NEAR(f.threshold / mc_limit(s[i], p1[i], p3[i], phi), 1.0, 1e-12) << i;
  }
}

TEST(MohrCoulomb, FrictionAngleEntersAsSineAndCosine) {
  for (double deg : {0.0, 40.0}) {
    SCOPED_TRACE(deg);
    auto c = make("mohr_coulomb", fmt::format("{{friction_angle: {} deg, tension_cutoff_ratio: 0}}", deg));
    Bench r = particles(*c, 2);
    const double phi = deg * std::numbers::pi / 180;
    for (Index i = 0; i < 2; ++i) {
      const double lam = 2 * r.p.strength[i] * std::cos(phi) / (56 - 54 * std::sin(phi));
      r.stress[i] = rotated(lam * (i ? 1 + kEps : 1 - kEps) * hand_tensor());
    }
    const auto out = select(*c, r);
    ASSERT_EQ(indices(out), (std::vector<Index>{1}));
    if (deg == 0) {
      EXPECT_NEAR(out[0].threshold / (2 * r.p.strength[1]), 1.0, 1e-12);  // Tresca: 2 c
    }
  }
}

TEST(MohrCoulomb, TensionCutoffAtAFractionOfTheCohesion) {
  auto c = make("mohr_coulomb", "{}");
  Bench r = particles(*c, 5);
  const auto& s = r.p.strength;
  r.stress[0] = rotated(diag(0, 0, -0.1 * s[0] * (1 - kEps)));
  r.stress[1] = rotated(diag(0, 0, -0.1 * s[1] * (1 + kEps)));
  r.stress[2] = diag(0.5 * s[2], 0.2 * s[2], -0.1 * s[2] * (1 + kEps));
  r.stress[3] = diag(10 * s[3], 0, -0.2 * s[3]);  // beyond both: reported as tension
  r.stress[4] = diag(-0.09 * s[4], -0.09 * s[4], -0.09 * s[4]);  // isotropic tension inside the cutoff
  const auto out = select(*c, r);
  ASSERT_EQ(indices(out), (std::vector<Index>{1, 2, 3}));
  EXPECT_NEAR(out[0].value / (0.1 * s[1] * (1 + kEps)), 1.0, 1e-12);
  EXPECT_NEAR(out[0].threshold / (0.1 * s[1]), 1.0, 1e-14);
  EXPECT_NEAR(out[2].value / (0.2 * s[3]), 1.0, 1e-12);
  EXPECT_NEAR(out[2].threshold / (0.1 * s[3]), 1.0, 1e-14);

  // Without the cutoff only the shear line is left: of these, only 3 fails,
  // now reported as shear (10.2 c against 2 c cos 30 + 9.8 c sin 30).
  auto plain = make("mohr_coulomb", "{tension_cutoff_ratio: 0}");
  Bench q = particles(*plain, 5);
  ASSERT_EQ(q.p.strength, r.p.strength);  // same seed and ids
  for (Index i = 0; i < 5; ++i) q.stress[i] = r.stress[i];
  const auto out2 = select(*plain, q);
  ASSERT_EQ(indices(out2), (std::vector<Index>{3}));
  EXPECT_NEAR(out2[0].value / (10.2 * s[3]), 1.0, 1e-12);
  EXPECT_NEAR(out2[0].threshold / (s[3] * (std::sqrt(3.0) + 4.9)), 1.0, 1e-12);
}

// ---- Drucker-Prager --------------------------------------------------------

TEST(DruckerPrager, HandComputedInvariantsAndThePressureEffect) {
  // T = [[60, 10, 0], [10, 30, 0], [0, 0, 20]]: I1 = 110,
  // J2 = ((60-30)^2 + (30-20)^2 + (20-60)^2) / 6 + 10^2 = 2600/6 + 100 = 1600/3,
  // sqrt(J2) = 23.094011. With alpha = 0.2, lambda T is on the cone when
  // lambda (23.094011 - 22) = k, i.e. lambda = k / 1.094011.
  Mat3 t;
  t << 60, 10, 0,  //
      10, 30, 0,   //
      0, 0, 20;
  const double sqrt_j2 = std::sqrt(1600.0 / 3), i1 = 110;
  auto c = make("drucker_prager", "{}");
  Bench r = particles(*c, 8);
  const auto& k = r.p.strength;
  auto lambda = [&](Index i) { return k[i] / (sqrt_j2 - 0.2 * i1); };
  r.stress[0] = lambda(0) * (1 - kEps) * t;
  r.stress[1] = lambda(1) * (1 + kEps) * t;
  r.stress[2] = rotated(with_spin(lambda(2) * (1 + kEps) * t, 30 * lambda(2)));
  // Mean pressure strengthens: +0.01 k on each normal stress adds 0.006 k to the limit.
  r.stress[3] = lambda(3) * (1 + kEps) * t + 0.01 * k[3] * Mat3::Identity();
  // Mean tension weakens: a state inside the cone becomes a failure.
  r.stress[4] = lambda(4) * 0.99 * t - 0.1 * k[4] * Mat3::Identity();
  // The apex: isotropic tension with I1 = -k / alpha.
  r.stress[5] = -(1 - kEps) * k[5] / 0.6 * Mat3::Identity();
  r.stress[6] = -(1 + kEps) * k[6] / 0.6 * Mat3::Identity();
  r.stress[7] = 1e12 * Mat3::Identity();  // any pressure: never
  const auto out = select(*c, r);
  ASSERT_EQ(indices(out), (std::vector<Index>{1, 2, 4, 6}));
  EXPECT_NEAR(out[0].value / (lambda(1) * (1 + kEps) * sqrt_j2), 1.0, 1e-12);
  EXPECT_NEAR(out[0].threshold / (k[1] + 0.2 * lambda(1) * (1 + kEps) * i1), 1.0, 1e-12);
  EXPECT_NEAR(out[1].value / (lambda(2) * (1 + kEps) * sqrt_j2), 1.0, 1e-12);
  EXPECT_NEAR(out[2].value / (lambda(4) * 0.99 * sqrt_j2), 1.0, 1e-12);
  EXPECT_NEAR(out[2].threshold / (k[4] + 0.2 * (lambda(4) * 0.99 * i1 - 0.3 * k[4])), 1.0, 1e-12);
  EXPECT_EQ(out[3].value, 0.0);
  EXPECT_LT(out[3].threshold, 0.0);

  // alpha = 0: pressure-independent, sqrt(J2) >= k.
  auto c0 = make("drucker_prager", "{alpha: 0}");
  Bench z = particles(*c0, 2);
  z.stress[0] = z.p.strength[0] / sqrt_j2 * (1 - kEps) * t + 5 * z.p.strength[0] * Mat3::Identity();
  z.stress[1] = z.p.strength[1] / sqrt_j2 * (1 + kEps) * t + 5 * z.p.strength[1] * Mat3::Identity();
  EXPECT_EQ(indices(select(*c0, z)), (std::vector<Index>{1}));
}
