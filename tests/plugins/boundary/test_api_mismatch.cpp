// A library from a future plugin API. Only api_version is filled in: a newer
// API may lay out the rest differently, so the loader must stop at the
// version and never touch the other members (a call through them would crash).
#include <frmdem/plugin/plugin.hpp>

namespace {

const frmdem::PluginEntry* future_entry() {
  static const frmdem::PluginEntry entry{frmdem::kPluginApiVersion + 1, nullptr, nullptr, nullptr, nullptr};
  return &entry;
}

}  // namespace

FRMDEM_PLUGIN(future_entry)
