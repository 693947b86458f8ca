// The flexible membrane: thin-cylinder theory for the membrane alone, the
// enclosed volume of the polygonal mesh, contacts against hand calculation and
// a brute-force search, a small packing confined through it, and
// detect_some against detect once it has deformed.
#include "frmdem_test/detect_some.hpp"
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <random>
#include <tuple>

using namespace frmdem;

namespace {

constexpr double kPi = std::numbers::pi;

using test::sphere;

// A run around the membrane alone: two platens at fixed heights.
BoundaryContext platens_at(double zb, double zt) {
  BoundaryContext ctx;
  ctx.name = "membrane";
  ctx.exists = [](const std::string& n) { return n == "bottom" || n == "top"; };
  ctx.geometry_of = [zb, zt](const std::string& n, const std::string& key) {
    if (n != "bottom" && n != "top") throw std::invalid_argument("no boundary named '" + n + "'");
    return key == "z" ? (n == "bottom" ? zb : zt) : std::numeric_limits<double>::quiet_NaN();
  };
  ctx.state_of = [](const std::string&) { return BoundaryState{}; };
  return ctx;
}

std::shared_ptr<Boundary> specimen_membrane(const std::string& extra = "") {
  // Free ends: the thin-cylinder answer holds for a membrane whose rings all move alike.
  auto m = test::make_boundary("membrane",
                               "{radius: 10 mm, ends: free, height_between: \"bottom, top\"" + extra + "}");
  m->init(platens_at(0.0, 0.04), Particles{});
  return m;
}

// Independent of the plugin: closest point by projection onto the plane, else
// the nearest of the three edges. feature: 0 face, 1-3 edges, 4-6 corners.
struct Hit {
  std::size_t tri;
  int feature;
  Vec3 q;
  double dist;
};

// Closest point of a triangle, whichever side c is on.
Hit brute_closest(const Vec3& c, const std::array<Vec3, 3>& v, std::size_t t) {
  const Vec3 n = (v[1] - v[0]).cross(v[2] - v[0]).normalized();
  const double s = (c - v[0]).dot(n);
  const Vec3 pp = c - s * n;
  Eigen::Matrix<double, 3, 2> e;
  e.col(0) = v[1] - v[0];
  e.col(1) = v[2] - v[0];
  const Eigen::Vector2d uv = (e.transpose() * e).ldlt().solve(e.transpose() * (pp - v[0]));
  if (uv[0] >= 0 && uv[1] >= 0 && uv[0] + uv[1] <= 1) return {t, 0, pp, std::abs(s)};
  Hit h{t, 0, Vec3::Zero(), 1e300};
  for (int k = 0; k < 3; ++k) {
    const Vec3 a = v[k], b = v[(k + 1) % 3];
    const double tt = std::clamp((c - a).dot(b - a) / (b - a).squaredNorm(), 0.0, 1.0);
    const Vec3 q = a + tt * (b - a);
    const double d = (c - q).norm();
    if (d < h.dist) h = {t, tt == 0 ? 4 + k : (tt == 1 ? 4 + (k + 1) % 3 : 1 + k), q, d};
  }
  return h;
}

}  // namespace

TEST(MembraneBoundary, UnknownPlatenNameIsAConfigErrorAtTheKey) {
  auto m = test::make_boundary("membrane", "{radius: 10 mm, height_between: \"bottom, lid\"}");
  try {
    m->init(platens_at(0.0, 0.04), Particles{});
    FAIL() << "expected a ConfigError";
  } catch (const config::ConfigError& e) {
    EXPECT_NE(e.message().find("'lid'"), std::string::npos) << e.what();
    EXPECT_EQ(e.where().line, 1);
    EXPECT_EQ(e.where().column, 33);  // the value of height_between
  }
}

