// The triaxial protocol through the run driver: servo accuracy, strain
// bookkeeping, Love-Weber stress against the boundaries, and an analytic
// isotropic compression of a simple cubic packing.
#include "frmdem_test/support.hpp"

#include <frmdem/measure/measure.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

using namespace frmdem;
namespace fs = std::filesystem;

namespace {

using Table = std::vector<std::map<std::string, std::string>>;

Table read_csv(const fs::path& p) {
  std::ifstream in(p);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> cols;
  for (std::stringstream ss(line); std::getline(ss, line, ',');) cols.push_back(line);
  Table t;
  std::string row;
  while (std::getline(in, row)) {
    std::map<std::string, std::string> m;
    std::stringstream ss(row);
    for (const auto& c : cols) {
      std::string cell;
      std::getline(ss, cell, ',');
      m[c] = cell;
    }
    t.push_back(m);
  }
  return t;
}

double num(const std::map<std::string, std::string>& r, const std::string& k) { return std::stod(r.at(k)); }

// A small triaxial: 400 spheres of 1-3 mm in 10 mm x 20 mm, sigma_3 = 200 kPa, 6 % axial strain.
// Frictionless walls before the shear, so that top and bottom carry the same
// stress and the boundary stresses are the specimen's (wall friction makes
// the platens differ; the Love-Weber average then lies between them).
const char* kSmallTriaxial = R"(name: small_triaxial
seed: 5
material: {density: 2790 kg/m^3, shear_modulus: 0.08 GPa, poisson_ratio: 0.3, friction: 0.57, restitution: 0.5}
gravity: [0, 0, 0]
particles:
  generate:
    count: 400
    grading: {sizes: [1 mm, 1.5 mm, 2 mm, 2.5 mm, 3 mm], passing: [0 %, 20 %, 45 %, 75 %, 100 %]}
    scale: 0.65
    region: {shape: cylinder, radius: 5.5 mm, z_min: 0 mm, z_max: 20 mm}
boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], area_from: wall}
  - {name: top, type: platen, point: [0, 0, 20 mm], normal: [0, 0, -1], area_from: wall}
  - {name: wall, type: servo_cylinder, radius: 5.5 mm, height_between: "bottom, top"}
specimen: {bottom: bottom, top: top, lateral: wall}
protocol:
  - name: generate
    friction: 0.1
    wall_friction: 0
    local_damping: 0.3
    boundaries:
      wall: {mode: fixed}
    grow: {void_ratio: 0.63, steps: 8000}
    stop: {steps: 15000}
    output: {every: 2 ms}
  - name: consolidate
    wall_friction: 0
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 200 kPa}
      wall: {mode: servo, stress: 200 kPa}
    stop: {time: 0.1 s, settled: {stress: 0.005, unbalanced_force: 0.005, after: 5 ms}}
    output: {every: 1 ms}
  - name: shear                    # no rate given: the default, I = 1e-3
    boundaries:
      wall: {mode: servo, stress: 200 kPa}
    stop: {time: 1 s, axial_strain: 6 %}
    output: {every: 0.1 ms}
)";

struct SmallRun {
  fs::path dir;
  Table rows;
  nlohmann::json summary;
};

SmallRun run_small(const std::string& yaml, const std::string& tag) {
    SmallRun r;
    r.dir = fs::temp_directory_path() / ("frmdem_triaxial_" + tag + std::to_string(getpid()));
    fs::remove_all(r.dir);
    fs::create_directories(r.dir);
    std::ofstream(r.dir / "t.yaml") << yaml;
    const std::string cmd = "cd '" + r.dir.string() + "' && '" FRMDEM_BINARY_DIR
                            "/bin/frmdem' run t.yaml --out out --quiet --threads 1 > log 2>&1";
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("small triaxial run failed, see " + r.dir.string());
    r.rows = read_csv(r.dir / "out" / "timeseries.csv");
    r.summary = nlohmann::json::parse(std::ifstream(r.dir / "out" / "summary.json"));
    return r;
}

const SmallRun& small_run() {
  static SmallRun run = run_small(kSmallTriaxial, "cyl");
  return run;
}

double worst_sigma3_error(const SmallRun& r, double target, std::size_t& rows) {
  double worst = 0;
  rows = 0;
  for (const auto& row : r.rows) {
    if (row.at("stage") != "shear" || num(row, "axial_strain") < 0.002) continue;  // after the start-up transient
    worst = std::max(worst, std::abs(num(row, "sigma_3") / target - 1));
    ++rows;
  }
  return worst;
}

}  // namespace

