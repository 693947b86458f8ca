// Neighbour list: equality with brute force for wide size ratios, history
// carried by ids across rebuilds, the Verlet-skin rebuild rule, and O(N) cost.
#include <frmdem/kernel/neighbor.hpp>
#include <frmdem/kernel/particles.hpp>

#include <gtest/gtest.h>

#include <limits>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <tuple>
#include <vector>

namespace frmdem {
namespace {

using PairSet = std::vector<std::pair<Id, Id>>;

constexpr double kR0 = 0.115e-3;  // smallest radius of the study, m

// Radii log-uniform in [r0, ratio r0], placed uniformly (overlaps allowed) in a
// cube sized for the given solid fraction: dense, random, polydisperse.
double add_random_particles(Particles& p, std::size_t n, double ratio, double solid_fraction, std::mt19937_64& rng,
                            double box = 0) {
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> r(n);
  double vol = 0;
  for (auto& x : r) {
    x = kR0 * std::exp(u(rng) * std::log(ratio));
    vol += 4.0 / 3.0 * std::numbers::pi * x * x * x;
  }
  if (box <= 0) box = std::cbrt(vol / solid_fraction);
  for (std::size_t k = 0; k < n; ++k) {
    ParticleInit in;
    in.radius = r[k];
    in.density = 2650;
    in.pos = Vec3(u(rng), u(rng), u(rng)) * box;
    p.add(in);
  }
  return box;
}

// Pair list as sorted id pairs, after checking the documented layout: owner is
// the lower index, pairs ordered by (pi, pj), each pair once, arrays consistent.
PairSet id_pairs_checked(const NeighborList& nl, const Particles& p) {
  EXPECT_EQ(nl.pi.size(), nl.pj.size());
  EXPECT_EQ(nl.shear.size(), nl.pi.size());
  EXPECT_EQ(nl.touching.size(), nl.pi.size());
  PairSet out;
  out.reserve(nl.size());
  for (std::size_t k = 0; k < nl.size(); ++k) {
    EXPECT_LT(nl.pi[k], nl.pj[k]);
    EXPECT_LT(nl.pj[k], p.size());
    if (k > 0) {
      const bool ascending = nl.pi[k - 1] < nl.pi[k] || (nl.pi[k - 1] == nl.pi[k] && nl.pj[k - 1] < nl.pj[k]);
      EXPECT_TRUE(ascending) << "pair " << k << " out of (pi, pj) order";
    }
    const Id a = p.id[nl.pi[k]], b = p.id[nl.pj[k]];
    out.emplace_back(std::min(a, b), std::max(a, b));
  }
  std::sort(out.begin(), out.end());
  return out;
}

// inc lists every pair of each particle exactly once, in ascending pair index.
void expect_incidence_consistent(const NeighborList& nl, std::size_t n) {
  ASSERT_EQ(nl.inc_offset.size(), n + 1);
  ASSERT_EQ(nl.inc.size(), 2 * nl.size());
  EXPECT_EQ(nl.inc_offset.front(), 0u);
  EXPECT_EQ(nl.inc_offset.back(), nl.inc.size());
  std::vector<int> seen(2 * nl.size(), 0);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::uint32_t e = nl.inc_offset[i]; e < nl.inc_offset[i + 1]; ++e) {
      const std::uint32_t k = nl.inc[e] >> 1, side = nl.inc[e] & 1u;
      ASSERT_LT(k, nl.size());
      EXPECT_EQ(side ? nl.pj[k] : nl.pi[k], i);
      if (e > nl.inc_offset[i]) {
        EXPECT_LT(nl.inc[e - 1] >> 1, k);
      }
      ++seen[nl.inc[e]];
    }
  }
  for (int s : seen) EXPECT_EQ(s, 1);
}

void expect_matches_brute_force(NeighborList& nl, const Particles& p, const char* stage) {
  nl.build(p);
  SCOPED_TRACE(stage);
  const PairSet got = id_pairs_checked(nl, p);
  const PairSet want = brute_force_pairs(p, nl.skin());
  EXPECT_EQ(got.size(), want.size());
  EXPECT_TRUE(got == want) << "neighbour pairs differ from brute force";
  expect_incidence_consistent(nl, p.size());
}

