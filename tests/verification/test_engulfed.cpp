// Engulfed fragments (breakage.engulfed): a fragment whose centre lies inside
// another grain or beyond a wall is removed as fines before the next force
// pass, with a record of its volume, mass and energy; originals and fragments
// short of their centre stay; the overlap guard does not stop on the ones
// about to go. Hand-placed spheres, so every number is known.
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

using namespace frmdem;

namespace {

std::shared_ptr<Criterion> unbreakable() {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Criterion, "max_contact_force").info;
  return reg.make_criterion("max_contact_force",
                            config::validate(YAML::Load("{sigma_lim_0: 1e30 Pa}"), info.params, "<test>", "mcf"));
}

std::shared_ptr<Layout> dfm() {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Layout, "dfm").info;
  return reg.make_layout("dfm", config::validate(YAML::Load("{}"), info.params, "<test>", "dfm"));
}

constexpr double kR = 1e-3, kr = 0.05e-3;

struct Scene {
  Simulation sim;
  Id inside, short_of_centre, beyond_wall, behind_wall, original_inside;
};

// Grain A at the origin with three fragments (generation 1) of radius 0.05 mm:
// one at 0.9 mm from A's centre (inside A: overlap 3 radii), one at 1.025 mm
// (overlap 0.5 radius), one whose centre is 0.01 mm beyond the floor
// (overlap 1.2 radii), one whose centre is 1.5 radii behind it (pressed
// through the plane: overlap 2.5 radii, still a contact). Far away, grain B with a small original 0.99 mm from
// its centre (overlap 1.2 radii): originals are never removed.
void build(Scene& s, bool remove) {
  Simulation& sim = s.sim;
  sim.add_boundary("floor", test::make_boundary("platen", "{point: [0, 0, -5 mm]}"));
  auto frag = [](const Vec3& x) {
    ParticleInit p = test::sphere(x, kr);
    p.generation = 1;
    return p;
  };
  sim.add_particle(test::sphere(Vec3::Zero(), kR));
  s.inside = sim.particles.id[sim.add_particle(frag(Vec3(0.9e-3, 0, 0)))];
  s.short_of_centre = sim.particles.id[sim.add_particle(frag(Vec3(-(kR + 0.5 * kr), 0, 0)))];
  s.beyond_wall = sim.particles.id[sim.add_particle(frag(Vec3(3e-3, 0, -5e-3 - 0.01e-3)))];
  s.behind_wall = sim.particles.id[sim.add_particle(frag(Vec3(5e-3, 0, -5e-3 - 1.5 * kr)))];
  sim.add_particle(test::sphere(Vec3(8e-3, 0, 0), kR));
  s.original_inside = sim.particles.id[sim.add_particle(test::sphere(Vec3(8e-3 + 0.99e-3, 0, 0), kr))];
  BreakageSetup b;
  b.criterion = unbreakable();
  b.layout = dfm();
  b.criterion_name = "max_contact_force";
  b.layout_name = "dfm";
  b.remove_engulfed = remove;
  sim.set_breakage(b);
  sim.set_max_overlap(1.0);
  sim.init();
}

}  // namespace

// The pair pass counts the deep pairs (one thread inline, two in its threaded
// path); the removal must not depend on which.
void removes_with_a_record(int threads) {
  Scene s;
  s.sim.set_threads(threads);
  s.sim.set_parallel_min_pairs(0);
  build(s, true);
  Simulation& sim = s.sim;
  const std::size_t n0 = sim.particles.size();
  // The three about to go do not count; the original pair does (1.2).
  EXPECT_NEAR(sim.max_overlap_ratio(), 1.2, 1e-9);
  ASSERT_TRUE(sim.check_health().has_value()) << "the original pressed 1.2 radii deep must stop the run";

  sim.step();
  const auto& p = sim.particles;
  EXPECT_EQ(p.size(), n0 - 3);
  EXPECT_EQ(p.index_of(s.inside), kNoIndex);
  EXPECT_EQ(p.index_of(s.beyond_wall), kNoIndex);
  EXPECT_EQ(p.index_of(s.behind_wall), kNoIndex);
  EXPECT_NE(p.index_of(s.short_of_centre), kNoIndex);
  EXPECT_NE(p.index_of(s.original_inside), kNoIndex);
  for (std::size_t i = 0; i < p.size(); ++i) EXPECT_EQ(p.index_of(p.id[i]), i);

  const double v = 4.0 / 3.0 * std::numbers::pi * kr * kr * kr;
  int removed = 0;
  for (const BreakageRecord& r : sim.breakage_events()) {
    ASSERT_TRUE(r.removed);
    ++removed;
    EXPECT_EQ(r.daughters, 0);
    EXPECT_NEAR(r.volume_before, v, 1e-12 * v);
    EXPECT_EQ(r.volume_after, 0.0);
    EXPECT_NEAR(r.mass_before, 2790 * v, 1e-12 * 2790 * v);
    EXPECT_EQ(r.threshold, 1.0);
    // Found by the force pass of init(), before anything moved: the placed overlaps.
    if (r.parent == s.inside) EXPECT_NEAR(r.value, (kR + kr - 0.9e-3) / kr, 1e-9);
    else if (r.parent == s.beyond_wall) EXPECT_NEAR(r.value, 1.2, 1e-9);
    else if (r.parent == s.behind_wall) EXPECT_NEAR(r.value, 2.5, 1e-9);
    else ADD_FAILURE() << "removed particle " << r.parent;
    EXPECT_GT(r.elastic_before, 0.0);
  }
  EXPECT_EQ(removed, 3);
  const BreakageTotals& t = sim.breakage_totals();
  EXPECT_EQ(t.removed, 3u);
  EXPECT_EQ(t.events, 0u) << "removals are not breakage events";
  EXPECT_NEAR(t.volume_removed, 3 * v, 1e-12 * v);
  EXPECT_NEAR(t.volume_lost, 3 * v, 1e-12 * v);
  // The rebuilt list holds the remaining contacts (A with the fragment short of its centre).
  bool found = false;
  const Index a = p.index_of(0), f = p.index_of(s.short_of_centre);
  for (std::size_t k = 0; k < sim.neighbors.size(); ++k)
    found |= (sim.neighbors.pi[k] == std::min(a, f) && sim.neighbors.pj[k] == std::max(a, f));
  EXPECT_TRUE(found);
}

TEST(Engulfed, FragmentsPastTheirCentreAreRemovedWithARecord) {
  for (const int threads : {1, 2}) {
    SCOPED_TRACE(threads);
    removes_with_a_record(threads);
  }
}

TEST(Engulfed, KeepLeavesThemAndTheGuardSeesThem) {
  Scene s;
  build(s, false);
  Simulation& sim = s.sim;
  const std::size_t n0 = sim.particles.size();
  EXPECT_NEAR(sim.max_overlap_ratio(), (kR + kr - 0.9e-3) / kr, 1e-9);
  sim.step();
  EXPECT_EQ(sim.particles.size(), n0);
  EXPECT_EQ(sim.breakage_totals().removed, 0u);
  EXPECT_TRUE(sim.breakage_events().empty());
}
