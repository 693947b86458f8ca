// Every plugin folder of the source tree (plugins/<kind>/<name>/) is a
// plugin the registry loads from the build under its folder's name, with
// its own test beside it; nothing else is loaded. The other tests here ask
// the registry for the plugins of a kind, so this is what makes them cover
// every folder.
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace frmdem;

namespace {

struct KindFolder {
  PluginKind kind;
  const char* folder;
};
const KindFolder kKinds[] = {
    {PluginKind::Criterion, "criteria"}, {PluginKind::Layout, "layouts"}, {PluginKind::Boundary, "boundaries"}};

bool is_test(const fs::path& f) { return f.filename().string().rfind("test_", 0) == 0; }

// Folders holding a plugin source (a .cpp that is not a test_*.cpp), as the build globs them.
std::vector<fs::path> plugin_folders(const char* folder) {
  std::vector<fs::path> out;
  for (const auto& d : fs::directory_iterator(fs::path(FRMDEM_SOURCE_DIR) / "plugins" / folder)) {
    if (!d.is_directory()) continue;
    for (const auto& f : fs::directory_iterator(d.path()))
      if (f.path().extension() == ".cpp" && !is_test(f.path())) {
        out.push_back(d.path());
        break;
      }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST(PluginFolders, EachIsLoadedByTheRegistryUnderItsName) {
  for (const auto& problem : test::registry().problems()) ADD_FAILURE() << problem;
  for (const auto& k : kKinds) {
    SCOPED_TRACE(k.folder);
    std::vector<std::string> names;
    for (const auto& d : plugin_folders(k.folder)) names.push_back(d.filename().string());
    EXPECT_FALSE(names.empty());
    EXPECT_EQ(test::registry().names(k.kind), names) << "built plugins against folders (a stale build?)";
  }
}

TEST(PluginFolders, EachHasItsOwnTest) {
  for (const auto& k : kKinds)
    for (const auto& d : plugin_folders(k.folder)) {
      const fs::path t = d / ("test_" + d.filename().string() + ".cpp");
      EXPECT_TRUE(fs::exists(t)) << t;
    }
}
