// `frmdem schema` and `frmdem plugins`: every run-file section's and every
// plugin's parameters as the code declares them, as text or as the
// markdown of docs/reference.md.
#pragma once
#include <frmdem/run/registry.hpp>

#include <string>

namespace frmdem::app {

// The whole run-file reference: sections, then the plugins found.
std::string schema_markdown(const PluginRegistry& registry);
std::string schema_text(const PluginRegistry& registry);
// Each plugin with its parameters and stage settings.
std::string plugins_text(const PluginRegistry& registry);

}  // namespace frmdem::app
