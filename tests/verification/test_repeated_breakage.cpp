// Repeated breakage under 2 MPa: 80 grains of 1-3 mm (Table 2's d_lim =
// 0.25 d_min) consolidated unbreakable to 2 MPa, then held there by both
// servos with breakage on, weakened (theta_0 = 5.5 deg) so that grains break
// and their fragments break again, generation after generation (expansion
// layout, through `frmdem run`). The run must complete, no particle below
// d_lim may break, parents of generation 3 must break, every event must
// replace one grain by 14, the mass must be conserved up to the engulfed
// fines it reports, and the servos must hold 2 MPa at the end.
// FRMDEM_REPEATED_MS and FRMDEM_REPEATED_THETA change the crushing time and
// theta_0 (defaults 3 ms, 5.5 deg; the `stress` ctest runs 8 ms at 5 deg).
#include "../cli_support.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

const char* kRun = R"(name: repeated
seed: 3
material: {density: 2790 kg/m^3, shear_modulus: 0.08 GPa, poisson_ratio: 0.3, friction: 0.57, restitution: 0.5}
gravity: [0, 0, 0]
particles:
  generate:
    count: 80
    grading: {sizes: [1 mm, 1.5 mm, 2 mm, 2.5 mm, 3 mm], passing: [0 %, 20 %, 45 %, 75 %, 100 %]}
    scale: 0.65
    region: {shape: cylinder, radius: 3 mm, z_min: 0 mm, z_max: 12 mm}
boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2, area_from: wall}
  - {name: top, type: platen, point: [0, 0, 12 mm], normal: [0, 0, -1], friction: 0.2, area_from: wall}
  - {name: wall, type: servo_cylinder, radius: 3 mm, friction: 0.2, height_between: "bottom, top"}
specimen: {bottom: bottom, top: top, lateral: wall}
breakage:
  criterion: {type: max_contact_force, sigma_lim_0: 500 MPa, weibull_modulus: 10, d_0: 2 mm, theta_0: THETA deg, d_lim_fraction: 0.25}
  layout: {type: expansion}
  min_age: 0.2 ms
  max_particles: 40000
protocol:
  - name: generate
    friction: 0.1
    wall_friction: 0
    local_damping: 0.3
    boundaries:
      wall: {mode: fixed}
    grow: {void_ratio: 0.63, steps: 8000}
    stop: {steps: 20000, settled: {kinetic_energy: 1e-11 J, after: 0 s}}
    output: {every: 2 ms}
  - name: consolidate
    breakage: off
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 2 MPa}
      wall: {mode: servo, stress: 2 MPa}
    stop: {time: 0.1 s, settled: {stress: 0.01, unbalanced_force: 0.01, after: 1 ms}}
    output: {every: 1 ms}
  - name: crush
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 2 MPa}
      wall: {mode: servo, stress: 2 MPa}
    stop: {time: DURATION ms}
    output: {every: 0.1 ms}
output: {vtk: false, max_overlap: 1.0}
)";

std::vector<std::map<std::string, std::string>> read_csv(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::map<std::string, std::string>> rows;
  std::vector<std::string> head;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (head.empty()) {
      head = cells;
      continue;
    }
    std::map<std::string, std::string> r;
    for (std::size_t k = 0; k < head.size() && k < cells.size(); ++k) r[head[k]] = cells[k];
    rows.push_back(std::move(r));
  }
  return rows;
}

}  // namespace

TEST(RepeatedBreakage, FragmentsBreakDownToDlimUnder2MPa) {
  const char* env = std::getenv("FRMDEM_REPEATED_MS");
  const std::string duration = env ? env : "3";
  const fs::path d = fs::temp_directory_path() / ("frmdem_repeated_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  std::string text = kRun;
  text.replace(text.find("DURATION"), 8, duration);
  const char* th = std::getenv("FRMDEM_REPEATED_THETA");
  text.replace(text.find("THETA"), 5, th ? th : "5.5");
  const auto r = frmdem::test::run_file(d, text);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto s = nlohmann::json::parse(std::ifstream(d / "out" / "summary.json"));
  ASSERT_EQ(s["status"], "completed");
  const auto& b = s["breakage"];

  // Three generations of re-breakage: parents of generation 0, 1, 2 and 3.
  const auto events = read_csv(d / "out" / "events.csv");
  std::map<int, int> by_generation;
  const double d_lim = 0.25e-3;
  std::size_t removed = 0, below = 0;
  for (const auto& e : events) {
    if (e.at("layout") == "removed") {
      ++removed;
      continue;
    }
    ++by_generation[std::stoi(e.at("generation"))];
    below += 2 * std::stod(e.at("parent_radius")) < d_lim * (1 - 1e-12);
  }
  EXPECT_EQ(below, 0u) << "a particle below d_lim broke";
  EXPECT_GE(by_generation.rbegin()->first, 3) << "fewer than three generations broke again";
  EXPECT_EQ(static_cast<double>(b["removed_fragments"]), static_cast<double>(removed));

  // Mass: the expansion layout conserves it; only the engulfed fines leave, and they are reported.
  const auto gsd = read_csv(d / "out" / "gsd" / "index.csv");
  ASSERT_GE(gsd.size(), 2u);
  const double m0 = std::stod(gsd.front().at("mass")), m1 = std::stod(gsd.back().at("mass"));
  EXPECT_NEAR((m1 + static_cast<double>(b["removed_mass"]) - m0) / m0, 0.0, 1e-9);
  EXPECT_EQ(std::stod(gsd.back().at("particles")),
            80.0 + 13.0 * (static_cast<double>(b["events"])) - static_cast<double>(removed))
      << "every event replaces one grain by 14";

  // The servos still hold 2 MPa over the last 0.5 ms, while the grains break.
  const auto ts = read_csv(d / "out" / "timeseries.csv");
  double sum_wall = 0, sum_top = 0;
  int n = 0;
  const double t_end = std::stod(ts.back().at("time"));
  for (const auto& row : ts)
    if (row.at("stage") == "crush" && std::stod(row.at("time")) > t_end - 0.5e-3) {
      sum_wall += std::stod(row.at("wall_stress"));
      sum_top += std::stod(row.at("top_stress"));
      ++n;
    }
  ASSERT_GT(n, 3);
  EXPECT_NEAR(sum_wall / n / 2e6, 1.0, 0.15);
  EXPECT_NEAR(sum_top / n / 2e6, 1.0, 0.15);
  std::printf("[ measured ] %s ms at 2 MPa: %s events (generation 0..%d: ", duration.c_str(),
              b["events"].dump().c_str(), by_generation.rbegin()->first);
  for (const auto& [g, c] : by_generation) std::printf("%d ", c);
  std::printf("), %s fragments, %zu engulfed removed, mass change %.3e, wall %.4g MPa, top %.4g MPa\n",
              b["fragments"].dump().c_str(), removed, (m1 - m0) / m0, sum_wall / n / 1e6, sum_top / n / 1e6);
  fs::remove_all(d);
}
