// Plugin registry: finds frmdem-*.so libraries, checks them, and keeps them
// loaded for as long as the registry or any object they created lives.
#include <frmdem/config/suggest.hpp>
#include <frmdem/run/registry.hpp>

#include <boost/dll/runtime_symbol_info.hpp>
#include <boost/dll/shared_library.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>
#include <optional>
#include <string_view>
#include <system_error>

#ifndef FRMDEM_PLUGIN_RELDIR
#define FRMDEM_PLUGIN_RELDIR "../lib/frmdem/plugins"
#endif

namespace frmdem {

PluginError::~PluginError() = default;


namespace fs = std::filesystem;

const char* to_string(PluginKind k) {
  switch (k) {
    case PluginKind::Criterion: return "criterion";
    case PluginKind::Layout: return "layout";
    case PluginKind::Boundary: return "boundary";
  }
  return "unknown";
}

namespace {

constexpr const char* kEntrySymbol = "frmdem_plugin_entry";

bool valid_kind(PluginKind k) {
  return k == PluginKind::Criterion || k == PluginKind::Layout || k == PluginKind::Boundary;
}

bool is_plugin_file_name(const std::string& file) {
  constexpr std::string_view prefix = "frmdem-", suffix = ".so";
  return file.size() > prefix.size() + suffix.size() && file.starts_with(prefix) && file.ends_with(suffix);
}

// A plugin is found under the name it declares, and its folder and library
// carry that name (plugins/<kinds>/<name>/ builds frmdem-<kind>-<name>.so):
// a library named otherwise is refused, so that no name means two things.
void check_file_name(const fs::path& library, const PluginInfo& info, const std::string& where) {
  const std::string expected = fmt::format("frmdem-{}-{}.so", to_string(info.kind), info.name);
  const std::string file = library.filename().string();
  if (file == expected) return;
  const std::string body = is_plugin_file_name(file) ? file.substr(7, file.size() - 10) : "";  // frmdem-<body>.so
  const auto dash = body.find('-');
  const std::string named = dash == std::string::npos || dash == 0
                                ? fmt::format("names no kind and plugin ({})", file)
                                : fmt::format("is named for {} plugin '{}'", body.substr(0, dash), body.substr(dash + 1));
  throw PluginError(fmt::format("plugin library {} declares {} plugin '{}', but its file {}: a plugin's library is "
                                "{}, named for the plugin it declares",
                                where, to_string(info.kind), info.name, named, expected));
}

// A folder as a comparable key; falls back to the lexical form if it cannot be resolved.
fs::path normalised(const fs::path& p) {
  std::error_code ec;
  fs::path c = fs::weakly_canonical(p, ec);
  return ec ? p.lexically_normal() : c;
}

}  // namespace

struct PluginRegistry::Impl {
  // Parallel to `plugins`: the library and its entry. The entry points into the
  // library's data, so both are dropped together.
  struct Library {
    std::shared_ptr<boost::dll::shared_library> lib;
    const PluginEntry* entry = nullptr;
    fs::path canonical;
  };
  std::vector<LoadedPlugin> plugins;
  std::vector<Library> libraries;
  std::vector<std::string> problems;
  std::vector<fs::path> searched;
  std::vector<fs::path> attempted;  // canonical files a scan already tried, loaded or refused

  std::optional<std::size_t> index_of(PluginKind kind, const std::string& name) const {
    for (std::size_t i = 0; i < plugins.size(); ++i)
      if (plugins[i].info.kind == kind && plugins[i].info.name == name) return i;
    return std::nullopt;
  }
};

PluginRegistry::PluginRegistry() : impl_(std::make_unique<Impl>()) {}
PluginRegistry::~PluginRegistry() = default;

std::vector<fs::path> PluginRegistry::default_search_path(const std::vector<fs::path>& extra) {
  std::vector<fs::path> candidates = extra;
  if (const char* env = std::getenv("FRMDEM_PLUGIN_PATH")) {
    const std::string value = env;
    std::size_t start = 0;
    while (start <= value.size()) {
      const std::size_t end = std::min(value.find(':', start), value.size());
      if (end > start) candidates.emplace_back(value.substr(start, end - start));
      start = end + 1;
    }
  }
  try {
    const fs::path exe_dir = boost::dll::program_location().parent_path().string();
    candidates.push_back(exe_dir / FRMDEM_PLUGIN_RELDIR);
  } catch (const std::exception&) {
    // No executable location (unusual platforms): the explicit folders still work.
  }

  std::vector<fs::path> out, seen;
  for (const auto& c : candidates) {
    std::error_code ec;
    if (!fs::is_directory(c, ec)) continue;
    const fs::path key = normalised(c);
    if (std::find(seen.begin(), seen.end(), key) != seen.end()) continue;
    seen.push_back(key);
    out.push_back(c);
  }
  return out;
}

void PluginRegistry::scan(const std::vector<fs::path>& folders) {
  for (const auto& folder : folders) {
    impl_->searched.push_back(folder);
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) {
      impl_->problems.push_back(fmt::format("plugin folder {} does not exist or is not a folder", folder.string()));
      continue;
    }
    std::vector<fs::path> files;
    for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
      std::error_code fec;
      if (is_plugin_file_name(it->path().filename().string()) && it->is_regular_file(fec))
        files.push_back(it->path());
    }
    if (ec) {
      impl_->problems.push_back(fmt::format("cannot list plugin folder {}: {}", folder.string(), ec.message()));
      continue;
    }
    // Sorted so that which duplicate wins does not depend on the file system.
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      // A folder listed twice must not report its refused libraries twice.
      const fs::path key = normalised(f);
      if (std::find(impl_->attempted.begin(), impl_->attempted.end(), key) != impl_->attempted.end()) continue;
      impl_->attempted.push_back(key);
      try {
        load(f);
      } catch (const PluginError& e) {
        impl_->problems.emplace_back(e.what());
      }
    }
  }
}

