// What every plugin library exports: one entry, checked for the API version
// before anything else in it is touched.
//
//   FRMDEM_PLUGIN(my_entry)   // in the plugin's one .cpp
//
// where `const frmdem::PluginEntry* my_entry()` returns a static entry.
//
// The plugin boundary is this header and the frmdem headers it includes:
// plugin/{boundary,criterion,layout,state}.hpp, config/{params,error}.hpp,
// kernel/{types,particles}.hpp, and kernel/random.hpp, which plugins use to
// draw from the core's streams. kPluginApiVersion covers them: their list
// and digest are recorded with it in plugin/api.txt, and a test fails when
// they change until tools/plugin_api.py records the decision.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/plugin/boundary.hpp>
#include <frmdem/plugin/criterion.hpp>
#include <frmdem/plugin/layout.hpp>

#include <boost/dll/alias.hpp>

#include <string>
#include <vector>

namespace frmdem {

// Bumped on any change of the plugin headers that breaks binary compatibility.
// 2: Boundary::detect_some; 3: Criterion::save/load; 4: force_floor;
// 5: Boundary::detect_by_particle; 6: SavedState for save/load, Params without YAML.
inline constexpr int kPluginApiVersion = 6;

enum class PluginKind { Criterion, Layout, Boundary };
const char* to_string(PluginKind k);

struct PluginInfo {
  std::string name;      // as written in YAML
  PluginKind kind = PluginKind::Boundary;
  std::string version;   // the plugin's own version
  std::string summary;   // one line
  std::vector<config::ParamSpec> params;    // construction parameters
  std::vector<config::ParamSpec> controls;  // per-stage settings (boundaries)
};

struct PluginEntry {
  int api_version;  // first member: read before anything else
  PluginInfo (*info)();
  // The factory of the plugin's kind is non-null; the others are null.
  Boundary* (*make_boundary)(const config::Params&);
  Criterion* (*make_criterion)(const config::Params&);
  Layout* (*make_layout)(const config::Params&);
};

using PluginEntryFn = const PluginEntry*();

}  // namespace frmdem

#define FRMDEM_PLUGIN(entry_function) BOOST_DLL_ALIAS(entry_function, frmdem_plugin_entry)

// A boundary plugin's whole export, written once at the end of its .cpp at
// global scope: FRMDEM_BOUNDARY_PLUGIN(frmdem::MyWall, frmdem::info), where
// MyWall is constructed from the validated config::Params and info() returns
// its PluginInfo.
#define FRMDEM_BOUNDARY_PLUGIN(Class, info_function)                                                     \
  namespace frmdem_plugin_export {                                                                        \
  inline ::frmdem::Boundary* make(const ::frmdem::config::Params& p) { return new Class(p); }            \
  inline const ::frmdem::PluginEntry* entry() {                                                           \
    static const ::frmdem::PluginEntry e{::frmdem::kPluginApiVersion, &info_function, &make, nullptr, nullptr}; \
    return &e;                                                                                            \
  }                                                                                                       \
  }                                                                                                       \
  FRMDEM_PLUGIN(frmdem_plugin_export::entry)

// The same for a criterion and a layout: FRMDEM_CRITERION_PLUGIN(frmdem::MyCriterion, frmdem::info).
#define FRMDEM_CRITERION_PLUGIN(Class, info_function)                                                    \
  namespace frmdem_plugin_export {                                                                        \
  inline ::frmdem::Criterion* make(const ::frmdem::config::Params& p) { return new Class(p); }           \
  inline const ::frmdem::PluginEntry* entry() {                                                           \
    static const ::frmdem::PluginEntry e{::frmdem::kPluginApiVersion, &info_function, nullptr, &make, nullptr}; \
    return &e;                                                                                            \
  }                                                                                                       \
  }                                                                                                       \
  FRMDEM_PLUGIN(frmdem_plugin_export::entry)

#define FRMDEM_LAYOUT_PLUGIN(Class, info_function)                                                       \
  namespace frmdem_plugin_export {                                                                        \
  inline ::frmdem::Layout* make(const ::frmdem::config::Params& p) { return new Class(p); }              \
  inline const ::frmdem::PluginEntry* entry() {                                                           \
    static const ::frmdem::PluginEntry e{::frmdem::kPluginApiVersion, &info_function, nullptr, nullptr, &make}; \
    return &e;                                                                                            \
  }                                                                                                       \
  }                                                                                                       \
  FRMDEM_PLUGIN(frmdem_plugin_export::entry)
