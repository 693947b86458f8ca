// The direct filling method (DFM): a parent sphere is replaced by the 14
// daughters of the Apollonian fill (common/apollonian.hpp), 6 of radius
// (sqrt2 - 1) R on the axes and 8 of radius 0.230093 R on the cube diagonals,
// all tangent to the parent surface and none overlapping. The daughters keep
// the parent density, so the volume and mass outside them (1 - 0.52386 =
// 47.6 %) are lost: this is the volume-losing method the paper compares
// against. No relaxation. The packing is given a uniformly random rotation
// per event (or none), and the daughters move with the parent as a rigid body.
#include "../common/apollonian.hpp"

#include <frmdem/plugin/plugin.hpp>

namespace frmdem {
namespace {

class Dfm final : public layouts::ApollonianLayout {
 public:
  explicit Dfm(const config::Params& p) : ApollonianLayout(p, layouts::Scaling{}) {}
};

PluginInfo info() {
  PluginInfo i;
  i.name = "dfm";
  i.kind = PluginKind::Layout;
  i.version = "1.0";
  i.summary = "direct filling method: 14 tangent Apollonian daughters (52.4 % of the parent volume)";
  i.params = {layouts::orientation_param()};
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_LAYOUT_PLUGIN(frmdem::Dfm, frmdem::info)
