// The expansion layout: the DFM packing inserted, then grown to the parent's
// volume by a local relaxation whose settings it passes through. What every
// layout must do is checked in tests/kinds/test_layouts.cpp.
#include "frmdem_test/layouts.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace frmdem::test {
namespace {

TEST(Expansion, InsertsTheDfmPackingInEveryOrientation) { expect_inserts_the_dfm_packing("expansion"); }

TEST(Expansion, InsertsDfmGrowsToParentVolume) {
  const Parent p = parent();
  const double R = p.radius;
  const auto ref = split(*make_layout("dfm", "{}"), p, 5);
  const auto d = split(*make_layout("expansion", "{}"), p, 5);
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
  const auto o = split(*make_layout("overlap", "{}"), p, 5);
  for (int i = 0; i < 14; ++i) EXPECT_EQ(d[i].final_radius, o[i].radius);
  EXPECT_EQ(pairs(d, R, true).overlapping, 36);
}

TEST(Expansion, RelaxationDefaults) {
  const auto& info = registry().find(PluginKind::Layout, "expansion").info;
  EXPECT_EQ(info.version, "1.0");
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

  const Relaxation r = make_layout("expansion", "{}")->relaxation();
  EXPECT_EQ(r.iterations, 1000);
  EXPECT_DOUBLE_EQ(r.velocity_limit, 1.0);
  EXPECT_DOUBLE_EQ(r.dt_factor, 0.2);
}

TEST(Expansion, RelaxationPassedThrough) {
  const Relaxation r = make_layout("expansion", "{iterations: 250, velocity_limit: 12 mm/s, dt_factor: 0.5}")->relaxation();
  EXPECT_EQ(r.iterations, 250);
  EXPECT_DOUBLE_EQ(r.velocity_limit, 0.012);
  EXPECT_DOUBLE_EQ(r.dt_factor, 0.5);
  const Relaxation edge = make_layout("expansion", "{iterations: 1, velocity_limit: 3, dt_factor: 1}")->relaxation();
  EXPECT_EQ(edge.iterations, 1);
  EXPECT_EQ(make_layout("expansion", "{iterations: 1e6}")->relaxation().iterations, 1000000);
  EXPECT_DOUBLE_EQ(edge.velocity_limit, 3.0);
  EXPECT_DOUBLE_EQ(edge.dt_factor, 1.0);
  // The parameters do not change the daughters.
  const auto a = split(*make_layout("expansion", "{iterations: 7}"), parent(), 8);
  const auto b = split(*make_layout("expansion", "{}"), parent(), 8);
  for (int i = 0; i < 14; ++i) {
    EXPECT_EQ(a[i].offset, b[i].offset);
    EXPECT_EQ(a[i].final_radius, b[i].final_radius);
  }
}

TEST(Expansion, RelaxationOutOfRangeRefused) {
  for (const char* yaml : {"{iterations: 0}", "{iterations: -5}", "{iterations: 2.5}", "{iterations: 1000001}",
                           "{velocity_limit: 0}", "{velocity_limit: -0.1}", "{velocity_limit: 5 MPa}",
                           "{dt_factor: 0}", "{dt_factor: -0.2}", "{dt_factor: 1.5}"})
    EXPECT_THROW(make_layout("expansion", yaml), config::ConfigError) << yaml;
}

}  // namespace
}  // namespace frmdem::test
