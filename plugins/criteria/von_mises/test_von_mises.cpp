// The von_mises criterion: its declarations, and the equivalent stress
// sqrt(3 J2) of hand-built average stresses (Eq. 6, compression positive)
// against its strength. The Weibull model it shares with every criterion is
// checked in tests/kinds/test_criteria.cpp.
#include "frmdem_test/criteria.hpp"

#include <gtest/gtest.h>

#include <numbers>
#include <string>
#include <vector>

using namespace frmdem;
using namespace frmdem::test;

TEST(VonMises, DeclaresItsStrengthAndNeeds) {
  const auto& info = registry().find(PluginKind::Criterion, "von_mises").info;
  auto def = [&](const std::string& param) -> std::string {
    for (const auto& s : info.params)
      if (s.name == param) return s.default_value.value_or("<required>");
    return "<missing>";
  };
  EXPECT_EQ(def("sigma_0"), "50 MPa");
  EXPECT_EQ(make_criterion("von_mises", "{}")->needs(), kNeedParticleStress);
}

TEST(VonMises, EquivalentStressOfUniaxialShearAndHydrostaticStates) {
  auto c = make_criterion("von_mises", "{}");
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
  auto weak = make_criterion("von_mises", "{sigma_0: 1e-3 Pa}");
  Bench w = particles(*weak, 10);
  for (Index i = 0; i < 10; ++i) w.stress[i] = cases[i].stress;
  EXPECT_EQ(indices(select(*weak, w)), (std::vector<Index>{0, 1, 2, 3, 4, 7, 8, 9}));
}
