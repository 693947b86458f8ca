// The kernel's breakage pipeline: local force and neighbour updates against
// full recomputation and brute force, volume and mass bookkeeping, the
// expansion relaxation against the overlap layout, thread independence.
#include "frmdem_test/support.hpp"

#include <frmdem/io/checkpoint.hpp>
#include <frmdem/kernel/random.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <set>
#include <utility>

using namespace frmdem;

namespace {

std::shared_ptr<Layout> layout(const std::string& type, const std::string& yaml = "{}") {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Layout, type).info;
  return reg.make_layout(type, config::validate(YAML::Load(yaml), info.params, "<test>", type));
}

std::shared_ptr<Criterion> criterion(const std::string& type, const std::string& yaml = "{}") {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Criterion, type).info;
  return reg.make_criterion(type, config::validate(YAML::Load(yaml), info.params, "<test>", type));
}

// A strength no particle reaches: the tests choose who breaks.
constexpr const char* kUnbreakable = "{sigma_lim_0: 1e30 Pa}";
// Grains that break in a loaded lattice; their fragments (< 1.3 mm) do not.
constexpr const char* kWeak = "{sigma_lim_0: 2 MPa, weibull_modulus: 3, d_lim: 1.3 mm}";

BreakageSetup setup(const std::string& lay, const std::string& lay_yaml = "{}",
                    const std::string& crit_yaml = "{}") {
  BreakageSetup b;
  b.criterion = criterion("max_contact_force", crit_yaml);
  b.layout = layout(lay, lay_yaml);
  b.criterion_name = "max_contact_force";
  b.layout_name = lay;
  b.seed = 7;
  // Far below the force floor the kernel keeps nothing to break with: tests
  // that choose who breaks ask it to.
  b.always_armed = crit_yaml == kUnbreakable;
  return b;
}

// Spheres of 0.8-1.2 mm on a 2 mm lattice, overlapping where big ones meet, in
// a fixed cylinder between two fixed platens: loaded contacts from the first step.
constexpr double kLattice = 2e-3;

void walls(Simulation& sim, int n_side, int layers, double mu = 0.2) {
  const double a = kLattice;
  const double R = 0.5 * a * n_side + 0.2e-3;
  sim.add_boundary("floor", test::make_boundary("platen", fmt::format("{{point: [0, 0, -1.1 mm], friction: {}}}", mu)));
  sim.add_boundary("top", test::make_boundary("platen", fmt::format("{{point: [0, 0, {} m], normal: [0, 0, -1], "
                                                                    "friction: {}}}",
                                                                    a * layers - 0.9e-3, mu)));
  sim.add_boundary("wall", test::make_boundary("cylinder", fmt::format("{{radius: {} m, friction: {}}}", R, mu)));
}

void fill(Simulation& sim, int n_side, int layers, std::uint64_t seed = 3, double mu_wall = 0.2) {
  const double a = kLattice;
  walls(sim, n_side, layers, mu_wall);
  CounterRng rng(seed, 1);
  for (int z = 0; z < layers; ++z)
    for (int y = 0; y < n_side; ++y)
      for (int x = 0; x < n_side; ++x) {
        const Vec3 c(a * (x - 0.5 * (n_side - 1)), a * (y - 0.5 * (n_side - 1)), a * z);
        sim.add_particle(test::sphere(c, rng.uniform(0.8e-3, 1.2e-3)));
      }
}

double solid(const Particles& p) {
  double v = 0;
  for (double r : p.radius) v += 4.0 / 3.0 * std::numbers::pi * r * r * r;
  return v;
}

double total_mass(const Particles& p) {
  double m = 0;
  for (double x : p.mass) m += x;
  return m;
}

// The most loaded particle, by its largest normal contact force.
Index most_loaded(const Simulation& sim) {
  const auto& f = sim.max_normal_force();
  return static_cast<Index>(std::max_element(f.begin(), f.end()) - f.begin());
}

std::set<std::pair<Id, Id>> touching_pairs_brute(const Particles& p) {
  std::set<std::pair<Id, Id>> s;
  for (const auto& pr : brute_force_pairs(p, 0.0)) s.insert(pr);
  return s;
}

std::set<std::pair<Id, Id>> listed_pairs(const Simulation& sim) {
  std::set<std::pair<Id, Id>> s;
  const auto& p = sim.particles;
  for (std::size_t k = 0; k < sim.neighbors.size(); ++k) {
    const Id a = p.id[sim.neighbors.pi[k]], b = p.id[sim.neighbors.pj[k]];
    s.insert({std::min(a, b), std::max(a, b)});
  }
  return s;
}


}  // namespace