const LoadedPlugin& PluginRegistry::load(const fs::path& library) {
  std::error_code ec;
  if (!fs::is_regular_file(library, ec))
    throw PluginError(fmt::format("plugin library {} does not exist or is not a file", library.string()));
  const fs::path canonical = normalised(library);
  // The same file reached twice (e.g. a folder both in plugin_path and FRMDEM_PLUGIN_PATH).
  for (std::size_t i = 0; i < impl_->libraries.size(); ++i)
    if (impl_->libraries[i].canonical == canonical) return impl_->plugins[i];

  const std::string where = library.string();
  auto lib = std::make_shared<boost::dll::shared_library>();
  try {
    lib->load(boost::dll::fs::path(canonical.string()),
              boost::dll::load_mode::rtld_lazy | boost::dll::load_mode::rtld_local);
  } catch (const std::exception& e) {
    throw PluginError(fmt::format("cannot load plugin library {}: {}", where, e.what()));
  }
  if (!lib->has(kEntrySymbol))
    throw PluginError(fmt::format("{} is not a frmdem plugin: it exports no '{}' (a plugin's .cpp must "
                                  "contain FRMDEM_PLUGIN(<entry function>))",
                                  where, kEntrySymbol));

  // Everything below runs plugin code; its exceptions are turned into messages
  // here, while `lib` still holds the library that threw them.
  const PluginEntry* entry = nullptr;
  try {
    entry = lib->get_alias<PluginEntryFn>(kEntrySymbol)();
  } catch (const std::exception& e) {
    throw PluginError(fmt::format("plugin library {} failed in its entry function: {}", where, e.what()));
  } catch (...) {
    throw PluginError(fmt::format("plugin library {} failed in its entry function (unknown exception)", where));
  }
  if (entry == nullptr) throw PluginError(fmt::format("plugin library {} returned no plugin entry", where));
  // The version is the only member whose layout is fixed across API versions.
  if (entry->api_version != kPluginApiVersion)
    throw PluginError(fmt::format("plugin library {} was built for plugin API {}, this frmdem uses API {}; "
                                  "rebuild it against this frmdem",
                                  where, entry->api_version, kPluginApiVersion));
  if (entry->info == nullptr)
    throw PluginError(fmt::format("plugin library {} has no info function in its entry", where));

  PluginInfo info;
  try {
    info = entry->info();
  } catch (const std::exception& e) {
    throw PluginError(fmt::format("plugin library {} failed while describing itself: {}", where, e.what()));
  } catch (...) {
    throw PluginError(fmt::format("plugin library {} failed while describing itself (unknown exception)", where));
  }
  if (info.name.empty()) throw PluginError(fmt::format("plugin library {} declares an empty plugin name", where));
  if (!valid_kind(info.kind))
    throw PluginError(fmt::format("plugin library {} declares an unknown plugin kind ({})", where,
                                  static_cast<int>(info.kind)));
  check_file_name(library, info, where);
  const bool has_factory = (info.kind == PluginKind::Boundary && entry->make_boundary) ||
                           (info.kind == PluginKind::Criterion && entry->make_criterion) ||
                           (info.kind == PluginKind::Layout && entry->make_layout);
  if (!has_factory)
    throw PluginError(fmt::format("plugin library {} declares {} plugin '{}' but has no {} factory", where,
                                  to_string(info.kind), info.name, to_string(info.kind)));
  if (auto i = impl_->index_of(info.kind, info.name))
    throw PluginError(fmt::format("plugin library {} provides {} plugin '{}', which is already loaded from {}; "
                                  "the first one found is used",
                                  where, to_string(info.kind), info.name, impl_->plugins[*i].path.string()));

  impl_->libraries.push_back({std::move(lib), entry, canonical});
  impl_->plugins.push_back({std::move(info), library});
  return impl_->plugins.back();
}

