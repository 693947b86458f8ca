// Regression: examples/triaxial_quick.yaml against a stored reference time
// series. DEM is chaotic: a change of summation order alone (the particles
// re-sorted every 49 neighbour builds instead of 50) moves q/p by 7 % and the
// volumetric strain by 0.007 at 30 % axial strain. So the reference is the
// mean and standard deviation of five runs that differ only so (sort_every 48
// to 52), of smoothed curves at fixed axial strains, and a run must stay
// within 4 standard deviations of the mean, and never tighter than q/p within
// 5 % (relative) and the volumetric strain within 0.003; the initial void
// ratio within 0.005. A change of physics moves the early points, where the
// five agree to four digits.
// Regenerate after an intended change: FRMDEM_UPDATE_REFERENCE=1 build/bin/frmdem_tests
//   --gtest_filter='TriaxialRegression.*' (and say why in the commit).
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <unistd.h>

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

namespace {
// Runs the quick example (with `neighbor: {sort_every: N}` when N > 0) into
// dir; returns its smoothed curve and initial void ratio.
std::vector<Point> run_quick(const fs::path& dir, const std::vector<double>& targets, int sort_every, double& e0) {
  fs::remove_all(dir);
  std::string file = "examples/triaxial_quick.yaml";
  if (sort_every > 0) {
    std::ifstream in(fs::path(FRMDEM_SOURCE_DIR) / file);
    std::stringstream text;
    text << in.rdbuf();
    std::string y = text.str();
    const std::string at = "\ngravity:";
    y.insert(y.find(at) + 1, "neighbor: {sort_every: " + std::to_string(sort_every) + "}\n");
    file = dir.string() + ".yaml";
    std::ofstream(file) << y;
  }
  const std::string cmd = "cd '" FRMDEM_SOURCE_DIR "' && '" FRMDEM_BINARY_DIR "/bin/frmdem' run '" + file +
                          "' --quiet --out '" + dir.string() + "' > '" + dir.string() + ".log' 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << "see " << dir.string() << ".log";
  const auto summary = nlohmann::json::parse(std::ifstream(dir / "summary.json"));
  e0 = summary["specimen"]["initial_void_ratio"];
  auto out = smoothed(dir / "timeseries.csv", targets);
  fs::remove_all(dir);
  return out;
}
}  // namespace

TEST(TriaxialRegression, QuickTriaxialFollowsTheStoredReference) {
  const fs::path dir = fs::temp_directory_path() / ("frmdem_regression_" + std::to_string(getpid()));
  const std::vector<double> targets = {0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.295};
  const fs::path ref_path = fs::path(FRMDEM_SOURCE_DIR) / "tests" / "data" / "triaxial_quick_reference.csv";
  double e0 = 0;

  if (std::getenv("FRMDEM_UPDATE_REFERENCE")) {
    std::vector<std::vector<Point>> runs;
    for (int se = 48; se <= 52; ++se) runs.push_back(run_quick(dir, targets, se, e0));
    std::ofstream ref(ref_path);
    ref << "axial_strain,q_over_p,volumetric_strain,q_over_p_sd,volumetric_strain_sd\n";
    for (std::size_t k = 0; k < targets.size(); ++k) {
      double mq = 0, me = 0, sq = 0, se = 0;
      for (const auto& r : runs) {
        mq += r[k].q_over_p / runs.size();
        me += r[k].volumetric / runs.size();
      }
      for (const auto& r : runs) {
        sq += (r[k].q_over_p - mq) * (r[k].q_over_p - mq) / (runs.size() - 1);
        se += (r[k].volumetric - me) * (r[k].volumetric - me) / (runs.size() - 1);
      }
      ref << fmt_double(targets[k]) << ',' << fmt_double(mq) << ',' << fmt_double(me) << ','
          << fmt_double(std::sqrt(sq)) << ',' << fmt_double(std::sqrt(se)) << '\n';
    }
    GTEST_SKIP() << "reference rewritten: " << ref_path;
  }
  const auto now = run_quick(dir, targets, 0, e0);
  std::ifstream ref(ref_path);
  ASSERT_TRUE(ref) << "no reference at " << ref_path;
  std::string line;
  std::getline(ref, line);
  std::size_t k = 0;
  while (std::getline(ref, line)) {
    double ea, qp, ev, sqp, sev;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf", &ea, &qp, &ev, &sqp, &sev), 5);
    ASSERT_LT(k, now.size());
    EXPECT_DOUBLE_EQ(now[k].strain, ea);
    const double tol_qp = std::max(0.05 * qp, 4 * sqp), tol_ev = std::max(0.003, 4 * sev);
    std::printf("[ measured ] axial strain %.3f: q/p %.4f (reference %.4f +- %.4f), eps_v %.5f (reference %.5f +- "
                "%.5f)\n",
                ea, now[k].q_over_p, qp, tol_qp, now[k].volumetric, ev, tol_ev);
    EXPECT_NEAR(now[k].q_over_p, qp, tol_qp) << "q/p at axial strain " << ea;
    EXPECT_NEAR(now[k].volumetric, ev, tol_ev) << "volumetric strain at axial strain " << ea;
    ++k;
  }
  EXPECT_EQ(k, targets.size());
  EXPECT_NEAR(e0, 0.63, 0.005);
}
