// Optional physics (rolling resistance, local damping), the time step
// following the smallest radius, and particles added/removed mid-run.
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace frmdem;

namespace {

KernelSettings table2() {
  KernelSettings k;
  k.material.density = 2790;
  k.material.shear_modulus = 8e7;
  k.material.poisson = 0.3;
  k.material.friction = 0.57;
  k.material.restitution = 0.3;
  return k;
}

using test::sphere;

}  // namespace

TEST(RollingResistance, RollingSphereDeceleratesAtFiveSeventhsMuRG) {
  // Constant rolling torque mu_r R Fn on a sphere rolling without slip:
  // (m + I/R^2) a = -mu_r Fn  ->  a = -(5/7) mu_r g.
  const double R = 0.005, g = 9.81, mur = 0.05, v0 = 0.5;
  KernelSettings k = table2();
  k.material.rolling_friction = mur;
  k.gravity = Vec3(0, 0, -g);
  k.dt_safety = 0.1;
  Simulation sim(k);
  const double mass = 4.0 / 3.0 * M_PI * R * R * R * 2790;
  const double kh = 4.0 / 3.0 * k.material.e_star() * std::sqrt(R);
  const double d_static = std::pow(mass * g / kh, 2.0 / 3.0);
  ParticleInit p = sphere(Vec3(0, 0, R - d_static), R, Vec3(v0, 0, 0));
  p.omega = Vec3(0, v0 / R, 0);  // already rolling
  sim.add_particle(p);
  sim.add_boundary("floor", test::make_boundary("platen", "{friction: 0.57}"));
  sim.init();
  const double t_end = 0.5 * v0 / (5.0 / 7.0 * mur * g);  // half-way to rest
  while (sim.time() < 0.02) sim.step();                     // let the static overlap settle
  const double t1 = sim.time(), v1 = sim.particles.vel[0].x();
  while (sim.time() < t_end) sim.step();
  const double a = (sim.particles.vel[0].x() - v1) / (sim.time() - t1);
  std::printf("[ measured ] rolling deceleration %.6g m/s^2 (theory %.6g)\n", a, -5.0 / 7.0 * mur * g);
  EXPECT_NEAR(a / (-5.0 / 7.0 * mur * g), 1.0, 0.02) << "deceleration " << a;
}

TEST(LocalDamping, FreeFallAcceleratesAtOneMinusAlphaTimesG) {
  // Cundall damping removes alpha |F| against the velocity: a = g (1 - alpha).
  const double alpha = 0.3, g = 9.81;
  KernelSettings k = table2();
  k.material.local_damping = alpha;
  k.gravity = Vec3(0, 0, -g);
  Simulation sim(k);
  sim.add_particle(sphere(Vec3::Zero(), 0.001, Vec3(0, 0, -0.1)));
  sim.init();
  for (int s = 0; s < 10000; ++s) sim.step();
  const double a = (sim.particles.vel[0].z() + 0.1) / sim.time();
  EXPECT_NEAR(a / (-g * (1 - alpha)), 1.0, 1e-9);
}

TEST(TimeStep, FollowsTheSmallestRadiusWhenParticlesAreAddedAndRemoved) {
  KernelSettings k = table2();
  k.gravity = Vec3::Zero();
  Simulation sim(k);
  sim.add_particle(sphere(Vec3(0, 0, 0), 1e-3));
  sim.add_particle(sphere(Vec3(0.01, 0, 0), 1.5e-3));
  sim.init();
  const double dt_big = sim.dt();
  EXPECT_NEAR(dt_big, 0.2 * rayleigh_dt(1e-3, 2790, 8e7, 0.3), 1e-18);
  // Rayleigh: pi R sqrt(rho/G) / (0.1631 nu + 0.8766), by hand for R = 1 mm.
  EXPECT_NEAR(dt_big, 0.2 * M_PI * 1e-3 * std::sqrt(2790 / 8e7) / (0.1631 * 0.3 + 0.8766), 1e-15);
  const Index small = sim.add_particle(sphere(Vec3(0.02, 0, 0), 0.25e-3));
  sim.step();
  EXPECT_NEAR(sim.dt() / dt_big, 0.25, 1e-12);
  sim.remove_particle(small);
  sim.step();
  EXPECT_NEAR(sim.dt() / dt_big, 1.0, 1e-12);
}

