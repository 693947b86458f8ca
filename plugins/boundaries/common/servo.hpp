// The servo both servo-controlled boundaries share.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/plugin/boundary.hpp>

#include <algorithm>
#include <limits>
#include <string>
#include <vector>

namespace frmdem::boundaries {

// Normal stiffness of a boundary's contacts: sum of dF/d(delta) = 3/2 F_n / delta (Hertz).
inline double contact_stiffness(const WallContacts& c) {
  double k = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const double fn = c.force[i].dot(c.normal[i]);
    if (fn > 0 && c.overlap[i] > 0) k += 1.5 * fn / c.overlap[i];
  }
  return k;
}

// Speed that moves a boundary to remove `error` (target minus measured stress,
// signed so that a positive speed raises the stress). With gain > 0 the speed
// is gain x error. With gain = 0 (auto) the boundary moves each step by the
// fraction `factor` of the displacement its contacts would need:
// factor x area x error / stiffness, as PFC's servo does; the specimen behind
// the contacts is softer than they are, so this under-corrects and stays stable.
inline double servo_speed(double error, double gain, double factor, double area, double stiffness, double dt,
                          double max_speed) {
  double v;
  if (gain > 0) {
    v = gain * error;
  } else if (stiffness > 0 && dt > 0) {
    v = factor * area * error / (stiffness * dt);
  } else {
    v = error > 0 ? max_speed : (error < 0 ? -max_speed : 0.0);  // no contact yet: approach at full speed
  }
  return std::clamp(v, -max_speed, max_speed);
}

// Proportional servo plus an integral term, so that a boundary that has to
// keep moving (the lateral wall of a dilating specimen) holds the target with
// no steady lag: each step the integral takes `integral` of the proportional
// speed. Reads and declares its own stage settings.
class Servo {
 public:
  // The stage settings every servo-controlled boundary takes (after its `mode`).
  static std::vector<config::ParamSpec> controls(const std::string& what) {
    using namespace config;
    std::vector<ParamSpec> v = {
        quantity("stress", "Pa", "0", "target " + what + " stress, mode servo"),
        quantity("gain", "m/(s*Pa)", "0", "servo gain: speed per unit stress error (0: automatic from the contact stiffness)"),
        quantity("servo_factor", "", "0.1", "automatic servo: fraction of the needed correction made per step"),
        quantity("servo_integral", "", "0.002", "integral action: fraction of the proportional speed accumulated per step"),
        quantity("max_velocity", "m/s", "0.05", "servo speed limit"),
        quantity("integral_max_velocity", "m/s", "0",
                 "limit of the integral term alone, > 0: the proportional speed keeps max_velocity and the two add "
                 "(0: both within max_velocity)"),
    };
    v[1].min = 0;
    v[2].min = 0;
    v[2].max = 1;
    v[3].min = 0;
    v[4].min = 0;
    v[5].min = 0;
    return v;
  }

  // Reads a stage's settings; `on` says whether the boundary is servo-controlled now.
  void configure(const config::Params& c, bool on, const std::string& who) {
    target_ = c.quantity("stress");
    gain_ = c.quantity("gain");
    factor_ = c.quantity("servo_factor");
    integral_ = c.quantity("servo_integral");
    max_speed_ = c.quantity("max_velocity");
    max_integral_ = c.quantity("integral_max_velocity");
    memory_ = 0;
    if (on && target_ <= 0) c.fail("stress", "a servo-controlled " + who + " needs a positive target stress");
  }

  double target() const { return target_; }
  // The integral term, for a restart (the rest comes from the stage settings).
  double memory() const { return memory_; }
  void set_memory(double m) { memory_ = m; }

  // Speed for a stress error (signed so that a positive speed raises the stress).
  // With a separate integral limit, a boundary that must keep moving faster
  // than max_velocity (a wall following a widening specimen) can, while the
  // proportional jumps after a breakage event stay within max_velocity.
  double speed(double error, double area, double stiffness, double dt) {
    const double p = servo_speed(error, gain_, factor_, area, stiffness, dt, max_speed_);
    const double m_max = max_integral_ > 0 ? max_integral_ : max_speed_;
    if (stiffness > 0 || gain_ > 0) memory_ = std::clamp(memory_ + integral_ * p, -m_max, m_max);
    return max_integral_ > 0 ? p + memory_ : std::clamp(p + memory_, -max_speed_, max_speed_);
  }

 private:
  double target_ = 0, gain_ = 0, factor_ = 0.1, integral_ = 0.002, max_speed_ = 0.05, max_integral_ = 0;
  double memory_ = 0;
};

}  // namespace frmdem::boundaries