class NeighborBruteForce : public ::testing::TestWithParam<std::tuple<int, double>> {};

TEST_P(NeighborBruteForce, EqualsBruteForceThroughMovesAddsRemovesAndResort) {
  const auto [n, skin_in_r0] = GetParam();
  std::mt19937_64 rng(1234 + n);
  Particles p;
  const double box = add_random_particles(p, n, 12.0, 0.6, rng);
  NeighborList nl(skin_in_r0 * kR0);
  expect_matches_brute_force(nl, p, "initial");
  EXPECT_EQ(nl.levels(), 4);  // [r, 12 r] spans levels [1,2) [2,4) [4,8) [8,12]

  std::normal_distribution<double> g(0, 0.3 * kR0);
  for (auto& x : p.pos) x += Vec3(g(rng), g(rng), g(rng));
  expect_matches_brute_force(nl, p, "after random displacements");

  // New fragments, some smaller than anything before (new finest level) and some outside the old box.
  const std::size_t before = p.size();
  add_random_particles(p, n / 10, 12.0, 0.6, rng, box);
  for (int k = 0; k < 20; ++k) {
    ParticleInit in;
    in.radius = kR0 / 3.0;
    in.density = 2650;
    in.pos = Vec3(box * 1.01 + k * 0.2 * kR0, 0.5 * box, -0.01 * box);
    p.add(in);
  }
  ASSERT_GT(p.size(), before);
  expect_matches_brute_force(nl, p, "after adding particles");
  EXPECT_EQ(nl.levels(), 6);  // levels restart at the new smallest radius r0/3: ratio 36 spans 6 octaves

  std::uniform_int_distribution<Index> pick(0, static_cast<Index>(p.size() - 1));
  for (int k = 0; k < n / 7; ++k) p.remove(pick(rng) % static_cast<Index>(p.size()));
  expect_matches_brute_force(nl, p, "after swap-and-pop removals");

  p.permute(nl.locality_order());
  expect_matches_brute_force(nl, p, "after locality permutation");
}

INSTANTIATE_TEST_SUITE_P(SizeRatio12, NeighborBruteForce,
                         ::testing::Combine(::testing::Values(2000, 5000), ::testing::Values(0.0, 0.2, 1.0, 3.0)));

// An antisymmetric value per id pair, like a tangential displacement of pj relative to pi.
Vec3 shear_for(Id a, Id b) {
  const Id lo = std::min(a, b), hi = std::max(a, b);
  const Vec3 v(1e-9 * double(lo + 1), 1e-12 * double(hi + 1), 1e-6 * double((lo * 31 + hi) % 97 + 1));
  return a < b ? v : Vec3(-v);
}

