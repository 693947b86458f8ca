// The fragment layouts dfm, overlap, mass_scaled and expansion: their shared
// 14-ball Apollonian geometry (checked by brute force, not from the code's
// own constants), orientation, rigid-body inheritance, and what each one
// conserves. The dfm-only checks are in test_dfm.cpp.
#include "test_support.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

namespace frmdem::test {
namespace {

const std::vector<std::string> kLayouts = {"dfm", "overlap", "mass_scaled", "expansion"};

// Written out by hand (DESIGN.md), not taken from the plugins.
const double kPhi = 0.52386;            // solid fraction of the fill, 5 digits
const double kScale = 1.24049;          // (1/phi)^(1/3), 5 digits
const double kAxis = std::sqrt(2.0) - 1;  // axis-sphere radius / R
const double kAxisDist = 2 - std::sqrt(2.0);

std::shared_ptr<Layout> make(const std::string& name, const std::string& yaml) {
  const auto& info = registry().find(PluginKind::Layout, name).info;
  return registry().make_layout(name, config::validate(YAML::Load(yaml), info.params, "<test>", name));
}

Parent parent(double R = 2.5e-3) {
  Parent p;
  p.id = 11;
  p.pos = Vec3(-1, 0.5, 2);
  p.vel = Vec3(-0.4, 0.9, 1.3);
  p.omega = Vec3(-30, 55, 12);
  p.radius = R;
  p.density = 2790;
  return p;
}

std::vector<Daughter> split(Layout& l, const Parent& p, std::uint64_t stream) {
  std::vector<Daughter> out;
  l.fragment(p, stream, out);
  return out;
}

double cube(double x) { return x * x * x; }

// Brute-force pair statistics of one set of radii (initial or final).
struct Pairs {
  int tangent = 0;      // |c_a - c_b| = r_a + r_b within 1e-9 R
  int overlapping = 0;  // |c_a - c_b| < r_a + r_b - 1e-9 R
  double max_overlap = 0;
  double max_reach = 0;  // max |offset| + r
  double fraction = 0;   // sum r^3 / R^3
};

Pairs pairs(const std::vector<Daughter>& d, double R, bool final) {
  Pairs s;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const double ri = final ? d[i].final_radius : d[i].radius;
    s.max_reach = std::max(s.max_reach, d[i].offset.norm() + ri);
    s.fraction += cube(ri / R);
    for (std::size_t j = i + 1; j < d.size(); ++j) {
      const double rj = final ? d[j].final_radius : d[j].radius;
      const double gap = (d[i].offset - d[j].offset).norm() - (ri + rj);
      if (std::abs(gap) < 1e-9 * R) ++s.tangent;
      else if (gap < 0) ++s.overlapping;
      s.max_overlap = std::max(s.max_overlap, -gap);
    }
  }
  return s;
}

// The DFM packing: 14 daughters inside the parent, none overlapping, 36
// tangent pairs, 6 axis and 8 diagonal radii, solid fraction 0.52386.
void expect_dfm_geometry(const std::vector<Daughter>& d, double R) {
  ASSERT_EQ(d.size(), 14u);
  const Pairs s = pairs(d, R, false);
  EXPECT_LE(s.max_reach, R * (1 + 1e-12));
  EXPECT_EQ(s.overlapping, 0);
  EXPECT_LE(s.max_overlap, 1e-9 * R);
  EXPECT_EQ(s.tangent, 36);
  EXPECT_NEAR(s.fraction, kPhi, 1e-5);
  int axis = 0, diag = 0;
  for (const auto& x : d) {
    if (std::abs(x.radius - kAxis * R) < 1e-12 * R) ++axis;
    if (std::abs(x.radius - 0.230093 * R) < 1e-6 * R) ++diag;
  }
  EXPECT_EQ(axis, 6);
  EXPECT_EQ(diag, 8);
}

// ---- All layouts --------------------------------------------------------

class AllLayouts : public ::testing::TestWithParam<std::string> {};

TEST_P(AllLayouts, InfoThroughRegistry) {
  const auto& info = registry().find(PluginKind::Layout, GetParam()).info;
  EXPECT_EQ(info.name, GetParam());
  EXPECT_EQ(info.kind, PluginKind::Layout);
  EXPECT_EQ(info.version, "1.0");
  EXPECT_FALSE(info.summary.empty());
  ASSERT_GE(info.params.size(), 1u);
  EXPECT_EQ(info.params[0].name, "orientation");
  EXPECT_EQ(info.params[0].kind, config::Kind::Choice);
  EXPECT_EQ(info.params[0].choices, (std::vector<std::string>{"random", "fixed"}));
  EXPECT_EQ(info.params[0].default_value.value_or(""), "random");
  EXPECT_EQ(info.params.size(), GetParam() == "expansion" ? 4u : 1u);
  EXPECT_THROW(make(GetParam(), "{orientation: sideways}"), config::ConfigError);
  EXPECT_THROW(make(GetParam(), "{iterationz: 3}"), config::ConfigError);
  const auto names = registry().names(PluginKind::Layout);
  EXPECT_NE(std::find(names.begin(), names.end(), GetParam()), names.end());
}

// Every layout puts its centres where dfm does and scales only radii/density.
TEST_P(AllLayouts, CentresAreDfmAndInitialGeometry) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make("dfm", "{orientation: fixed}"), p, 3);
  const auto d = split(*make(GetParam(), "{orientation: fixed}"), p, 3);
  ASSERT_EQ(d.size(), 14u);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(d[i].offset, ref[i].offset) << "daughter " << i;
  // Fixed orientation: daughter 0 on +x at (2 - sqrt2) R, daughter 13 on a diagonal at 0.769907 R.
  EXPECT_NEAR((d[0].offset - Vec3(kAxisDist * R, 0, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR(d[13].offset.norm(), 0.769907 * R, 1e-6 * R);
  if (GetParam() != "overlap") {
    expect_dfm_geometry(d, R);  // dfm, mass_scaled, expansion insert the DFM packing itself
    for (int i = 0; i < 14; ++i) EXPECT_EQ(d[i].radius, ref[i].radius);
  }
}

TEST_P(AllLayouts, RandomOrientationIsARotationOfTheFixedOne) {
  const Parent p = parent();
  const double R = p.radius;
  const auto fixed = split(*make(GetParam(), "{orientation: fixed}"), p, 0);
  auto l = make(GetParam(), "{}");
  for (std::uint64_t s : {0ull, 1ull, 12345ull, 0xffffffffffffffffull}) {
    const auto d = split(*l, p, s);
    ASSERT_EQ(d.size(), 14u);
    // The images of +x, +y, +z (daughters 0, 2, 4) are the columns of the rotation.
    Mat3 Q;
    for (int c = 0; c < 3; ++c) Q.col(c) = d[2 * c].offset / (kAxisDist * R);
    EXPECT_NEAR((Q.transpose() * Q - Mat3::Identity()).norm(), 0, 1e-12);
    EXPECT_NEAR(Q.determinant(), 1, 1e-12);  // proper: no reflection
    EXPECT_GT((Q - Mat3::Identity()).norm(), 1e-6);
    for (int i = 0; i < 14; ++i) {
      EXPECT_NEAR((d[i].offset - Q * fixed[i].offset).norm(), 0, 1e-12 * R) << "stream " << s << " daughter " << i;
      EXPECT_EQ(d[i].radius, fixed[i].radius);
      EXPECT_EQ(d[i].final_radius, fixed[i].final_radius);
      EXPECT_EQ(d[i].density, fixed[i].density);
    }
    // Rotation preserves every pair distance, hence the geometry statistics.
    const Pairs a = pairs(d, R, false), b = pairs(fixed, R, false);
    EXPECT_EQ(a.tangent, b.tangent);
    EXPECT_EQ(a.overlapping, b.overlapping);
    EXPECT_NEAR(a.max_overlap, b.max_overlap, 1e-12 * R);
    EXPECT_NEAR(a.max_reach, b.max_reach, 1e-12 * R);
    if (GetParam() != "overlap") expect_dfm_geometry(d, R);
  }
}

TEST_P(AllLayouts, InheritsRigidBodyMotion) {
  const Parent p = parent();
  const auto d = split(*make(GetParam(), "{}"), p, 42);
  for (const auto& x : d) EXPECT_EQ(x.omega, p.omega);
  for (int k : {1, 9}) {  // one axis and one diagonal daughter, v + omega x offset by hand
    const Vec3 o = d[k].offset, w = p.omega;
    const Vec3 expected(p.vel.x() + w.y() * o.z() - w.z() * o.y(), p.vel.y() + w.z() * o.x() - w.x() * o.z(),
                        p.vel.z() + w.x() * o.y() - w.y() * o.x());
    EXPECT_NEAR((d[k].vel - expected).norm(), 0, 1e-14);
    EXPECT_GT((d[k].vel - p.vel).norm(), 1e-3);  // the spin term is really there
  }
  // Momentum of the kept mass is that of the parent's: the offsets are symmetric about the centre.
  Vec3 momentum = Vec3::Zero();
  double mass = 0;
  for (const auto& x : d) {
    const double m = x.density * cube(x.radius);
    momentum += m * x.vel;
    mass += m;
  }
  EXPECT_NEAR((momentum / mass - p.vel).norm(), 0, 1e-12);
}

TEST_P(AllLayouts, SeededOrientation) {
  auto l = make(GetParam(), "{orientation: random}");
  const Parent p = parent();
  const auto a = split(*l, p, 777), b = split(*l, p, 777), c = split(*l, p, 778);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(a[i].offset, b[i].offset);
  EXPECT_GT((a[0].offset - c[0].offset).norm(), 1e-6 * p.radius);
  EXPECT_EQ(split(*make(GetParam(), "{}"), p, 777)[3].offset, a[3].offset);  // another instance
  // One key for all layouts: under one stream, every layout orients the packing as dfm does.
  const auto ref = split(*make("dfm", "{}"), p, 777);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(a[i].offset, ref[i].offset);
  // Fixed: no dependence on the stream.
  auto f = make(GetParam(), "{orientation: fixed}");
  EXPECT_EQ(split(*f, p, 1)[5].offset, split(*f, p, 99)[5].offset);
}

TEST_P(AllLayouts, AppendsToTheOutput) {
  auto l = make(GetParam(), "{}");
  std::vector<Daughter> out(3);
  l->fragment(parent(), 5, out);
  l->fragment(parent(), 6, out);
  EXPECT_EQ(out.size(), 3u + 28u);
}

INSTANTIATE_TEST_SUITE_P(Layout, AllLayouts, ::testing::ValuesIn(kLayouts),
                         [](const auto& info) { return info.param; });

TEST(Layout, OnlyExpansionAsksForRelaxation) {
  for (const auto& name : {"dfm", "overlap", "mass_scaled"}) {
    const Relaxation r = make(name, "{}")->relaxation();
    EXPECT_EQ(r.iterations, 0) << name;
    EXPECT_EQ(r.velocity_limit, 0) << name;
    EXPECT_EQ(r.dt_factor, 1.0) << name;
  }
  EXPECT_EQ(make("expansion", "{}")->relaxation().iterations, 1000);
}

// ---- overlap --------------------------------------------------------------

TEST(Overlap, VolumeAndMassConservedAtOnce) {
  auto l = make("overlap", "{}");
  for (double R : {2.5e-3, 1e-5}) {
    Parent p = parent(R);
    const auto d = split(*l, p, 9);
    double volume = 0, mass = 0;
    for (const auto& x : d) {
      EXPECT_EQ(x.final_radius, x.radius);  // no relaxation
      EXPECT_EQ(x.density, p.density);
      volume += 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
      mass += x.density * 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
    }
    const double V = 4.0 / 3.0 * std::numbers::pi * cube(R);
    EXPECT_NEAR(volume / V, 1, 1e-12);
    EXPECT_NEAR(mass / (p.density * V), 1, 1e-12);
  }
}

TEST(Overlap, RadiiScaledAndPairOverlaps) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make("dfm", "{orientation: fixed}"), p, 0);
  const auto d = split(*make("overlap", "{orientation: fixed}"), p, 0);
  for (int i = 0; i < 14; ++i) EXPECT_NEAR(d[i].radius / ref[i].radius, kScale, 1e-5);
  const double s = d[0].radius / ref[0].radius;
  EXPECT_NEAR(s, std::cbrt(1 / pairs(ref, R, false).fraction), 1e-14);  // from the geometry, not hard-coded

  // The 36 formerly tangent pairs now overlap by (r_a + r_b)(s - 1); nothing else does.
  const Pairs o = pairs(d, R, false);
  EXPECT_EQ(o.tangent, 0);
  EXPECT_EQ(o.overlapping, 36);
  int checked = 0;
  for (int a = 0; a < 14; ++a)
    for (int b = a + 1; b < 14; ++b) {
      const double dist = (ref[a].offset - ref[b].offset).norm();
      if (std::abs(dist - (ref[a].radius + ref[b].radius)) > 1e-9 * R) continue;
      ++checked;
      EXPECT_NEAR(d[a].radius + d[b].radius - dist, (ref[a].radius + ref[b].radius) * (s - 1), 1e-15);
    }
  EXPECT_EQ(checked, 36);
  // Largest: two neighbouring axis spheres, 2 (sqrt2 - 1) (1.24049 - 1) R = 0.19923 R.
  const double hand = 2 * kAxis * (kScale - 1) * R;
  EXPECT_NEAR(o.max_overlap, hand, 5e-6 * R);
  EXPECT_NEAR(o.max_overlap, 2 * kAxis * (s - 1) * R, 1e-15);
  EXPECT_NEAR(o.max_overlap / R, 0.19923, 1e-5);
  // And they reach beyond the parent: (2 - sqrt2) R + 1.24049 (sqrt2 - 1) R = 1.09961 R.
  EXPECT_NEAR(o.max_reach, (kAxisDist + kAxis * s) * R, 1e-15);
  EXPECT_NEAR(o.max_reach / R, 1.09961, 1e-5);
}

