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

  SavedState save() const override {
    SavedState s = CylinderWall::save();
    s.set("mode", mode_);
    s.set("stiffness", stiffness_);
    s.set("servo_memory", servo_.memory());
    return s;
  }
  void load(const SavedState& s) override {
    CylinderWall::load(s);
    mode_ = s.text("mode");
    stiffness_ = s.number("stiffness");
    servo_.set_memory(s.number("servo_memory"));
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
