// Shared set-up for the tests (tests/ and each plugin folder's test_<name>.cpp):
// the real plugins from the build tree's plugin folder.
#pragma once
#include <frmdem/config/yaml.hpp>
#include <frmdem/run/registry.hpp>
#include <frmdem/kernel/simulation.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>
#include <string>

namespace frmdem::test {

inline PluginRegistry& registry() {
  static PluginRegistry* reg = [] {
    auto* r = new PluginRegistry;  // lives to the end: objects may still use its libraries
    r->scan({FRMDEM_PLUGIN_DIR});
    return r;
  }();
  return *reg;
}

inline std::shared_ptr<Boundary> make_boundary(const std::string& type, const std::string& yaml) {
  auto& reg = registry();
  const auto& info = reg.find(PluginKind::Boundary, type).info;
  return reg.make_boundary(type, config::validate(YAML::Load(yaml), info.params, "<test>", type));
}

// A sphere of Table 2's density at rest (or moving at v).
inline ParticleInit sphere(const Vec3& x, double r, const Vec3& v = Vec3::Zero()) {
  ParticleInit p;
  p.pos = x;
  p.vel = v;
  p.radius = r;
  p.density = 2790;
  return p;
}

// An FCC lattice of spheres (nominal radius rn, radius from radius_of()) in
// the cylinder rho <= 4.4 mm, 0 <= z <= 10.1 mm, for membrane tests; returns
// the largest rho + r and z + r reached.
template <class RadiusOf>
std::pair<double, double> fcc_membrane_fill(Simulation& sim, double rn, RadiusOf&& radius_of) {
  const double a = 2 * std::sqrt(2.0) * rn;
  const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
  double rho_max = 0, z_max = 0;
  for (int ix = -4; ix <= 4; ++ix)
    for (int iy = -4; iy <= 4; ++iy)
      for (int iz = 0; iz <= 6; ++iz)
        for (const Vec3& b : basis) {
          const Vec3 x = a * (Vec3(ix, iy, iz) + b) + Vec3(0, 0, rn);
          if (std::hypot(x.x(), x.y()) > 0.0044 || x.z() > 0.0101) continue;
          const double r = radius_of();
          sim.add_particle(sphere(x, r));
          rho_max = std::max(rho_max, std::hypot(x.x(), x.y()) + r);
          z_max = std::max(z_max, x.z() + r);
        }
  return {rho_max, z_max};
}

inline config::Params controls(const std::string& type, const std::string& yaml) {
  const auto& info = registry().find(PluginKind::Boundary, type).info;
  return config::validate(YAML::Load(yaml), info.controls, "<test>", type + " controls");
}

}  // namespace frmdem::test
