// Sliding to rolling on a frictional plane, energy conservation of elastic
// spheres in a box, and bit-identical determinism across runs and threads.
#include "frmdem_test/support.hpp"

#include <frmdem/kernel/random.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>

using namespace frmdem;

TEST(SlidingSphere, ReachesRollingAtFiveSeventhsOfInitialSpeedAtTheoreticalTime) {
  // v(t) = v0 - mu g t and omega R = 5/2 mu g t meet at t* = 2 v0 / (7 mu g), v* = 5/7 v0.
  const double R = 0.005, rho = 2790, mu = 0.3, g = 9.81, v0 = 1.0;
  KernelSettings k;
  k.material.density = rho;
  k.material.shear_modulus = 8e7;
  k.material.poisson = 0.3;
  k.material.friction = mu;
  k.material.restitution = 0.3;  // settles the normal bounce quickly
  k.gravity = Vec3(0, 0, -g);
  k.dt_safety = 0.1;
  Simulation sim(k);
  const double mass = 4.0 / 3.0 * M_PI * R * R * R * rho;
  const double kh = 4.0 / 3.0 * k.material.e_star() * std::sqrt(R);
  const double d_static = std::pow(mass * g / kh, 2.0 / 3.0);
  ParticleInit p;
  p.radius = R;
  p.density = rho;
  p.pos = Vec3(0, 0, R - d_static);
  p.vel = Vec3(v0, 0, 0);
  sim.add_particle(p);
  sim.add_boundary("floor", test::make_boundary("platen", fmt::format("{{friction: {}}}", mu)));
  sim.init();
  const double t_theory = 2 * v0 / (7 * mu * g);
  double t_roll = -1, v_roll = 0;
  while (sim.time() < 2 * t_theory) {
    sim.step();
    const double slip = sim.particles.vel[0].x() - sim.particles.omega[0].y() * R;
    if (t_roll < 0 && slip <= 1e-3 * v0) {
      t_roll = sim.time();
      v_roll = sim.particles.vel[0].x();
    }
  }
  ASSERT_GT(t_roll, 0) << "never reached rolling";
  std::printf("[ measured ] rolling at t = %.6g s (theory %.6g), v = %.6g m/s (theory %.6g)\n", t_roll, t_theory,
              v_roll, 5.0 / 7.0 * v0);
  EXPECT_NEAR(v_roll / (5.0 / 7.0 * v0), 1.0, 0.01) << "v at rolling " << v_roll;
  EXPECT_NEAR(t_roll / t_theory, 1.0, 0.01) << "t at rolling " << t_roll << " vs " << t_theory;
  // Once rolling, it keeps rolling at 5/7 v0 (no rolling resistance).
  EXPECT_NEAR(sim.particles.vel[0].x() / (5.0 / 7.0 * v0), 1.0, 0.01);
}

namespace {

std::unique_ptr<Simulation> box_of_spheres(int n, double restitution, double friction, std::uint64_t seed,
                                           int threads, double dt_safety = 0.2) {
  KernelSettings k;
  k.material.density = 2790;
  k.material.shear_modulus = 8e7;
  k.material.poisson = 0.3;
  k.material.friction = friction;
  k.material.restitution = restitution;
  k.gravity = Vec3::Zero();
  k.threads = threads;
  k.parallel_min_pairs = 0;  // the threaded pair pass even for this small box
  k.dt_safety = dt_safety;
  auto sim = std::make_unique<Simulation>(k);
  // Spheres on a jittered lattice in a 10 mm box, random velocities of ~1 m/s.
  const double L = 0.01;
  const int side = static_cast<int>(std::ceil(std::cbrt(n)));
  const double pitch = L / side;
  int made = 0;
  for (int a = 0; a < side && made < n; ++a)
    for (int b = 0; b < side && made < n; ++b)
      for (int c = 0; c < side && made < n; ++c, ++made) {
        CounterRng rng(seed, made);
        ParticleInit p;
        p.radius = pitch * rng.uniform(0.25, 0.45);
        p.density = 2790;
        p.pos = Vec3((a + 0.5) * pitch, (b + 0.5) * pitch, (c + 0.5) * pitch);
        p.vel = Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
        sim->add_particle(p);
      }
  const char* walls[6][2] = {{"[0, 0, 0]", "[1, 0, 0]"},    {"[0.01, 0, 0]", "[-1, 0, 0]"},
                             {"[0, 0, 0]", "[0, 1, 0]"},    {"[0, 0.01, 0]", "[0, -1, 0]"},
                             {"[0, 0, 0]", "[0, 0, 1]"},    {"[0, 0, 0.01]", "[0, 0, -1]"}};
  for (int w = 0; w < 6; ++w)
    sim->add_boundary("wall" + std::to_string(w),
                      test::make_boundary("platen", fmt::format("{{point: {}, normal: {}, friction: {}}}", walls[w][0],
                                                                walls[w][1], friction)));
  sim->init();
  return sim;
}

}  // namespace

