// The mass_scaled layout: the DFM packing itself, its density raised by
// 1/phi so mass is kept and volume is not. What every layout must do is
// checked in tests/kinds/test_layouts.cpp.
#include "frmdem_test/layouts.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace frmdem::test {
namespace {

TEST(MassScaled, InfoAndDefaults) {
  const auto& info = registry().find(PluginKind::Layout, "mass_scaled").info;
  EXPECT_EQ(info.version, "1.0");
  ASSERT_EQ(info.params.size(), 1u);
  EXPECT_EQ(info.params[0].name, "orientation");
}

TEST(MassScaled, AsksForNoRelaxation) {
  const Relaxation r = make_layout("mass_scaled", "{}")->relaxation();
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.velocity_limit, 0);
  EXPECT_EQ(r.dt_factor, 1.0);
}

TEST(MassScaled, InsertsTheDfmPackingInEveryOrientation) { expect_inserts_the_dfm_packing("mass_scaled"); }

TEST(MassScaled, MassConservedVolumeNot) {
  auto l = make_layout("mass_scaled", "{}");
  const auto ref = split(*make_layout("dfm", "{}"), parent(), 21);
  for (double R : {2.5e-3, 1e-5}) {
    const Parent p = parent(R);
    const auto d = split(*l, p, 21);
    double volume = 0, mass = 0;
    for (const auto& x : d) {
      EXPECT_EQ(x.final_radius, x.radius);
      volume += 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
      mass += x.density * 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
    }
    const double V = 4.0 / 3.0 * std::numbers::pi * cube(R);
    EXPECT_NEAR(mass / (p.density * V), 1, 1e-12);
    EXPECT_NEAR(volume / V, kPhi, 1e-5);
    EXPECT_NEAR(d[0].density, p.density / kPhi, 1e-5 * p.density / kPhi);  // 5325.9 kg/m^3
    EXPECT_NEAR(d[0].density * (volume / V), p.density, 1e-12 * p.density);
  }
  const auto d = split(*l, parent(), 21);
  for (int i = 0; i < 14; ++i) {
    EXPECT_EQ(d[i].offset, ref[i].offset);
    EXPECT_EQ(d[i].radius, ref[i].radius);
  }
}

}  // namespace
}  // namespace frmdem::test