TEST(NeighborHistory, ShearAndTouchingFollowIdsThroughMoveRemoveAddPermute) {
  std::mt19937_64 rng(77);
  Particles p;
  const double box = add_random_particles(p, 4000, 12.0, 0.6, rng);
  NeighborList nl(0.5 * kR0);
  nl.build(p);
  // State on every third pair; touching on every fifth (some with zero shear).
  std::map<std::pair<Id, Id>, std::uint8_t> stored;  // key (lo id, hi id) -> touching
  for (std::size_t k = 0; k < nl.size(); ++k) {
    const Id a = p.id[nl.pi[k]], b = p.id[nl.pj[k]];
    const bool with_shear = k % 3 == 0, is_touching = k % 5 == 0;
    if (!with_shear && !is_touching) continue;
    if (with_shear) nl.shear[k] = shear_for(a, b);
    nl.touching[k] = is_touching ? 1 : 0;
    stored[{std::min(a, b), std::max(a, b)}] = is_touching ? 1 : 0;
    if (!with_shear) stored[{std::min(a, b), std::max(a, b)}] |= 2;  // marks "shear stays zero"
  }
  ASSERT_GT(stored.size(), 1000u);

  std::normal_distribution<double> g(0, 0.1 * kR0);
  for (auto& x : p.pos) x += Vec3(g(rng), g(rng), g(rng));
  for (int k = 0; k < 300; ++k) p.remove(static_cast<Index>((k * 7919) % p.size()));
  add_random_particles(p, 300, 12.0, 0.6, rng, box);
  // Reverse the order too: nearly every owner flips, so orientation must be handled.
  std::vector<Index> rev(p.size());
  for (Index k = 0; k < rev.size(); ++k) rev[k] = static_cast<Index>(rev.size() - 1 - k);
  p.permute(rev);
  nl.build(p);

  std::size_t carried = 0, fresh = 0;
  for (std::size_t k = 0; k < nl.size(); ++k) {
    const Id a = p.id[nl.pi[k]], b = p.id[nl.pj[k]];
    const auto it = stored.find({std::min(a, b), std::max(a, b)});
    if (it == stored.end()) {
      EXPECT_TRUE(nl.shear[k].isZero(0.0)) << "new pair " << a << "," << b << " has history";
      EXPECT_EQ(nl.touching[k], 0);
      ++fresh;
      continue;
    }
    ++carried;
    const Vec3 want = (it->second & 2) ? Vec3::Zero() : shear_for(a, b);
    EXPECT_EQ(nl.shear[k], want) << "pair " << a << "," << b;
    EXPECT_EQ(nl.touching[k], it->second & 1);
  }
  EXPECT_GT(carried, 800u);
  EXPECT_GT(fresh, 100u);

  // A second rebuild with nothing changed keeps everything bit for bit.
  const auto shear_before = nl.shear;
  const auto touching_before = nl.touching;
  nl.build(p);
  EXPECT_EQ(nl.shear, shear_before);
  EXPECT_EQ(nl.touching, touching_before);
}

TEST(NeighborHistory, ScatteredIdsAreMatchedToo) {
  // Ids far apart defeat the dense id table and take the container's map instead.
  Particles p;
  for (int k = 0; k < 4; ++k) {
    ParticleInit in;
    in.radius = 1e-3;
    in.density = 2650;
    in.pos = Vec3(1.9e-3 * k, 0, 0);
    in.id = Id(k) * 1000000007ULL;
    p.add(in);
  }
  NeighborList nl(1e-4);
  nl.build(p);
  ASSERT_EQ(nl.size(), 3u);
  for (std::size_t k = 0; k < nl.size(); ++k) nl.shear[k] = shear_for(p.id[nl.pi[k]], p.id[nl.pj[k]]);
  p.remove(0);  // the last particle moves into slot 0
  nl.build(p);
  ASSERT_EQ(nl.size(), 2u);
  for (std::size_t k = 0; k < nl.size(); ++k)
    EXPECT_EQ(nl.shear[k], shear_for(p.id[nl.pi[k]], p.id[nl.pj[k]]));
}

TEST(NeighborRebuild, TriggersWhenAParticleMovesPastHalfTheSkinAndNotBefore) {
  std::mt19937_64 rng(5);
  Particles p;
  add_random_particles(p, 500, 12.0, 0.5, rng);
  const double skin = 0.4 * kR0;
  NeighborList nl(skin);
  EXPECT_TRUE(nl.needs_rebuild(p)) << "never built";
  nl.build(p);
  EXPECT_FALSE(nl.needs_rebuild(p));

  const Vec3 start = p.pos[123];
  const Vec3 dir = Vec3(1, 2, -2).normalized();
  p.pos[123] = start + 0.49 * skin * dir;
  p.pos[7] += 0.3 * skin * Vec3::UnitX();
  EXPECT_FALSE(nl.needs_rebuild(p));
  p.pos[123] = start + 0.51 * skin * dir;
  EXPECT_TRUE(nl.needs_rebuild(p));
  nl.build(p);
  EXPECT_FALSE(nl.needs_rebuild(p)) << "displacement is measured from the last build";
  EXPECT_EQ(nl.builds(), 2u);

  // Radius growth uses up the skin like displacement does.
  const double r0 = p.radius[40];
  p.radius[40] = r0 + 0.2 * skin;
  EXPECT_FALSE(nl.needs_rebuild(p));
  p.pos[40] += 0.25 * skin * Vec3::UnitZ();
  EXPECT_FALSE(nl.needs_rebuild(p));
  p.pos[40] += 0.1 * skin * Vec3::UnitZ();
  EXPECT_TRUE(nl.needs_rebuild(p));
  p.radius[40] = 0.5 * r0;  // shrinking gives nothing back, only displacement counts
  EXPECT_FALSE(nl.needs_rebuild(p));
}

