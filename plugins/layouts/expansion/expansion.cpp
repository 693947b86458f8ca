// The expansion method (the paper's Table 1 and Fig. 2): the daughters are
// inserted as dfm's 14 Apollonian spheres (no overlap, inside the parent,
// parent density) and then grown to final_radius = (1/phi)^(1/3) x their
// Apollonian radius (1.24049, phi = 0.52386 from common/apollonian.hpp), so
// that once grown their total volume, and with the parent density their mass,
// equal the parent's. Until then the daughters hold only 52.4 % of them.
//
// This plugin only returns the daughters and relaxation(); the kernel's
// breakage step (core/src/kernel/breakage.cpp) runs the growth after inserting the
// daughters of an event, while the rest of the specimen waits:
//   - `iterations` (I_e) local steps over the daughters and the first ring of
//     their neighbours; the particles beyond and the walls are held;
//   - local step = `dt_factor` x the Rayleigh step of the smallest daughter;
//   - velocities are relative to the motion before the event; in each step a
//     particle faster than `velocity_limit` has its velocity and spin zeroed
//     and neither moves nor grows (Table 1), the others translate and the
//     daughters grow by their remaining growth over the remaining steps;
//   - at the end every daughter has its final radius; the event records the
//     volume, mass and energy before and after.
// Defaults (1000 steps, 1 m/s) were chosen by measurement: 100 steps at
// 0.05 m/s let the daughters move 5e-7 m, no relaxation at all (see
// docs/validation.md, "Breakage").
#include "../common/apollonian.hpp"

#include <frmdem/plugin/plugin.hpp>

namespace frmdem {
namespace {

class Expansion final : public layouts::ApollonianLayout {
 public:
  explicit Expansion(const config::Params& p)
      : ApollonianLayout(p, {1.0, layouts::apollonian().volume_scale, 1.0}) {
    relax_.iterations = static_cast<int>(p.integer("iterations"));
    relax_.velocity_limit = p.quantity("velocity_limit");
    relax_.dt_factor = p.quantity("dt_factor");
    // The declared bounds are inclusive; zero would stall the growth or freeze every daughter.
    if (relax_.velocity_limit <= 0) p.fail("velocity_limit", "the velocity limit must be positive");
    if (relax_.dt_factor <= 0) p.fail("dt_factor", "the local step factor must be positive");
  }

  Relaxation relaxation() const override { return relax_; }

 private:
  Relaxation relax_;
};

PluginInfo info() {
  PluginInfo i;
  i.name = "expansion";
  i.kind = PluginKind::Layout;
  i.version = "1.0";
  i.summary = "Apollonian daughters grown by 1.24049 over I_e local steps (Table 1): volume and mass conserved";
  i.params = {
      layouts::orientation_param(),
      config::integer("iterations", "1000", "I_e: local steps over which the daughters grow to their final radius"),
      config::quantity("velocity_limit", "m/s", "1 m/s",
                       "a daughter faster than this has its velocity and spin zeroed during the growth (> 0)"),
      config::quantity("dt_factor", "", "0.2",
                       "local step as a fraction of the Rayleigh step of the smallest daughter, in (0, 1]"),
  };
  i.params[1].min = 1;
  i.params[1].max = 1e6;  // fits Relaxation::iterations; more local steps per event than that is a mistake
  i.params[2].min = 0;
  i.params[3].min = 0;
  i.params[3].max = 1;
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_LAYOUT_PLUGIN(frmdem::Expansion, frmdem::info)