// Frictionless and without damping, contact forces depend on positions only,
// so the forces the local update leaves must equal a full pass on the same state.
TEST(Breakage, LocalForceUpdateEqualsAFullForcePass) {
  Material m;
  m.friction = 0;
  m.restitution = 1;
  for (const std::string lay : {"dfm", "overlap", "expansion"}) {
    KernelSettings ks;
    ks.material = m;
    Simulation sim(ks);
    fill(sim, 5, 4, 3, 0.0);
    sim.set_breakage(setup(lay, "{}", kUnbreakable));
    sim.init();
    for (int s = 0; s < 50; ++s) sim.step();
    // Break three loaded particles, one of them touching a wall.
    std::vector<FailingParticle> which;
    const Index i0 = most_loaded(sim);
    which.push_back({i0, 1, 1});
    // One on the floor, so the boundaries' contact lists must be updated too.
    const auto& floor = sim.wall_contacts(0);
    ASSERT_GT(floor.size(), 0u);
    if (floor.particle[0] != i0) which.push_back({floor.particle[0], 1, 1});
    for (Index i = 0; i < sim.particles.size() && which.size() < 3; ++i)
      if (i != i0 && i != which.back().index && sim.max_normal_force()[i] > 0 && (i % 7 == 0))
        which.push_back({i, 1, 1});
    const std::size_t n0 = sim.particles.size();
    ASSERT_EQ(sim.break_particles(which), 3u);
    ASSERT_EQ(sim.particles.size(), n0 + 3 * 13);

    // The same state, forces from scratch.
    Simulation ref(ks);
    walls(ref, 5, 4, 0.0);
    for (std::size_t i = 0; i < sim.particles.size(); ++i) {
      ParticleInit p = test::sphere(sim.particles.pos[i], sim.particles.radius[i], sim.particles.vel[i]);
      p.density = sim.particles.density[i];
      p.omega = sim.particles.omega[i];
      ref.add_particle(p);
    }
    ref.init();
    double fscale = 0, worst = 0;
    for (std::size_t i = 0; i < ref.particles.size(); ++i) fscale = std::max(fscale, ref.particles.force[i].norm());
    for (std::size_t i = 0; i < ref.particles.size(); ++i) {
      worst = std::max(worst, (sim.particles.force[i] - ref.particles.force[i]).norm());
      worst = std::max(worst, 1e-3 * (sim.particles.torque[i] - ref.particles.torque[i]).norm());
    }
    EXPECT_LT(worst, 1e-10 * fscale) << lay << ": largest force " << fscale << " N";
    // Measurements read the boundaries' contact lists: they must hold the daughters, not the parents.
    EXPECT_EQ(sim.wall_contact_count(), ref.wall_contact_count()) << lay;
    EXPECT_NEAR(sim.elastic_energy() / ref.elastic_energy(), 1.0, 1e-12) << lay;
    std::printf("[ measured ] %s: local vs full force pass, worst difference %.3g of the largest force %.4g N\n",
                lay.c_str(), worst / fscale, fscale);
  }
}

// After local insertions the Verlet list must still hold every touching pair,
// step after step, until the next build.
TEST(Breakage, NeighbourListHoldsEveryContactAfterLocalInserts) {
  KernelSettings ks;
  Simulation sim(ks);
  fill(sim, 5, 4);
  sim.set_breakage(setup("expansion", "{}", kUnbreakable));
  sim.set_local_damping(0.7);
  sim.init();
  for (int s = 0; s < 3000; ++s) sim.step();  // calm enough for the list to outlive a few steps
  sim.set_local_damping(0);
  const auto builds0 = sim.neighbors.builds();
  std::vector<FailingParticle> which = {{most_loaded(sim), 1, 1}};
  sim.break_particles(which);
  which = {{static_cast<Index>(sim.particles.size() / 3), 1, 1}};
  sim.break_particles(which);
  EXPECT_GT(sim.neighbors.size(), sim.neighbors.built_pairs()) << "pairs were added locally";
  int checked_local = 0;
  for (int s = 0; s < 300; ++s) {
    const auto brute = touching_pairs_brute(sim.particles);
    const auto listed = listed_pairs(sim);
    for (const auto& pr : brute) ASSERT_TRUE(listed.count(pr)) << "pair " << pr.first << "-" << pr.second << " missing at step " << s;
    if (sim.neighbors.builds() == builds0) ++checked_local;
    sim.step();
  }
  std::printf("[ measured ] %d steps checked on the locally updated list before the next build\n", checked_local);
  EXPECT_GE(checked_local, 2) << "the local list was exercised before a rebuild";
}