// Above 20 000 particles the test runs on the list's threads (each on the
// integrator's half): the same answers, wherever the particle that moved is.
TEST(NeighborRebuild, TwoThreadsOnALargeSetSeeEveryMoveAndNaN) {
  std::mt19937_64 rng(8);
  Particles p;
  add_random_particles(p, 24000, 40.0, 0.5, rng);
  const double skin = 0.4 * kR0;
  NeighborList nl(skin);
  nl.set_threads(2);
  nl.build(p);
  ASSERT_FALSE(nl.needs_rebuild(p));
  for (const Index i : {Index(0), Index(11999), Index(12000), Index(23999)}) {
    const Vec3 start = p.pos[i];
    p.pos[i] = start + 0.49 * skin * Vec3::UnitY();
    EXPECT_FALSE(nl.needs_rebuild(p)) << "particle " << i;
    p.pos[i] = start + 0.51 * skin * Vec3::UnitY();
    EXPECT_TRUE(nl.needs_rebuild(p)) << "particle " << i;
    p.pos[i] = start;
  }
  const double r0 = p.radius[20000];
  p.radius[20000] = r0 + 0.3 * skin;
  p.pos[20000] += 0.25 * skin * Vec3::UnitZ();
  EXPECT_TRUE(nl.needs_rebuild(p)) << "growth and displacement together";
  p.radius[20000] = r0;
  EXPECT_FALSE(nl.needs_rebuild(p));
  p.pos[17000].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(nl.needs_rebuild(p)) << "a NaN position";
}

TEST(NeighborRebuild, TriggersOnCountOrIdChangesAndAlwaysWithZeroSkin) {
  std::mt19937_64 rng(6);
  Particles p;
  add_random_particles(p, 300, 4.0, 0.5, rng);
  NeighborList nl(0.2 * kR0);
  nl.build(p);
  ASSERT_FALSE(nl.needs_rebuild(p));

  Particles removed = p;
  removed.remove(10);
  EXPECT_TRUE(nl.needs_rebuild(removed));

  Particles replaced = p;
  replaced.remove(static_cast<Index>(replaced.size() - 1));
  ParticleInit in;
  in.radius = kR0;
  in.density = 2650;
  in.pos = p.pos.back();
  replaced.add(in);  // same count, same positions, different id
  EXPECT_TRUE(nl.needs_rebuild(replaced));

  Particles resorted = p;  // same particles and positions, other indices
  std::vector<Index> swap01(p.size());
  for (Index k = 0; k < swap01.size(); ++k) swap01[k] = k;
  std::swap(swap01[0], swap01[1]);
  resorted.permute(swap01);
  EXPECT_TRUE(nl.needs_rebuild(resorted));

  nl.set_skin(0.4 * kR0);  // the list was built for a thinner skin
  EXPECT_TRUE(nl.needs_rebuild(p));
  nl.build(p);
  EXPECT_FALSE(nl.needs_rebuild(p));

  NeighborList zero(0.0);
  zero.build(p);
  EXPECT_TRUE(zero.needs_rebuild(p));
}