TEST(Triaxial, GenerationReachesTheTargetVoidRatio) {
  const auto& r = small_run();
  EXPECT_NEAR(r.summary["specimen"]["initial_void_ratio"].get<double>(), 0.63, 0.005);
  EXPECT_EQ(r.summary["stages"][1]["end_reason"], "settled") << "consolidation never held its stresses";
  // The grading by mass: 400 spheres drawn at random, grown by (443/400)^(1/3) = 1.035 to reach e = 0.63
  // in this volume, so the curve moves by a few percent passing.
  const auto& g = r.summary["specimen"]["grading"];
  ASSERT_EQ(g["passing_achieved"].size(), 5u);
  for (std::size_t k = 0; k < 5; ++k)
    EXPECT_NEAR(g["passing_achieved"][k].get<double>(), g["passing_requested"][k].get<double>(), 0.08) << k;
}

TEST(Triaxial, MembraneInServoModeHoldsSigma3WithinOnePercentThroughAShortShear) {
  // The same file with the lateral boundary's type changed (the one change a
  // user makes), a shorter consolidation (the membrane costs more per step)
  // and 2 % of shear.
  std::string yaml = kSmallTriaxial;
  yaml.replace(yaml.find("type: servo_cylinder"), 20, "type: membrane");
  const std::string long_stop = "stop: {time: 0.1 s, settled";
  yaml.replace(yaml.find(long_stop), long_stop.size(), "stop: {time: 0.02 s, settled");
  yaml.replace(yaml.find("axial_strain: 6 %"), 17, "axial_strain: 2 %");
  const SmallRun r = run_small(yaml, "mem");
  std::size_t n = 0;
  const double worst = worst_sigma3_error(r, 2e5, n);
  std::printf("[ measured ] membrane: largest sigma_3 error through the shear %.3f %% over %zu rows\n", 100 * worst,
              n);
  EXPECT_GT(n, 30u);
  EXPECT_LT(worst, 0.01);
  // The specimen volume is the membrane's own: it bulges, so it differs from pi R^2 H.
  EXPECT_EQ(r.summary["status"], "completed");
  fs::remove_all(r.dir);
}

TEST(Triaxial, ServoCylinderHoldsSigma3WithinOnePercentThroughTheShear) {
  const auto& r = small_run();
  std::size_t n = 0;
  const double worst = worst_sigma3_error(r, 2e5, n);
  std::printf("[ measured ] servo_cylinder: largest sigma_3 error through the shear %.3f %% over %zu rows\n",
              100 * worst, n);
  EXPECT_GT(n, 100u);
  EXPECT_LT(worst, 0.01);
}

TEST(Triaxial, VolumetricStrainFromBoundariesMatchesTheVoidRatioChange) {
  // Without breakage the solid volume is constant: 1 - eps_v = (1 + e) / (1 + e0).
  const auto& r = small_run();
  double e0 = -1, worst = 0;
  std::size_t n = 0;
  for (const auto& row : r.rows) {
    if (row.at("stage") != "shear") continue;
    if (e0 < 0) e0 = num(row, "void_ratio");
    const double from_e = 1 - (1 + num(row, "void_ratio")) / (1 + e0);
    worst = std::max(worst, std::abs(num(row, "volumetric_strain") - from_e));
    ++n;
  }
  EXPECT_GT(n, 100u);
  EXPECT_LT(worst, 1e-12);
  // And the specimen really changed volume, so the check is not empty.
  EXPECT_GT(std::abs(num(r.rows.back(), "volumetric_strain")), 1e-3);
}

TEST(Triaxial, LoveWeberStressAgreesWithTheBoundariesInEquilibriumWithinThreePercent) {
  const auto& r = small_run();
  const auto* last = &r.rows.front();
  for (const auto& row : r.rows)
    if (row.at("stage") == "consolidate") last = &row;
  const double s1 = num(*last, "sigma_1"), s3 = num(*last, "sigma_3");
  const double lzz = num(*last, "lw_zz"), lxy = 0.5 * (num(*last, "lw_xx") + num(*last, "lw_yy"));
  std::printf("[ measured ] end of consolidation: Love-Weber zz %.0f vs sigma_1 %.0f Pa, (xx+yy)/2 %.0f vs sigma_3 %.0f\n",
              lzz, s1, lxy, s3);
  EXPECT_NEAR(lzz / s1, 1.0, 0.03);
  EXPECT_NEAR(lxy / s3, 1.0, 0.03);
  EXPECT_NEAR(num(*last, "p") / num(*last, "p_boundary"), 1.0, 0.03);
}

