// A plugin whose info function throws: the loader must turn that into a
// recorded problem while the library is still loaded.
#include <frmdem/plugin/plugin.hpp>

#include <stdexcept>

namespace {

frmdem::PluginInfo throwing_info() { throw std::runtime_error("test_throwing_info cannot describe itself"); }

const frmdem::PluginEntry* throwing_info_entry() {
  static const frmdem::PluginEntry entry{frmdem::kPluginApiVersion, &throwing_info, nullptr, nullptr, nullptr};
  return &entry;
}

}  // namespace

FRMDEM_PLUGIN(throwing_info_entry)