const std::vector<LoadedPlugin>& PluginRegistry::plugins() const { return impl_->plugins; }
const std::vector<std::string>& PluginRegistry::problems() const { return impl_->problems; }

std::vector<std::string> PluginRegistry::names(PluginKind kind) const {
  std::vector<std::string> out;
  for (const auto& p : impl_->plugins)
    if (p.info.kind == kind) out.push_back(p.info.name);
  std::sort(out.begin(), out.end());
  return out;
}

const LoadedPlugin& PluginRegistry::find(PluginKind kind, const std::string& name) const {
  if (auto i = impl_->index_of(kind, name)) return impl_->plugins[*i];

  const std::vector<std::string> available = names(kind);
  const std::string list = available.empty() ? "none" : config::join(available);
  std::string msg;
  const auto other = std::find_if(impl_->plugins.begin(), impl_->plugins.end(),
                                  [&](const LoadedPlugin& p) { return p.info.name == name; });
  if (other != impl_->plugins.end()) {
    msg = fmt::format("'{}' is a {} plugin, not a {} plugin; available {} plugins: {}", name,
                      to_string(other->info.kind), to_string(kind), to_string(kind), list);
  } else {
    msg = fmt::format("unknown {} plugin '{}'; available: {}", to_string(kind), name, list);
    if (auto hint = config::closest(name, available)) msg += fmt::format("; did you mean '{}'?", *hint);
  }
  if (available.empty()) {
    std::vector<std::string> folders;
    for (const auto& f : impl_->searched) folders.push_back(f.string());
    msg += fmt::format(" (searched: {})", folders.empty() ? "no folders" : config::join(folders));
  }
  // A refused library is the usual reason a plugin that should be there is missing.
  if (!impl_->problems.empty())
    msg += fmt::format("; {} plugin librar{} refused: {}", impl_->problems.size(),
                       impl_->problems.size() == 1 ? "y was" : "ies were", config::join(impl_->problems, "; "));
  throw PluginError(msg);
}

namespace {

// Creates an object with the plugin's factory. Its deleter owns a reference to
// the library, so the destructor code stays mapped until the object is gone.
template <class T>
std::shared_ptr<T> create(const std::shared_ptr<boost::dll::shared_library>& lib, T* (*factory)(const config::Params&),
                          const config::Params& params, const LoadedPlugin& plugin) {
  T* raw = nullptr;
  try {
    raw = factory(params);
  } catch (const config::ConfigError& e) {
    // Rethrown as the core's own copy so it does not depend on the library afterwards.
    throw config::ConfigError(e.where(), e.message());
  } catch (const std::exception& e) {
    throw PluginError(fmt::format("{} plugin '{}' ({}) failed to start: {}", to_string(plugin.info.kind),
                                  plugin.info.name, plugin.path.string(), e.what()));
  } catch (...) {
    throw PluginError(fmt::format("{} plugin '{}' ({}) failed to start (unknown exception)",
                                  to_string(plugin.info.kind), plugin.info.name, plugin.path.string()));
  }
  if (raw == nullptr)
    throw PluginError(fmt::format("{} plugin '{}' ({}) returned no object", to_string(plugin.info.kind),
                                  plugin.info.name, plugin.path.string()));
  return std::shared_ptr<T>(raw, [lib](T* p) { delete p; });
}

}  // namespace

std::shared_ptr<Boundary> PluginRegistry::make_boundary(const std::string& name, const config::Params& params) const {
  const LoadedPlugin& p = find(PluginKind::Boundary, name);
  const auto& l = impl_->libraries[static_cast<std::size_t>(&p - impl_->plugins.data())];
  return create(l.lib, l.entry->make_boundary, params, p);
}

std::shared_ptr<Criterion> PluginRegistry::make_criterion(const std::string& name,
                                                          const config::Params& params) const {
  const LoadedPlugin& p = find(PluginKind::Criterion, name);
  const auto& l = impl_->libraries[static_cast<std::size_t>(&p - impl_->plugins.data())];
  return create(l.lib, l.entry->make_criterion, params, p);
}

std::shared_ptr<Layout> PluginRegistry::make_layout(const std::string& name, const config::Params& params) const {
  const LoadedPlugin& p = find(PluginKind::Layout, name);
  const auto& l = impl_->libraries[static_cast<std::size_t>(&p - impl_->plugins.data())];
  return create(l.lib, l.entry->make_layout, params, p);
}

}  // namespace frmdem
