// Plugin registry: loading, checking and looking up plugin libraries, and
// keeping them loaded for the objects they create. Uses the libraries built
// from tests/plugins/<kind>/<name>.cpp into FRMDEM_TEST_PLUGIN_DIR.
#include <frmdem/config/yaml.hpp>
#include <frmdem/run/registry.hpp>

#include <gtest/gtest.h>
#include <dlfcn.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <string>

namespace fs = std::filesystem;
using namespace frmdem;

namespace {

const fs::path kDir = FRMDEM_TEST_PLUGIN_DIR;

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const PluginError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a PluginError";
  return {};
}

// The one problem line that mentions `needle`, or "" when there is none (or several).
std::string problem_about(const PluginRegistry& r, const std::string& needle) {
  std::string found;
  int n = 0;
  for (const auto& p : r.problems())
    if (p.find(needle) != std::string::npos) found = p, ++n;
  return n == 1 ? found : std::string();
}

bool is_loaded(const fs::path& library) {
  void* h = dlopen(library.c_str(), RTLD_LAZY | RTLD_NOLOAD);
  if (h) dlclose(h);  // NOLOAD took a reference; give it back
  return h != nullptr;
}

config::Params params_of(const LoadedPlugin& p, const std::string& yaml) {
  return config::validate(YAML::Load(yaml), p.info.params, "test.yaml", p.info.name);
}

// A private folder for files a test puts next to the real plugins.
class TempDir {
 public:
  explicit TempDir(const std::string& tag)
      : path_(fs::temp_directory_path() / ("frmdem-plugins-" + tag + "-" + std::to_string(getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

// Sets an environment variable for one test and restores it afterwards.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() {
    if (old_) setenv(name_, old_->c_str(), 1);
    else unsetenv(name_);
  }

 private:
  const char* name_;
  std::optional<std::string> old_;
};

class PluginRegistryTest : public ::testing::Test {
 protected:
  void SetUp() override { registry.scan({kDir}); }
  PluginRegistry registry;
};

Particles three_particles_near_z(double radius, const std::vector<double>& z) {
  Particles p;
  for (std::size_t k = 0; k < z.size(); ++k) {
    ParticleInit init;
    init.pos = Vec3(0.01 * k, 0, z[k]);
    init.radius = radius;
    init.density = 2650;
    p.add(init);
  }
  return p;
}

}  // namespace

TEST(PluginKindName, IsTheYamlWord) {
  EXPECT_STREQ(to_string(PluginKind::Criterion), "criterion");
  EXPECT_STREQ(to_string(PluginKind::Layout), "layout");
  EXPECT_STREQ(to_string(PluginKind::Boundary), "boundary");
}

TEST_F(PluginRegistryTest, ScanLoadsTheGoodLibrariesAndRecordsTheBadOnes) {
  std::vector<std::string> loaded;
  for (const auto& p : registry.plugins()) loaded.push_back(p.info.name);
  // Sorted file order: frmdem-boundary-test_plane, -test_throwing_factory, frmdem-layout-test_halves.
  EXPECT_EQ(loaded, (std::vector<std::string>{"test_plane", "test_throwing_factory", "test_halves"}));
  EXPECT_EQ(registry.problems().size(), 4u);  // api_mismatch, misnamed, no_entry, throwing_info
  EXPECT_EQ(registry.names(PluginKind::Boundary), (std::vector<std::string>{"test_plane", "test_throwing_factory"}));
  EXPECT_EQ(registry.names(PluginKind::Layout), (std::vector<std::string>{"test_halves"}));
  EXPECT_TRUE(registry.names(PluginKind::Criterion).empty());
}

TEST_F(PluginRegistryTest, GoodPluginInfoIsAsDeclared) {
  const LoadedPlugin& p = registry.find(PluginKind::Boundary, "test_plane");
  EXPECT_EQ(p.info.name, "test_plane");
  EXPECT_EQ(p.info.kind, PluginKind::Boundary);
  EXPECT_EQ(p.info.version, "1.2.0");
  EXPECT_EQ(p.info.summary, "fixed plane z = height (loader test)");
  EXPECT_EQ(p.path.filename(), "frmdem-boundary-test_plane.so");
  ASSERT_EQ(p.info.params.size(), 1u);
  EXPECT_EQ(p.info.params[0].name, "height");
  EXPECT_EQ(p.info.params[0].kind, config::Kind::Quantity);
  EXPECT_EQ(p.info.params[0].unit, "m");
  EXPECT_EQ(p.info.params[0].default_value, std::optional<std::string>("0 m"));
  EXPECT_TRUE(p.info.controls.empty());
}

TEST_F(PluginRegistryTest, BoundaryFromPluginReportsOverlapsOfParticlesReachingBelowIt) {
  const auto& plugin = registry.find(PluginKind::Boundary, "test_plane");
  auto wall = registry.make_boundary("test_plane", params_of(plugin, "{height: 2 mm}"));
  ASSERT_TRUE(wall);
  // r = 1 mm; centres at 2.5 mm (overlap 0.5 mm), 3.5 mm (gap 0.5 mm), 2.9 mm (overlap 0.1 mm).
  Particles p = three_particles_near_z(1e-3, {2.5e-3, 3.5e-3, 2.9e-3});
  WallContacts c;
  wall->detect(p, c);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.particle, (std::vector<Index>{0, 2}));
  EXPECT_NEAR(c.overlap[0], 0.5e-3, 1e-15);
  EXPECT_NEAR(c.overlap[1], 0.1e-3, 1e-15);
  for (std::size_t k = 0; k < c.size(); ++k) {
    EXPECT_EQ(c.normal[k], Vec3(0, 0, 1));
    EXPECT_EQ(c.wall_velocity[k], Vec3::Zero());
    EXPECT_EQ(c.facet[k], 0u);
  }
  EXPECT_DOUBLE_EQ(wall->friction(), 0.4);

