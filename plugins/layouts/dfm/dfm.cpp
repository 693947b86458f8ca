// The direct filling method (DFM): a parent sphere is replaced by 14 daughters
// of an Apollonian packing, 6 of radius (sqrt2 - 1) R on the axes and 8 of
// radius r8 on the cube diagonals, all tangent to the parent surface. The
// daughters keep the parent density, so the mass outside them (47.6 %) is lost.
// The packing is given a uniformly random rotation per event (or none).
#include <frmdem/plugin/plugin.hpp>
#include <frmdem/random.hpp>

#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <numbers>

namespace frmdem {
namespace {

// Unit-parent geometry (R = 1), exact.
struct DfmGeometry {
  std::array<Vec3, 14> pos;     // centres
  std::array<double, 14> rad;   // radii
  DfmGeometry() {
    const double s2 = std::sqrt(2.0), s6 = std::sqrt(6.0);
    const double a = s2 - 1.0;        // axis spheres: radius
    const double d6 = 2.0 - s2;       //               centre distance (d6 + a = 1)
    // Diagonal spheres at t (+-1,+-1,+-1), radius 1 - sqrt3 t, tangent to the
    // parent and to the three nearest axis spheres:
    // (t - d6)^2 + 2 t^2 = (1 + a - sqrt3 t)^2  =>  t = (2 sqrt2 - 2) / (sqrt6 + sqrt2 - 2).
    const double t = (2.0 * s2 - 2.0) / (s6 + s2 - 2.0);
    const double r8 = 1.0 - std::sqrt(3.0) * t;  // 0.230093...
    int k = 0;
    for (int axis = 0; axis < 3; ++axis)
      for (const double sg : {1.0, -1.0}) {
        Vec3 p = Vec3::Zero();
        p[axis] = sg * d6;
        pos[k] = p;
        rad[k++] = a;
      }
    for (const double x : {1.0, -1.0})
      for (const double y : {1.0, -1.0})
        for (const double z : {1.0, -1.0}) {
          pos[k] = t * Vec3(x, y, z);
          rad[k++] = r8;
        }
  }
};

const DfmGeometry& geometry() {
  static const DfmGeometry g;
  return g;
}

class Dfm final : public Layout {
 public:
  explicit Dfm(const config::Params& p) : random_(p.string("orientation") == "random") {}

  void fragment(const Parent& parent, std::uint64_t stream, std::vector<Daughter>& out) override {
    Mat3 rot = Mat3::Identity();
    if (random_) {
      // Shoemake's uniform random unit quaternion from three uniforms.
      CounterRng rng(stream, 0x64666d2d6f7269ULL);  // "dfm-ori"
      const double u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
      const double tau = 2.0 * std::numbers::pi;
      const double s1 = std::sqrt(1.0 - u1), s2 = std::sqrt(u1);
      const Eigen::Quaterniond q(s2 * std::cos(tau * u3), s1 * std::sin(tau * u2), s1 * std::cos(tau * u2),
                                 s2 * std::sin(tau * u3));
      rot = q.normalized().toRotationMatrix();
    }
    const auto& g = geometry();
    const double R = parent.radius;
    out.reserve(out.size() + 14);
    for (int k = 0; k < 14; ++k) {
      Daughter d;
      d.offset = R * (rot * g.pos[k]);
      d.radius = d.final_radius = R * g.rad[k];
      d.density = parent.density;
      d.vel = parent.vel + parent.omega.cross(d.offset);
      d.omega = parent.omega;
      out.push_back(d);
    }
  }

 private:
  bool random_;
};

PluginInfo info() {
  PluginInfo i;
  i.name = "dfm";
  i.kind = PluginKind::Layout;
  i.version = "1.0";
  i.summary = "direct filling method: 14 tangent Apollonian daughters (52.4 % of the parent volume)";
  i.params = {config::choice("orientation", {"random", "fixed"}, "random",
                             "uniformly random rotation per event, or none (tests and figures)")};
  return i;
}

Layout* make(const config::Params& p) { return new Dfm(p); }

const PluginEntry* entry() {
  static const PluginEntry e{kPluginApiVersion, &info, nullptr, nullptr, &make};
  return &e;
}

}  // namespace
}  // namespace frmdem

FRMDEM_PLUGIN(frmdem::entry)