TEST(NeighborLocality, OrderIsAPermutationThatBringsNeighboursTogether) {
  std::mt19937_64 rng(9);
  Particles p;
  add_random_particles(p, 6000, 12.0, 0.6, rng);
  NeighborList nl(0.3 * kR0);
  nl.build(p);
  const auto& ord = nl.locality_order();
  ASSERT_EQ(ord.size(), p.size());
  std::vector<Index> sorted_ord = ord;
  std::sort(sorted_ord.begin(), sorted_ord.end());
  for (Index k = 0; k < sorted_ord.size(); ++k) ASSERT_EQ(sorted_ord[k], k);

  auto mean_pair_index_gap = [](const NeighborList& l) {
    double s = 0;
    for (std::size_t k = 0; k < l.size(); ++k) s += double(l.pj[k] - l.pi[k]);
    return s / double(l.size());
  };
  const double gap_random = mean_pair_index_gap(nl);
  p.permute(ord);
  nl.build(p);
  const double gap_sorted = mean_pair_index_gap(nl);
  // Random insertion order: partners are ~N/3 apart; cell order brings them within a few hundred.
  EXPECT_GT(gap_random, 1500.0);
  EXPECT_LT(gap_sorted, 0.1 * gap_random);
}

TEST(NeighborEdgeCases, EmptySingleAndFarAwayParticles) {
  Particles p;
  NeighborList nl(1e-4);
  nl.build(p);
  EXPECT_EQ(nl.size(), 0u);
  EXPECT_EQ(nl.levels(), 0);
  ASSERT_EQ(nl.inc_offset.size(), 1u);
  EXPECT_TRUE(nl.locality_order().empty());
  EXPECT_FALSE(nl.needs_rebuild(p));

  ParticleInit in;
  in.radius = 1e-3;
  in.density = 2650;
  p.add(in);
  nl.build(p);
  EXPECT_EQ(nl.size(), 0u);
  EXPECT_EQ(nl.levels(), 1);
  EXPECT_EQ(nl.locality_order(), std::vector<Index>{0});

  // A cloud plus two particles that left it by a kilometre (no fixed domain):
  // the cell-count guard must keep the build small and the answer exact.
  std::mt19937_64 rng(3);
  add_random_particles(p, 3000, 12.0, 0.6, rng);
  in.radius = kR0;
  in.pos = Vec3(1000.0, -500.0, 250.0);
  p.add(in);
  in.pos = Vec3(1000.0 + 1.5 * kR0, -500.0, 250.0);
  p.add(in);
  expect_matches_brute_force(nl, p, "far-away pair");
  const PairSet got = id_pairs_checked(nl, p);
  EXPECT_TRUE(std::binary_search(got.begin(), got.end(), std::make_pair(p.id[p.size() - 2], p.id[p.size() - 1])));
}

TEST(NeighborEdgeCases, CopiedListsBuildIndependently) {
  std::mt19937_64 rng(4);
  Particles a, b;
  add_random_particles(a, 800, 12.0, 0.6, rng);
  add_random_particles(b, 300, 3.0, 0.4, rng);
  NeighborList la(0.2 * kR0);
  la.build(a);
  NeighborList lb = la;  // shares scratch storage until one of them builds
  lb.build(b);
  la.build(a);
  EXPECT_TRUE(id_pairs_checked(la, a) == brute_force_pairs(a, la.skin()));
  EXPECT_TRUE(id_pairs_checked(lb, b) == brute_force_pairs(b, lb.skin()));
}

TEST(NeighborEdgeCases, NegativeSkinIsRejected) {
  Particles p;
  NeighborList nl(-1e-5);
  EXPECT_THROW(nl.build(p), std::invalid_argument);
}

