// The overlap layout: the DFM centres with radii scaled by (1/phi)^(1/3),
// so volume and mass are kept at once and the 36 formerly tangent pairs
// overlap. What every layout must do is checked in tests/kinds/test_layouts.cpp.
#include "frmdem_test/layouts.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace frmdem::test {
namespace {

TEST(Overlap, InfoAndDefaults) {
  const auto& info = registry().find(PluginKind::Layout, "overlap").info;
  EXPECT_EQ(info.version, "1.0");
  ASSERT_EQ(info.params.size(), 1u);
  EXPECT_EQ(info.params[0].name, "orientation");
}

TEST(Overlap, AsksForNoRelaxation) {
  const Relaxation r = make_layout("overlap", "{}")->relaxation();
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.velocity_limit, 0);
  EXPECT_EQ(r.dt_factor, 1.0);
}

TEST(Overlap, VolumeAndMassConservedAtOnce) {
  auto l = make_layout("overlap", "{}");
  for (double R : {2.5e-3, 1e-5}) {
    Parent p = parent(R);
    const auto d = split(*l, p, 9);
    double volume = 0, mass = 0;
    for (const auto& x : d) {
      EXPECT_EQ(x.final_radius, x.radius);  // no relaxation
      EXPECT_EQ(x.density, p.density);
      volume += 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
      mass += x.density * 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
    }
    const double V = 4.0 / 3.0 * std::numbers::pi * cube(R);
    EXPECT_NEAR(volume / V, 1, 1e-12);
    EXPECT_NEAR(mass / (p.density * V), 1, 1e-12);
  }
}

TEST(Overlap, RadiiScaledAndPairOverlaps) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make_layout("dfm", "{orientation: fixed}"), p, 0);
  const auto d = split(*make_layout("overlap", "{orientation: fixed}"), p, 0);
  for (int i = 0; i < 14; ++i) EXPECT_NEAR(d[i].radius / ref[i].radius, kScale, 1e-5);
  const double s = d[0].radius / ref[0].radius;
  EXPECT_NEAR(s, std::cbrt(1 / pairs(ref, R, false).fraction), 1e-14);  // from the geometry, not hard-coded

  // The 36 formerly tangent pairs now overlap by (r_a + r_b)(s - 1); nothing else does.
  const Pairs o = pairs(d, R, false);
  EXPECT_EQ(o.tangent, 0);
  EXPECT_EQ(o.overlapping, 36);
  int checked = 0;
  for (int a = 0; a < 14; ++a)
    for (int b = a + 1; b < 14; ++b) {
      const double dist = (ref[a].offset - ref[b].offset).norm();
      if (std::abs(dist - (ref[a].radius + ref[b].radius)) > 1e-9 * R) continue;
      ++checked;
      EXPECT_NEAR(d[a].radius + d[b].radius - dist, (ref[a].radius + ref[b].radius) * (s - 1), 1e-15);
    }
  EXPECT_EQ(checked, 36);
  // Largest: two neighbouring axis spheres, 2 (sqrt2 - 1) (1.24049 - 1) R = 0.19923 R.
  const double hand = 2 * kAxis * (kScale - 1) * R;
  EXPECT_NEAR(o.max_overlap, hand, 5e-6 * R);
  EXPECT_NEAR(o.max_overlap, 2 * kAxis * (s - 1) * R, 1e-15);
  EXPECT_NEAR(o.max_overlap / R, 0.19923, 1e-5);
  // And they reach beyond the parent: (2 - sqrt2) R + 1.24049 (sqrt2 - 1) R = 1.09961 R.
  EXPECT_NEAR(o.max_reach, (kAxisDist + kAxis * s) * R, 1e-15);
  EXPECT_NEAR(o.max_reach / R, 1.09961, 1e-5);
}

}  // namespace
}  // namespace frmdem::test
