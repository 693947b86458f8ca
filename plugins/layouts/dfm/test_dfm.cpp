// The dfm layout: 14-ball Apollonian direct filling method. What every
// layout must do is checked in tests/kinds/test_layouts.cpp.
#include "frmdem_test/support.hpp"

#include <frmdem/plugin/plugin.hpp>
#include <frmdem/kernel/random.hpp>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace frmdem::test {
namespace {

std::shared_ptr<Layout> make_dfm(const std::string& yaml) {
  const auto& info = registry().find(PluginKind::Layout, "dfm").info;
  return registry().make_layout("dfm", config::validate(YAML::Load(yaml), info.params, "<test>", "dfm"));
}

Parent parent(double R = 2.5e-3) {
  Parent p;
  p.id = 7;
  p.pos = Vec3(1, 2, 3);
  p.vel = Vec3(0.3, -1.2, 0.7);
  p.omega = Vec3(40, -15, 25);
  p.radius = R;
  p.density = 2650;
  return p;
}

std::vector<Daughter> split(Layout& l, const Parent& p, std::uint64_t stream) {
  std::vector<Daughter> out;
  l.fragment(p, stream, out);
  return out;
}

TEST(Dfm, InfoAndDefaults) {
  const auto& info = registry().find(PluginKind::Layout, "dfm").info;
  EXPECT_EQ(info.name, "dfm");
  EXPECT_EQ(info.kind, PluginKind::Layout);
  EXPECT_EQ(info.version, "1.0");
  ASSERT_EQ(info.params.size(), 1u);
  EXPECT_EQ(info.params[0].name, "orientation");
  EXPECT_EQ(info.params[0].default_value.value_or(""), "random");
  EXPECT_THROW(make_dfm("{orientation: sideways}"), config::ConfigError);
}

TEST(Dfm, AsksForNoRelaxation) {
  const Relaxation r = make_dfm("{}")->relaxation();
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.velocity_limit, 0);
  EXPECT_EQ(r.dt_factor, 1.0);
}

void check_geometry(const std::vector<Daughter>& d, double R) {
  ASSERT_EQ(d.size(), 14u);
  int tangent = 0, parent_tangent = 0, big = 0, small = 0;
  double fraction = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const double r = d[i].radius;
    EXPECT_EQ(d[i].final_radius, r);
    EXPECT_LE(d[i].offset.norm() + r, R * (1 + 1e-12)) << "daughter " << i << " leaves the parent";
    if (std::abs(d[i].offset.norm() + r - R) < 1e-9 * R) ++parent_tangent;
    if (std::abs(r - (std::sqrt(2.0) - 1) * R) < 1e-12 * R) ++big;
    if (std::abs(r - 0.230093 * R) < 1e-6 * R) ++small;
    fraction += std::pow(r / R, 3);
    for (std::size_t j = i + 1; j < d.size(); ++j) {
      const double dist = (d[i].offset - d[j].offset).norm();
      const double sum = r + d[j].radius;
      EXPECT_GE(dist, sum - 1e-12 * R) << "daughters " << i << " and " << j << " overlap";
      if (std::abs(dist - sum) < 1e-9 * R) ++tangent;
    }
  }
  EXPECT_EQ(big, 6);
  EXPECT_EQ(small, 8);
  EXPECT_EQ(tangent, 36);  // 12 among the axis spheres + 3 axis spheres for each of the 8
  EXPECT_EQ(parent_tangent, 14);
  EXPECT_NEAR(fraction, 0.52386, 1e-5);
}

TEST(Dfm, FixedGeometry) {
  auto l = make_dfm("{orientation: fixed}");
  const double R = 2.5e-3;
  const auto d = split(*l, parent(R), 1);
  check_geometry(d, R);
  // Fixed orientation: the axis spheres lie on the axes at (2 - sqrt2) R.
  EXPECT_NEAR(d[0].offset.x(), (2 - std::sqrt(2.0)) * R, 1e-15);
  EXPECT_NEAR(d[0].offset.y(), 0, 1e-15);
  EXPECT_NEAR(d[13].offset.norm(), 0.769907 * R, 1e-6 * R);
  EXPECT_EQ(split(*l, parent(R), 99)[5].offset, d[5].offset);  // no dependence on the stream
}

