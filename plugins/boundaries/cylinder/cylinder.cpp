// The rigid inner surface of a cylinder of fixed radius (particles inside).
#include "../common/cylinder_wall.hpp"

namespace frmdem {
namespace {

PluginInfo info() {
  PluginInfo i;
  i.name = "cylinder";
  i.kind = PluginKind::Boundary;
  i.version = "1.0";
  i.summary = "rigid inner surface of a cylinder of fixed radius; particles stay inside";
  i.params = boundaries::cylinder_params();
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_BOUNDARY_PLUGIN(frmdem::boundaries::CylinderWall, frmdem::info)
