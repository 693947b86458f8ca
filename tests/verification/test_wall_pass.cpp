// The kernel's threaded wall pass against its one-thread pass, on real
// boundary plugins (platen, cylinder).
#include "frmdem_test/support.hpp"

#include <frmdem/kernel/random.hpp>

#include <gtest/gtest.h>

#include <vector>

using namespace frmdem;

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