TEST(EnergyConservation, UndampedElasticSpheresInABoxDriftBelow1e4Over1e5Steps) {
  // Velocity Verlet is symplectic, but the Hertz force has no smooth onset, so
  // each impact leaves an O((dt / t_contact)^2) error; at 0.2 x Rayleigh that is
  // ~1e-3 over this run, at 0.05 x Rayleigh (~70 steps per impact) it is ~5e-5.
  auto sim = box_of_spheres(64, 1.0, 0.0, 7, 1, 0.05);
  const double e0 = sim->kinetic_energy() + sim->elastic_energy();
  double worst = 0;
  std::size_t collisions = 0;
  for (int s = 0; s < 100000; ++s) {
    sim->step();
    if (s % 1000 == 999) {
      const double e = sim->kinetic_energy() + sim->elastic_energy();
      worst = std::max(worst, std::abs(e - e0) / e0);
      collisions += sim->pair_contacts() + sim->wall_contact_count();
    }
  }
  std::printf("[ measured ] largest relative energy error over 1e5 steps: %.3g\n", worst);
  EXPECT_GT(collisions, 0u) << "the spheres never met: the test would prove nothing";
  EXPECT_LT(worst, 1e-4) << "relative energy drift";
}

namespace {

// A frictional, damped, gravity-driven scene that exercises every force path.
std::vector<Vec3> settle(int threads, int steps, bool magnitudes = true) {
  auto sim = box_of_spheres(300, 0.5, 0.5, 11, threads);
  sim->set_gravity(Vec3(0, 0, -100));
  sim->record_pair_magnitudes(magnitudes);
  for (int s = 0; s < steps; ++s) sim->step();
  if (!magnitudes) {
    EXPECT_THROW(sim->pair_fn(), std::logic_error);
    EXPECT_THROW(sim->unbalanced_force_ratio(), std::logic_error);
  }
  std::vector<Vec3> out(sim->particles.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[sim->particles.id[i]] = sim->particles.pos[i];
  return out;
}

}  // namespace

TEST(Determinism, SameRunTwiceIsBitIdenticalAndTwoThreadsEqualOne) {
  const auto a = settle(1, 3000), b = settle(1, 3000), c = settle(2, 3000);
  // Without the pairs' force magnitudes (frmdem bench's setting), 1 and 2 threads: the same motion.
  const auto d = settle(1, 3000, false), e = settle(2, 3000, false);
  ASSERT_EQ(a.size(), 300u);
  std::size_t differ_ab = 0, differ_ac = 0, differ_ad = 0, differ_ae = 0;
  double moved = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    differ_ab += a[i] != b[i];
    differ_ac += a[i] != c[i];
    differ_ad += a[i] != d[i];
    differ_ae += a[i] != e[i];
  }
  auto fresh = box_of_spheres(300, 0.5, 0.5, 11, 1);
  for (std::size_t i = 0; i < a.size(); ++i) moved = std::max(moved, (a[i] - fresh->particles.pos[i]).norm());
  EXPECT_GT(moved, 1e-4) << "nothing moved: the comparison would be empty";
  EXPECT_EQ(differ_ab, 0u) << "two identical runs differ";
  EXPECT_EQ(differ_ac, 0u) << "2 threads differ from 1 thread";
  EXPECT_EQ(differ_ad, 0u) << "1 thread without pair magnitudes differs";
  EXPECT_EQ(differ_ae, 0u) << "2 threads without pair magnitudes differ";
}
