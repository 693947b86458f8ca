// Boundary::detect_some against detect on one boundary and particle set:
// the same contacts (particle, overlap, normal, wall velocity, facet), in
// `which` order, for a random subset, for all particles, for a particle
// added after the last detect, and for the daughters of a broken particle
// that touched the wall. Each boundary's test builds its own scene and calls
// check_detect_some; tests/kinds/test_boundaries.cpp makes sure every
// boundary does.
#pragma once
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace frmdem::test {

constexpr double kDetectSomeTol = 1e-15;  // the same code path: expected bitwise, allowed a few ulps

using Rng = std::mt19937_64;

inline double uniform(Rng& rng, double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }

// detect's contacts of the particles in `which`, in that order.
inline WallContacts restrict_to(const WallContacts& all, const std::vector<Index>& which) {
  WallContacts r;
  for (const Index i : which)
    for (std::size_t k = 0; k < all.size(); ++k)
      if (all.particle[k] == i) r.push(i, all.overlap[k], all.normal[k], all.wall_velocity[k], all.facet[k]);
  return r;
}

inline void expect_vec(const Vec3& a, const Vec3& b, const char* what, std::size_t k) {
  for (int d = 0; d < 3; ++d) EXPECT_NEAR(a[d], b[d], kDetectSomeTol) << what << " of contact " << k << ", component " << d;
}

// got[from..] must be want, contact by contact.
inline void expect_same(const WallContacts& got, std::size_t from, const WallContacts& want, const std::string& label) {
  SCOPED_TRACE(label);
  ASSERT_EQ(got.size() - from, want.size());
  ASSERT_EQ(got.facet.size(), got.size());
  for (std::size_t k = 0; k < want.size(); ++k) {
    const std::size_t g = from + k;
    EXPECT_EQ(got.particle[g], want.particle[k]) << "contact " << k;
    EXPECT_EQ(got.facet[g], want.facet[k]) << "contact " << k;
    EXPECT_NEAR(got.overlap[g], want.overlap[k], kDetectSomeTol) << "contact " << k;
    expect_vec(got.normal[g], want.normal[k], "normal", k);
    expect_vec(got.wall_velocity[g], want.wall_velocity[k], "wall velocity", k);
  }
}

// detect_some appended after a contact already in `out`, which it must leave alone.
inline WallContacts some(const Boundary& b, const Particles& p, const std::vector<Index>& which) {
  WallContacts out;
  out.push(kNoIndex, -1.0, Vec3(1, 2, 3), Vec3(4, 5, 6), 99);
  b.detect_some(p, which, out);
  EXPECT_EQ(out.particle[0], kNoIndex);
  EXPECT_EQ(out.facet[0], 99u);
  return out;
}

inline std::size_t touching(const WallContacts& c) {
  std::vector<Index> ps(c.particle.begin(), c.particle.end());
  std::sort(ps.begin(), ps.end());
  return static_cast<std::size_t>(std::unique(ps.begin(), ps.end()) - ps.begin());
}

// A centre for a sphere of radius r that touches the boundary (overlap a fraction of r).
using TouchingCentre = std::function<Vec3(double r, Rng& rng)>;

// The four cases on one boundary and particle set; `moving`: the wall velocity
// must not be zero (so that it is compared too).
inline void check_detect_some(Boundary& b, Particles p, const TouchingCentre& touch, Rng& rng, bool moving) {
  WallContacts all;
  b.detect(p, all);
  const std::size_t n = p.size();
  double vmax = 0;
  for (const Vec3& vw : all.wall_velocity) vmax = std::max(vmax, vw.norm());
  if (moving) {
    ASSERT_GT(vmax, 0.0) << "the wall is not moving";
  }
  ASSERT_GE(touching(all), 20u) << "too few particles touch the boundary for a meaningful test";
  ASSERT_LT(touching(all), n) << "every particle touches: the test would not see a spurious contact";

  // (a) A random subset in random order.
  std::vector<Index> order(n);
  std::iota(order.begin(), order.end(), Index{0});
  for (int rep = 0; rep < 5; ++rep) {
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<Index> which(order.begin(), order.begin() + n / 3 + rep * 7);
    const WallContacts want = restrict_to(all, which);
    ASSERT_GT(want.size(), 3u);
    expect_same(some(b, p, which), 1, want, "random subset " + std::to_string(rep));
  }
  // The empty set.
  expect_same(some(b, p, {}), 1, WallContacts{}, "empty");

  // (b) All particles: in index order exactly detect's list; reversed, the same per particle.
  std::vector<Index> every(n);
  std::iota(every.begin(), every.end(), Index{0});
  expect_same(some(b, p, every), 1, all, "all, in order");
  std::reverse(every.begin(), every.end());
  expect_same(some(b, p, every), 1, restrict_to(all, every), "all, reversed");

  // detect_some left the boundary as it was: detect gives the same again.
  {
    WallContacts again;
    b.detect(p, again);
    expect_same(again, 0, all, "detect after detect_some");
  }

  // (c) A particle added after the last detect, touching the boundary (with an old one).
  {
    const double r = uniform(rng, 0.4e-3, 1.0e-3);
    const Index added = p.add(sphere(touch(r, rng), r));
    const std::vector<Index> which = {added, order[0], order[1]};
    const WallContacts got = some(b, p, which);  // before the boundary has seen it
    WallContacts fresh;
    b.detect(p, fresh);
    ASSERT_GT(restrict_to(fresh, {added}).size(), 0u) << "the added particle does not touch the boundary";
    expect_same(got, 1, restrict_to(fresh, which), "added after detect");
  }

  // (d) Breakage: a particle touching the wall is replaced (swap-and-pop) by 14
  // daughters inside its volume, one reaching its point nearest the wall; the
  // boundary has not seen any of them.
  {
    WallContacts now;
    b.detect(p, now);
    const std::size_t pick = std::uniform_int_distribution<std::size_t>(0, now.size() - 1)(rng);
    const Index parent = now.particle[pick];
    const Vec3 c = p.pos[parent], towards_wall = -now.normal[pick];
    const double rp = p.radius[parent];
    p.remove(parent);
    std::vector<Index> daughters;
    for (int k = 0; k < 14; ++k) {
      const double rd = uniform(rng, 0.2, 0.45) * rp;
      Vec3 x = c + (rp - rd) * towards_wall;
      if (k < 13) {  // the last one (a new index) reaches the wall
        Vec3 dir;
        do dir = Vec3(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
        while (dir.squaredNorm() > 1 || dir.squaredNorm() < 1e-6);
        x = c + (rp - rd) * std::cbrt(uniform(rng, 0, 1)) * dir.normalized();
      }
      daughters.push_back(p.add(sphere(x, rd)));
    }
    std::shuffle(daughters.begin(), daughters.end(), rng);
    const WallContacts got = some(b, p, daughters);  // the last detect saw the parent, not them
    WallContacts fresh;
    b.detect(p, fresh);
    const WallContacts want = restrict_to(fresh, daughters);
    ASSERT_GT(want.size(), 0u) << "no daughter touches the boundary";
    expect_same(got, 1, want, "daughters of a broken particle");
    std::printf("  %zu of %zu particles touch (%zu contacts, wall speed up to %.3g m/s); %zu daughter contacts\n",
                touching(all), n, all.size(), vmax, want.size());
  }
}

// Random spheres of 0.3-1.5 mm in a box, some of them below or across the plane.
inline Particles around_plane(const Vec3& point, const Vec3& normal, int count, Rng& rng) {
  const Vec3 nz = normal.normalized(), u = nz.unitOrthogonal(), v = nz.cross(u);
  Particles p;
  for (int k = 0; k < count; ++k) {
    const double r = uniform(rng, 0.3e-3, 1.5e-3);
    const double s = uniform(rng, -2 * r, 4 * r);  // height above the plane
    p.add(sphere(point + uniform(rng, -0.012, 0.012) * u + uniform(rng, -0.012, 0.012) * v + s * nz, r));
  }
  return p;
}

inline Vec3 on_plane(const Vec3& point, const Vec3& normal, double within, double r, Rng& rng) {
  const Vec3 nz = normal.normalized(), u = nz.unitOrthogonal(), v = nz.cross(u);
  const double a = uniform(rng, 0, 2 * std::numbers::pi), rho = within * std::sqrt(uniform(rng, 0, 1));
  return point + rho * (std::cos(a) * u + std::sin(a) * v) + 0.7 * r * nz;
}

// Random spheres inside a cylinder, about a third reaching its wall.
inline Particles in_cylinder(const Vec3& centre, const Vec3& axis, double radius, int count, Rng& rng) {
  const Vec3 ax = axis.normalized(), u = ax.unitOrthogonal(), v = ax.cross(u);
  Particles p;
  for (int k = 0; k < count; ++k) {
    const double r = uniform(rng, 0.3e-3, 1.5e-3);
    const double rho = (radius - r + 0.4 * r) * std::sqrt(uniform(rng, 0, 1)), a = uniform(rng, 0, 2 * std::numbers::pi);
    p.add(sphere(centre + rho * (std::cos(a) * u + std::sin(a) * v) + uniform(rng, -0.02, 0.02) * ax, r));
  }
  return p;
}

inline Vec3 on_cylinder(const Vec3& centre, const Vec3& axis, double radius, double r, Rng& rng) {
  const Vec3 ax = axis.normalized(), u = ax.unitOrthogonal(), v = ax.cross(u);
  const double a = uniform(rng, 0, 2 * std::numbers::pi);
  return centre + (radius - 0.7 * r) * (std::cos(a) * u + std::sin(a) * v) + uniform(rng, -0.02, 0.02) * ax;
}

}  // namespace frmdem::test
