// The boundary plugins: cylinder geometry, platen prescribed motion and the
// servo holding a target stress, checked against hand calculation and Hertz.
#include "test_support.hpp"

#include "../../plugins/boundaries/common/servo.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <frmdem/kernel/random.hpp>

using namespace frmdem;

namespace {

using test::sphere;

}  // namespace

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

// A boundary that must keep moving at 0.2 m/s to hold its stress (the
// target recedes at that speed; stress error = K x lag), with
// max_velocity 0.05 m/s. Alone, the limit caps the speed and the lag grows
// without bound; with integral_max_velocity the integral term carries the
// boundary at the target's speed, while the proportional part never
// exceeds max_velocity (so a jump in the error, as after a breakage event
// at the wall, moves it no faster than before).
TEST(Servo, TheIntegralLimitLetsABoundaryFollowFasterThanMaxVelocity) {
  // gain x K = 1e6 /s: the proportional part alone would close the lag in 1 us
  const double dt = 1e-7, need = 0.2, K = 1e10;
  auto follow = [&](const std::string& yaml, double& lag, double& worst_p) {
    boundaries::Servo servo;
    servo.configure(test::controls("servo_cylinder", yaml), true, "wall");
    double x = 0, v = 0;
    worst_p = 0;
    for (int s = 0; s < 200000; ++s) {  // 0.02 s: the target moves 4 mm
      const double error = K * (need * s * dt - x);
      v = servo.speed(error, 1.0, 0.0, dt);
      worst_p = std::max(worst_p, std::abs(v - servo.memory()));
      x += v * dt;
    }
    lag = need * 200000 * dt - x;
    return v;
  };
  double lag = 0, worst_p = 0;
  const double capped = follow("{mode: servo, stress: 1 MPa, gain: 1e-4, max_velocity: 0.05}", lag, worst_p);
  EXPECT_DOUBLE_EQ(capped, 0.05);
  EXPECT_NEAR(lag, (need - 0.05) * 0.02, 2e-4) << "the lag grows at the speed it lacks";
  const double freed =
      follow("{mode: servo, stress: 1 MPa, gain: 1e-4, max_velocity: 0.05, integral_max_velocity: 0.5}", lag, worst_p);
  EXPECT_NEAR(freed, need, 1e-3 * need);
  EXPECT_LT(std::abs(lag), 1e-5) << "steady lag: the integral term carries the speed";
  EXPECT_LE(worst_p, 0.05 * (1 + 1e-12)) << "the proportional part keeps max_velocity";
  // A jump of the error: the proportional part alone stays within its limit.
  boundaries::Servo servo;
  servo.configure(test::controls("servo_cylinder", "{mode: servo, stress: 1 MPa, gain: 1e-4, max_velocity: 0.05, "
                                                   "integral_max_velocity: 0.5}"),
                  true, "wall");
  const double jump = servo.speed(1e12, 1.0, 0.0, dt);
  EXPECT_NEAR(jump, 0.05 + 0.002 * 0.05, 1e-15) << "p clamped, plus one step of the integral";
}

// The threaded wall pass (each thread detects and computes its own range of
// particles, the lists joined in order) gives the bits of the one-thread
// pass: spheres thrown at a cylinder and a floor, with friction and gravity.
TEST(WallPass, TwoThreadsGiveTheBitsOfOne) {
  auto run = [](int threads, std::size_t& wall_contacts) {
    KernelSettings k;
    k.material.friction = 0.5;
    k.material.restitution = 0.5;
    k.gravity = Vec3(0, 0, -100);
    k.threads = threads;
    k.parallel_min_pairs = 0;  // the threaded passes even for this small specimen
    Simulation sim(k);
    CounterRng rng(3, 0);
    test::fcc_membrane_fill(sim, 0.5e-3, [&] { return 0.5e-3 * (0.85 + 0.1 * rng.uniform()); });
    for (std::size_t i = 0; i < sim.particles.size(); ++i) {
      const Vec3 x = sim.particles.pos[i];
      sim.particles.vel[i] = 0.5 * Vec3(x.x(), x.y(), 0) / 4.4e-3 + Vec3(0, 0, -0.2);  // outwards and down
    }
    sim.add_boundary("floor", test::make_boundary("platen", "{friction: 0.3}"));
    sim.add_boundary("wall", test::make_boundary("cylinder", "{radius: 4.6 mm, friction: 0.3}"));
    sim.init();
    wall_contacts = 0;
    for (int s = 0; s < 1500; ++s) {
      sim.step();
      wall_contacts += sim.boundary(0).state().contacts + sim.boundary(1).state().contacts;
    }
    std::vector<Vec3> out(2 * sim.particles.size());
    for (std::size_t i = 0; i < sim.particles.size(); ++i) {
      out[2 * sim.particles.id[i]] = sim.particles.pos[i];
      out[2 * sim.particles.id[i] + 1] = sim.particles.omega[i];
    }
    return out;
  };
  std::size_t c1 = 0, c2 = 0;
  const auto one = run(1, c1), two = run(2, c2);
  ASSERT_EQ(one.size(), two.size());
  EXPECT_GT(c1, 10000u) << "the walls were hardly touched: the comparison would be empty";
  EXPECT_EQ(c1, c2);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < one.size(); ++i) differ += one[i] != two[i];
  EXPECT_EQ(differ, 0u) << "2 threads differ from 1 thread";
}