double best_build_ms(NeighborList& nl, const Particles& p, int reps) {
  double best = 1e300;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    nl.build(p);
    const auto t1 = std::chrono::steady_clock::now();
    best = std::min(best, std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  return best;
}

// The candidate search runs on the owner's thread count (Simulation passes
// its own; OpenMP's default would give a one-thread run every core): one and
// two threads build the same arrays, history included.
TEST(NeighborThreads, OneAndTwoThreadsBuildTheSameList) {
  std::mt19937_64 rng(17);
  Particles p;
  add_random_particles(p, 12000, 12.0, 0.6, rng);
  NeighborList one(0.2 * kR0), two(0.2 * kR0);
  EXPECT_EQ(one.threads(), 1);
  two.set_threads(2);
  EXPECT_EQ(two.threads(), 2);
  for (int round = 0; round < 2; ++round) {
    one.build(p);
    two.build(p);
    ASSERT_GT(one.size(), p.size());
    EXPECT_EQ(one.pi, two.pi);
    EXPECT_EQ(one.pj, two.pj);
    EXPECT_EQ(one.inc, two.inc);
    EXPECT_EQ(one.shear, two.shear);
    EXPECT_EQ(one.locality_order(), two.locality_order());
    // History to carry into the second round, then a shuffle of positions.
    for (std::size_t k = 0; k < one.size(); ++k) {
      one.shear[k] = two.shear[k] = shear_for(p.id[one.pi[k]], p.id[one.pj[k]]);
      one.touching[k] = two.touching[k] = 1;
    }
    for (std::size_t i = 0; i < p.size(); i += 3) p.pos[i] += Vec3(0.3, -0.2, 0.1) * kR0;
  }
}

TEST(NeighborScaling, FourTimesTheParticlesCostsLessThanSixTimesTheTime) {
  std::mt19937_64 rng(11);
  Particles small, large;
  add_random_particles(small, 10000, 12.0, 0.6, rng);
  add_random_particles(large, 40000, 12.0, 0.6, rng);
  NeighborList a(0.2 * kR0), b(0.2 * kR0);
  // Interleaved, best of each: under ctest -j2 another test shares the cores,
  // and back-to-back batches could give one size the quiet moment and the other the busy one.
  double t_small = 1e300, t_large = 1e300;
  for (int r = 0; r < 7; ++r) {
    t_small = std::min(t_small, best_build_ms(a, small, 1));
    t_large = std::min(t_large, best_build_ms(b, large, 1));
  }
  RecordProperty("build_ms_10k", std::to_string(t_small));
  RecordProperty("build_ms_40k", std::to_string(t_large));
  EXPECT_LT(t_large, 6.0 * t_small) << t_small << " ms for 10k, " << t_large << " ms for 40k";
  // Pairs per particle stay bounded too (a dense packing has O(10) neighbours).
  EXPECT_LT(double(b.size()) / double(large.size()), 1.6 * double(a.size()) / double(small.size()));
}

TEST(NeighborScaling, SizeRatio12CostsAboutAsMuchPerParticleAsMonodisperse) {
  // A single grid sized for the largest grain would visit ~12^3 more cells'
  // worth of small grains per particle; the hierarchy keeps the visits bounded.
  std::mt19937_64 rng(12);
  Particles mono, poly;
  add_random_particles(mono, 20000, 1.0, 0.6, rng);
  add_random_particles(poly, 20000, 12.0, 0.6, rng);
  NeighborList a(0.2 * kR0), b(0.2 * kR0);
  const double t_mono = best_build_ms(a, mono, 5);
  const double t_poly = best_build_ms(b, poly, 5);
  RecordProperty("build_ms_mono_20k", std::to_string(t_mono));
  RecordProperty("build_ms_ratio12_20k", std::to_string(t_poly));
  EXPECT_LT(t_poly, 5.0 * t_mono) << t_mono << " ms monodisperse, " << t_poly << " ms size ratio 12";
}

}  // namespace