// ---- mass_scaled ------------------------------------------------------------

TEST(MassScaled, MassConservedVolumeNot) {
  auto l = make("mass_scaled", "{}");
  const auto ref = split(*make("dfm", "{}"), parent(), 21);
  for (double R : {2.5e-3, 1e-5}) {
    const Parent p = parent(R);
    const auto d = split(*l, p, 21);
    double volume = 0, mass = 0;
    for (const auto& x : d) {
      EXPECT_EQ(x.final_radius, x.radius);
      volume += 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
      mass += x.density * 4.0 / 3.0 * std::numbers::pi * cube(x.radius);
    }
    const double V = 4.0 / 3.0 * std::numbers::pi * cube(R);
    EXPECT_NEAR(mass / (p.density * V), 1, 1e-12);
    EXPECT_NEAR(volume / V, kPhi, 1e-5);
    EXPECT_NEAR(d[0].density, p.density / kPhi, 1e-5 * p.density / kPhi);  // 5325.9 kg/m^3
    EXPECT_NEAR(d[0].density * (volume / V), p.density, 1e-12 * p.density);
  }
  const auto d = split(*l, parent(), 21);
  for (int i = 0; i < 14; ++i) {
    EXPECT_EQ(d[i].offset, ref[i].offset);
    EXPECT_EQ(d[i].radius, ref[i].radius);
  }
}

