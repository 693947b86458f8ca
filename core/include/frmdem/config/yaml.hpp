// Run files as YAML (yaml-cpp): maps validated against declarations into
// Params, with file:line:column errors; the raw and resolved forms of a
// section for the run layer. Not included by the kernel or the plugin API.
#pragma once
#include <frmdem/config/error.hpp>
#include <frmdem/config/params.hpp>

#include <yaml-cpp/yaml.h>

#include <string>
#include <vector>

namespace frmdem::config {

Location location_of(const YAML::Node& node, const std::string& file);

// The text of a single value; a ConfigError at the node when it is a list or a map.
std::string scalar_text(const YAML::Node& node, const std::string& file, const std::string& what);

// A file's top node must be a map: otherwise a ConfigError at the node, or at
// 1:1 for a file with no YAML content (empty, only comments).
void require_map_root(const YAML::Node& root, const std::string& file, const std::string& expected);

// Validates `map` (must be a YAML map) against `spec`: unknown keys (with a
// "did you mean" hint when close), wrong types, bad units, out-of-range and
// missing values are ConfigErrors naming file:line:column and what was
// expected. Keys listed in `ignore` are skipped (e.g. "type").
Params validate(const YAML::Node& map, const std::vector<ParamSpec>& spec, const std::string& file,
                const std::string& context, const std::vector<std::string>& ignore = {});

// The raw node of a key as written (a Node-kind sub-tree, or any key's value).
const YAML::Node& yaml_of(const Params& p, const std::string& name);

// The resolved map (defaults filled in, quantities in SI numbers) for config.resolved.yaml.
YAML::Node resolved(const Params& p);

// Loads a YAML file; a syntax error becomes a ConfigError with its location.
YAML::Node load_file(const std::string& path);

}  // namespace frmdem::config
