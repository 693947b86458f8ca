// A bench for the fragment layouts that insert the 14-ball Apollonian
// packing (plugins/layouts/common/apollonian.hpp): a parent, its daughters,
// and their geometry checked by brute force, not from the code's own
// constants. Shared by tests/kinds/test_layouts.cpp and the layouts' own tests.
#pragma once
#include "frmdem_test/support.hpp"

#include <frmdem/plugin/layout.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace frmdem::test {

// Written out by hand (DESIGN.md), not taken from the plugins.
inline const double kPhi = 0.52386;              // solid fraction of the fill, 5 digits
inline const double kScale = 1.24049;            // (1/phi)^(1/3), 5 digits
inline const double kAxis = std::sqrt(2.0) - 1;  // axis-sphere radius / R
inline const double kAxisDist = 2 - std::sqrt(2.0);

inline std::shared_ptr<Layout> make_layout(const std::string& name, const std::string& yaml) {
  const auto& info = registry().find(PluginKind::Layout, name).info;
  return registry().make_layout(name, config::validate(YAML::Load(yaml), info.params, "<test>", name));
}

inline Parent parent(double R = 2.5e-3) {
  Parent p;
  p.id = 11;
  p.pos = Vec3(-1, 0.5, 2);
  p.vel = Vec3(-0.4, 0.9, 1.3);
  p.omega = Vec3(-30, 55, 12);
  p.radius = R;
  p.density = 2790;
  return p;
}

inline std::vector<Daughter> split(Layout& l, const Parent& p, std::uint64_t stream) {
  std::vector<Daughter> out;
  l.fragment(p, stream, out);
  return out;
}

inline double cube(double x) { return x * x * x; }

// Brute-force pair statistics of one set of radii (initial or final).
struct Pairs {
  int tangent = 0;      // |c_a - c_b| = r_a + r_b within 1e-9 R
  int overlapping = 0;  // |c_a - c_b| < r_a + r_b - 1e-9 R
  double max_overlap = 0;
  double max_reach = 0;  // max |offset| + r
  double fraction = 0;   // sum r^3 / R^3
};

inline Pairs pairs(const std::vector<Daughter>& d, double R, bool final) {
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
inline void expect_dfm_geometry(const std::vector<Daughter>& d, double R) {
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

// What dfm, mass_scaled and expansion share: they insert the DFM packing
// itself (dfm's radii at dfm's centres), fixed or in any orientation.
inline void expect_inserts_the_dfm_packing(const std::string& name) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make_layout("dfm", "{orientation: fixed}"), p, 3);
  const auto d = split(*make_layout(name, "{orientation: fixed}"), p, 3);
  expect_dfm_geometry(d, R);
  ASSERT_EQ(d.size(), ref.size());
  for (std::size_t i = 0; i < d.size(); ++i) EXPECT_EQ(d[i].radius, ref[i].radius) << "daughter " << i;
  auto l = make_layout(name, "{}");
  for (std::uint64_t s : {0ull, 1ull, 12345ull, 0xffffffffffffffffull}) {
    SCOPED_TRACE(s);
    expect_dfm_geometry(split(*l, p, s), R);
  }
}

}  // namespace frmdem::test