  c.force = {Vec3(0, 0, 3.0), Vec3(0.5, 0, 1.0)};
  wall->reactions(c, p);
  const BoundaryState s = wall->state();
  EXPECT_EQ(s.mode, "fixed");
  EXPECT_EQ(s.contacts, 2u);
  EXPECT_EQ(s.force, Vec3(-0.5, 0, -4.0));
  EXPECT_DOUBLE_EQ(s.get("z"), 2e-3);
}

TEST_F(PluginRegistryTest, LayoutFromPluginKeepsTheParentVolume) {
  auto layout = registry.make_layout("test_halves", {});
  Parent parent;
  parent.radius = 2e-3;
  parent.density = 2650;
  parent.vel = Vec3(1, 2, 3);
  std::vector<Daughter> d;
  layout->fragment(parent, 7, d);
  ASSERT_EQ(d.size(), 2u);
  const double v = std::pow(d[0].radius, 3) + std::pow(d[1].radius, 3);
  EXPECT_NEAR(v, std::pow(parent.radius, 3), 1e-20);
  EXPECT_NEAR(d[1].offset.x() + d[1].radius, parent.radius, 1e-15);  // touches the parent surface
  EXPECT_EQ(d[0].vel, parent.vel);
}

TEST(PluginRegistry, ObjectOutlivesTheRegistryThatLoadedIt) {
  const fs::path lib = kDir / "frmdem-boundary-test_plane.so";
  std::shared_ptr<Boundary> wall;
  {
    PluginRegistry registry;
    const auto& plugin = registry.load(lib);
    wall = registry.make_boundary("test_plane", params_of(plugin, "{height: 1 mm}"));
  }
  // The registry is gone; the object's deleter still holds the library.
  ASSERT_TRUE(is_loaded(lib));
  Particles p = three_particles_near_z(1e-3, {1.25e-3});
  WallContacts c;
  wall->detect(p, c);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_NEAR(c.overlap[0], 0.75e-3, 1e-15);
  EXPECT_DOUBLE_EQ(wall->state().get("z"), 1e-3);
  wall.reset();  // runs the plugin's destructor, then releases the library
  EXPECT_FALSE(is_loaded(lib));
}

TEST_F(PluginRegistryTest, UnknownNameListsTheAvailableOnesAndSuggestsTheClosest) {
  const std::string msg = error_of([&] { registry.find(PluginKind::Boundary, "test_plan"); });
  EXPECT_NE(msg.find("unknown boundary plugin 'test_plan'; available: test_plane, test_throwing_factory; "
                     "did you mean 'test_plane'?"),
            std::string::npos)
      << msg;
  const std::string far = error_of([&] { registry.make_boundary("cylinder", {}); });
  EXPECT_NE(far.find("unknown boundary plugin 'cylinder'; available: test_plane, test_throwing_factory"),
            std::string::npos)
      << far;
  EXPECT_EQ(far.find("did you mean"), std::string::npos) << far;
}

TEST_F(PluginRegistryTest, NameOfAnotherKindSaysWhichKindItIs) {
  const std::string msg = error_of([&] { registry.make_boundary("test_halves", {}); });
  EXPECT_NE(msg.find("'test_halves' is a layout plugin, not a boundary plugin"), std::string::npos) << msg;
  EXPECT_NE(msg.find("available boundary plugins: test_plane, test_throwing_factory"), std::string::npos) << msg;
}

TEST_F(PluginRegistryTest, NoPluginOfAKindNamesTheFoldersSearched) {
  const std::string msg = error_of([&] { registry.find(PluginKind::Criterion, "weibull"); });
  EXPECT_NE(msg.find("unknown criterion plugin 'weibull'; available: none (searched: " + kDir.string() + ")"),
            std::string::npos)
      << msg;
}

TEST(PluginRegistry, ApiMismatchIsRefusedNamingBothVersions) {
  PluginRegistry registry;
  const fs::path lib = kDir / "frmdem-boundary-test_api_mismatch.so";
  const std::string msg = error_of([&] { registry.load(lib); });
  const std::string expected = "plugin library " + lib.string() + " was built for plugin API " +
                               std::to_string(kPluginApiVersion + 1) + ", this frmdem uses API " +
                               std::to_string(kPluginApiVersion) + "; rebuild it against this frmdem";
  EXPECT_EQ(msg, expected);
  EXPECT_TRUE(registry.plugins().empty());
}