// Bookkeeping: the solid volume and mass change by exactly the events' sums.
TEST(Breakage, VolumeAndMassChangeByTheSumOfTheEvents) {
  for (const std::string lay : {"dfm", "expansion", "overlap", "mass_scaled"}) {
    Simulation sim;
    fill(sim, 5, 4);
    // Weak grains (1.6-2.4 mm) break from the lattice's initial overlaps; with
    // d_lim = 1.3 mm their daughters (at most 1.24 mm, grown) never do.
    sim.set_breakage(setup(lay, "{}", kWeak));
    const double v0 = solid(sim.particles), m0 = total_mass(sim.particles);
    sim.init();  // may break already; counted below
    double dv = 0, dm = 0, dv_removed = 0, dm_removed = 0;
    std::size_t events = 0, removed = 0;
    std::vector<BreakageRecord> all;
    auto count = [&](const std::vector<BreakageRecord>& rs) {
      for (const auto& r : rs) {
        if (r.removed) {  // an engulfed fragment taken out as fines: in the balance, not an event
          dv_removed -= r.volume_before;
          dm_removed -= r.mass_before;
          ++removed;
          continue;
        }
        dv += r.volume_after - r.volume_before;
        dm += r.mass_after - r.mass_before;
        ++events;
        all.push_back(r);
      }
    };
    count(sim.breakage_events());  // the first force pass, in init()
    for (int s = 0; s < 200; ++s) {
      sim.step();
      count(sim.breakage_events());  // those of this step's force pass
    }
    ASSERT_GT(events, 10u) << lay;
    std::size_t small = 0, daughters = 0;
    for (const auto& r : all) {
      small += 2 * r.parent_radius < 1.3e-3;
      daughters += r.generation > 0;
    }
    EXPECT_EQ(small, 0u) << "a particle below d_lim broke";
    EXPECT_EQ(daughters, 0u) << "a daughter (all below d_lim) broke";
    EXPECT_NEAR((solid(sim.particles) - v0 - dv - dv_removed) / v0, 0.0, 1e-9) << lay;
    EXPECT_NEAR((total_mass(sim.particles) - m0 - dm - dm_removed) / m0, 0.0, 1e-9) << lay;
    EXPECT_NEAR(sim.breakage_totals().volume_lost, -(dv + dv_removed), 1e-12 * v0);
    EXPECT_NEAR(sim.breakage_totals().volume_removed, -dv_removed, 1e-12 * v0);
    EXPECT_EQ(sim.breakage_totals().events, events);
    EXPECT_EQ(sim.breakage_totals().removed, removed);
    std::printf("[ measured ] %s: %zu events, volume change %.4e m^3 (%.3f %% of the solid), mass change %.4e kg; "
                "%zu engulfed fragments removed (%.3f %% of the solid)\n",
                lay.c_str(), events, dv, 100 * dv / v0, dm, removed, -100 * dv_removed / v0);
    if (lay == "dfm" || lay == "mass_scaled") {
      double parents = 0;  // every event keeps the 52.386 % of its parent that the 14 daughters fill
      for (const auto& r : all) parents += r.volume_before;
      EXPECT_NEAR(dv / parents, -(1 - 0.52386), 2e-5) << lay;
    }
    if (lay == "expansion" || lay == "overlap") {
      EXPECT_NEAR(dv / v0, 0.0, 1e-12);
    }
    if (lay == "mass_scaled") {
      EXPECT_NEAR(dm / m0, 0.0, 1e-12);
    }
  }
}

// Table 1 against Li et al.'s overlap layout on the same parent in the same
// packing: relaxing in local steps leaves the specimen with less kinetic plus
// elastic energy, and the event injects less.
TEST(Breakage, ExpansionLeavesLessEnergyThanOverlap) {
  double left[2] = {0, 0}, injected[2] = {0, 0};
  const char* names[2] = {"expansion", "overlap"};
  for (int k = 0; k < 2; ++k) {
    Simulation sim;
    fill(sim, 5, 4);
    sim.set_breakage(setup(names[k], "{}", kUnbreakable));
    sim.init();
    for (int s = 0; s < 50; ++s) sim.step();
    const double before = sim.kinetic_energy() + sim.elastic_energy();
    const Index i = most_loaded(sim);
    const double vparent = 4.0 / 3.0 * std::numbers::pi * std::pow(sim.particles.radius[i], 3);
    std::vector<FailingParticle> which = {{i, 1, 1}};
    ASSERT_EQ(sim.break_particles(which), 1u);
    const BreakageRecord& r = sim.breakage_events().back();
    EXPECT_NEAR(r.volume_after / vparent, 1.0, 0.005) << names[k];
    left[k] = sim.kinetic_energy() + sim.elastic_energy();
    injected[k] = (r.kinetic_after + r.elastic_after) - (r.kinetic_before + r.elastic_before);
    // The event's own balance is the specimen's change.
    EXPECT_NEAR(injected[k], left[k] - before, 1e-9 * before) << names[k];
    std::printf("[ measured ] %s: parent %.4g mm; specimen kinetic + elastic %.5e J before, %.5e J left after; "
                "event injected %.4e J, %d local steps\n",
                names[k], 2e3 * r.parent_radius, before, left[k], injected[k], r.local_steps);
  }
  EXPECT_LT(left[0], left[1]);
  EXPECT_LT(injected[0], 0.75 * injected[1]);
}