// ---- expansion --------------------------------------------------------------

TEST(Expansion, InsertsDfmGrowsToParentVolume) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make("dfm", "{}"), p, 5);
  const auto d = split(*make("expansion", "{}"), p, 5);
  double v0 = 0, v1 = 0;
  for (int i = 0; i < 14; ++i) {
    EXPECT_EQ(d[i].offset, ref[i].offset);
    EXPECT_EQ(d[i].radius, ref[i].radius);  // initial = DFM, overlap-free
    EXPECT_EQ(d[i].density, p.density);
    EXPECT_NEAR(d[i].final_radius / d[i].radius, kScale, 1e-5);
    v0 += cube(d[i].radius);
    v1 += cube(d[i].final_radius);
  }
  EXPECT_NEAR(v0 / cube(R), kPhi, 1e-5);
  EXPECT_NEAR(v1 / cube(R), 1, 1e-12);
  // Grown in place they would overlap exactly as the overlap layout's do: the relaxation must move them.
  const auto o = split(*make("overlap", "{}"), p, 5);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(d[i].final_radius, o[i].radius);
  EXPECT_EQ(pairs(d, R, true).overlapping, 36);
}

TEST(Expansion, RelaxationDefaults) {
  const auto& info = registry().find(PluginKind::Layout, "expansion").info;
  ASSERT_EQ(info.params.size(), 4u);
  EXPECT_EQ(info.params[1].name, "iterations");
  EXPECT_EQ(info.params[1].kind, config::Kind::Integer);
  EXPECT_EQ(info.params[1].default_value.value_or(""), "1000");
  EXPECT_EQ(info.params[1].min.value_or(0), 1);
  EXPECT_EQ(info.params[1].max.value_or(0), 1e6);
  EXPECT_EQ(info.params[2].name, "velocity_limit");
  EXPECT_EQ(info.params[2].unit, "m/s");
  EXPECT_EQ(info.params[2].default_value.value_or(""), "1 m/s");
  EXPECT_EQ(info.params[3].name, "dt_factor");
  EXPECT_EQ(info.params[3].unit, "");
  EXPECT_EQ(info.params[3].default_value.value_or(""), "0.2");
  EXPECT_EQ(info.params[3].max.value_or(0), 1);

  const Relaxation r = make("expansion", "{}")->relaxation();
  EXPECT_EQ(r.iterations, 1000);
  EXPECT_DOUBLE_EQ(r.velocity_limit, 1.0);
  EXPECT_DOUBLE_EQ(r.dt_factor, 0.2);
}

