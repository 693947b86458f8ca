// The platen boundary: a disc limits its contacts, a plane holds what is
// pressed through it, prescribed motion, the servo holding a target stress
// against Hertz, and detect_some against detect while it moves.
#include "frmdem_test/detect_some.hpp"
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace frmdem;
using namespace frmdem::test;

TEST(PlatenBoundary, DiscRadiusLimitsContactsAndPrescribedVelocityMovesThePlane) {
  auto plat = test::make_boundary("platen", "{point: [0, 0, 5 mm], normal: [0, 0, -1], radius: 4 mm}");
  plat->control(test::controls("platen", "{mode: velocity, velocity: 0.1 m/s}"));
  Particles p;
  p.add(sphere(Vec3(0.0, 0.0, 0.0045), 0.001));   // under the disc, 0.5 mm overlap
  p.add(sphere(Vec3(0.005, 0.0, 0.0045), 0.001)); // outside the disc radius
  WallContacts wc;
  plat->detect(p, wc);
  ASSERT_EQ(wc.size(), 1u);
  EXPECT_NEAR(wc.overlap[0], 0.0005, 1e-12);
  EXPECT_NEAR(wc.normal[0].z(), -1.0, 1e-15);
  for (int s = 0; s < 100; ++s) plat->advance(StepInfo{s * 1e-5, 1e-5, static_cast<std::uint64_t>(s)});
  const BoundaryState st = plat->state();
  EXPECT_NEAR(st.position.z(), 0.005 - 0.1 * 1e-3, 1e-12);  // moved 0.1 mm towards the particles
  EXPECT_NEAR(st.velocity.z(), -0.1, 1e-15);
  EXPECT_NEAR(st.get("offset"), 1e-4, 1e-12);
  EXPECT_NEAR(st.area, M_PI * 16e-6, 1e-15);
}

// A plane is a half-space: a sphere pressed past it is still touching, with
// the whole depth as overlap; a disc is a plate with another side.
TEST(PlatenBoundary, APlaneHoldsWhatIsPressedThroughItADiscDoesNot) {
  auto plane = test::make_boundary("platen", "{point: [0, 0, 5 mm], normal: [0, 0, -1]}");
  auto disc = test::make_boundary("platen", "{point: [0, 0, 5 mm], normal: [0, 0, -1], radius: 4 mm}");
  Particles p;
  p.add(sphere(Vec3(0.0, 0.0, 0.0045), 0.001));  // 0.5 mm into it
  p.add(sphere(Vec3(0.001, 0.0, 0.0065), 0.001)); // centre 1.5 radii behind: 2.5 mm overlap
  p.add(sphere(Vec3(0.002, 0.0, 0.0035), 0.001)); // 0.5 mm clear
  WallContacts wp, wd;
  plane->detect(p, wp);
  disc->detect(p, wd);
  ASSERT_EQ(wp.size(), 2u);
  EXPECT_EQ(wp.particle[1], 1u);
  EXPECT_NEAR(wp.overlap[0], 0.0005, 1e-12);
  EXPECT_NEAR(wp.overlap[1], 0.0025, 1e-12);
  EXPECT_NEAR(wp.normal[1].z(), -1.0, 1e-15) << "pushed back towards the specimen";
  ASSERT_EQ(wd.size(), 1u);
  EXPECT_EQ(wd.particle[0], 0u);
  // detect_some is the same test.
  WallContacts ws;
  const Index which[2] = {1, 2};
  plane->detect_some(p, which, ws);
  ASSERT_EQ(ws.size(), 1u);
  EXPECT_NEAR(ws.overlap[0], 0.0025, 1e-12);
}

TEST(PlatenBoundary, ServoHoldsTheTargetStressOnASphereAtTheHertzOverlap) {
  // One sphere between a fixed floor and a servo platen pressing down with
  // sigma over area A: in equilibrium F = sigma A = k delta^(3/2) at each wall.
  const double R = 1e-3, sigma = 1e5, A = 1e-5;  // F = 1 N
  KernelSettings k;
  k.material.restitution = 0.2;
  k.material.local_damping = 0.5;
  k.gravity = Vec3::Zero();
  Simulation sim(k);
  sim.add_particle(sphere(Vec3(0, 0, R), R));
  sim.add_boundary("floor", test::make_boundary("platen", "{friction: 0.2}"));
  sim.add_boundary("top", test::make_boundary("platen", "{point: [0, 0, 2.02 mm], normal: [0, 0, -1], area: 1e-5}"));
  sim.boundary(1).control(test::controls("platen", "{mode: servo, stress: 100 kPa, gain: 2e-6, max_velocity: 0.05}"));
  sim.init();
  for (int s = 0; s < 200000; ++s) sim.step();
  const BoundaryState top = sim.boundary(1).state();
  EXPECT_NEAR(top.stress / sigma, 1.0, 0.01) << "servo stress " << top.stress;
  const double kh = 4.0 / 3.0 * k.material.e_star() * std::sqrt(R);
  const double delta = std::pow(sigma * A / kh, 2.0 / 3.0);
  // The gap between the walls is 2R minus the two Hertz overlaps.
  EXPECT_NEAR((top.position.z() - (2 * R - 2 * delta)) / delta, 0.0, 0.01) << "platen at " << top.position.z();
  EXPECT_NEAR(-sim.boundary(0).state().force.z(), sigma * A, 0.01 * sigma * A);  // the floor carries it too
}

TEST(DetectSome, PlatenPlaneAndDiscMovingAtAVelocity) {
  Rng rng(101);
  const Vec3 point(0.001, -0.002, 0.003), normal(0.1, -0.2, 1.0);
  for (const double disc : {0.0, 0.008}) {
    SCOPED_TRACE(disc > 0 ? "disc" : "plane");
    auto b = test::make_boundary(
        "platen", fmt::format("{{point: [1 mm, -2 mm, 3 mm], normal: [0.1, -0.2, 1], radius: {}}}", disc));
    b->control(test::controls("platen", "{mode: velocity, velocity: 0.1 m/s}"));
    b->advance(StepInfo{0, 1e-6, 0});  // moving: wall_velocity is not zero
    const Vec3 moved = point + 1e-7 * normal.normalized();
    ASSERT_NEAR(b->state().velocity.norm(), 0.1, 1e-12);
    check_detect_some(*b, around_plane(point, normal, 400, rng),
                      [&](double r, Rng& g) { return on_plane(moved, normal, disc > 0 ? 0.9 * disc : 0.01, r, g); },
                      rng, true);
  }
}
