// Boundary::detect_some against detect for every boundary plugin: the same
// contacts (particle, overlap, normal, wall velocity, facet), in `which`
// order, for a random subset, for all particles, for a particle added after
// the last detect, and for the daughters of a broken particle that touched
// the wall. The membrane is checked after it has deformed under pressure.
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <numeric>
#include <random>
#include <vector>

using namespace frmdem;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTol = 1e-15;  // the same code path: expected bitwise, allowed a few ulps

using test::sphere;
using Rng = std::mt19937_64;

double uniform(Rng& rng, double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }

// detect's contacts of the particles in `which`, in that order.
WallContacts restrict_to(const WallContacts& all, const std::vector<Index>& which) {
  WallContacts r;
  for (const Index i : which)
    for (std::size_t k = 0; k < all.size(); ++k)
      if (all.particle[k] == i) r.push(i, all.overlap[k], all.normal[k], all.wall_velocity[k], all.facet[k]);
  return r;
}

void expect_vec(const Vec3& a, const Vec3& b, const char* what, std::size_t k) {
  for (int d = 0; d < 3; ++d) EXPECT_NEAR(a[d], b[d], kTol) << what << " of contact " << k << ", component " << d;
}

// got[from..] must be want, contact by contact.
void expect_same(const WallContacts& got, std::size_t from, const WallContacts& want, const std::string& label) {
  SCOPED_TRACE(label);
  ASSERT_EQ(got.size() - from, want.size());
  ASSERT_EQ(got.facet.size(), got.size());
  for (std::size_t k = 0; k < want.size(); ++k) {
    const std::size_t g = from + k;
    EXPECT_EQ(got.particle[g], want.particle[k]) << "contact " << k;
    EXPECT_EQ(got.facet[g], want.facet[k]) << "contact " << k;
    EXPECT_NEAR(got.overlap[g], want.overlap[k], kTol) << "contact " << k;
    expect_vec(got.normal[g], want.normal[k], "normal", k);
    expect_vec(got.wall_velocity[g], want.wall_velocity[k], "wall velocity", k);
  }
}

// detect_some appended after a contact already in `out`, which it must leave alone.
WallContacts some(const Boundary& b, const Particles& p, const std::vector<Index>& which) {
  WallContacts out;
  out.push(kNoIndex, -1.0, Vec3(1, 2, 3), Vec3(4, 5, 6), 99);
  b.detect_some(p, which, out);
  EXPECT_EQ(out.particle[0], kNoIndex);
  EXPECT_EQ(out.facet[0], 99u);
  return out;
}

std::size_t touching(const WallContacts& c) {
  std::vector<Index> ps(c.particle.begin(), c.particle.end());
  std::sort(ps.begin(), ps.end());
  return static_cast<std::size_t>(std::unique(ps.begin(), ps.end()) - ps.begin());
}

// A centre for a sphere of radius r that touches the boundary (overlap a fraction of r).
using TouchingCentre = std::function<Vec3(double r, Rng& rng)>;

// The four cases on one boundary and particle set; `moving`: the wall velocity
// must not be zero (so that it is compared too).
void check_detect_some(Boundary& b, Particles p, const TouchingCentre& touch, Rng& rng, bool moving) {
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
Particles around_plane(const Vec3& point, const Vec3& normal, int count, Rng& rng) {
  const Vec3 nz = normal.normalized(), u = nz.unitOrthogonal(), v = nz.cross(u);
  Particles p;
  for (int k = 0; k < count; ++k) {
    const double r = uniform(rng, 0.3e-3, 1.5e-3);
    const double s = uniform(rng, -2 * r, 4 * r);  // height above the plane
    p.add(sphere(point + uniform(rng, -0.012, 0.012) * u + uniform(rng, -0.012, 0.012) * v + s * nz, r));
  }
  return p;
}

Vec3 on_plane(const Vec3& point, const Vec3& normal, double within, double r, Rng& rng) {
  const Vec3 nz = normal.normalized(), u = nz.unitOrthogonal(), v = nz.cross(u);
  const double a = uniform(rng, 0, 2 * kPi), rho = within * std::sqrt(uniform(rng, 0, 1));
  return point + rho * (std::cos(a) * u + std::sin(a) * v) + 0.7 * r * nz;
}

// Random spheres inside a cylinder, about a third reaching its wall.
Particles in_cylinder(const Vec3& centre, const Vec3& axis, double radius, int count, Rng& rng) {
  const Vec3 ax = axis.normalized(), u = ax.unitOrthogonal(), v = ax.cross(u);
  Particles p;
  for (int k = 0; k < count; ++k) {
    const double r = uniform(rng, 0.3e-3, 1.5e-3);
    const double rho = (radius - r + 0.4 * r) * std::sqrt(uniform(rng, 0, 1)), a = uniform(rng, 0, 2 * kPi);
    p.add(sphere(centre + rho * (std::cos(a) * u + std::sin(a) * v) + uniform(rng, -0.02, 0.02) * ax, r));
  }
  return p;
}

Vec3 on_cylinder(const Vec3& centre, const Vec3& axis, double radius, double r, Rng& rng) {
  const Vec3 ax = axis.normalized(), u = ax.unitOrthogonal(), v = ax.cross(u);
  const double a = uniform(rng, 0, 2 * kPi);
  return centre + (radius - 0.7 * r) * (std::cos(a) * u + std::sin(a) * v) + uniform(rng, -0.02, 0.02) * ax;
}

}  // namespace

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

