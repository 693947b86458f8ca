// A layout for the loader tests (and for the wrong-kind message): splits a
// parent into two equal daughters along x that keep its volume.
#include <frmdem/plugin/plugin.hpp>

#include <cmath>

namespace {

using namespace frmdem;

class TestHalves final : public Layout {
 public:
  void fragment(const Parent& parent, std::uint64_t, std::vector<Daughter>& out) override {
    const double r = parent.radius * std::cbrt(0.5);  // two spheres of half the volume
    for (const double side : {-1.0, 1.0}) {
      Daughter d;
      d.offset = Vec3(side * (parent.radius - r), 0, 0);
      d.radius = d.final_radius = r;
      d.density = parent.density;
      d.vel = parent.vel;
      d.omega = parent.omega;
      out.push_back(d);
    }
  }
};

PluginInfo test_halves_info() {
  PluginInfo info;
  info.name = "test_halves";
  info.kind = PluginKind::Layout;
  info.version = "0.1.0";
  info.summary = "two equal daughters along x (loader test)";
  return info;
}

Layout* make_test_halves(const config::Params&) { return new TestHalves(); }

const PluginEntry* test_halves_entry() {
  static const PluginEntry entry{kPluginApiVersion, &test_halves_info, nullptr, nullptr, &make_test_halves};
  return &entry;
}

}  // namespace

FRMDEM_PLUGIN(test_halves_entry)