// Daughters carry lineage and strengths; the parent's id is gone; the time
// step follows the new smallest radius.
TEST(Breakage, LineageStrengthAndTimeStep) {
  Simulation sim;
  fill(sim, 4, 3);
  sim.set_breakage(setup("dfm", "{}", kUnbreakable));
  sim.init();
  sim.step();
  const double dt0 = sim.dt(), rmin0 = sim.particles.min_radius();
  const Index i = most_loaded(sim);
  const Id pid = sim.particles.id[i];
  const double R = sim.particles.radius[i];
  std::vector<FailingParticle> which = {{i, 1, 1}};
  sim.break_particles(which);
  const BreakageRecord& r = sim.breakage_events().back();
  EXPECT_EQ(sim.particles.index_of(pid), kNoIndex);
  for (int q = 0; q < r.daughters; ++q) {
    const Index d = sim.particles.index_of(r.first_daughter + q);
    ASSERT_NE(d, kNoIndex);
    EXPECT_EQ(sim.particles.parent[d], pid);
    EXPECT_EQ(sim.particles.generation[d], 1);
    EXPECT_GT(sim.particles.strength[d], 0);
  }
  EXPECT_NEAR(r.min_daughter_radius, 0.230093 * R, 1e-6 * R);
  const double rd = r.min_daughter_radius;
  sim.step();
  // The Rayleigh step is proportional to the smallest radius.
  EXPECT_DOUBLE_EQ(sim.particles.min_radius(), rd);
  EXPECT_NEAR(sim.dt() / dt0, rd / rmin0, 1e-12);
}

// Breakage does not make results depend on the thread count.
TEST(Breakage, OneAndTwoThreadsAgreeBitForBit) {
  std::vector<Vec3> pos[2];
  std::uint64_t events[2] = {0, 0};
  for (int t = 0; t < 2; ++t) {
    Simulation sim;
    fill(sim, 5, 4);
    sim.set_threads(t + 1);
    sim.set_parallel_min_pairs(0);  // the threaded pair pass even for this small lattice
    sim.set_breakage(setup("expansion", "{}", kWeak));
    sim.init();
    for (int s = 0; s < 300; ++s) sim.step();
    events[t] = sim.breakage_totals().events;
    for (std::size_t i = 0; i < sim.particles.size(); ++i) pos[t].push_back(sim.particles.pos[i]);
  }
  ASSERT_GT(events[0], 0u);
  EXPECT_EQ(events[0], events[1]);
  ASSERT_EQ(pos[0].size(), pos[1].size());
  for (std::size_t i = 0; i < pos[0].size(); ++i) ASSERT_EQ(pos[0][i], pos[1][i]) << i;
}


// The force floor (Criterion::force_floor): a lattice of touching 1 mm
// spheres pressed by a platen at 0.1 m/s, forces ramping from zero past the
// weakest grains' F' (2 MPa x pi R^2 sin^2 30 deg = 1.57 N characteristic).
void pressed_lattice(Simulation& sim, bool always_armed) {
  sim.set_gravity(Vec3::Zero());
  const double a = kLattice, R = 7e-3;  // clear of the corner grains (5.66 mm + 1 mm)
  sim.add_boundary("floor", test::make_boundary("platen", "{point: [0, 0, -1.05 mm]}"));
  auto top = test::make_boundary("platen", fmt::format("{{point: [0, 0, {} m], normal: [0, 0, -1]}}", 3 * a + 1.05e-3));
  top->control(test::controls("platen", "{mode: velocity, velocity: 0.1 m/s}"));
  sim.add_boundary("top", top);
  sim.add_boundary("wall", test::make_boundary("cylinder", fmt::format("{{radius: {} m}}", R)));
  for (int z = 0; z < 4; ++z)
    for (int y = 0; y < 5; ++y)
      for (int x = 0; x < 5; ++x) sim.add_particle(test::sphere(Vec3(a * (x - 2), a * (y - 2), a * z), 1e-3));
  BreakageSetup b = setup("expansion", "{}", kWeak);
  b.always_armed = always_armed;
  sim.set_breakage(b);
  sim.init();
}

