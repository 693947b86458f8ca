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
    servo_.configure(c, mode_ == "servo", "cylinder");
  }

  void advance(const StepInfo& s) override {
    // Expand while the particles push harder than the target, contract while softer.
    radial_speed_ = mode_ == "servo" ? servo_.speed(radial_stress() - servo_.target(),
                                                    2 * std::numbers::pi * radius_ * height(), stiffness_, s.dt)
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
    s.target_stress = mode_ == "servo" ? servo_.target() : 0.0;
    s.velocity = Vec3::Zero();
    s.geometry.emplace_back("radial_velocity", radial_speed_);
    return s;
  }

  YAML::Node save() const override {
    YAML::Node n = CylinderWall::save();
    n["mode"] = mode_;
    n["stiffness"] = stiffness_;
    n["servo_memory"] = servo_.memory();
    return n;
  }
  void load(const YAML::Node& n) override {
    CylinderWall::load(n);
    mode_ = n["mode"].as<std::string>();
    stiffness_ = n["stiffness"].as<double>();
    servo_.set_memory(n["servo_memory"].as<double>());
  }

 private:
  std::string mode_ = "fixed";
  boundaries::Servo servo_;
  double stiffness_ = 0;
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
  };
  for (auto& c : boundaries::Servo::controls("radial")) i.controls.push_back(c);
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_BOUNDARY_PLUGIN(frmdem::ServoCylinder, frmdem::info)
