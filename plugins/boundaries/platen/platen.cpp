// A rigid plane (optionally a disc): fixed, moving at a prescribed velocity,
// or servo-controlled to a target normal stress.
#include "../common/servo.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <span>

namespace frmdem {
namespace {

using namespace config;

class Platen final : public Boundary {
 public:
  explicit Platen(const Params& p) {
    const auto pt = p.quantities("point");
    const auto nv = p.quantities("normal");
    point_ = Vec3(pt[0], pt[1], pt[2]);
    normal_ = Vec3(nv[0], nv[1], nv[2]);
    if (normal_.norm() == 0) p.fail("normal", "the normal of a platen must not be zero");
    normal_.normalize();
    friction_ = p.quantity("friction");
    disc_radius_ = p.quantity("radius");
    area_ = p.quantity("area");
    if (p.has("area_from")) {
      area_from_ = p.string("area_from");
      area_from_where_ = p.where("area_from");
    }
    if (area_ == 0 && disc_radius_ > 0) area_ = std::numbers::pi * disc_radius_ * disc_radius_;
    start_ = point_;
  }

  void init(const BoundaryContext& ctx, const Particles&) override {
    ctx_ = ctx;
    start_ = point_;
    if (!area_from_.empty()) {
      if (!ctx.exists(area_from_))
        throw ConfigError(area_from_where_, "area_from: no boundary named '" + area_from_ + "'");
      if (!(ctx.geometry_of(area_from_, "radius") > 0))
        throw ConfigError(area_from_where_, "area_from: boundary '" + area_from_ + "' has no radius (use a cylinder)");
    }
  }

  void control(const Params& c) override {
    mode_ = c.string("mode");
    speed_ = c.quantity("velocity");
    servo_.configure(c, mode_ == "servo", "platen");
  }

  void advance(const StepInfo& s) override {
    if (mode_ == "fixed") {
      velocity_n_ = 0;
    } else if (mode_ == "velocity") {
      velocity_n_ = speed_;
    } else {  // servo: move into the specimen while the stress is below the target
      velocity_n_ = servo_.speed(servo_.target() - stress(), loaded_area(), stiffness_, s.dt);
    }
    point_ += s.dt * velocity_n_ * normal_;
  }

  void detect(const Particles& p, WallContacts& out) override {
    const Vec3 vw = velocity_n_ * normal_;
    const std::size_t n = p.size();
    for (std::size_t i = 0; i < n; ++i) contact(p, static_cast<Index>(i), vw, out);
  }

  void detect_some(const Particles& p, std::span<const Index> which, WallContacts& out) const override {
    const Vec3 vw = velocity_n_ * normal_;
    for (const Index i : which) contact(p, i, vw, out);
  }

  bool detect_by_particle() const override { return true; }  // detect is contact() of each particle in order

  void reactions(const WallContacts& c, const Particles&) override {
    Vec3 f = Vec3::Zero();
    for (const auto& fk : c.force) f -= fk;
    force_ = f;
    contacts_ = c.size();
    stiffness_ = boundaries::contact_stiffness(c);
  }

  double loaded_area() const {
    if (!area_from_.empty() && ctx_.state_of) {
      const double r = ctx_.geometry_of(area_from_, "radius");
      return std::numbers::pi * r * r;
    }
    return area_;
  }
  double stress() const {
    const double a = loaded_area();
    return a > 0 ? -force_.dot(normal_) / a : 0.0;
  }

  BoundaryState state() const override {
    BoundaryState s;
    s.mode = mode_;
    s.position = point_;
    s.velocity = velocity_n_ * normal_;
    s.force = force_;
    s.area = loaded_area();
    s.stress = stress();
    s.target_stress = mode_ == "servo" ? servo_.target() : 0.0;
    s.contacts = contacts_;
    s.geometry = {{"offset", (point_ - start_).dot(normal_)}, {"x", point_.x()}, {"y", point_.y()}, {"z", point_.z()}};
    return s;
  }

  double geometry(const std::string& key) const override {
    if (key == "x") return point_.x();
    if (key == "y") return point_.y();
    if (key == "z") return point_.z();
    if (key == "offset") return (point_ - start_).dot(normal_);
    if (key == "radius" && disc_radius_ > 0) return disc_radius_;
    return Boundary::geometry(key);
  }

