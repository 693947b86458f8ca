// What every fragment layout shares: the 14-ball Apollonian fill of a parent
// (DESIGN.md, "Breakage pipeline"), its solid fraction, the per-event
// orientation and the rigid-body motion the daughters inherit. The layouts
// differ only in how they scale radii and density from this one packing.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/plugin/layout.hpp>
#include <frmdem/kernel/random.hpp>
#include <frmdem/kernel/types.hpp>

#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace frmdem::layouts {

inline constexpr int kApollonianCount = 14;

// Unit parent (R = 1), exact: 6 spheres of radius (sqrt2 - 1) on the axes and
// 8 of radius r8 on the cube diagonals, all tangent to the parent surface.
struct ApollonianUnit {
  std::array<Vec3, kApollonianCount> pos;   // centres
  std::array<double, kApollonianCount> rad;  // radii
  double solid_fraction = 0;  // daughters' volume / parent volume, sum of rad^3 (0.52386)
  double volume_scale = 0;    // (1/solid_fraction)^(1/3) = 1.24049: radius factor restoring the volume

  ApollonianUnit() {
    const double s2 = std::sqrt(2.0), s6 = std::sqrt(6.0);
    const double a = s2 - 1.0;   // axis spheres: radius
    const double d6 = 2.0 - s2;  //               centre distance (d6 + a = 1)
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
    for (const double r : rad) solid_fraction += r * r * r;
    volume_scale = std::cbrt(1.0 / solid_fraction);
  }
};

inline const ApollonianUnit& apollonian() {
  static const ApollonianUnit g;
  return g;
}

// ---- Orientation ---------------------------------------------------------

inline config::ParamSpec orientation_param() {
  return config::choice("orientation", {"random", "fixed"}, "random",
                        "uniformly random rotation per event, or none (tests and figures)");
}

inline bool random_orientation(const config::Params& p) { return p.string("orientation") == "random"; }

// Rotation of the packing for one event: Shoemake's uniform random unit
// quaternion from three uniforms of CounterRng(stream, "dfm-ori"). Every layout
// uses this same key (dfm's original one, so its results are unchanged), so
// under one seed all layouts orient a parent's packing identically and runs
// that swap the layout differ by the method only.
inline Mat3 orientation(bool random, std::uint64_t stream) {
  if (!random) return Mat3::Identity();
  CounterRng rng(stream, 0x64666d2d6f7269ULL);  // "dfm-ori"
  const double u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
  const double tau = 2.0 * std::numbers::pi;
  const double s1 = std::sqrt(1.0 - u1), s2 = std::sqrt(u1);
  const Eigen::Quaterniond q(s2 * std::cos(tau * u3), s1 * std::sin(tau * u2), s1 * std::cos(tau * u2),
                             s2 * std::sin(tau * u3));
  return q.normalized().toRotationMatrix();
}

// ---- Daughters -----------------------------------------------------------

// The daughter moves with the parent as a rigid body: v = v_p + omega_p x offset,
// spin = omega_p, so a spinning parent's momentum and angular velocity carry over.
inline void inherit_rigid_motion(const Parent& parent, Daughter& d) {
  d.vel = parent.vel + parent.omega.cross(d.offset);
  d.omega = parent.omega;
}

// Per-layout scaling of the unit packing (all relative to the parent).
struct Scaling {
  double radius = 1.0;        // insertion radius / Apollonian radius
  double final_radius = 1.0;  // radius after relaxation / Apollonian radius
  double density = 1.0;       // daughter density / parent density
};

// Appends the 14 daughters of `parent`, rotated by `rot`; centres are always the
// Apollonian ones, only radii and density are scaled.
inline void apollonian_daughters(const Parent& parent, const Mat3& rot, const Scaling& s,
                                 std::vector<Daughter>& out) {
  const auto& g = apollonian();
  const double R = parent.radius;
  out.reserve(out.size() + kApollonianCount);
  for (int k = 0; k < kApollonianCount; ++k) {
    Daughter d;
    d.offset = R * (rot * g.pos[k]);
    const double r = R * g.rad[k];  // multiplying by a factor of 1 below is exact: dfm stays bit-identical
    d.radius = r * s.radius;
    d.final_radius = r * s.final_radius;
    d.density = parent.density * s.density;
    inherit_rigid_motion(parent, d);
    out.push_back(d);
  }
}

// The common body of the shipped layouts: orientation from the `orientation`
// parameter, geometry from the Apollonian fill, scaling fixed per layout.
class ApollonianLayout : public Layout {
 public:
  ApollonianLayout(const config::Params& p, const Scaling& s) : random_(random_orientation(p)), scaling_(s) {}

  void fragment(const Parent& parent, std::uint64_t stream, std::vector<Daughter>& out) override {
    apollonian_daughters(parent, orientation(random_, stream), scaling_, out);
  }

 private:
  bool random_;
  Scaling scaling_;
};

}  // namespace frmdem::layouts