// With the ends held by the platens, eps_z = 0 and the hoop resultant carries
// the pressure: N_theta = -p R = k/(1 - nu^2) eps_theta, so
// dR = -p R^2 (1 - nu^2) / k. For the polygon with Green strain the exact
// answer is lambda^2 = 1 - 2 p R cos(pi/N) (1 - nu^2) / k (the hoop force
// balances the pressure over the apothem). p = -1 kPa, a net outward
// pressure: with nothing inside, a membrane without bending stiffness under
// external pressure is unstable (it wrinkles), as a real one would.
TEST(MembraneBoundary, FreeMembraneUnderPressureShrinksByTheThinCylinderAnswer) {
  for (const double nu : {0.0, 0.5}) {
    const double R = 0.01, k = 2000, p = -1000;
    auto m = specimen_membrane(fmt::format(", stiffness: {}, poisson: {}, damping: 1.0", k, nu));
    m->control(test::controls("membrane", "{mode: pressure, pressure: -1 kPa}"));
    const double dt = m->stable_dt();
    ASSERT_GT(dt, 1e-7);
    ASSERT_LT(dt, 1e-4);
    for (int s = 0; s < 4000; ++s) m->advance(StepInfo{s * dt, dt, static_cast<std::uint64_t>(s)});
    const BoundaryState st = m->state();
    const double dr = st.get("radius") - R;
    const double linear = -p * R * R * (1 - nu * nu) / k;
    const double exact = R * (std::sqrt(1 - 2 * p * R * std::cos(kPi / 48) * (1 - nu * nu) / k) - 1);
    EXPECT_NEAR(dr / linear, 1.0, 0.02) << "nu " << nu << ": dR " << dr << " m, thin-cylinder " << linear;
    EXPECT_NEAR(dr / exact, 1.0, 1e-4) << "nu " << nu << ": dR " << dr << " m, polygon " << exact;
    // Uniform: every node on the same circle, the end rings still on the platens.
    EXPECT_NEAR(st.get("max_radius") - st.get("min_radius"), 0.0, 1e-4 * std::abs(dr));
    EXPECT_DOUBLE_EQ(st.get("height"), 0.04);
    RecordProperty(nu == 0 ? "dR_nu0_um" : "dR_nu05_um", std::to_string(dr * 1e6));
  }
}

TEST(MembraneBoundary, EnclosedVolumeOfTheUndeformedMeshIsThePolygonPrism) {
  for (const int n : {48, 7}) {
    auto m = test::make_boundary("membrane",
                                 fmt::format("{{radius: 10 mm, center: [1 mm, -2 mm, 0], segments: {}, rings: 5, "
                                             "height_between: \"bottom, top\"}}",
                                             n));
    m->init(platens_at(-0.01, 0.03), Particles{});
    const double R = 0.01, H = 0.04;
    const double v = kPi * R * R * H * (n / (2 * kPi)) * std::sin(2 * kPi / n);
    EXPECT_NEAR(m->geometry("volume") / v, 1.0, 1e-9) << n << " segments";
    EXPECT_NEAR(m->geometry("radius"), R, 1e-15);
    EXPECT_NEAR(m->geometry("height"), H, 1e-15);
    SurfaceMesh mesh;
    m->mesh(mesh);
    EXPECT_EQ(mesh.points.size(), static_cast<std::size_t>(n * 6));
    EXPECT_EQ(mesh.triangles.size(), static_cast<std::size_t>(2 * n * 5));
  }
}

// Node (i, j) sits at angle 2 pi i / 48 and height j h; quad (i, j) holds
// triangles 2 (48 j + i) (lower right) and 2 (48 j + i) + 1 (upper left).
TEST(MembraneBoundary, SpherePressedOnAFacetAndIntoACrease) {
  auto m = specimen_membrane();
  const double R = 0.01, r = 0.001, delta = 5e-5, h = 0.04 / 24, dth = 2 * kPi / 48;
  const Vec3 n0(std::cos(dth / 2), std::sin(dth / 2), 0);  // outward normal of facet 0
  // A point of facet 0 a quarter along the chord, 3/4 up quad row 12: upper-left triangle.
  const Vec3 a(R, 0, 12 * h), b(R * std::cos(dth), R * std::sin(dth), 12 * h);
  const Vec3 q = a + 0.25 * (b - a) + Vec3(0, 0, 0.75 * h);
  Particles p;
  p.add(sphere(q - (r - delta) * n0, r));
  // Centred on the radius through node (0, 12), 0.1 h above it: the crease
  // between facets 47 and 0 is concave seen from inside, so the sphere touches
  // both facets, each at overlap r - (r - delta) cos(dth / 2).
  p.add(sphere(Vec3(R - (r - delta), 0, 12.1 * h), r));
  p.add(sphere(Vec3(0, 0, 0.02), r));  // on the axis: far from everything
  WallContacts wc;
  m->detect(p, wc);
  ASSERT_EQ(wc.size(), 3u);
  EXPECT_EQ(wc.particle[0], 0u);
  EXPECT_EQ(wc.facet[0], 2u * (48 * 12 + 0) + 1);
  EXPECT_NEAR(wc.overlap[0], delta, 1e-15);
  EXPECT_NEAR(wc.normal[0].x(), -0.99785892, 1e-8);  // -cos(pi/48)
  EXPECT_NEAR(wc.normal[0].y(), -0.06540313, 1e-8);  // -sin(pi/48)
  EXPECT_NEAR(wc.normal[0].z(), 0.0, 1e-15);
  EXPECT_NEAR(wc.wall_velocity[0].norm(), 0.0, 1e-15);
  const double crease = r - (r - delta) * std::cos(dth / 2);  // 5.2034e-5 m
  for (std::size_t k = 1; k < 3; ++k) {
    EXPECT_EQ(wc.particle[k], 1u);
    EXPECT_NEAR(wc.overlap[k], crease, 1e-15);
    EXPECT_NEAR(wc.normal[k].x(), -std::cos(dth / 2), 1e-12);
    EXPECT_NEAR(std::abs(wc.normal[k].y()), std::sin(dth / 2), 1e-12);
    const std::uint32_t facet_around = (wc.facet[k] / 2) % 48;
    EXPECT_TRUE(facet_around == 0 || facet_around == 47) << wc.facet[k];
  }
  EXPECT_LT(wc.normal[1].y() * wc.normal[2].y(), 0.0);  // one from each side of the crease
}

