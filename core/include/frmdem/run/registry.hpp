// Loads plugin libraries with Boost.DLL and owns them for the whole run.
#pragma once
#include <frmdem/plugin/plugin.hpp>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace frmdem {

// A plugin load or lookup failure (unknown name, wrong kind, API mismatch, bad library).
class PluginError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
  PluginError(const PluginError&) = default;
  ~PluginError() override;  // out of line, as ConfigError
};

struct LoadedPlugin {
  PluginInfo info;
  std::filesystem::path path;
};

class PluginRegistry {
 public:
  PluginRegistry();
  ~PluginRegistry();
  PluginRegistry(const PluginRegistry&) = delete;
  PluginRegistry& operator=(const PluginRegistry&) = delete;

  // The default search path: `extra` (the run's plugin_path) first, then each
  // entry of FRMDEM_PLUGIN_PATH (':'-separated), then the folder relative to
  // the running executable (build tree and installed tree).
  static std::vector<std::filesystem::path> default_search_path(const std::vector<std::filesystem::path>& extra = {});

  // Loads every frmdem-*.so in these folders (first found wins for a name).
  // Libraries that fail to load or check are recorded in problems(), not fatal.
  void scan(const std::vector<std::filesystem::path>& folders);
  // Loads one library file; throws PluginError on any failure (API version, no entry, ...).
  const LoadedPlugin& load(const std::filesystem::path& library);

  const std::vector<LoadedPlugin>& plugins() const;
  const std::vector<std::string>& problems() const;  // one line per library that was refused
  // The plugin `name` of `kind`, or PluginError naming the available ones of that kind
  // (and saying so if `name` exists with another kind).
  const LoadedPlugin& find(PluginKind kind, const std::string& name) const;
  std::vector<std::string> names(PluginKind kind) const;

  // Objects keep their library loaded for as long as they live.
  std::shared_ptr<Boundary> make_boundary(const std::string& name, const config::Params& params) const;
  std::shared_ptr<Criterion> make_criterion(const std::string& name, const config::Params& params) const;
  std::shared_ptr<Layout> make_layout(const std::string& name, const config::Params& params) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace frmdem
