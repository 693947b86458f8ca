// examples/crush_single.yaml: one sphere with a fixed strength crushed between
// two platens breaks when its largest contact force reaches sigma_lim A_f.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace fs = std::filesystem;

TEST(CrushSingle, BreaksAtSigmaLimTimesContactArea) {
  const fs::path dir = fs::temp_directory_path() / ("frmdem_crush_" + std::to_string(getpid()));
  fs::remove_all(dir);
  const std::string cmd = "cd '" FRMDEM_SOURCE_DIR "' && '" FRMDEM_BINARY_DIR
                          "/bin/frmdem' run examples/crush_single.yaml --quiet --out '" +
                          dir.string() + "' > '" + dir.string() + ".log' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << dir.string() << ".log";
  const auto s = nlohmann::json::parse(std::ifstream(dir / "summary.json"));
  // By hand: Eqs. 4 and 7 with the file's sigma_lim_0 = 500 MPa, R = 1 mm, theta_0 = 3 deg.
  const double sin_t = std::sin(3.0 * std::numbers::pi / 180.0);
  const double f_lim = 500e6 * std::numbers::pi * 1e-6 * sin_t * sin_t;
  const auto& e = s["breakage"]["first_event"];
  EXPECT_EQ(s["breakage"]["events"], 1);
  EXPECT_NEAR(double(e["threshold"]) / f_lim, 1.0, 1e-12);
  EXPECT_NEAR(double(e["value"]) / f_lim, 1.0, 0.02);
  // The platen saw the same force one output row before: independent of the criterion's own number.
  std::ifstream ts(dir / "timeseries.csv");
  std::string line;
  std::getline(ts, line);
  std::vector<std::string> cols;
  for (std::stringstream ss(line); std::getline(ss, line, ',');) cols.push_back(line);
  const auto col = std::find(cols.begin(), cols.end(), "top_force_z") - cols.begin();
  double fz_max = 0;
  while (std::getline(ts, line)) {
    std::stringstream ss(line);
    std::string cell;
    for (long k = 0; std::getline(ss, cell, ','); ++k)
      if (k == col) fz_max = std::max(fz_max, std::abs(std::stod(cell)));
  }
  EXPECT_NEAR(fz_max / f_lim, 1.0, 0.02) << "largest top platen force in the timeseries";
  std::printf("[ measured ] F' by hand %.6g N; criterion at breakage %.6g N (%.3f %%); top platen up to %.6g N\n",
              f_lim, double(e["value"]), 100 * (double(e["value"]) / f_lim - 1), fz_max);

  // Grading: one 2 mm grain into the 14 DFM daughters. By hand (DESIGN.md's
  // radii, 0.074 mm cutoff): B_r 0.63357 with the lost 47.6 % as fines,
  // 0.30051 with it ignored; the first frame is the reference (B_r 0).
  EXPECT_EQ(s["breakage"]["removed_fragments"], 0);
  const auto& g = s["grading"];
  EXPECT_NEAR(double(g["breakage_potential_initial"]), std::log10(2e-3 / 0.074e-3), 1e-9);
  EXPECT_NEAR(double(g["relative_breakage"]), 0.63357, 1e-4);
  EXPECT_NEAR(double(g["relative_breakage_present"]), 0.30051, 1e-4);
  EXPECT_EQ(g["generation_counts"], nlohmann::json::array({0, 14}));
  std::ifstream idx(dir / "gsd" / "index.csv");
  std::vector<std::vector<std::string>> rows;
  while (std::getline(idx, line)) {
    rows.emplace_back();
    for (std::stringstream ss(line); std::getline(ss, line, ',');) rows.back().push_back(line);
  }
  ASSERT_GE(rows.size(), 3u) << "header, the reference frame and the end";
  const auto at = [&](const char* c) { return std::find(rows[0].begin(), rows[0].end(), c) - rows[0].begin(); };
  EXPECT_EQ(std::stod(rows[1][at("relative_breakage")]), 0.0);
  EXPECT_NEAR(std::stod(rows.back()[at("relative_breakage")]), double(g["relative_breakage"]), 1e-9);
  EXPECT_EQ(rows.back()[at("fragments")], "14");
  // The last curve: every daughter (0.46 and 0.83 mm) passes 1 mm, and 47.6 % (the lost mass) passes 0.074 mm.
  std::ifstream curve(dir / "gsd" / rows.back()[at("file")]);
  double at_cutoff = -1, at_1mm = -1;
  while (std::getline(curve, line)) {
    if (line.empty() || line[0] == '#' || line[0] == 's') continue;
    const double size = std::stod(line.substr(0, line.find(',')));
    const double pass = std::stod(line.substr(line.find(',') + 1));
    if (std::abs(size - 0.074e-3) < 1e-12) at_cutoff = pass;
    if (std::abs(size - 1e-3) < 1e-12) at_1mm = pass;
  }
  EXPECT_NEAR(at_cutoff, 100 * (1 - 0.52386), 1e-3);
  EXPECT_NEAR(at_1mm, 100, 1e-9);
  fs::remove_all(dir);
}