// Until half the floor no per-pair data is kept and nothing is selected;
// from there on the steps are armed, so the run is bit-identical to one that
// keeps everything every step, and no check was deferred.
TEST(Breakage, ForceFloorSkipsWorkAndChangesNoBitWhereForcesRamp) {
  std::vector<Vec3> pos[2];
  std::uint64_t events[2] = {0, 0}, deferred[2] = {9, 9};
  int unarmed_steps = 0, steps_to_first = -1;
  for (int armed = 0; armed < 2; ++armed) {
    Simulation sim;
    pressed_lattice(sim, armed == 1);
    for (int s = 0; s < 3000; ++s) {
      sim.step();
      if (armed == 1 || steps_to_first >= 0) continue;
      if (sim.breakage_totals().events > 0) steps_to_first = s;
      else if (sim.max_normal_force().empty()) ++unarmed_steps;
    }
    events[armed] = sim.breakage_totals().events;
    deferred[armed] = sim.breakage_totals().deferred_checks;
    for (std::size_t i = 0; i < sim.particles.size(); ++i) pos[armed].push_back(sim.particles.pos[i]);
  }
  ASSERT_GT(events[0], 0u);
  EXPECT_EQ(events[0], events[1]);
  EXPECT_EQ(deferred[0], 0u);
  EXPECT_EQ(deferred[1], 0u);
  // The approach and most of the loading ran unarmed.
  EXPECT_GT(unarmed_steps, steps_to_first / 2) << "first event at step " << steps_to_first;
  EXPECT_LT(unarmed_steps, steps_to_first) << "armed before the first event";
  ASSERT_EQ(pos[0].size(), pos[1].size());
  for (std::size_t i = 0; i < pos[0].size(); ++i) ASSERT_EQ(pos[0][i], pos[1][i]) << i;
  std::printf("[ measured ] %llu events; %d of the %d steps before the first ran without per-pair data\n",
              static_cast<unsigned long long>(events[0]), unarmed_steps, steps_to_first);
}