  double friction() const override { return friction_; }

  void mesh(SurfaceMesh& out) const override {
    // A square (or the disc's bounding square) in the plane, for display.
    const double half = disc_radius_ > 0 ? disc_radius_ : std::max(0.01, std::sqrt(std::max(loaded_area(), 1e-4)));
    Vec3 u = normal_.unitOrthogonal(), v = normal_.cross(u);
    const Index base = static_cast<Index>(out.points.size());
    for (auto [a, b] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}})
      out.points.push_back(point_ + half * (a * u + b * v));
    out.triangles.push_back({base, base + 1, base + 2});
    out.triangles.push_back({base, base + 2, base + 3});
  }

  // Restart: position, motion and the reactions of the last force pass (what the next advance reads).
  SavedState save() const override {
    SavedState s;
    s.set("point", point_);
    s.set("start", start_);
    s.set("velocity", velocity_n_);
    s.set("mode", mode_);
    s.set("speed", speed_);
    s.set("force", force_);
    s.set("contacts", std::uint64_t(contacts_));
    s.set("stiffness", stiffness_);
    s.set("servo_memory", servo_.memory());
    return s;
  }
  void load(const SavedState& s) override {
    point_ = s.vec3("point");
    start_ = s.vec3("start");
    velocity_n_ = s.number("velocity");
    mode_ = s.text("mode");
    speed_ = s.number("speed");
    force_ = s.vec3("force");
    contacts_ = static_cast<std::size_t>(s.integer("contacts"));
    stiffness_ = s.number("stiffness");
    servo_.set_memory(s.number("servo_memory"));
  }

 private:
  // The one per-particle test of detect and detect_some (inlined in both loops).
  void contact(const Particles& p, Index i, const Vec3& vw, WallContacts& out) const {
    const Vec3 rel = p.pos[i] - point_;
    const double s = rel.dot(normal_);
    const double delta = p.radius[i] - s;
    // A plane is a half-space: whatever is pressed past it stays in contact
    // (a fragment past its centre is then removed as engulfed; an original
    // trips the overlap guard). Releasing it behind the plane lost a 0.1 mm
    // fragment from two paper-scale expansion runs. A disc is a thin plate:
    // more than a radius behind it is its other side.
    if (delta <= 0 || (disc_radius_ > 0 && s < -p.radius[i])) return;
    if (disc_radius_ > 0 && (rel - s * normal_).squaredNorm() > disc_radius_ * disc_radius_) return;
    out.push(i, delta, normal_, vw);
  }

  BoundaryContext ctx_;
  Vec3 point_, start_, normal_;
  double friction_ = 0.2, disc_radius_ = 0, area_ = 0;
  std::string area_from_;
  config::Location area_from_where_;
  std::string mode_ = "fixed";
  boundaries::Servo servo_;
  double speed_ = 0, stiffness_ = 0;
  double velocity_n_ = 0;
  Vec3 force_ = Vec3::Zero();
  std::size_t contacts_ = 0;
};

PluginInfo info() {
  PluginInfo i;
  i.name = "platen";
  i.kind = PluginKind::Boundary;
  i.version = "1.0";
  i.summary = "rigid plane or disc: fixed, prescribed velocity, or servo-controlled to a target normal stress";
  i.params = {
      vector3("point", "m", "[0, 0, 0]", "a point of the plane"),
      vector3("normal", "", "[0, 0, 1]", "normal pointing towards the particles"),
      quantity("friction", "", "0.2", "particle-wall Coulomb friction coefficient"),
      quantity("radius", "m", "0", "radius of the disc about `point` (0: unbounded plane)"),
      quantity("area", "m^2", "0", "area the stress is taken over (0: pi radius^2, or from area_from)"),
      string("area_from", "", "name of a cylinder boundary whose radius gives the loaded area"),
  };
  i.params[2].min = 0;
  i.params[3].min = 0;
  i.params[4].min = 0;
  i.controls = {
      choice("mode", {"fixed", "velocity", "servo"}, "fixed", "how the platen moves in this stage"),
      quantity("velocity", "m/s", "0", "speed along the normal (positive: towards the particles), mode velocity"),
  };
  for (auto& c : boundaries::Servo::controls("normal")) i.controls.push_back(c);
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_BOUNDARY_PLUGIN(frmdem::Platen, frmdem::info)
