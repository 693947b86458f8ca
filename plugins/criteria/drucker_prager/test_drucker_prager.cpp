// The drucker_prager criterion: its declarations, defaults that agree with
// von_mises in uniaxial compression, and the cone sqrt(J2) = k + alpha I1 on
// hand-built average stresses (Eq. 6, compression positive) with
// hand-computed invariants. The Weibull model it shares with every criterion
// is checked in tests/kinds/test_criteria.cpp.
#include "frmdem_test/criteria.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

using namespace frmdem;
using namespace frmdem::test;

TEST(DruckerPrager, DeclaresItsStrengthAndNeeds) {
  const auto& info = registry().find(PluginKind::Criterion, "drucker_prager").info;
  auto def = [&](const std::string& param) -> std::string {
    for (const auto& s : info.params)
      if (s.name == param) return s.default_value.value_or("<required>");
    return "<missing>";
  };
  EXPECT_EQ(def("sigma_0"), "18.87 MPa");
  EXPECT_EQ(def("alpha"), "0.2");
  EXPECT_EQ(make_criterion("drucker_prager", "{}")->needs(), kNeedParticleStress);
}

// Its default k reaches the strength at the uniaxial average stress at d_0
// of von_mises's default (50 MPa), so swapping criteria keeps the scale.
TEST(DruckerPrager, DefaultsAgreeWithVonMisesInUniaxialCompression) {
  const double sc_vm = 50e6, sc_dp = 18.87e6;
  // Within the rounding of the default to four digits.
  EXPECT_NEAR(sc_dp / (1 / std::numbers::sqrt3 - 0.2) / sc_vm, 1.0, 4e-4);
  // ... and so its strengths at one seed are those of von_mises, scaled.
  auto vm = make_criterion("von_mises", "{}");
  auto c = make_criterion("drucker_prager", "{}");
  Bench a = particles(*vm, 50), b = particles(*c, 50);
  for (Index i = 0; i < 50; ++i) EXPECT_NEAR(b.p.strength[i] / a.p.strength[i], sc_dp / sc_vm, 1e-12);
}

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
  auto c = make_criterion("drucker_prager", "{}");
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
  auto c0 = make_criterion("drucker_prager", "{alpha: 0}");
  Bench z = particles(*c0, 2);
  z.stress[0] = z.p.strength[0] / sqrt_j2 * (1 - kEps) * t + 5 * z.p.strength[0] * Mat3::Identity();
  z.stress[1] = z.p.strength[1] / sqrt_j2 * (1 + kEps) * t + 5 * z.p.strength[1] * Mat3::Identity();
  EXPECT_EQ(indices(select(*c0, z)), (std::vector<Index>{1}));
}