TEST(AddRemove, WallHistoryAndContactsFollowParticlesThroughSwapAndPop) {
  // Three spheres resting on a frictional floor, pushed sideways; removing the
  // first moves the last into its slot, and its wall spring must come along.
  KernelSettings k = table2();
  k.gravity = Vec3(0, 0, -9.81);
  Simulation sim(k);
  for (int i = 0; i < 3; ++i) sim.add_particle(sphere(Vec3(0.01 * i, 0, 0.001 - 1e-7), 0.001));
  sim.add_boundary("floor", test::make_boundary("platen", "{friction: 0.57}"));
  sim.init();
  for (int s = 0; s < 2000; ++s) {
    for (std::size_t i = 0; i < sim.particles.size(); ++i) sim.particles.force[i].x() += 1e-6;  // a small push
    sim.step();
  }
  const Id last_id = sim.particles.id[2];
  const Vec3 f_before = sim.wall_contacts(0).force[2];
  sim.remove_particle(0);
  ASSERT_EQ(sim.particles.index_of(last_id), 0u);
  for (std::size_t i = 0; i < sim.particles.size(); ++i) sim.particles.force[i].x() += 1e-6;
  sim.step();
  // The same sphere, now at index 0, still has its wall contact and a tangential force of the same sign.
  const auto& wc = sim.wall_contacts(0);
  ASSERT_EQ(wc.size(), 2u);
  EXPECT_EQ(wc.particle[0], 0u);
  EXPECT_NEAR(wc.force[0].z(), f_before.z(), 1e-3 * std::abs(f_before.z()));
  // Lost history would restart the tangential spring from zero.
  ASSERT_LT(f_before.x(), -1e-7);  // rolling: friction = 2/7 of the (half-step) push of 0.5 uN
  EXPECT_NEAR(wc.force[0].x() / f_before.x(), 1.0, 0.05);
  EXPECT_EQ(sim.particles.size(), 2u);
  EXPECT_FALSE(sim.check_health().has_value());
}

TEST(Health, NonFiniteStateAndEscapedParticlesAreDiagnosed) {
  KernelSettings k = table2();
  k.gravity = Vec3::Zero();
  k.domain_lo = Vec3::Constant(-1);
  k.domain_hi = Vec3::Constant(1);
  Simulation sim(k);
  sim.add_particle(sphere(Vec3(0, 0, 0), 1e-3));
  sim.add_particle(sphere(Vec3(0.5, 0, 0), 1e-3, Vec3(1e4, 0, 0)));
  sim.init();
  EXPECT_FALSE(sim.check_health().has_value());
  for (int s = 0; s < 200 && !sim.check_health(); ++s) sim.step();
  auto bad = sim.check_health();
  ASSERT_TRUE(bad.has_value());
  EXPECT_NE(bad->what.find("particle 1 left the domain"), std::string::npos) << bad->what;
  sim.particles.pos[0].y() = std::nan("");
  bad = sim.check_health();
  ASSERT_TRUE(bad.has_value());
  EXPECT_NE(bad->what.find("particle 0 has a non-finite state"), std::string::npos) << bad->what;
}

// The run's thread count reaches the neighbour build: --threads 1 next to
// other runs must not wake a second thread there (it did, through OpenMP's
// default, and spun at the build's barrier on a busy machine).
TEST(Threads, TheNeighbourBuildUsesTheKernelsThreadCount) {
  Simulation one;
  EXPECT_EQ(one.neighbors.threads(), 1);
  one.set_threads(2);
  EXPECT_EQ(one.neighbors.threads(), 2);
  KernelSettings ks;
  ks.threads = 2;
  Simulation two(ks);
  EXPECT_EQ(two.neighbors.threads(), 2);
}
