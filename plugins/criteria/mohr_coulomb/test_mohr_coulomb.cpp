// The mohr_coulomb criterion: its declarations, defaults that agree with
// von_mises in uniaxial compression, and the shear line and tension cutoff
// on hand-built average stresses (Eq. 6, compression positive) with
// hand-computed principal stresses. The Weibull model it shares with every
// criterion is checked in tests/kinds/test_criteria.cpp.
#include "frmdem_test/criteria.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

using namespace frmdem;
using namespace frmdem::test;

TEST(MohrCoulomb, DeclaresItsStrengthAndNeeds) {
  const auto& info = registry().find(PluginKind::Criterion, "mohr_coulomb").info;
  auto def = [&](const std::string& param) -> std::string {
    for (const auto& s : info.params)
      if (s.name == param) return s.default_value.value_or("<required>");
    return "<missing>";
  };
  EXPECT_EQ(def("sigma_0"), "14.43 MPa");
  EXPECT_EQ(def("friction_angle"), "30 deg");
  EXPECT_EQ(def("tension_cutoff_ratio"), "0.1");
  EXPECT_EQ(make_criterion("mohr_coulomb", "{}")->needs(), kNeedParticleStress);
}

// Its default cohesion reaches the strength at the uniaxial average stress
// at d_0 of von_mises's default (50 MPa), so swapping criteria keeps the scale.
TEST(MohrCoulomb, DefaultsAgreeWithVonMisesInUniaxialCompression) {
  const double sc_vm = 50e6, sc_mc = 14.43e6;
  const double phi = std::numbers::pi / 6;
  // Within the rounding of the default to four digits.
  EXPECT_NEAR(2 * sc_mc * std::cos(phi) / (1 - std::sin(phi)) / sc_vm, 1.0, 4e-4);
  // ... and so its strengths at one seed are those of von_mises, scaled.
  auto vm = make_criterion("von_mises", "{}");
  auto c = make_criterion("mohr_coulomb", "{}");
  Bench a = particles(*vm, 50), b = particles(*c, 50);
  for (Index i = 0; i < 50; ++i) EXPECT_NEAR(b.p.strength[i] / a.p.strength[i], sc_mc / sc_vm, 1e-12);
}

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
  auto c = make_criterion("mohr_coulomb", "{}");  // phi = 30 deg, cutoff 0.1 c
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
    auto c = make_criterion("mohr_coulomb", fmt::format("{{friction_angle: {} deg, tension_cutoff_ratio: 0}}", deg));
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
  auto c = make_criterion("mohr_coulomb", "{}");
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
  auto plain = make_criterion("mohr_coulomb", "{tension_cutoff_ratio: 0}");
  Bench q = particles(*plain, 5);
  ASSERT_EQ(q.p.strength, r.p.strength);  // same seed and ids
  for (Index i = 0; i < 5; ++i) q.stress[i] = r.stress[i];
  const auto out2 = select(*plain, q);
  ASSERT_EQ(indices(out2), (std::vector<Index>{3}));
  EXPECT_NEAR(out2[0].value / (10.2 * s[3]), 1.0, 1e-12);
  EXPECT_NEAR(out2[0].threshold / (s[3] * (std::sqrt(3.0) + 4.9)), 1.0, 1e-12);
}
