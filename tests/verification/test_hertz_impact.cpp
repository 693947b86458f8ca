// Normal impacts against Hertz theory (Chung & Ooi 2011, tests 1 and 2) and
// the restitution the damping is set for.
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace frmdem;

namespace {

// Chung & Ooi test 1/2 material: E = 4.8e10 Pa, nu = 0.2, rho = 2800 kg/m^3, R = 0.01 m, v = 10 m/s.
constexpr double kE = 4.8e10, kNu = 0.2, kRho = 2800, kR = 0.01, kV = 10.0;

Material chung_ooi(double restitution) {
  Material m;
  m.density = kRho;
  m.shear_modulus = kE / (2 * (1 + kNu));
  m.poisson = kNu;
  m.friction = 0.0;
  m.restitution = restitution;
  return m;
}

struct Impact {
  double duration = 0, max_overlap = 0, max_force = 0, rebound_ratio = 0;
};

// Two equal spheres approaching at kV each way (sphere_wall: one sphere onto a fixed plane at kV).
Impact simulate(bool sphere_wall, double restitution) {
  KernelSettings k;
  k.material = chung_ooi(restitution);
  k.gravity = Vec3::Zero();
  const double mass = 4.0 / 3.0 * M_PI * kR * kR * kR * kRho;
  const double estar = k.material.e_star();
  const double rstar = sphere_wall ? kR : kR / 2, mstar = sphere_wall ? mass : mass / 2;
  const double kh = 4.0 / 3.0 * estar * std::sqrt(rstar);
  const double vrel = sphere_wall ? kV : 2 * kV;
  const double tc = 3.2181 * std::pow(mstar / kh, 0.4) * std::pow(vrel, -0.2);
  k.dt_fixed = tc / 4000;  // resolves the duration to well under 0.1 %
  k.skin = 1e-3;
  Simulation sim(k);
  ParticleInit a;
  a.radius = kR;
  a.density = kRho;
  if (sphere_wall) {
    a.pos = Vec3(0, 0, kR + 1e-6);
    a.vel = Vec3(0, 0, -kV);
    sim.add_particle(a);
    sim.add_boundary("floor", test::make_boundary("platen", "{point: [0, 0, 0], normal: [0, 0, 1], friction: 0}"));
  } else {
    a.pos = Vec3(-kR - 1e-6, 0, 0);
    a.vel = Vec3(kV, 0, 0);
    sim.add_particle(a);
    a.pos = Vec3(kR + 1e-6, 0, 0);
    a.vel = Vec3(-kV, 0, 0);
    sim.add_particle(a);
  }
  sim.init();
  Impact out;
  int touching_steps = 0;
  bool started = false;
  for (int s = 0; s < 20000; ++s) {
    sim.step();
    double overlap = 0, force = 0;
    if (sphere_wall) {
      const auto& wc = sim.wall_contacts(0);
      if (wc.size()) { overlap = wc.overlap[0]; force = wc.force[0].norm(); }
    } else if (sim.pair_contacts()) {
      overlap = 2 * kR - (sim.particles.pos[1] - sim.particles.pos[0]).norm();
      force = sim.pair_fn()[0];
    }
    if (overlap > 0) { started = true; ++touching_steps; }
    out.max_overlap = std::max(out.max_overlap, overlap);
    out.max_force = std::max(out.max_force, force);
    if (started && overlap <= 0) break;
  }
  out.duration = touching_steps * sim.dt();
  const Index i = sim.particles.index_of(0);
  out.rebound_ratio = sphere_wall ? sim.particles.vel[i].z() / kV : -sim.particles.vel[i].x() / kV;
  return out;
}

struct Theory {
  double duration, max_overlap, max_force;
};

Theory hertz(bool sphere_wall) {
  const Material m = chung_ooi(1.0);
  const double mass = 4.0 / 3.0 * M_PI * kR * kR * kR * kRho;
  const double rstar = sphere_wall ? kR : kR / 2, mstar = sphere_wall ? mass : mass / 2;
  const double vrel = sphere_wall ? kV : 2 * kV;
  const double kh = 4.0 / 3.0 * m.e_star() * std::sqrt(rstar);
  // 1/2 m* v^2 = 2/5 k d^(5/2); F = k d^(3/2); t_c = 3.2181 (m*/k)^(2/5) v^(-1/5).
  const double dmax = std::pow(1.25 * mstar * vrel * vrel / kh, 0.4);
  return {3.2181 * std::pow(mstar / kh, 0.4) * std::pow(vrel, -0.2), dmax, kh * std::pow(dmax, 1.5)};
}

}  // namespace

class HertzImpact : public ::testing::TestWithParam<bool> {};

TEST_P(HertzImpact, DurationOverlapAndForceMatchTheoryWithinOnePercent) {
  const bool wall = GetParam();
  const Impact sim = simulate(wall, 1.0);
  const Theory th = hertz(wall);
  std::printf("[ measured ] %s: duration %.6g / %.6g s, max overlap %.6g / %.6g m, max force %.6g / %.6g N "
              "(simulated / Hertz)\n",
              wall ? "sphere-wall" : "sphere-sphere", sim.duration, th.duration, sim.max_overlap, th.max_overlap,
              sim.max_force, th.max_force);
  EXPECT_NEAR(sim.duration / th.duration, 1.0, 0.01) << "duration " << sim.duration << " vs " << th.duration;
  EXPECT_NEAR(sim.max_overlap / th.max_overlap, 1.0, 0.01) << sim.max_overlap << " vs " << th.max_overlap;
  EXPECT_NEAR(sim.max_force / th.max_force, 1.0, 0.01) << sim.max_force << " vs " << th.max_force;
  EXPECT_NEAR(sim.rebound_ratio, 1.0, 1e-3);  // elastic: all the energy comes back
}

INSTANTIATE_TEST_SUITE_P(SphereSphereAndSphereWall, HertzImpact, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "SphereWall" : "SphereSphere"; });

class Restitution : public ::testing::TestWithParam<std::tuple<bool, double>> {};

TEST_P(Restitution, ReboundVelocityRatioWithinTwoPercentOfRequested) {
  const auto [wall, e] = GetParam();
  const Impact sim = simulate(wall, e);
  std::printf("[ measured ] %s e = %.2f: rebound ratio %.5f\n", wall ? "sphere-wall" : "sphere-sphere", e,
              sim.rebound_ratio);
  EXPECT_NEAR(sim.rebound_ratio / e, 1.0, 0.02) << "requested " << e << ", got " << sim.rebound_ratio;
}

INSTANTIATE_TEST_SUITE_P(ChungOoi, Restitution,
                         ::testing::Combine(::testing::Values(false, true), ::testing::Values(0.2, 0.5, 0.9)),
                         [](const auto& info) {
                           return std::string(std::get<0>(info.param) ? "SphereWall" : "SphereSphere") + "_e" +
                                  std::to_string(static_cast<int>(std::get<1>(info.param) * 10));
                         });

TEST(RestitutionInversion, DampingReproducesRequestedRestitution) {
  for (double e : {0.1, 0.3, 0.5, 0.7, 0.95}) {
    EXPECT_NEAR(restitution_for_damping(damping_for_restitution(e)), e, 1e-6);
  }
  EXPECT_DOUBLE_EQ(damping_for_restitution(1.0), 0.0);
  EXPECT_THROW(damping_for_restitution(0.0), std::invalid_argument);
  // Velocity-independence is what makes one eta valid for every impact: the
  // undamped dimensionless contact lasts 3.2181 (Hertz), and e falls as eta grows.
  EXPECT_GT(restitution_for_damping(0.5), restitution_for_damping(1.0));
}
