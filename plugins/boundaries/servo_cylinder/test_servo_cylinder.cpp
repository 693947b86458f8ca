// The servo_cylinder boundary: the servo it shares with platen
// (common/servo.hpp) following a target faster than max_velocity through its
// integral limit, and detect_some against detect while the radius moves.
#include "frmdem_test/detect_some.hpp"
#include "frmdem_test/support.hpp"

#include "../common/servo.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

using namespace frmdem;
using namespace frmdem::test;

// A boundary that must keep moving at 0.2 m/s to hold its stress (the
// target recedes at that speed; stress error = K x lag), with
// max_velocity 0.05 m/s. Alone, the limit caps the speed and the lag grows
// without bound; with integral_max_velocity the integral term carries the
// boundary at the target's speed, while the proportional part never
// exceeds max_velocity (so a jump in the error, as after a breakage event
// at the wall, moves it no faster than before).
TEST(Servo, TheIntegralLimitLetsABoundaryFollowFasterThanMaxVelocity) {
  // gain x K = 1e6 /s: the proportional part alone would close the lag in 1 us
  const double dt = 1e-7, need = 0.2, K = 1e10;
  auto follow = [&](const std::string& yaml, double& lag, double& worst_p) {
    boundaries::Servo servo;
    servo.configure(test::controls("servo_cylinder", yaml), true, "wall");
    double x = 0, v = 0;
    worst_p = 0;
    for (int s = 0; s < 200000; ++s) {  // 0.02 s: the target moves 4 mm
      const double error = K * (need * s * dt - x);
      v = servo.speed(error, 1.0, 0.0, dt);
      worst_p = std::max(worst_p, std::abs(v - servo.memory()));
      x += v * dt;
    }
    lag = need * 200000 * dt - x;
    return v;
  };
  double lag = 0, worst_p = 0;
  const double capped = follow("{mode: servo, stress: 1 MPa, gain: 1e-4, max_velocity: 0.05}", lag, worst_p);
  EXPECT_DOUBLE_EQ(capped, 0.05);
  EXPECT_NEAR(lag, (need - 0.05) * 0.02, 2e-4) << "the lag grows at the speed it lacks";
  const double freed =
      follow("{mode: servo, stress: 1 MPa, gain: 1e-4, max_velocity: 0.05, integral_max_velocity: 0.5}", lag, worst_p);
  EXPECT_NEAR(freed, need, 1e-3 * need);
  EXPECT_LT(std::abs(lag), 1e-5) << "steady lag: the integral term carries the speed";
  EXPECT_LE(worst_p, 0.05 * (1 + 1e-12)) << "the proportional part keeps max_velocity";
  // A jump of the error: the proportional part alone stays within its limit.
  boundaries::Servo servo;
  servo.configure(test::controls("servo_cylinder", "{mode: servo, stress: 1 MPa, gain: 1e-4, max_velocity: 0.05, "
                                                   "integral_max_velocity: 0.5}"),
                  true, "wall");
  const double jump = servo.speed(1e12, 1.0, 0.0, dt);
  EXPECT_NEAR(jump, 0.05 + 0.002 * 0.05, 1e-15) << "p clamped, plus one step of the integral";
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