TEST_F(PluginRegistryTest, ApiMismatchFoundByScanIsAProblem) {
  EXPECT_NE(problem_about(registry, "frmdem-boundary-test_api_mismatch.so").find("was built for plugin API"),
            std::string::npos);
}

TEST_F(PluginRegistryTest, ALibraryNamedForAnotherPluginIsRefused) {
  const std::string p = problem_about(registry, "frmdem-boundary-test_misnamed.so");
  EXPECT_NE(p.find("declares boundary plugin 'test_other_name', but its file is named for boundary plugin "
                   "'test_misnamed'"),
            std::string::npos)
      << p;
  EXPECT_THROW(registry.find(PluginKind::Boundary, "test_other_name"), PluginError);
}

TEST_F(PluginRegistryTest, LibraryWithoutEntryIsAProblemNotACrash) {
  const std::string p = problem_about(registry, "frmdem-boundary-test_no_entry.so");
  EXPECT_NE(p.find("is not a frmdem plugin: it exports no 'frmdem_plugin_entry'"), std::string::npos) << p;
}

TEST_F(PluginRegistryTest, ExceptionWhileDescribingItselfIsAProblem) {
  const std::string p = problem_about(registry, "frmdem-boundary-test_throwing_info.so");
  EXPECT_NE(p.find("failed while describing itself: test_throwing_info cannot describe itself"), std::string::npos)
      << p;
}

TEST_F(PluginRegistryTest, ExceptionInFactoryBecomesPluginErrorNamingThePlugin) {
  const std::string msg = error_of([&] { registry.make_boundary("test_throwing_factory", {}); });
  EXPECT_NE(msg.find("boundary plugin 'test_throwing_factory'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("failed to start: the wall refuses to be built"), std::string::npos) << msg;
}

TEST(PluginRegistry, FileThatIsNotALibraryIsAProblem) {
  TempDir tmp("garbage");
  std::ofstream(tmp.path() / "frmdem-garbage.so") << "not an ELF file\n";
  std::ofstream(tmp.path() / "notes.txt") << "ignored: not named frmdem-*.so\n";
  PluginRegistry registry;
  registry.scan({tmp.path()});
  ASSERT_EQ(registry.problems().size(), 1u);
  EXPECT_NE(registry.problems()[0].find("cannot load plugin library " + (tmp.path() / "frmdem-garbage.so").string()),
            std::string::npos)
      << registry.problems()[0];
  EXPECT_TRUE(registry.plugins().empty());
}

TEST(PluginRegistry, MissingFolderIsAProblem) {
  PluginRegistry registry;
  registry.scan({"/nonexistent/frmdem/plugins"});
  ASSERT_EQ(registry.problems().size(), 1u);
  EXPECT_EQ(registry.problems()[0], "plugin folder /nonexistent/frmdem/plugins does not exist or is not a folder");
}

TEST(PluginRegistry, FirstLibraryFoundForANameWinsAndTheDuplicateIsNoted) {
  TempDir tmp("duplicate");
  fs::copy_file(kDir / "frmdem-boundary-test_plane.so", tmp.path() / "frmdem-boundary-test_plane.so");
  PluginRegistry registry;
  registry.scan({kDir, tmp.path()});
  EXPECT_EQ(registry.find(PluginKind::Boundary, "test_plane").path, kDir / "frmdem-boundary-test_plane.so");
  const std::string p = problem_about(registry, (tmp.path() / "frmdem-boundary-test_plane.so").string());
  EXPECT_NE(p.find("provides boundary plugin 'test_plane', which is already loaded from " +
                   (kDir / "frmdem-boundary-test_plane.so").string()),
            std::string::npos)
      << p;
}

TEST(PluginRegistry, FolderListedTwiceIsScannedOnce) {
  PluginRegistry registry;
  registry.scan({kDir, kDir / "."});
  EXPECT_EQ(registry.plugins().size(), 3u);
  EXPECT_EQ(registry.problems().size(), 4u);
}

TEST(PluginRegistry, SearchPathIsExtraThenEnvironmentThenExistingFoldersOnly) {
  TempDir extra("extra");
  ScopedEnv env("FRMDEM_PLUGIN_PATH", "/nonexistent/a::" + kDir.string());
  const auto path = PluginRegistry::default_search_path({extra.path(), "/nonexistent/b"});
  ASSERT_GE(path.size(), 2u);
  EXPECT_EQ(path[0], extra.path());
  EXPECT_EQ(path[1], kDir);
  for (const auto& f : path) EXPECT_TRUE(fs::is_directory(f)) << f;
  // At most one more: the folder next to the executable, if it exists.
  EXPECT_LE(path.size(), 3u);
}

TEST(PluginRegistry, PluginPathEnvironmentVariableFindsPlugins) {
  ScopedEnv env("FRMDEM_PLUGIN_PATH", kDir.string());
  PluginRegistry registry;
  registry.scan(PluginRegistry::default_search_path());
  EXPECT_EQ(registry.find(PluginKind::Boundary, "test_plane").path, kDir / "frmdem-boundary-test_plane.so");
}
