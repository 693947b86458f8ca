// A boundary plugin that loads fine but whose factory throws: make_boundary
// must report that as a PluginError naming the plugin.
#include <frmdem/plugin/plugin.hpp>

#include <stdexcept>

namespace {

using namespace frmdem;

PluginInfo throwing_factory_info() {
  PluginInfo info;
  info.name = "test_throwing_factory";
  info.kind = PluginKind::Boundary;
  info.version = "0.0.1";
  info.summary = "a boundary that cannot be built (loader test)";
  return info;
}

Boundary* make_throwing(const config::Params&) { throw std::invalid_argument("the wall refuses to be built"); }

const PluginEntry* throwing_factory_entry() {
  static const PluginEntry entry{kPluginApiVersion, &throwing_factory_info, &make_throwing, nullptr, nullptr};
  return &entry;
}

}  // namespace

FRMDEM_PLUGIN(throwing_factory_entry)