TEST(Dfm, RandomGeometryAndInheritance) {
  auto l = make_dfm("{}");
  const Parent p = parent();
  for (std::uint64_t s : {0ull, 1ull, 12345ull, 0xffffffffffffffffull}) check_geometry(split(*l, p, s), p.radius);
  const auto d = split(*l, p, 42);
  for (const auto& x : d) {
    EXPECT_EQ(x.density, p.density);
    EXPECT_EQ(x.omega, p.omega);
  }
  // v + omega x offset, by hand for daughter 9.
  const Vec3 o = d[9].offset, w = p.omega;
  const Vec3 expected(p.vel.x() + w.y() * o.z() - w.z() * o.y(), p.vel.y() + w.z() * o.x() - w.x() * o.z(),
                      p.vel.z() + w.x() * o.y() - w.y() * o.x());
  EXPECT_NEAR((d[9].vel - expected).norm(), 0, 1e-14);
  EXPECT_GT((d[9].vel - p.vel).norm(), 1e-3);  // the spin term is really there
}

TEST(Dfm, RandomOrientationIsIsotropicAndDeterministic) {
  auto l = make_dfm("{orientation: random}");
  const Parent p = parent();
  Vec3 mean = Vec3::Zero(), mean_small = Vec3::Zero();
  Mat3 second = Mat3::Zero();
  const int n = 1000;
  for (int k = 0; k < n; ++k) {
    const auto d = split(*l, p, 1000003ull * k + 17);
    const Vec3 e = d[0].offset.normalized();  // one largest daughter
    mean += e / n;
    second += e * e.transpose() / n;
    mean_small += d[6].offset.normalized() / n;  // one small daughter
  }
  EXPECT_LT(mean.norm(), 0.1);
  EXPECT_LT(mean_small.norm(), 0.1);
  EXPECT_LT((second - Mat3::Identity() / 3).norm(), 0.1);

  const auto a = split(*l, p, 777), b = split(*l, p, 777), c = split(*l, p, 778);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(a[i].offset, b[i].offset);
  EXPECT_GT((a[0].offset - c[0].offset).norm(), 1e-6 * p.radius);
  auto l2 = make_dfm("{}");  // another instance: same answer
  EXPECT_EQ(split(*l2, p, 777)[3].offset, a[3].offset);
}

// The orientation stream is pinned: this is dfm's formula from before the
// Apollonian code moved to plugins/layouts/common, written out again, and the
// plugin must reproduce it bit for bit so earlier dfm runs stay reproducible.
TEST(Dfm, OrientationStreamIsPinned) {
  auto l = make_dfm("{}");
  const Parent p = parent();
  const auto unit = split(*make_dfm("{orientation: fixed}"), parent(1.0), 0);  // R = 1: the unit centres exactly
  for (std::uint64_t s : {0ull, 3ull, 777ull, 0x123456789abcdefull}) {
    CounterRng rng(s, 0x64666d2d6f7269ULL);  // "dfm-ori"
    const double u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
    const double tau = 2.0 * std::numbers::pi;
    const double s1 = std::sqrt(1.0 - u1), s2 = std::sqrt(u1);
    const Eigen::Quaterniond q(s2 * std::cos(tau * u3), s1 * std::sin(tau * u2), s1 * std::cos(tau * u2),
                               s2 * std::sin(tau * u3));
    const Mat3 rot = q.normalized().toRotationMatrix();
    const auto d = split(*l, p, s);
    for (int k = 0; k < 14; ++k) {
      EXPECT_EQ(d[k].offset, Vec3(p.radius * (rot * unit[k].offset))) << "stream " << s << " daughter " << k;
      EXPECT_EQ(d[k].radius, p.radius * unit[k].radius);
      EXPECT_EQ(d[k].vel, Vec3(p.vel + p.omega.cross(d[k].offset)));
    }
  }
}

}  // namespace
}  // namespace frmdem::test
