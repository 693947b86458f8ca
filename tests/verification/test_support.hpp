// Shared set-up for the verification tests: real plugins from the build tree.
#pragma once
#include <frmdem/config.hpp>
#include <frmdem/registry.hpp>
#include <frmdem/simulation.hpp>

#include <fmt/format.h>

#include <memory>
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

inline config::Params controls(const std::string& type, const std::string& yaml) {
  const auto& info = registry().find(PluginKind::Boundary, type).info;
  return config::validate(YAML::Load(yaml), info.controls, "<test>", type + " controls");
}

}  // namespace frmdem::test