// A bumpy mesh (loaded through save/load) and 3000 spheres of 1-3 mm: the
// binned search finds exactly the contacts of an all-triangles search with
// the same one-contact-per-feature rule.
TEST(MembraneBoundary, BinnedDetectEqualsBruteForceOn3000Spheres) {
  auto m = specimen_membrane();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  SavedState saved = m->save();
  auto pos = saved.numbers("positions");
  const std::size_t nn = pos.size() / 3;
  for (std::size_t a = 48; a + 48 < nn; ++a) {  // interior rings: +-0.3 mm radially, +-0.2 mm axially
    const double s = 1 + 0.03 * (2 * u(rng) - 1);
    pos[3 * a] *= s;
    pos[3 * a + 1] *= s;
    pos[3 * a + 2] += 0.0002 * (2 * u(rng) - 1);
  }
  saved.set("positions", pos);
  m->load(saved);

  Particles p;
  for (int k = 0; k < 3000; ++k) {
    const double r = 0.0005 + 0.001 * u(rng);
    const double rho = (10.3e-3 - r) * std::sqrt(u(rng)), th = 2 * kPi * u(rng);
    p.add(sphere(Vec3(rho * std::cos(th), rho * std::sin(th), -0.001 + 0.042 * u(rng)), r));
  }
  WallContacts wc;
  m->detect(p, wc);

  SurfaceMesh mesh;
  m->mesh(mesh);
  using Row = std::tuple<Index, std::uint32_t, double>;
  std::vector<Row> brute;
  std::vector<Hit> hits;
  int feature_contacts = 0;  // on an edge or corner
  for (std::size_t i = 0; i < p.size(); ++i) {
    hits.clear();
    auto corners = [&](std::size_t t) {
      const auto& tr = mesh.triangles[t];
      return std::array<Vec3, 3>{mesh.points[tr[0]], mesh.points[tr[1]], mesh.points[tr[2]]};
    };
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      const auto v = corners(t);
      const Vec3 n = (v[1] - v[0]).cross(v[2] - v[0]);
      if ((p.pos[i] - v[0]).dot(n) >= 0) continue;  // only from the inner side
      const Hit h = brute_closest(p.pos[i], v, t);
      if (h.dist < p.radius[i]) hits.push_back(h);
    }
    // Faces always count. An edge or corner counts if every other triangle
    // holding it has its closest point there too, once per point.
    const double tol = 1e-9 * p.radius[i];
    std::vector<Vec3> taken;
    for (const Hit& h : hits) {
      if (h.feature == 0) brute.emplace_back(static_cast<Index>(i), static_cast<std::uint32_t>(h.tri), p.radius[i] - h.dist);
    }
    for (const Hit& h : hits) {
      if (h.feature == 0) continue;
      const auto& tr = mesh.triangles[h.tri];
      std::vector<Index> ns;
      if (h.feature <= 3) ns = {tr[h.feature - 1], tr[h.feature % 3]};
      else ns = {tr[h.feature - 4]};
      bool ok = true;
      for (const Vec3& q : taken) ok = ok && (q - h.q).norm() > tol;
      for (std::size_t t = 0; t < mesh.triangles.size() && ok; ++t) {
        const auto& o = mesh.triangles[t];
        if (t == h.tri) continue;
        bool holds = true;
        for (Index a : ns) holds = holds && (o[0] == a || o[1] == a || o[2] == a);
        if (holds) ok = (brute_closest(p.pos[i], corners(t), t).q - h.q).norm() <= tol;
      }
      if (ok) {
        ++feature_contacts;
        taken.push_back(h.q);
        brute.emplace_back(static_cast<Index>(i), static_cast<std::uint32_t>(h.tri), p.radius[i] - h.dist);
      }
    }
  }
  std::vector<Row> fast;
  for (std::size_t k = 0; k < wc.size(); ++k) fast.emplace_back(wc.particle[k], wc.facet[k], wc.overlap[k]);
  std::sort(brute.begin(), brute.end());
  std::sort(fast.begin(), fast.end());
  ASSERT_GT(brute.size(), 200u);
  EXPECT_GT(feature_contacts, 10);
  ASSERT_EQ(fast.size(), brute.size());
  for (std::size_t k = 0; k < fast.size(); ++k) {
    EXPECT_EQ(std::get<0>(fast[k]), std::get<0>(brute[k]));
    EXPECT_EQ(std::get<1>(fast[k]), std::get<1>(brute[k]));
    EXPECT_NEAR(std::get<2>(fast[k]), std::get<2>(brute[k]), 1e-13);
  }
  RecordProperty("contacts", static_cast<int>(fast.size()));
  std::printf("%zu contacts, %d on edges or corners\n", fast.size(), feature_contacts);

  // Cost of one detect for the specimen (time only reported, not asserted tightly).
  const int reps = 200;
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < reps; ++k) {
    wc.clear();
    m->detect(p, wc);
  }
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() / reps;
  std::printf("membrane detect, 3000 spheres, %zu contacts: %.1f us per call\n", wc.size(), us);
  EXPECT_LT(us, 5000.0);
}

