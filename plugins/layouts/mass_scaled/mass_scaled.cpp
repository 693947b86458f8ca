// Mass-scaled direct filling: dfm's geometry and radii (no overlaps, 52.386 %
// of the parent volume), with the daughter density raised to
// parent density / phi (phi = 0.52386, computed in common/apollonian.hpp) so
// the mass is conserved while the volume is not. Grains become denser with
// every generation; use it to separate the effect of lost mass from that of
// lost volume. No relaxation.
#include "../common/apollonian.hpp"

#include <frmdem/plugin/plugin.hpp>

namespace frmdem {
namespace {

class MassScaled final : public layouts::ApollonianLayout {
 public:
  explicit MassScaled(const config::Params& p)
      : ApollonianLayout(p, {1.0, 1.0, 1.0 / layouts::apollonian().solid_fraction}) {}
};

PluginInfo info() {
  PluginInfo i;
  i.name = "mass_scaled";
  i.kind = PluginKind::Layout;
  i.version = "1.0";
  i.summary = "dfm geometry with density / 0.52386: mass conserved, 47.6 % of the volume lost";
  i.params = {layouts::orientation_param()};
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_LAYOUT_PLUGIN(frmdem::MassScaled, frmdem::info)