// A kernel state saved before the force floor (version 1: no last largest
// force, no deferred count) still loads, and continues as the same state saved
// now does (it starts armed, which changes nothing where forces ramp).
TEST(Breakage, KernelStateOfVersion1StillLoads) {
  Simulation sim;
  pressed_lattice(sim, false);
  // Loaded, none near failure yet; a state is saved right after a neighbour build.
  for (int s = 0; s < 300 || !sim.checkpointable(); ++s) sim.step();
  ASSERT_EQ(sim.breakage_totals().events, 0u);
  ckpt::Writer w;
  sim.save_state(w);
  std::string v2 = w.bytes(), v1 = v2;
  // magic, 5 doubles and 3 counters, 2 flags, 8 totals; then the two words v1 has not.
  const std::size_t at = 8 + 8 * 8 + 2 + 8 * 8;
  v1.erase(at, 16);
  const std::uint64_t magic1 = 0x314c4e524b4d5246ULL;  // "FRMKRNL1"
  std::memcpy(v1.data(), &magic1, 8);
  const auto dir = std::filesystem::temp_directory_path() / ("frmdem_kernel_v1_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  std::vector<Vec3> pos[2];
  for (int k = 0; k < 2; ++k) {
    const auto file = dir / (k == 0 ? "v1.bin" : "v2.bin");
    std::ofstream(file, std::ios::binary) << (k == 0 ? v1 : v2);
    Simulation again;
    pressed_lattice(again, false);
    ckpt::Reader r(file);
    again.load_state(r);
    EXPECT_EQ(again.step_count(), sim.step_count());
    for (int s = 0; s < 1000; ++s) again.step();
    EXPECT_GT(again.breakage_totals().events, 0u);
    for (std::size_t i = 0; i < again.particles.size(); ++i) pos[k].push_back(again.particles.pos[i]);
  }
  std::filesystem::remove_all(dir);
  ASSERT_EQ(pos[0].size(), pos[1].size());
  for (std::size_t i = 0; i < pos[0].size(); ++i) ASSERT_EQ(pos[0][i], pos[1][i]) << i;
}

// A force that jumps from zero past the floor in one step (a 1 m/s impact on
// grains of 1 Pa strength) is acted on one step late, and counted.
TEST(Breakage, ForceFloorDefersAJumpPastItByOneStep) {
  std::uint64_t event_step[2] = {0, 0}, deferred[2] = {9, 9};
  for (int armed = 0; armed < 2; ++armed) {
    Simulation sim;
    sim.set_gravity(Vec3::Zero());
    sim.add_particle(test::sphere(Vec3::Zero(), 1e-3));
    sim.add_particle(test::sphere(Vec3(2.001e-3, 0, 0), 1e-3, Vec3(-1, 0, 0)));
    BreakageSetup b = setup("dfm", "{}", "{sigma_lim_0: 1 Pa}");
    b.always_armed = armed == 1;
    sim.set_breakage(b);
    sim.init();
    for (int s = 0; s < 2000 && sim.breakage_totals().events == 0; ++s) {
      sim.step();
      if (!sim.breakage_events().empty()) event_step[armed] = sim.breakage_events().front().step;
    }
    ASSERT_GT(sim.breakage_totals().events, 0u);
    deferred[armed] = sim.breakage_totals().deferred_checks;
  }
  EXPECT_EQ(deferred[0], 1u);
  EXPECT_EQ(deferred[1], 0u);
  EXPECT_EQ(event_step[0], event_step[1] + 1);
}

// breakage.max_particles stops the step before an event would pass it, and
// the message says what reached it and both ways on; at the limit exactly
// the event goes through (two grains, one DFM event: 2 + 13 = 15).
TEST(Breakage, MaxParticlesStopsBeforeAnEventWouldPassIt) {
  for (const std::size_t limit : {14u, 15u}) {
    Simulation sim;
    sim.set_gravity(Vec3::Zero());
    ParticleInit anvil = test::sphere(Vec3::Zero(), 1e-3);
    anvil.flags |= kFlagUnbreakable;  // one event, not two
    sim.add_particle(anvil);
    sim.add_particle(test::sphere(Vec3(2.001e-3, 0, 0), 1e-3, Vec3(-1, 0, 0)));
    BreakageSetup b = setup("dfm", "{}", "{sigma_lim_0: 1 Pa}");
    b.always_armed = true;
    b.max_particles = limit;
    sim.set_breakage(b);
    sim.init();
    std::string error;
    try {
      for (int s = 0; s < 2000 && sim.breakage_totals().events == 0; ++s) sim.step();
    } catch (const std::runtime_error& e) {
      error = e.what();
    }
    if (limit == 14) {
      EXPECT_NE(error.find("breakage.max_particles = 14 reached: 1 particle(s) failing at 2 particles after 0 events"),
                std::string::npos)
          << error;
      EXPECT_NE(error.find("raise breakage.max_particles"), std::string::npos) << error;
      EXPECT_EQ(sim.particles.size(), 2u);
      EXPECT_EQ(sim.breakage_totals().events, 0u);
    } else {
      EXPECT_EQ(error, "");
      EXPECT_EQ(sim.particles.size(), 15u);
      EXPECT_EQ(sim.breakage_totals().events, 1u);
      EXPECT_FALSE(sim.check_health().has_value());
    }
  }
}

// Far below the floor a caller cannot break particles: nothing was kept to
// take their contacts off the neighbours with, and the kernel says so.
TEST(Breakage, BreakingFromOutsideFarBelowTheFloorIsRefused) {
  Simulation sim;
  fill(sim, 5, 4);
  BreakageSetup b = setup("dfm", "{}", kUnbreakable);
  b.always_armed = false;
  sim.set_breakage(b);
  sim.init();
  sim.step();
  sim.step();
  EXPECT_TRUE(sim.max_normal_force().empty());
  const std::vector<FailingParticle> which = {{0, 1, 1}};
  EXPECT_THROW(sim.break_particles(which), std::logic_error);
}

// An event's cost must not grow with the specimen: the same breakage in a
// lattice of ~3 000 and of ~30 000 spheres (expansion, the costliest layout).
TEST(Breakage, EventCostDoesNotGrowWithSpecimenSize) {
  double per_event[2] = {0, 0};
  std::size_t sizes[2] = {0, 0};
  const int sides[2] = {14, 30};
  const int layers[2] = {15, 33};
  for (int c = 0; c < 2; ++c) {
    Simulation sim;
    fill(sim, sides[c], layers[c]);
    sim.set_breakage(setup("expansion", "{}", kUnbreakable));
    sim.init();
    sim.step();
    sizes[c] = sim.particles.size();
    // The same 40 interior lattice sites in both: broken one at a time, each
    // timed from the call to its return (neighbour, force and relaxation work).
    std::vector<Index> sites;
    for (int k = 0; k < 40; ++k) {
      const int x = 3 + k % 5, y = 3 + (k / 5) % 4, z = 3 + k / 20;
      sites.push_back(static_cast<Index>((z * sides[c] + y) * sides[c] + x));
    }
    double best = 1e300;
    for (int rep = 0; rep < 3; ++rep) {  // the least disturbed of three batches (noisy machines)
      const auto t0 = std::chrono::steady_clock::now();
      for (int k = 0; k < 8; ++k) {
        std::vector<FailingParticle> which = {{sites[rep * 8 + k], 1, 1}};
        ASSERT_EQ(sim.break_particles(which), 1u);
      }
      best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 8);
    }
    per_event[c] = best;
  }
  std::printf("[ measured ] one expansion event: %.3g ms at %zu particles, %.3g ms at %zu particles (ratio %.2f)\n",
              1e3 * per_event[0], sizes[0], 1e3 * per_event[1], sizes[1], per_event[1] / per_event[0]);
  // O(N) per event would give ~10x here.
  EXPECT_LT(per_event[1] / per_event[0], 3.0);
}