namespace {
// The list's completeness invariant, by brute force: a pair absent from the
// list is at least r + r' + skin apart at the two particles' references, and
// no particle has moved (plus grown) past half the skin from its reference.
void expect_complete(const NeighborList& nl, const Particles& p, const std::string& when) {
  const std::size_t n = p.size();
  std::set<std::pair<Index, Index>> listed;
  for (std::size_t k = 0; k < nl.size(); ++k) listed.insert(std::minmax(nl.pi[k], nl.pj[k]));
  EXPECT_EQ(listed.size(), nl.size()) << when << ": a pair listed twice";
  std::size_t missing = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double moved = (p.pos[i] - nl.reference_position(i)).norm() +
                         std::max(0.0, p.radius[i] - nl.reference_radius(i));
    EXPECT_LE(moved, 0.5 * nl.skin()) << when << ": particle " << i << " past its skin";
    for (std::size_t j = i + 1; j < n; ++j) {
      const double cut = nl.reference_radius(i) + nl.reference_radius(j) + nl.skin();
      const double d = (nl.reference_position(i) - nl.reference_position(j)).norm();
      if (d < cut && !listed.count({Index(i), Index(j)})) ++missing;
    }
  }
  EXPECT_EQ(missing, 0u) << when;
}
}  // namespace

// A few particles that jump (fast fragments) are re-referenced alone: after
// each refresh the list holds every pair the invariant needs, over many
// rounds of jumps of up to three skins, across levels of a size ratio of 8.
TEST(NeighborRefresh, JumpsReReferencedAloneKeepTheListComplete) {
  std::mt19937_64 rng(21);
  Particles p;
  const double box = add_random_particles(p, 700, 8.0, 0.45, rng);
  const double skin = 0.4 * kR0;
  NeighborList nl(skin);
  nl.build(p);
  expect_complete(nl, p, "after the build");
  std::uniform_int_distribution<std::size_t> pick(0, p.size() - 1);
  std::normal_distribution<double> g(0, 1.0);
  std::vector<Index> moved;
  std::size_t refreshed = 0, added_pairs = 0;
  for (int round = 0; round < 120 && !nl.local_overflow(); ++round) {
    for (int k = 0; k < 6; ++k) {
      const std::size_t i = pick(rng);
      Vec3 d(g(rng), g(rng), g(rng));
      p.pos[i] += (3.0 * skin * std::min(1.0, std::abs(g(rng)))) * d.normalized();
      p.pos[i] = p.pos[i].cwiseMax(Vec3::Zero()).cwiseMin(Vec3::Constant(box));
    }
    ASSERT_FALSE(nl.stale(p));
    const std::size_t before = nl.size();
    nl.past_skin(p, moved);
    ASSERT_TRUE(std::is_sorted(moved.begin(), moved.end()));
    nl.refresh(p, moved);
    refreshed += moved.size();
    added_pairs += nl.size() - before;
    EXPECT_EQ(nl.past_skin(p, moved), 0u) << "round " << round;
    expect_complete(nl, p, "round " + std::to_string(round));
    if (HasFailure()) break;
  }
  EXPECT_EQ(nl.builds(), 1u);
  EXPECT_GT(refreshed, 300u) << "the refresh was exercised";
  EXPECT_GT(added_pairs, 50u) << "jumps brought new neighbours";
  std::printf("[ measured ] %zu particles re-referenced in 120 rounds, %zu pairs added, no build\n", refreshed,
              added_pairs);
}

// The threaded search for particles past their skin gives the serial list.
TEST(NeighborRefresh, TwoThreadsFindTheSameParticlesPastTheirSkin) {
  std::mt19937_64 rng(9);
  Particles p;
  add_random_particles(p, 24000, 10.0, 0.5, rng);
  const double skin = 0.4 * kR0;
  NeighborList one(skin), two(skin);
  two.set_threads(2);
  one.build(p);
  two.build(p);
  const std::vector<Index> jumpers = {0, 5, 11999, 12000, 12001, 17777, 23999};
  for (const Index i : jumpers) p.pos[i] += 0.51 * skin * Vec3::UnitX();
  p.pos[300] += 0.49 * skin * Vec3::UnitX();  // within its skin
  std::vector<Index> a, b;
  EXPECT_EQ(one.past_skin(p, a), jumpers.size());
  EXPECT_EQ(two.past_skin(p, b), jumpers.size());
  EXPECT_EQ(a, jumpers);
  EXPECT_EQ(b, jumpers);
}

}  // namespace frmdem