TEST(Expansion, RelaxationPassedThrough) {
  const Relaxation r = make("expansion", "{iterations: 250, velocity_limit: 12 mm/s, dt_factor: 0.5}")->relaxation();
  EXPECT_EQ(r.iterations, 250);
  EXPECT_DOUBLE_EQ(r.velocity_limit, 0.012);
  EXPECT_DOUBLE_EQ(r.dt_factor, 0.5);
  const Relaxation edge = make("expansion", "{iterations: 1, velocity_limit: 3, dt_factor: 1}")->relaxation();
  EXPECT_EQ(edge.iterations, 1);
  EXPECT_EQ(make("expansion", "{iterations: 1e6}")->relaxation().iterations, 1000000);
  EXPECT_DOUBLE_EQ(edge.velocity_limit, 3.0);
  EXPECT_DOUBLE_EQ(edge.dt_factor, 1.0);
  // The parameters do not change the daughters.
  const auto a = split(*make("expansion", "{iterations: 7}"), parent(), 8);
  const auto b = split(*make("expansion", "{}"), parent(), 8);
  for (int i = 0; i < 14; ++i) {
    EXPECT_EQ(a[i].offset, b[i].offset);
    EXPECT_EQ(a[i].final_radius, b[i].final_radius);
  }
}

TEST(Expansion, RelaxationOutOfRangeRefused) {
  for (const char* yaml : {"{iterations: 0}", "{iterations: -5}", "{iterations: 2.5}", "{iterations: 1000001}",
                           "{velocity_limit: 0}", "{velocity_limit: -0.1}", "{velocity_limit: 5 MPa}",
                           "{dt_factor: 0}", "{dt_factor: -0.2}", "{dt_factor: 1.5}"})
    EXPECT_THROW(make("expansion", yaml), config::ConfigError) << yaml;
}

}  // namespace
}  // namespace frmdem::test