// A face-centred cubic packing of ~450 spheres (r 0.58-0.60 mm) between a
// fixed floor and a servo-controlled top platen, wrapped in the membrane and
// confined isotropically at 100 kPa through frmdem::Simulation with local
// damping. In equilibrium each node balances pressure, contact reactions and
// membrane tension, so the radial stress of the particles on the membrane is
// the cell pressure plus the membrane's own squeeze (`membrane_stress`, the
// classic membrane correction). The lattice's stepped surface lets the
// membrane sink into voids and stretch: about +4 % at 420 N/m, +1.5 % for a
// very soft one (the sag tension goes as k^(1/3)).
TEST(MembraneBoundary, PackingConfinedAt100kPaCarriesThePressureRadially) {
  for (double k : {420.0, 20.0}) {
  const double rn = 0.0006, p0 = 1e5;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  KernelSettings ks;
  ks.gravity = Vec3::Zero();
  ks.material.local_damping = 0.7;
  ks.material.friction = 0.3;
  Simulation sim(ks);
  const auto [rho_max, z_max] = test::fcc_membrane_fill(sim, rn, [&] { return rn * (0.9667 + 0.0333 * u(rng)); });
  ASSERT_GT(sim.particles.size(), 300u);
  ASSERT_LT(sim.particles.size(), 700u);
  sim.add_boundary("bottom", test::make_boundary("platen", "{friction: 0.3}"));
  sim.add_boundary("top", test::make_boundary("platen", fmt::format("{{point: [0, 0, {}], normal: [0, 0, -1], "
                                                                     "friction: 0.3, area_from: membrane}}",
                                                                     z_max)));
  sim.add_boundary("membrane", test::make_boundary("membrane", fmt::format("{{radius: {}, ends: free, segments: 32, rings: 12, "
                                                                           "stiffness: {}, height_between: \"bottom, top\"}}",
                                                                           rho_max + 1e-6, k)));
  sim.init();
  sim.boundary(1).control(test::controls("platen", "{mode: servo, stress: 100 kPa, gain: 2e-6, max_velocity: 0.05}"));
  sim.boundary(2).control(test::controls("membrane", "{mode: pressure, pressure: 100 kPa, ramp: 3 ms}"));
  const double dt = sim.dt();
  int steps = 0;
  for (; steps < 4000; ++steps) sim.step();
  const BoundaryState m = sim.boundary(2).state();
  const BoundaryState top = sim.boundary(1).state();
  std::printf("k %g: dt %.3g s, %d steps: radial stress %.1f Pa, membrane %.1f Pa, top %.1f Pa, contacts %zu, radius %.5g mm, volume %.5g mm^3\n",
              k, dt, steps, m.stress, m.get("membrane_stress"), top.stress, m.contacts, 1e3 * m.get("radius"), 1e9 * m.get("volume"));
  // Node balance: contacts carry the pressure plus the membrane's own squeeze.
  EXPECT_NEAR((m.stress - m.get("membrane_stress")) / p0, 1.0, 0.01) << "k " << k;
  EXPECT_GT(m.get("membrane_stress"), 0.0);  // stretched into the surface voids
  if (k < 50) {
    EXPECT_NEAR(m.stress / p0, 1.0, 0.02) << "soft membrane";
  }
  EXPECT_NEAR(top.stress / p0, 1.0, 0.02);  // the servo still hunts by ~1 %
  EXPECT_NEAR(m.get("pressure"), p0, 1e-9);
  EXPECT_LT(m.get("volume"), kPi * rho_max * rho_max * z_max);  // pressed onto the packing
  }
}

// The membrane after a few hundred kernel steps confining a packing: the
// facets have moved off their initial cylinder and the nodes are moving.
// Checked on the kernel's own particles and on a random cloud of 0.2-1.2 mm
// spheres strewn across the deformed surface (edge and corner contacts too).
TEST(DetectSome, MembraneDeformedUnderPressure) {
  using test::check_detect_some, test::Rng, test::uniform;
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