TEST(Triaxial, SummaryReportsPeakCriticalWindowAndTheInertialNumberRunAt) {
  const auto& r = small_run();
  const auto& sp = r.summary["specimen"];
  EXPECT_GT(sp["peak_q"].get<double>(), 0.5 * 2e5);  // a frictional packing: q peaks well above zero
  EXPECT_LE(sp["max_inertial_number"].get<double>(), 1e-3 * 1.0001);
  EXPECT_GT(sp["max_inertial_number"].get<double>(), 5e-4);
  EXPECT_DOUBLE_EQ(sp["sigma_3"].get<double>(), 2e5);
}

TEST(IsotropicCompression, SimpleCubicPackingFollowsHertzWithinTwoPercent) {
  // n x n x n equal frictionless spheres on a simple cubic lattice in a box of
  // six servo platens. Under sigma each contact carries F = sigma (2R)^2, so a
  // row of n spheres shortens by (n - 1) pair overlaps and 2 wall overlaps:
  // L = 2 n R - (n - 1) (F / k_pp)^(2/3) - 2 (F / k_pw)^(2/3),
  // k_pp = 4/3 E* sqrt(R/2), k_pw = 4/3 E* sqrt(R).
  const int n = 4;
  const double R = 1e-3, L0 = 2 * n * R;
  KernelSettings k;
  k.material.friction = 0;
  k.material.restitution = 0.3;
  k.material.local_damping = 0.5;
  k.gravity = Vec3::Zero();
  Simulation sim(k);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b)
      for (int c = 0; c < n; ++c) {
        ParticleInit p;
        p.radius = R;
        p.density = 2790;
        p.pos = Vec3((2 * a + 1) * R, (2 * b + 1) * R, (2 * c + 1) * R);
        sim.add_particle(p);
      }
  const double area = L0 * L0;
  for (int d = 0; d < 3; ++d) {
    Vec3 nrm = Vec3::Zero();
    nrm[d] = 1;
    Vec3 far = Vec3::Zero();
    far[d] = L0;
    auto pl = [&](const Vec3& x, const Vec3& nv) {
      return fmt::format("{{point: [{}, {}, {}], normal: [{}, {}, {}], friction: 0, area: {}}}", x.x(), x.y(), x.z(),
                         nv.x(), nv.y(), nv.z(), area);
    };
    sim.add_boundary(fmt::format("lo{}", d), test::make_boundary("platen", pl(Vec3::Zero(), nrm)));
    sim.add_boundary(fmt::format("hi{}", d), test::make_boundary("platen", pl(far, -nrm)));
  }
  sim.init();
  const double estar = k.material.e_star();
  const double kpp = 4.0 / 3.0 * estar * std::sqrt(R / 2), kpw = 4.0 / 3.0 * estar * std::sqrt(R);
  for (double sigma : {1e5, 1e6}) {
    for (std::size_t b = 0; b < sim.boundary_count(); ++b)
      sim.boundary(b).control(test::controls("platen", fmt::format("{{mode: servo, stress: {}}}", sigma)));
    for (int s = 0; s < 60000; ++s) sim.step();
    const double F = sigma * 4 * R * R;
    const double L = L0 - (n - 1) * std::pow(F / kpp, 2.0 / 3.0) - 2 * std::pow(F / kpw, 2.0 / 3.0);
    const double strain_theory = (L0 - L) / L0;
    for (int d = 0; d < 3; ++d) {
      const double lo = sim.boundary(2 * d).geometry("xyz"[d] == 'x' ? "x" : (d == 1 ? "y" : "z"));
      const double hi = sim.boundary(2 * d + 1).geometry(d == 0 ? "x" : (d == 1 ? "y" : "z"));
      const double strain = (L0 - (hi - lo)) / L0;
      std::printf("[ measured ] simple cubic at %.0f kPa, axis %d: strain %.6e (Hertz %.6e), stress %.1f kPa\n",
                  sigma / 1e3, d, strain, strain_theory, sim.boundary(2 * d + 1).state().stress / 1e3);
      EXPECT_NEAR(strain / strain_theory, 1.0, 0.02) << "axis " << d << " at " << sigma;
      EXPECT_NEAR(sim.boundary(2 * d + 1).state().stress / sigma, 1.0, 0.01);
    }
  }
}