TEST(DetectSome, CylinderFixedRadius) {
  Rng rng(202);
  auto b = test::make_boundary("cylinder", "{radius: 10 mm, center: [1 mm, -2 mm, 0], axis: [0.1, 0.05, 1]}");
  const Vec3 c(0.001, -0.002, 0), ax(0.1, 0.05, 1);
  check_detect_some(*b, in_cylinder(c, ax, 0.01, 400, rng),
                    [&](double r, Rng& g) { return on_cylinder(c, ax, 0.01, r, g); }, rng, false);
}

TEST(DetectSome, ServoCylinderWhileTheRadiusMoves) {
  Rng rng(303);
  auto b = test::make_boundary("servo_cylinder", "{radius: 10 mm, height: 20 mm}");
  b->control(test::controls("servo_cylinder", "{mode: servo, stress: 100 kPa, max_velocity: 0.05}"));
  const Vec3 c = Vec3::Zero(), ax(0, 0, 1);
  // One servo step on a first packing: the wall then has a radial speed.
  {
    const Particles p0 = in_cylinder(c, ax, 0.01, 300, rng);
    WallContacts wc;
    b->detect(p0, wc);
    wc.force.assign(wc.size(), Vec3::Zero());
    for (std::size_t k = 0; k < wc.size(); ++k) wc.force[k] = 50.0 * wc.normal[k];  // pushed hard: expand
    b->reactions(wc, p0);
    b->advance(StepInfo{0, 1e-6, 0});
  }
  const double radius = b->geometry("radius");
  ASSERT_GT(radius, 0.01);
  ASSERT_GT(b->state().get("radial_velocity"), 0.0);
  check_detect_some(*b, in_cylinder(c, ax, radius, 400, rng),
                    [&](double r, Rng& g) { return on_cylinder(c, ax, radius, r, g); }, rng, true);
}

// The membrane after a few hundred kernel steps confining a packing: the
// facets have moved off their initial cylinder and the nodes are moving.
// Checked on the kernel's own particles and on a random cloud of 0.2-1.2 mm
// spheres strewn across the deformed surface (edge and corner contacts too).
TEST(DetectSome, MembraneDeformedUnderPressure) {
  const double rn = 0.0006;
  Rng rng(404);
  KernelSettings ks;
  ks.gravity = Vec3::Zero();
  ks.material.local_damping = 0.7;
  ks.material.friction = 0.3;
  Simulation sim(ks);
  const auto [rho_max, z_max] = test::fcc_membrane_fill(sim, rn, [&] { return rn * uniform(rng, 0.9, 1.0); });
  sim.add_boundary("bottom", test::make_boundary("platen", "{friction: 0.3}"));
  sim.add_boundary("top", test::make_boundary("platen", fmt::format("{{point: [0, 0, {}], normal: [0, 0, -1], "
                                                                     "friction: 0.3, area_from: membrane}}",
                                                                     z_max)));
  sim.add_boundary("membrane", test::make_boundary("membrane", fmt::format("{{radius: {}, ends: free, segments: 32, "
                                                                           "rings: 12, stiffness: 100, "
                                                                           "height_between: \"bottom, top\"}}",
                                                                           rho_max + 1e-6)));
  sim.init();
  sim.boundary(1).control(test::controls("platen", "{mode: servo, stress: 100 kPa, gain: 2e-6, max_velocity: 0.05}"));
  sim.boundary(2).control(test::controls("membrane", "{mode: pressure, pressure: 100 kPa, ramp: 1 ms}"));
  for (int s = 0; s < 600; ++s) sim.step();
  Boundary& m = sim.boundary(2);
  const BoundaryState st = m.state();
  // Deformed: the node rings are no longer one circle, and the mesh is moving.
  ASSERT_GT(st.get("max_radius") - st.get("min_radius"), 2e-6) << "the membrane has not deformed";
  ASSERT_GT(st.contacts, 20u);
  std::printf("membrane after 600 steps: node radii %.4f-%.4f mm, pressure %.0f Pa\n", 1e3 * st.get("min_radius"),
              1e3 * st.get("max_radius"), st.get("pressure"));

  SurfaceMesh mesh;
  m.mesh(mesh);
  // On a random triangle, from inside, overlapping by 0.1-0.3 r.
  auto on_membrane = [&](double r, Rng& g) {
    const auto& t = mesh.triangles[std::uniform_int_distribution<std::size_t>(0, mesh.triangles.size() - 1)(g)];
    const Vec3 &p0 = mesh.points[t[0]], &p1 = mesh.points[t[1]], &p2 = mesh.points[t[2]];
    const double w1 = uniform(g, 0.2, 0.4), w2 = uniform(g, 0.2, 0.4);
    const Vec3 q = p0 + w1 * (p1 - p0) + w2 * (p2 - p0);
    const Vec3 n_out = (p1 - p0).cross(p2 - p0).normalized();
    return Vec3(q - uniform(g, 0.7, 0.9) * r * n_out);
  };

  {
    SCOPED_TRACE("the kernel's particles");
    std::printf("membrane, the kernel's particles:\n");
    check_detect_some(m, sim.particles, on_membrane, rng, true);
  }
  {
    SCOPED_TRACE("random cloud across the deformed surface");
    const double R = st.get("radius"), zb = sim.boundary(0).geometry("z"), zt = sim.boundary(1).geometry("z");
    Particles p;
    for (int k = 0; k < 500; ++k) {
      const double r = uniform(rng, 0.2e-3, 1.2e-3);
      const double rho = (R + 0.3e-3 - 0.6 * r) * std::sqrt(uniform(rng, 0, 1)), th = uniform(rng, 0, 2 * kPi);
      p.add(sphere(Vec3(rho * std::cos(th), rho * std::sin(th), uniform(rng, zb - 0.5e-3, zt + 0.5e-3)), r));
    }
    std::printf("membrane, random cloud:\n");
    check_detect_some(m, p, on_membrane, rng, true);
  }
}