// A burst: 200 grains of a loaded 360-grain specimen break in one call (one
// step), with each layout; then 2000 steps. No state goes non-finite, no
// particle is lost or leaves the walls, the energy the burst injects is what
// its records report, and the specimen calms down afterwards instead of
// running away.
TEST(Breakage, BurstOf200EventsInOneStepStaysBoundedWithEveryLayout) {
  const int n_side = 10, layers = 6;
  const double a = kLattice, R = 0.5 * a * n_side + 0.2e-3;
  for (const std::string lay : {"dfm", "expansion", "overlap", "mass_scaled"}) {
    Simulation sim;
    walls(sim, n_side, layers);
    CounterRng rng(11, 1);
    for (int z = 0; z < layers; ++z)
      for (int y = 0; y < n_side; ++y)
        for (int x = 0; x < n_side; ++x) {
          const Vec3 c(a * (x - 0.5 * (n_side - 1)), a * (y - 0.5 * (n_side - 1)), a * z);
          if (std::hypot(c.x(), c.y()) < R - 1.2e-3) sim.add_particle(test::sphere(c, rng.uniform(0.8e-3, 1.2e-3)));
        }
    // Damped, as every straining stage of a run is; breakage only where the test says.
    sim.set_local_damping(0.3);
    sim.set_breakage(setup(lay, "{}", kUnbreakable));
    sim.init();
    for (int s = 0; s < 50; ++s) sim.step();
    const std::size_t n0 = sim.particles.size();
    ASSERT_GE(n0, 300u);
    const double m0 = total_mass(sim.particles);
    // The 200 most loaded grains: neighbours of neighbours, the worst case for the layouts.
    std::vector<Index> order(n0);
    for (std::size_t i = 0; i < n0; ++i) order[i] = static_cast<Index>(i);
    const auto& f = sim.max_normal_force();
    std::sort(order.begin(), order.end(), [&](Index x, Index y) { return f[x] > f[y]; });
    std::vector<FailingParticle> which;
    for (int k = 0; k < 200; ++k) which.push_back({order[k], 1, 1});
    const double before = sim.kinetic_energy() + sim.elastic_energy();
    ASSERT_EQ(sim.break_particles(which), 200u) << lay;
    double injected = 0, dm = 0;
    int daughters = 0;
    double born_overlap = 0;
    for (const auto& r : sim.breakage_events()) {
      born_overlap = std::max(born_overlap, r.max_overlap_after);
      injected += (r.kinetic_after + r.elastic_after) - (r.kinetic_before + r.elastic_before);
      dm += r.mass_after - r.mass_before;
      daughters += r.daughters;
    }
    const double after = sim.kinetic_energy() + sim.elastic_energy();
    EXPECT_NEAR(injected, after - before, 1e-9 * std::max(before, after)) << lay << ": the records are the change";
    EXPECT_EQ(sim.particles.size(), n0 - 200 + static_cast<std::size_t>(daughters)) << lay;
    // The overlap layout's daughters overlap by design (siblings by 0.24 (r_a + r_b); more where neighbouring
    // parents both grew), and the 2.8 J it injects here squeezes them further for a few steps: measured 0.65 of
    // the smaller radius after the first step, 0.86 at the sixth, 0.12 by step 200. It runs under the guard
    // the paper-scale examples use (output.max_overlap: 1); the other layouts under the default 0.5.
    sim.step();
    const double left_overlap = sim.max_overlap_ratio();
    if (lay == "overlap") sim.set_max_overlap(1.0);
    double peak = after;
    std::size_t lost = 0;
    for (int s = 1; s < 2000; ++s) {
      sim.step();
      ASSERT_FALSE(sim.check_health().has_value()) << lay << " step " << s << ": " << sim.check_health()->what;
      for (const auto& r : sim.breakage_events()) lost += r.removed;
      peak = std::max(peak, sim.kinetic_energy() + sim.elastic_energy());
    }
    const double end = sim.kinetic_energy() + sim.elastic_energy();
    // Every particle is accounted for (engulfed fragments are removed as fines, with a record) and inside.
    EXPECT_EQ(sim.particles.size() + lost, n0 - 200 + static_cast<std::size_t>(daughters)) << lay;
    EXPECT_NEAR(total_mass(sim.particles) + sim.breakage_totals().mass_removed, m0 + dm, 1e-12 * m0) << lay;
    double vmax = 0;
    for (std::size_t i = 0; i < sim.particles.size(); ++i) {
      const Vec3& x = sim.particles.pos[i];
      EXPECT_LT(std::hypot(x.x(), x.y()), R) << lay << ": particle " << sim.particles.id[i] << " left the cylinder";
      EXPECT_GT(x.z(), -1.1e-3) << lay;
      EXPECT_LT(x.z(), a * layers - 0.9e-3) << lay;
      vmax = std::max(vmax, sim.particles.vel[i].norm());
    }
    // Bounded: with fixed walls and damping no step may add energy to what the burst left; a blow-up would.
    EXPECT_LE(peak, after * (1 + 1e-6)) << lay;
    EXPECT_LT(end, 0.1 * after) << lay;
    std::printf("[ measured ] %s: %zu grains, 200 events -> %d daughters; kinetic + elastic %.4e J before, %.4e J "
                "after (injected %+.4e J), peak %.4e J, %.4e J after 2000 steps; %zu engulfed removed; max speed "
                "%.3g m/s; largest overlap at birth %.3f, after the burst %.3f of the smaller radius\n",
                lay.c_str(), n0, daughters, before, after, injected, peak, end, lost, vmax, born_overlap, left_overlap);
  }
}

