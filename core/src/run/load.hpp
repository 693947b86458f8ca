// Reading a run file into a RunSpec, section by section (internal to libfrmdem).
#pragma once
#include <frmdem/config/yaml.hpp>
#include <frmdem/run/registry.hpp>
#include <frmdem/run/spec.hpp>

#include <string>
#include <vector>

namespace frmdem::load {

// What every section's reader needs: the file, the plugins, the spec being
// filled and its resolved form (config.resolved.yaml).
struct Context {
  std::string file;
  PluginRegistry& registry;
  RunSpec& spec;
  YAML::Node& resolved;
};

// The sub-map `key` of `parent` validated against `specs` (an empty map when absent).
config::Params sub(const Context& c, const config::Params& parent, const std::string& key,
                   const std::vector<config::ParamSpec>& specs, const std::string& context);
[[noreturn]] void fail_at(const Context& c, const YAML::Node& n, const std::string& message);

// protocol: each stage, its stop conditions and boundary settings (load_protocol.cpp).
void protocol(const Context& c, const config::Params& top);
// output: frames, section, void fields (load_output.cpp).
void output(const Context& c, const config::Params& top);

}  // namespace frmdem::load
