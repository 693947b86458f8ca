// The rigid inner surface of a cylinder (particles inside), shared by the
// `cylinder` (fixed radius) and `servo_cylinder` (radius servo-controlled) plugins.
#pragma once
#include <frmdem/plugin/plugin.hpp>

#include <cmath>
#include <numbers>
#include <span>
#include <string>
#include <vector>

namespace frmdem::boundaries {

using config::ConfigError;

class CylinderWall : public Boundary {
 public:
  explicit CylinderWall(const config::Params& p) {
    const auto c = p.quantities("center");
    const auto a = p.quantities("axis");
    center_ = Vec3(c[0], c[1], c[2]);
    axis_ = Vec3(a[0], a[1], a[2]);
    if (axis_.norm() == 0) p.fail("axis", "the axis of a cylinder must not be zero");
    axis_.normalize();
    radius_ = p.quantity("radius");
    if (radius_ <= 0) p.fail("radius", "the radius of a cylinder must be positive");
    friction_ = p.quantity("friction");
    height_ = p.quantity("height");
    const std::string hb = p.has("height_between") ? p.string("height_between") : "";
    if (!hb.empty()) {
      auto comma = hb.find(',');
      if (comma == std::string::npos)
        p.fail("height_between", "expected two boundary names separated by a comma, e.g. \"bottom, top\"");
      auto trim = [](std::string s) {
        s.erase(0, s.find_first_not_of(" \t"));
        s.erase(s.find_last_not_of(" \t") + 1);
        return s;
      };
      height_between_ = {trim(hb.substr(0, comma)), trim(hb.substr(comma + 1))};
      height_where_ = p.where("height_between");
    }
  }

  void init(const BoundaryContext& ctx, const Particles&) override {
    ctx_ = ctx;
    for (const auto& n : height_between_)
      if (!ctx.exists(n) || std::isnan(ctx.geometry_of(n, "z")))
        throw ConfigError(height_where_, "height_between: '" + n + "' is not a platen of this run");
  }

  void advance(const StepInfo&) override {}

  double radius() const { return radius_; }
  double radial_stress() const {
    const double a = 2 * std::numbers::pi * radius_ * height();
    return a > 0 ? radial_force_ / a : 0.0;
  }

  void detect(const Particles& p, WallContacts& out) override {
    const std::size_t n = p.size();
    for (std::size_t i = 0; i < n; ++i) contact(p, static_cast<Index>(i), out);
  }

  void detect_some(const Particles& p, std::span<const Index> which, WallContacts& out) const override {
    for (const Index i : which) contact(p, i, out);
  }

  bool detect_by_particle() const override { return true; }  // detect is contact() of each particle in order

  void reactions(const WallContacts& c, const Particles& p) override {
    double radial = 0;
    Vec3 f = Vec3::Zero();
    for (std::size_t k = 0; k < c.size(); ++k) {
      f -= c.force[k];
      radial += c.force[k].dot(c.normal[k]);  // = the outward push of the particle on the wall
    }
    force_ = f;
    radial_force_ = radial;
    contacts_ = c.size();
  }

  double height() const {
    if (height_between_.size() == 2 && ctx_.state_of) {
      auto point = [this](const std::string& n) {
        return Vec3(ctx_.geometry_of(n, "x"), ctx_.geometry_of(n, "y"), ctx_.geometry_of(n, "z"));
      };
      return std::abs((point(height_between_[1]) - point(height_between_[0])).dot(axis_));
    }
    return height_;
  }

  virtual std::string mode() const { return "fixed"; }

  BoundaryState state() const override {
    BoundaryState s;
    s.mode = mode();
    s.position = center_;
    s.force = force_;
    const double h = height();
    s.area = 2 * std::numbers::pi * radius_ * h;
    s.stress = radial_stress();
    s.contacts = contacts_;
    s.geometry = {{"radius", radius_}, {"height", h}, {"radial_force", radial_force_}};
    return s;
  }

  double geometry(const std::string& key) const override {
    if (key == "radius") return radius_;
    return Boundary::geometry(key);
  }

  double friction() const override { return friction_; }

  // Restart: the geometry and the reactions of the last force pass (what the next advance reads).
  SavedState save() const override {
    SavedState s;
    s.set("radius", radius_);
    s.set("radial_velocity", radial_speed_);
    s.set("force", force_);
    s.set("radial_force", radial_force_);
    s.set("contacts", std::uint64_t(contacts_));
    return s;
  }
  void load(const SavedState& s) override {
    radius_ = s.number("radius");
    radial_speed_ = s.number("radial_velocity");
    force_ = s.vec3("force");
    radial_force_ = s.number("radial_force");
    contacts_ = static_cast<std::size_t>(s.integer("contacts"));
  }

  void mesh(SurfaceMesh& out) const override {
    const double h = height() > 0 ? height() : 4 * radius_;
    const int seg = 48;
    const Vec3 u = axis_.unitOrthogonal(), v = axis_.cross(u);
    const Index base = static_cast<Index>(out.points.size());
    for (int k = 0; k < seg; ++k) {
      const double a = 2 * std::numbers::pi * k / seg;
      const Vec3 rim = center_ + radius_ * (std::cos(a) * u + std::sin(a) * v);
      out.points.push_back(rim);
      out.points.push_back(rim + h * axis_);
    }
    for (int k = 0; k < seg; ++k) {
      const Index a0 = base + 2 * k, a1 = a0 + 1, b0 = base + 2 * ((k + 1) % seg), b1 = b0 + 1;
      out.triangles.push_back({a0, b0, b1});
      out.triangles.push_back({a0, b1, a1});
    }
  }

 protected:
  // The one per-particle test of detect and detect_some (inlined in both loops).
  void contact(const Particles& p, Index i, WallContacts& out) const {
    const Vec3 rel = p.pos[i] - center_;
    const Vec3 radial = rel - rel.dot(axis_) * axis_;
    const double rho2 = radial.squaredNorm();
    const double reach = radius_ - p.radius[i];
    if (rho2 <= reach * reach) return;
    const double rho = std::sqrt(rho2);
    const double delta = rho + p.radius[i] - radius_;
    if (rho == 0) return;
    const Vec3 inward = -radial / rho;
    out.push(i, delta, inward, -radial_speed_ * inward);
  }

  BoundaryContext ctx_;
  double radial_speed_ = 0;  // m/s, positive outwards (servo)
  Vec3 center_, axis_;
  double radius_ = 0, friction_ = 0.2, height_ = 0, radial_force_ = 0;
  std::vector<std::string> height_between_;
  config::Location height_where_;
  Vec3 force_ = Vec3::Zero();
  std::size_t contacts_ = 0;
};

// The parameters both plugins declare.
inline std::vector<config::ParamSpec> cylinder_params() {
  using namespace config;
  std::vector<ParamSpec> v = {
      quantity("radius", "m", std::nullopt, "inner radius (the initial radius for servo_cylinder)"),
      vector3("center", "m", "[0, 0, 0]", "a point on the axis (the mesh starts here)"),
      vector3("axis", "", "[0, 0, 1]", "axis direction"),
      quantity("friction", "", "0.2", "particle-wall Coulomb friction coefficient"),
      quantity("height", "m", "0", "height the radial stress is taken over (0: from height_between)"),
      string("height_between", "", "two platen names, \"bottom, top\", whose distance is the height"),
  };
  v[0].min = 0;
  v[3].min = 0;
  return v;
}

}  // namespace frmdem::boundaries
