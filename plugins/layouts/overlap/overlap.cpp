// The overlap method (Li et al.): the Apollonian centres of dfm, with every
// radius scaled at once by (1/phi)^(1/3) = 1.24049, phi = 0.52386 the solid
// fraction of the fill (computed in common/apollonian.hpp). The daughters keep
// the parent density, so volume and mass are conserved from the first step,
// at the price of overlaps: tangent daughters a, b now overlap by
// (r_a + r_b)(1.24049 - 1), up to 0.199 R for two axis spheres, and the
// daughters stick out of the parent by up to 0.100 R. That stored elastic
// energy is released into the specimen; the kernel measures it per event.
// No relaxation: radius == final_radius.
#include "../common/apollonian.hpp"

#include <frmdem/plugin/plugin.hpp>

namespace frmdem {
namespace {

layouts::Scaling scaling() {
  const double s = layouts::apollonian().volume_scale;
  return {s, s, 1.0};
}

class Overlap final : public layouts::ApollonianLayout {
 public:
  explicit Overlap(const config::Params& p) : ApollonianLayout(p, scaling()) {}
};

PluginInfo info() {
  PluginInfo i;
  i.name = "overlap";
  i.kind = PluginKind::Layout;
  i.version = "1.0";
  i.summary = "Apollonian centres, radii x 1.24049 at once: volume and mass conserved, daughters overlap";
  i.params = {layouts::orientation_param()};
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_LAYOUT_PLUGIN(frmdem::Overlap, frmdem::info)
