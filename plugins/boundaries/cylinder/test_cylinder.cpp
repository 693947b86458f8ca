// The cylinder boundary: overlap and normal from the axis distance, checked
// by hand, and detect_some against detect.
#include "frmdem_test/detect_some.hpp"
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace frmdem;
using namespace frmdem::test;

TEST(CylinderBoundary, OverlapAndNormalFromTheAxisDistance) {
  auto cyl = test::make_boundary("cylinder", "{radius: 10 mm, center: [1 mm, 0, 0]}");
  Particles p;
  p.add(sphere(Vec3(0.001 + 0.0095 * std::cos(0.3), 0.0095 * std::sin(0.3), 0.02), 0.001));  // 0.5 mm into the wall
  p.add(sphere(Vec3(0.001, 0.0085, -0.05), 0.001));                                           // 0.5 mm clear
  p.add(sphere(Vec3(0.001, 0.0, 0.0), 0.001));                                                // on the axis
  WallContacts wc;
  cyl->detect(p, wc);
  ASSERT_EQ(wc.size(), 1u);
  EXPECT_EQ(wc.particle[0], 0u);
  EXPECT_NEAR(wc.overlap[0], 0.0005, 1e-12);
  EXPECT_NEAR(wc.normal[0].x(), -std::cos(0.3), 1e-12);  // pointing back to the axis
  EXPECT_NEAR(wc.normal[0].y(), -std::sin(0.3), 1e-12);
  EXPECT_NEAR(wc.normal[0].z(), 0.0, 1e-12);
}

TEST(DetectSome, CylinderFixedRadius) {
  Rng rng(202);
  auto b = test::make_boundary("cylinder", "{radius: 10 mm, center: [1 mm, -2 mm, 0], axis: [0.1, 0.05, 1]}");
  const Vec3 c(0.001, -0.002, 0), ax(0.1, 0.05, 1);
  check_detect_some(*b, in_cylinder(c, ax, 0.01, 400, rng),
                    [&](double r, Rng& g) { return on_cylinder(c, ax, 0.01, r, g); }, rng, false);
}
