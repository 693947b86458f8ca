// The servo both servo-controlled boundaries share.
#pragma once
#include <frmdem/plugin/boundary.hpp>

#include <algorithm>
#include <limits>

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
// no steady lag: each step the integral takes `integral` of the proportional speed.
class Servo {
 public:
  double speed(double error, double gain, double factor, double integral, double area, double stiffness, double dt,
               double max_speed) {
    const double p = servo_speed(error, gain, factor, area, stiffness, dt, max_speed);
    if (stiffness > 0 || gain > 0) memory_ = std::clamp(memory_ + integral * p, -max_speed, max_speed);
    return std::clamp(p + memory_, -max_speed, max_speed);
  }
  void reset() { memory_ = 0; }
  double memory() const { return memory_; }
  void set_memory(double m) { memory_ = m; }

 private:
  double memory_ = 0;
};

}  // namespace frmdem::boundaries
