// What every boundary the registry finds must have: detect_some checked
// against detect. The scene that makes contacts (where the wall is, how it
// moves or deforms) is the boundary's own, so the check is in its folder
// (DetectSome.* in plugins/boundaries/<name>/test_<name>.cpp, through
// frmdem_test/detect_some.hpp); this test fails for a boundary without one.
#include "frmdem_test/support.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

namespace fs = std::filesystem;
using namespace frmdem;

namespace {

class AllBoundaries : public ::testing::TestWithParam<std::string> {};

TEST_P(AllBoundaries, HaveDetectSomeCheckedAgainstDetect) {
  const fs::path exe = fs::path(FRMDEM_BINARY_DIR) / "bin" / ("test-boundary-" + GetParam());
  ASSERT_TRUE(fs::exists(exe)) << exe << " is not built: plugins/boundaries/" << GetParam() << " has no test";
  const std::string cmd = fmt::format("'{}' --gtest_list_tests --gtest_filter='DetectSome.*'", exe.string());
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(cmd.c_str(), "r"), pclose);
  ASSERT_TRUE(pipe) << cmd;
  // gtest lists "DetectSome." then one indented line per test.
  int tests = 0;
  char line[512];
  while (std::fgets(line, sizeof line, pipe.get()))
    if (line[0] == ' ' && line[1] == ' ') ++tests;
  EXPECT_GE(tests, 1) << GetParam() << ": no DetectSome test in " << exe;
}

INSTANTIATE_TEST_SUITE_P(Boundary, AllBoundaries, ::testing::ValuesIn(test::registry().names(PluginKind::Boundary)),
                         [](const auto& info) { return info.param; });

}  // namespace