namespace {
// Steps a breaking lattice whose new daughters leave at 50 m/s in random
// directions (the fastest fragments of the paper-scale runs move at 15-43
// m/s), checking after every step that the list is complete: every pair
// absent from it is r + r' + skin apart at the references, and no particle
// is past its skin. Returns the run's neighbour counts.
NeighborCounts run_fast_fragments(double refresh_share, int steps, bool check, std::size_t& events,
                                  std::size_t& checked) {
  KernelSettings ks;
  ks.refresh_share = refresh_share;
  Simulation sim(ks);
  fill(sim, 6, 5);
  sim.set_breakage(setup("dfm", "{}", kWeak));
  sim.set_local_damping(0.3);
  sim.init();
  CounterRng rng(5, 2);
  events = 0;
  checked = 0;
  for (int s = 0; s < steps; ++s) {
    sim.step();
    for (const auto& r : sim.breakage_events()) {
      if (r.removed) continue;
      ++events;
      for (int q = 0; q < r.daughters; ++q) {
        const Index k = sim.particles.index_of(r.first_daughter + Id(q));
        if (k == kNoIndex) continue;
        const Vec3 dir(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
        sim.particles.vel[k] = 50.0 * dir.normalized();
      }
    }
    if (!check) continue;
    const Particles& p = sim.particles;
    const NeighborList& nl = sim.neighbors;
    std::set<std::pair<Id, Id>> listed;
    for (std::size_t k = 0; k < nl.size(); ++k) listed.insert(std::minmax(p.id[nl.pi[k]], p.id[nl.pj[k]]));
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double moved = (p.pos[i] - nl.reference_position(i)).norm() +
                           std::max(0.0, p.radius[i] - nl.reference_radius(i));
      EXPECT_LE(moved, 0.5 * nl.skin() * (1 + 1e-12)) << "step " << s << ": particle " << p.id[i] << " past its skin";
      for (std::size_t j = i + 1; j < p.size(); ++j) {
        const double cut = nl.reference_radius(i) + nl.reference_radius(j) + nl.skin();
        if ((nl.reference_position(i) - nl.reference_position(j)).squaredNorm() < cut * cut) {
          EXPECT_TRUE(listed.count(std::minmax(p.id[i], p.id[j])))
              << "step " << s << ": pair " << p.id[i] << "-" << p.id[j] << " missing";
        }
      }
    }
    ++checked;
    if (::testing::Test::HasFailure()) break;
  }
  return sim.neighbor_counts();
}
}  // namespace

// The neighbour list follows the particles that move: fast fragments are
// re-referenced alone, the list stays complete at every step, and the whole
// list is built far less often than when every skin crossing builds it.
TEST(Breakage, NeighbourListCompleteAtEveryStepWithFragmentsAt50MetresPerSecond) {
  std::size_t events = 0, checked = 0, events0 = 0, checked0 = 0;
  const NeighborCounts c = run_fast_fragments(KernelSettings{}.refresh_share, 1500, true, events, checked);
  const NeighborCounts c0 = run_fast_fragments(0.0, 1500, false, events0, checked0);
  EXPECT_EQ(checked, 1500u);
  EXPECT_GE(events, 10u) << "grains broke, fragments flew";
  EXPECT_GE(c.refreshes, 50u);
  const auto builds = c.moved + c.overflow + c.scheduled, builds0 = c0.moved + c0.overflow + c0.scheduled;
  EXPECT_LT(3 * builds, builds0) << "refreshing the fast ones avoids most builds";
  std::printf("[ measured ] %zu events, 1500 steps checked: builds for motion %llu (past skin %llu, overflow %llu, "
              "scheduled %llu), refreshes %llu of %llu particles; without refresh %llu builds (%zu events)\n",
              events, (unsigned long long)builds, (unsigned long long)c.moved, (unsigned long long)c.overflow,
              (unsigned long long)c.scheduled, (unsigned long long)c.refreshes, (unsigned long long)c.refreshed,
              (unsigned long long)builds0, events0);
}