// Swapping the criterion or the layout in the run file is the only change
// needed: every pair runs crush_single to its first breakage event.
TEST(CrushSingle, EveryCriterionAndLayoutByTheirNameOnly) {
  std::ifstream in(FRMDEM_SOURCE_DIR "/examples/crush_single.yaml");
  std::stringstream buf;
  buf << in.rdbuf();
  const std::string base = buf.str();
  const fs::path dir = fs::temp_directory_path() / ("frmdem_swap_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "data");
  fs::copy_file(FRMDEM_SOURCE_DIR "/examples/data/single_sphere.xyzr", dir / "data" / "single_sphere.xyzr");
  // Stress criteria on one sphere between platens: uniaxial, sigma about F 2R / V;
  // a 2 MPa strength breaks it at a few newtons, like the contact-force case.
  const std::vector<std::pair<std::string, std::string>> criteria = {
      {"max_contact_force", "theta_0: 3 deg, scatter: none"},
      {"von_mises", "sigma_0: 2 MPa, scatter: none"},
      {"mohr_coulomb", "sigma_0: 1 MPa, scatter: none"},
      {"drucker_prager", "sigma_0: 1 MPa, scatter: none"}};
  for (const auto& [crit, params] : criteria) {
    for (const std::string lay : {"dfm", "expansion", "overlap", "mass_scaled"}) {
      std::string y = base;
      const auto a = y.find("breakage:"), b = y.find("protocol:");
      y.replace(a, b - a,
                "breakage:\n  criterion: {type: " + crit + ", " + params + "}\n  layout: {type: " + lay + "}\n\n");
      const fs::path file = dir / (crit + "_" + lay + ".yaml");
      std::ofstream(file) << y;
      const fs::path out = dir / (crit + "_" + lay);
      const std::string cmd = "'" FRMDEM_BINARY_DIR "/bin/frmdem' run '" + file.string() + "' --quiet --out '" +
                              out.string() + "' > '" + out.string() + ".log' 2>&1";
      ASSERT_EQ(std::system(cmd.c_str()), 0) << crit << " + " << lay << ": see " << out << ".log";
      const auto s = nlohmann::json::parse(std::ifstream(out / "summary.json"));
      EXPECT_EQ(s["breakage"]["events"], 1) << crit << " + " << lay;
      EXPECT_EQ(s["breakage"]["criterion"], crit);
      EXPECT_EQ(s["breakage"]["layout"], lay);
      EXPECT_EQ(s["particles"], 14) << crit << " + " << lay;
      const double lost = s["breakage"]["volume_loss_fraction"];
      if (lay == "dfm" || lay == "mass_scaled") {
        EXPECT_NEAR(lost, 1 - 0.52386, 1e-5) << crit << " + " << lay;
      } else {
        EXPECT_NEAR(lost, 0.0, 1e-12) << crit << " + " << lay;
      }
    }
  }
  fs::remove_all(dir);
}

// breakage.max_particles is a guard, so --max-particles is not part of what
// a checkpoint must match: a run interrupted before its event (as SIGTERM
// would: FRMDEM_STOP_AT_STEP) resumes with a higher limit than its file's,
// and completes; the file's limit alone stops the event (exit 3), and its
// blowup checkpoint is not resumable. One grain into 14 DFM daughters: 10
// stops it, 14 lets it through.
TEST(CrushSingle, MaxParticlesFromTheCommandLineAndResume) {
  const fs::path dir = fs::temp_directory_path() / ("frmdem_crush_limit_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ifstream in(FRMDEM_SOURCE_DIR "/examples/crush_single.yaml");
  std::string yaml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string from = "from: data/single_sphere.xyzr";
  ASSERT_NE(yaml.find(from), std::string::npos);
  yaml.replace(yaml.find(from), from.size(), "from: " FRMDEM_SOURCE_DIR "/examples/data/single_sphere.xyzr");
  const std::string layout = "  layout: {type: dfm, orientation: fixed}\n";
  ASSERT_NE(yaml.find(layout), std::string::npos);
  yaml.replace(yaml.find(layout), layout.size(), layout + "  max_particles: 10\n");
  std::ofstream(dir / "run.yaml") << yaml;
  auto run = [&](const std::string& env, const std::string& out, const std::string& extra) {
    const std::string cmd = env + " '" FRMDEM_BINARY_DIR "/bin/frmdem' run '" + (dir / "run.yaml").string() +
                            "' --quiet --out '" + (dir / out).string() + "'" + extra + " >> '" + dir.string() +
                            "/cmd.log' 2>&1";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  };
  auto summary = [&](const std::string& out) { return nlohmann::json::parse(std::ifstream(dir / out / "summary.json")); };
  // The file's limit: the event would pass it.
  ASSERT_EQ(run("", "a", ""), 3) << "the 14 daughters would pass 10";
  EXPECT_EQ(summary("a")["breakage"]["events"], 0);
  EXPECT_NE(run("", "a", " --resume --max-particles 14"), 0) << "a blowup checkpoint is for diagnosis only";
  // Interrupted at step 1000, before the event (step 4625 above), then resumed with 14.
  ASSERT_EQ(run("FRMDEM_STOP_AT_STEP=1000", "b", ""), 130);
  EXPECT_EQ(summary("b")["status"], "interrupted");
  ASSERT_EQ(run("", "b", " --resume --max-particles 14"), 0);
  const auto s = summary("b");
  EXPECT_EQ(s["breakage"]["events"], 1);
  EXPECT_EQ(s["particles"], 14);
  std::ifstream lg(dir / "b" / "log.txt");
  const std::string log((std::istreambuf_iterator<char>(lg)), std::istreambuf_iterator<char>());
  EXPECT_NE(log.find("breakage.max_particles = 14 from the command line (the file says 10"), std::string::npos)
      << log;
  // A fresh run with the higher limit from the start ends the same.
  ASSERT_EQ(run("", "c", " --max-particles 14"), 0);
  EXPECT_EQ(summary("c")["breakage"]["first_event"]["step"], s["breakage"]["first_event"]["step"]);
  EXPECT_EQ(summary("c")["breakage"]["first_event"]["value"], s["breakage"]["first_event"]["value"]);
  EXPECT_FALSE(fs::exists(dir / "c" / "checkpoint.resumable"));
  // Interrupted at step 1000, resumed with the file's limit: the blow-up keeps
  // the step-1000 checkpoint beside its own, and the message says how to use it.
  ASSERT_EQ(run("FRMDEM_STOP_AT_STEP=1000", "d", ""), 130);
  ASSERT_EQ(run("", "d", " --resume"), 3);
  ASSERT_TRUE(fs::exists(dir / "d" / "checkpoint.resumable" / "state.yaml"));
  EXPECT_EQ(run("", "d", " --resume --max-particles 14"), 2) << "checkpoint/ is the blow-up's";
  std::ifstream cl(dir / "cmd.log");
  const std::string cmdlog((std::istreambuf_iterator<char>(cl)), std::istreambuf_iterator<char>());
  EXPECT_NE(cmdlog.find("The last resumable checkpoint before it is " + (dir / "d" / "checkpoint.resumable").string()),
            std::string::npos)
      << cmdlog;
  fs::remove_all(dir / "d" / "checkpoint");
  fs::rename(dir / "d" / "checkpoint.resumable", dir / "d" / "checkpoint");
  ASSERT_EQ(run("", "d", " --resume --max-particles 14"), 0);
  EXPECT_EQ(summary("d")["breakage"]["first_event"]["step"], s["breakage"]["first_event"]["step"]);
  EXPECT_EQ(summary("d")["breakage"]["first_event"]["value"], s["breakage"]["first_event"]["value"]);
  EXPECT_EQ(summary("d")["particles"], 14);
  fs::remove_all(dir);
}
