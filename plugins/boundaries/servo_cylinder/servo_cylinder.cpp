// A rigid cylinder whose radius is servo-controlled so that the radial stress
// the particles exert on it equals a target (the confining pressure sigma_3).
#include "../common/cylinder_wall.hpp"
#include "../common/servo.hpp"

#include <algorithm>

namespace frmdem {
namespace {

class ServoCylinder final : public boundaries::CylinderWall {
 public:
  using CylinderWall::CylinderWall;

  void control(const config::Params& c) override {
    mode_ = c.string("mode");
    target_ = c.quantity("stress");
    gain_ = c.quantity("gain");
    factor_ = c.quantity("servo_factor");
    integral_ = c.quantity("servo_integral");
    servo_.reset();
    max_speed_ = c.quantity("max_velocity");
    if (mode_ == "servo" && target_ <= 0) c.fail("stress", "a servo-controlled cylinder needs a positive target stress");
  }

  void advance(const StepInfo& s) override {
    // Expand while the particles push harder than the target, contract while softer.
    radial_speed_ = mode_ == "servo" ? servo_.speed(radial_stress() - target_, gain_, factor_, integral_,
                                                               2 * std::numbers::pi * radius_ * height(), stiffness_,
                                                               s.dt, max_speed_)
                                     : 0.0;
    radius_ += s.dt * radial_speed_;
  }

  void reactions(const WallContacts& c, const Particles& p) override {
    CylinderWall::reactions(c, p);
    stiffness_ = boundaries::contact_stiffness(c);
  }

  std::string mode() const override { return mode_; }

  BoundaryState state() const override {
    BoundaryState s = CylinderWall::state();
    s.target_stress = mode_ == "servo" ? target_ : 0.0;
    s.velocity = Vec3::Zero();
    s.geometry.emplace_back("radial_velocity", radial_speed_);
    return s;
  }

  YAML::Node save() const override {
    YAML::Node n;
    n["radius"] = radius_;
    n["radial_velocity"] = radial_speed_;
    return n;
  }
  void load(const YAML::Node& n) override {
    radius_ = n["radius"].as<double>();
    radial_speed_ = n["radial_velocity"].as<double>();
  }

 private:
  std::string mode_ = "fixed";
  boundaries::Servo servo_;
  double target_ = 0, gain_ = 0, factor_ = 0.1, integral_ = 0, max_speed_ = 0, stiffness_ = 0;
};

PluginInfo info() {
  using namespace config;
  PluginInfo i;
  i.name = "servo_cylinder";
  i.kind = PluginKind::Boundary;
  i.version = "1.0";
  i.summary = "rigid cylinder whose radius is servo-controlled to hold a radial stress (sigma_3)";
  i.params = boundaries::cylinder_params();
  i.controls = {
      choice("mode", {"fixed", "servo"}, "fixed", "radius held (fixed) or servo-controlled to `stress`"),
      quantity("stress", "Pa", "0", "target radial stress, mode servo"),
      quantity("gain", "m/(s*Pa)", "0", "servo gain: radial speed per unit stress error (0: automatic)"),
      quantity("servo_factor", "", "0.1", "automatic servo: fraction of the needed correction made per step"),
      quantity("servo_integral", "", "0.002", "integral action: fraction of the proportional speed accumulated per step"),
      quantity("max_velocity", "m/s", "0.05", "servo speed limit"),
  };
  i.controls[2].min = 0;
  i.controls[3].min = 0;
  i.controls[3].max = 1;
  return i;
}

Boundary* make(const config::Params& p) { return new ServoCylinder(p); }

const PluginEntry* entry() {
  static const PluginEntry e{kPluginApiVersion, &info, &make, nullptr, nullptr};
  return &e;
}

}  // namespace
}  // namespace frmdem

FRMDEM_PLUGIN(frmdem::entry)
