// What every fragment layout the registry finds must do: its registry info
// and orientation parameter, the DFM centres, a proper random rotation,
// rigid-body inheritance, the seeded orientation shared by all layouts, and
// appending to the output. Each layout's own radii, densities and relaxation
// are tested in its folder (plugins/layouts/<name>/test_<name>.cpp).
#include "frmdem_test/layouts.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace frmdem::test {
namespace {

class AllLayouts : public ::testing::TestWithParam<std::string> {};

TEST_P(AllLayouts, InfoThroughRegistry) {
  const auto& info = registry().find(PluginKind::Layout, GetParam()).info;
  EXPECT_EQ(info.name, GetParam());
  EXPECT_EQ(info.kind, PluginKind::Layout);
  EXPECT_FALSE(info.version.empty());
  EXPECT_FALSE(info.summary.empty());
  ASSERT_GE(info.params.size(), 1u);
  EXPECT_EQ(info.params[0].name, "orientation");
  EXPECT_EQ(info.params[0].kind, config::Kind::Choice);
  EXPECT_EQ(info.params[0].choices, (std::vector<std::string>{"random", "fixed"}));
  EXPECT_EQ(info.params[0].default_value.value_or(""), "random");
  EXPECT_THROW(make_layout(GetParam(), "{orientation: sideways}"), config::ConfigError);
  EXPECT_THROW(make_layout(GetParam(), "{iterationz: 3}"), config::ConfigError);
  const auto names = registry().names(PluginKind::Layout);
  EXPECT_NE(std::find(names.begin(), names.end(), GetParam()), names.end());
}

// Every layout puts its centres where dfm does and scales only radii/density.
TEST_P(AllLayouts, CentresAreDfmAndInitialGeometry) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make_layout("dfm", "{orientation: fixed}"), p, 3);
  const auto d = split(*make_layout(GetParam(), "{orientation: fixed}"), p, 3);
  ASSERT_EQ(d.size(), 14u);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(d[i].offset, ref[i].offset) << "daughter " << i;
  // Fixed orientation: daughter 0 on +x at (2 - sqrt2) R, daughter 13 on a diagonal at 0.769907 R.
  EXPECT_NEAR((d[0].offset - Vec3(kAxisDist * R, 0, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR(d[13].offset.norm(), 0.769907 * R, 1e-6 * R);
}

TEST_P(AllLayouts, RandomOrientationIsARotationOfTheFixedOne) {
  const Parent p = parent();
  const double R = p.radius;
  const auto fixed = split(*make_layout(GetParam(), "{orientation: fixed}"), p, 0);
  auto l = make_layout(GetParam(), "{}");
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
  }
}

TEST_P(AllLayouts, InheritsRigidBodyMotion) {
  const Parent p = parent();
  const auto d = split(*make_layout(GetParam(), "{}"), p, 42);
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
  auto l = make_layout(GetParam(), "{orientation: random}");
  const Parent p = parent();
  const auto a = split(*l, p, 777), b = split(*l, p, 777), c = split(*l, p, 778);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(a[i].offset, b[i].offset);
  EXPECT_GT((a[0].offset - c[0].offset).norm(), 1e-6 * p.radius);
  EXPECT_EQ(split(*make_layout(GetParam(), "{}"), p, 777)[3].offset, a[3].offset);  // another instance
  // One key for all layouts: under one stream, every layout orients the packing as dfm does.
  const auto ref = split(*make_layout("dfm", "{}"), p, 777);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(a[i].offset, ref[i].offset);
  // Fixed: no dependence on the stream.
  auto f = make_layout(GetParam(), "{orientation: fixed}");
  EXPECT_EQ(split(*f, p, 1)[5].offset, split(*f, p, 99)[5].offset);
}

TEST_P(AllLayouts, AppendsToTheOutput) {
  auto l = make_layout(GetParam(), "{}");
  std::vector<Daughter> out(3);
  l->fragment(parent(), 5, out);
  l->fragment(parent(), 6, out);
  EXPECT_EQ(out.size(), 3u + 28u);
}

// Final radii differ from the inserted ones only if a relaxation grows them
// (layout.hpp: final_radius == radius if none), and a relaxation asked for
// can run: a positive speed limit and a step no larger than the stable one.
TEST_P(AllLayouts, DaughtersGrowOnlyUnderARelaxation) {
  auto l = make_layout(GetParam(), "{}");
  const Relaxation r = l->relaxation();
  const auto d = split(*l, parent(), 4);
  for (const auto& x : d) {
    if (r.iterations == 0) {
      EXPECT_EQ(x.final_radius, x.radius);
    } else {
      EXPECT_GE(x.final_radius, x.radius);
    }
  }
  if (r.iterations > 0) {
    EXPECT_GT(r.velocity_limit, 0.0);
    EXPECT_GT(r.dt_factor, 0.0);
    EXPECT_LE(r.dt_factor, 1.0);
  }
}

INSTANTIATE_TEST_SUITE_P(Layout, AllLayouts, ::testing::ValuesIn(registry().names(PluginKind::Layout)),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace frmdem::test
