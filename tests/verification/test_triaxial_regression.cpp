// Regression: examples/triaxial_quick.yaml against a stored reference time
// series. DEM is chaotic, so the comparison is of smoothed curves at fixed
// axial strains, with tolerances that a change of summation order passes and
// a change of physics does not: q/p within 5 % (relative), volumetric strain
// within 0.003, the initial void ratio within 0.005.
// Regenerate after an intended change: FRMDEM_UPDATE_REFERENCE=1 build/bin/frmdem_tests
//   --gtest_filter='TriaxialRegression.*' (and say why in the commit).
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace fs = std::filesystem;

namespace {

struct Point {
  double strain, q_over_p, volumetric;
};

// Mean of q/p (boundary stresses) and volumetric strain within +-0.5 % axial strain of each target.
std::vector<Point> smoothed(const fs::path& csv, const std::vector<double>& targets) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::map<std::string, int> col;
  {
    std::stringstream ss(line);
    int k = 0;
    for (std::string c; std::getline(ss, c, ',');) col[c] = k++;
  }
  std::vector<std::vector<std::string>> rows;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (cells[col.at("stage")] == "shear") rows.push_back(cells);
  }
  std::vector<Point> out;
  for (double t : targets) {
    double n = 0, qp = 0, ev = 0;
    for (const auto& r : rows) {
      const double ea = std::stod(r[col.at("axial_strain")]);
      if (std::abs(ea - t) > 0.005) continue;
      qp += std::stod(r[col.at("q_boundary")]) / std::stod(r[col.at("p_boundary")]);
      ev += std::stod(r[col.at("volumetric_strain")]);
      ++n;
    }
    out.push_back({t, n ? qp / n : NAN, n ? ev / n : NAN});
  }
  return out;
}

std::string fmt_double(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

}  // namespace

TEST(TriaxialRegression, QuickTriaxialFollowsTheStoredReference) {
  const fs::path dir = fs::temp_directory_path() / ("frmdem_regression_" + std::to_string(getpid()));
  fs::remove_all(dir);
  const std::string cmd = "cd '" FRMDEM_SOURCE_DIR "' && '" FRMDEM_BINARY_DIR
                          "/bin/frmdem' run examples/triaxial_quick.yaml --quiet --out '" +
                          dir.string() + "' > '" + dir.string() + ".log' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << dir.string() << ".log";
  const std::vector<double> targets = {0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.295};
  const auto now = smoothed(dir / "timeseries.csv", targets);
  const auto summary = nlohmann::json::parse(std::ifstream(dir / "summary.json"));
  const double e0 = summary["specimen"]["initial_void_ratio"];
  const fs::path ref_path = fs::path(FRMDEM_SOURCE_DIR) / "tests" / "data" / "triaxial_quick_reference.csv";

  if (std::getenv("FRMDEM_UPDATE_REFERENCE")) {
    std::ofstream ref(ref_path);
    ref << "axial_strain,q_over_p,volumetric_strain\n";
    for (const auto& p : now) ref << fmt_double(p.strain) << ',' << fmt_double(p.q_over_p) << ','
                                  << fmt_double(p.volumetric) << '\n';
    GTEST_SKIP() << "reference rewritten: " << ref_path;
  }
  std::ifstream ref(ref_path);
  ASSERT_TRUE(ref) << "no reference at " << ref_path;
  std::string line;
  std::getline(ref, line);
  std::size_t k = 0;
  while (std::getline(ref, line)) {
    double ea, qp, ev;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf", &ea, &qp, &ev), 3);
    ASSERT_LT(k, now.size());
    EXPECT_DOUBLE_EQ(now[k].strain, ea);
    std::printf("[ measured ] axial strain %.3f: q/p %.4f (reference %.4f), eps_v %.5f (reference %.5f)\n", ea,
                now[k].q_over_p, qp, now[k].volumetric, ev);
    EXPECT_NEAR(now[k].q_over_p / qp, 1.0, 0.05) << "q/p at axial strain " << ea;
    EXPECT_NEAR(now[k].volumetric, ev, 0.003) << "volumetric strain at axial strain " << ea;
    ++k;
  }
  EXPECT_EQ(k, targets.size());
  EXPECT_NEAR(e0, 0.63, 0.005);
  fs::remove_all(dir);
}
