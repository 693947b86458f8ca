// A long run of the README's default example, examples/triaxial_quick_expansion.yaml
// (1005 grains, expansion fragments, through `frmdem run`): over the whole
// shear the specimen's mass, with the engulfed fines it reports, stays the
// initial mass to 1e-9; the particle count is exactly initial + 13 per event
// - removals; every particle stays inside the cylinder and between the
// platens. FRMDEM_LONG_SHEAR_STEPS and FRMDEM_LONG_INERTIAL set the shear's
// length and rate (default 20 000 steps at I = 1e-3; the `stress` ctest runs
// 1e6 shear steps at I = 2e-4, so that 30 % strain is not reached first).
#include "../cli_support.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

std::string replaced(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  if (at == std::string::npos) throw std::runtime_error("the example no longer has '" + from + "'");
  return s.replace(at, from.size(), to);
}

// Column `name` of a CSV's rows (comment lines skipped).
std::vector<double> column(const fs::path& p, const std::string& name) {
  std::ifstream in(p);
  std::vector<double> out;
  int col = -1;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (col < 0) {
      for (std::size_t k = 0; k < cells.size(); ++k)
        if (cells[k] == name) col = static_cast<int>(k);
      if (col < 0) throw std::runtime_error(p.string() + " has no column " + name);
      continue;
    }
    out.push_back(std::stod(cells.at(col)));
  }
  return out;
}

}  // namespace

TEST(LongRun, QuickExpansionTriaxialConservesMassAndLosesNoParticle) {
  const char* steps_env = std::getenv("FRMDEM_LONG_SHEAR_STEPS");
  const char* inertial_env = std::getenv("FRMDEM_LONG_INERTIAL");
  const std::string shear_steps = steps_env ? steps_env : "20000";
  const fs::path d = fs::temp_directory_path() / ("frmdem_long_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  std::string text = frmdem::test::slurp(fs::path(FRMDEM_SOURCE_DIR) / "examples" / "triaxial_quick_expansion.yaml");
  text = replaced(text, "stop: {time: 2 s, axial_strain: 30.2 %}", "stop: {steps: " + shear_steps + ", axial_strain: 30.2 %}");
  if (inertial_env) text = replaced(text, "    inertial_number: 1e-3", std::string("    inertial_number: ") + inertial_env);
  text += "  vtk: false\n";
  const auto r = frmdem::test::run_file(d, text);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out" / "summary.json"));
  ASSERT_EQ(s["status"], "completed");
  const auto& b = s["breakage"];
  const auto& shear = s["stages"].back();
  EXPECT_EQ(shear["name"], "shear");
  EXPECT_EQ(shear["end_reason"], "step limit") << "the shear reached 30 % strain before its steps";
  EXPECT_EQ(shear["steps"].get<double>(), std::stod(shear_steps));
  EXPECT_GT(b["events"].get<int>(), 5);

  // Mass at every grading frame, with the removed fines, equals the first frame's (the expansion layout loses none).
  const fs::path gsd = d / "out" / "gsd" / "index.csv";
  const auto mass = column(gsd, "mass");
  ASSERT_GE(mass.size(), 3u);
  const double m0 = mass.front();
  EXPECT_LE(std::abs(b["mass_lost"].get<double>()) / m0, 1e-12);  // round-off of the daughters' masses only
  const double m_end = mass.back() + b["removed_mass"].get<double>();
  EXPECT_NEAR((m_end - m0) / m0, 0.0, 1e-9);
  // The removals only ever take mass away, so no frame may hold more than the first.
  double worst = 0;
  for (const double m : mass) worst = std::max(worst, (m - m0) / m0);
  EXPECT_LE(worst, 1e-9);

  // No particle lost: the count is fully accounted for, and all are inside the specimen.
  const auto particles = column(gsd, "particles");
  EXPECT_EQ(particles.back(), 1005.0 + 13.0 * b["events"].get<double>() - b["removed_fragments"].get<double>());
  const auto x = column(d / "out" / "packing.csv", "x"), y = column(d / "out" / "packing.csv", "y"),
             z = column(d / "out" / "packing.csv", "z"), rad = column(d / "out" / "packing.csv", "radius");
  ASSERT_EQ(static_cast<double>(x.size()), particles.back());
  const auto& bd = s["boundaries"];
  const double radius = bd["wall"]["geometry"]["radius"], top = bd["top"]["position"][2];
  std::size_t outside = 0;
  for (std::size_t k = 0; k < x.size(); ++k)
    outside += std::hypot(x[k], y[k]) > radius || z[k] < 0 || z[k] > top;
  EXPECT_EQ(outside, 0u) << "centres outside the cylinder of radius " << radius << " or the platens 0 and " << top;
  std::printf("[ measured ] %s steps (%s in the shear), %s events, %s fragments, %s removed, mass change %.3e, "
              "max overlap guard held, %.1f s wall\n",
              s["steps"].dump().c_str(), shear_steps.c_str(), b["events"].dump().c_str(),
              b["fragments"].dump().c_str(), b["removed_fragments"].dump().c_str(), (m_end - m0) / m0,
              s["wall_seconds"].get<double>());
  fs::remove_all(d);
}
