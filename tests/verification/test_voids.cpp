// Void fields (core/src/io/voids.cpp) on arrangements with known answers: one
// sphere in a box, simple cubic and FCC packings of touching spheres; and a
// run with `output.voids` whose .vdb is read back with OpenVDB.
#include "../cli_support.hpp"
#include <frmdem/io/voids.hpp>

#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using frmdem::Vec3;
namespace voids = frmdem::voids;

namespace {

constexpr double kPi = std::numbers::pi;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Spheres of radius r on the points a (i + b) of a lattice with basis b, i in [0, n)^3.
void lattice(double a, double r, int n, const std::vector<Vec3>& basis, std::vector<Vec3>& pos,
             std::vector<double>& rad) {
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k)
        for (const Vec3& b : basis) {
          pos.push_back(a * (Vec3(i, j, k) + b));
          rad.push_back(r);
        }
}

}  // namespace

// One sphere of radius R at the centre of a cube of side L: porosity
// 1 - (4/3) pi R^3 / L^3; the farthest pore point is the corner, at
// sqrt(3) L / 2 - R; for d <= L/2 - R the void within distance d of the
// sphere is the shell (4/3) pi ((R + d)^3 - R^3).
TEST(Voids, OneSphereInABoxPorosityCornerDistanceAndDistribution) {
  const double R = 1e-3, L = 4e-3, h = L / 160;
  const std::vector<Vec3> pos{Vec3::Zero()};
  const std::vector<double> rad{R};
  voids::Region region;
  region.shape = voids::Region::Shape::Box;
  region.lo = Vec3::Constant(-L / 2);
  region.hi = Vec3::Constant(L / 2);
  voids::Options opt;
  opt.voxel = h;
  const auto t0 = std::chrono::steady_clock::now();
  const voids::Fields f = voids::compute(pos, rad, region, opt);
  const double wall = seconds_since(t0);
  const voids::Stats& s = f.stats;

  ASSERT_EQ(s.region_voxels, 160ull * 160 * 160) << "a box of whole voxels is tiled exactly";
  EXPECT_NEAR(s.region_volume / (L * L * L), 1.0, 1e-12);
  const double v_sphere = 4.0 / 3.0 * kPi * R * R * R;
  const double phi = 1 - v_sphere / (L * L * L);
  EXPECT_NEAR(s.solid_volume / v_sphere, 1.0, 0.01);
  EXPECT_NEAR(s.porosity / phi, 1.0, 0.01);
  // The farthest void voxel centre is half a voxel in from the corner.
  const double corner = std::sqrt(3.0) * L / 2 - R;
  const double corner_voxel = std::sqrt(3.0) * (L / 2 - h / 2) - R;
  EXPECT_NEAR(s.distance_max / corner, 1.0, 0.01);
  EXPECT_NEAR(s.distance_max / corner_voxel, 1.0, 0.005) << "fast sweeping beyond the exact band (measured 0.31 %)";
  EXPECT_GT(s.extended_voxels, 0u) << "the corners lie beyond one radius: this case checks the extension";
  EXPECT_EQ(s.components, 1u);
  EXPECT_DOUBLE_EQ(s.largest_component_fraction, 1.0);

  // Distribution: the fraction of the void within d of the sphere, from the
  // histogram (whole bins up to L/2 - R) and from the grid itself.
  const double void_true = L * L * L - v_sphere;
  auto shell = [&](double d) { return 4.0 / 3.0 * kPi * (std::pow(R + d, 3) - R * R * R) / void_true; };
  std::uint64_t total = 0;
  for (auto c : s.histogram) total += c;
  EXPECT_EQ(total, s.void_voxels);
  std::uint64_t below = 0;
  std::size_t b = 0;
  for (; b < s.histogram.size() && s.histogram_edges[b + 1] <= L / 2 - R; ++b) below += s.histogram[b];
  ASSERT_GT(b, 10u);
  const double edge = s.histogram_edges[b];
  const double hist_frac = double(below) / double(s.void_voxels);
  EXPECT_NEAR(hist_frac / shell(edge), 1.0, 0.01) << "histogram up to " << edge;
  std::printf("[ measured ] one sphere R = %.3g mm in a %.3g mm box, voxel %.4g mm (R/h = %.0f), %.2f s: porosity %.5f "
              "vs %.5f (%.3f %%), solid volume %.3f %% off; largest distance %.5f mm vs corner %.5f mm (%.3f %%; "
              "%.3f %% from the corner voxel centre); void within %.4f mm: %.5f vs %.5f (%.3f %%)\n",
              R * 1e3, L * 1e3, h * 1e3, R / h, wall, s.porosity, phi, 100 * (s.porosity / phi - 1),
              100 * (s.solid_volume / v_sphere - 1), s.distance_max * 1e3, corner * 1e3,
              100 * (s.distance_max / corner - 1), 100 * (s.distance_max / corner_voxel - 1), edge * 1e3, hist_frac,
              shell(edge), 100 * (hist_frac / shell(edge) - 1));
  double worst = 0;
  std::vector<float> d;
  for (auto it = f.pore_distance->tree().cbeginValueOn(); it; ++it) d.push_back(*it);
  std::sort(d.begin(), d.end());
  for (double x : {0.1e-3, 0.25e-3, 0.5e-3, 0.75e-3, 1.0e-3}) {
    const double frac = double(std::upper_bound(d.begin(), d.end(), float(x)) - d.begin()) / double(d.size());
    EXPECT_NEAR(frac / shell(x), 1.0, 0.01) << "d = " << x;
    worst = std::max(worst, std::abs(frac / shell(x) - 1));
  }
  std::printf("[ measured ] one sphere: distance distribution at d = 0.1 .. 1 mm, worst %.3f %% off the analytic "
              "shell fraction; median %.4f mm, mean %.4f mm\n",
              100 * worst, s.distance_median * 1e3, s.distance_mean * 1e3);
  // The grids carry their names and the level set is negative inside.
  EXPECT_EQ(f.level_set->getName(), "level_set");
  EXPECT_EQ(f.level_set->getGridClass(), openvdb::GRID_LEVEL_SET);
  EXPECT_LT(f.level_set->tree().getValue(openvdb::Coord(80, 80, 80)), 0.f);
}

// Simple cubic packing of touching spheres: porosity 1 - pi/6; the void is
// one connected region; its largest distance to the solid is at the cube
// centres, (sqrt(3) - 1) R. The default region (bounding box shrunk by R)
// runs from the first to the last layer of centres: 3 x 3 x 3 whole cells.
TEST(Voids, SimpleCubicPackingPorosityOneComponentAndCubeCentreDistance) {
  const double R = 1e-3;
  std::vector<Vec3> pos;
  std::vector<double> rad;
  lattice(2 * R, R, 4, {Vec3(0.5, 0.5, 0.5)}, pos, rad);
  voids::Options opt;
  opt.voxel = R / 20.5;  // cube centres fall on voxel centres
  opt.cell = 2 * R;      // one unit cell per porosity cell
  const auto t0 = std::chrono::steady_clock::now();
  const voids::Fields f = voids::compute(pos, rad, voids::Region{}, opt);
  const double wall = seconds_since(t0);
  const voids::Stats& s = f.stats;
  EXPECT_NEAR(s.region_volume / std::pow(6 * R, 3), 1.0, 1e-9);
  const double phi = 1 - kPi / 6;
  const double dmax = (std::sqrt(3.0) - 1) * R;
  EXPECT_NEAR(s.porosity / phi, 1.0, 0.01);
  EXPECT_NEAR(s.distance_max / dmax, 1.0, 0.01);
  EXPECT_EQ(s.components, 1u);
  EXPECT_DOUBLE_EQ(s.largest_component_fraction, 1.0);
  EXPECT_EQ(s.extended_voxels, 0u) << "a band of one radius covers the pores of a packing: distances are exact";
  // Every unit cell has the same porosity.
  double lo = 1, hi = 0;
  std::size_t cells = 0;
  for (auto it = f.porosity->tree().cbeginValueOn(); it; ++it, ++cells) {
    lo = std::min<double>(lo, *it);
    hi = std::max<double>(hi, *it);
  }
  EXPECT_EQ(cells, 27u);
  EXPECT_NEAR(lo / phi, 1.0, 0.01);
  EXPECT_NEAR(hi / phi, 1.0, 0.01);
  std::printf("[ measured ] simple cubic, 64 spheres, voxel R/20.5, %.2f s: porosity %.5f vs 1 - pi/6 = %.5f (%.3f %%), "
              "27 cells %.5f .. %.5f; largest distance %.5f R vs (sqrt3 - 1) R = %.5f R (%.3f %%); %llu void "
              "component(s); median distance %.4f R\n",
              wall, s.porosity, phi, 100 * (s.porosity / phi - 1), lo, hi, s.distance_max / R, dmax / R,
              100 * (s.distance_max / dmax - 1), (unsigned long long)s.components, s.distance_median / R);
}

// FCC packing of touching spheres (a = 2 sqrt2 R): porosity 1 - pi / (3 sqrt2);
// the largest pores are the octahedral holes, (sqrt2 - 1) R from the solid.
TEST(Voids, FccPackingPorosityAndOctahedralHole) {
  const double R = 1e-3, a = 2 * std::sqrt(2.0) * R;
  std::vector<Vec3> pos;
  std::vector<double> rad;
  lattice(a, R, 4, {Vec3(0, 0, 0), Vec3(0.5, 0.5, 0), Vec3(0.5, 0, 0.5), Vec3(0, 0.5, 0.5)}, pos, rad);
  voids::Region region;
  region.shape = voids::Region::Shape::Box;
  region.lo = Vec3::Constant(a);
  region.hi = Vec3::Constant(3 * a);  // 2 x 2 x 2 whole cells, inside the packing
  voids::Options opt;
  opt.voxel = a / 61;  // the cell body centres (octahedral holes) fall on voxel centres
  const auto t0 = std::chrono::steady_clock::now();
  const voids::Fields f = voids::compute(pos, rad, region, opt);
  const double wall = seconds_since(t0);
  const voids::Stats& s = f.stats;
  const double phi = 1 - kPi / (3 * std::sqrt(2.0));
  const double dmax = (std::sqrt(2.0) - 1) * R;
  EXPECT_NEAR(s.porosity / phi, 1.0, 0.01);
  EXPECT_NEAR(s.distance_max / dmax, 1.0, 0.01);
  EXPECT_EQ(s.components, 1u);
  std::printf("[ measured ] FCC, 256 spheres, voxel a/61 = R/%.1f, %.2f s: porosity %.5f vs 1 - pi/(3 sqrt2) = %.5f "
              "(%.3f %%); largest distance %.5f R vs (sqrt2 - 1) R = %.5f R (%.3f %%); %llu void component(s)\n",
              R / opt.voxel, wall, s.porosity, phi, 100 * (s.porosity / phi - 1), s.distance_max / R, dmax / R,
              100 * (s.distance_max / dmax - 1), (unsigned long long)s.components);
}

// Six spheres at +-1.2 R on the axes overlap their neighbours (1.70 R apart)
// and seal a cavity at the centre (0.2 R from each surface on the axes, 0.49 R
// along the diagonals, walls 0.4 R thick): the void is two components.
// Six spheres at +-1.2 R on the axes seal a cavity at the centre (a ray along
// a cube diagonal passes 0.98 R from the nearest centre): two pores. Where
// the spheres nearly meet, single voxel centres fall just outside them: an
// independent labelling of the same lattice (scipy.ndimage.label, 6-connected)
// finds 26 components, 24 of them one voxel. Those are specks, not pores.
TEST(Voids, SealedPoreIsItsOwnComponent) {
  const double R = 1e-3;
  std::vector<Vec3> pos;
  std::vector<double> rad;
  for (int a = 0; a < 3; ++a)
    for (double sgn : {-1.0, 1.0}) {
      Vec3 x = Vec3::Zero();
      x[a] = sgn * 1.2 * R;
      pos.push_back(x);
      rad.push_back(R);
    }
  voids::Region region;
  region.shape = voids::Region::Shape::Box;
  region.lo = Vec3::Constant(-3 * R);
  region.hi = Vec3::Constant(3 * R);
  voids::Options opt;
  opt.voxel = R / 20;
  const voids::Stats s = voids::compute(pos, rad, region, opt).stats;
  EXPECT_EQ(s.components, 2u);
  EXPECT_EQ(s.specks, 24u);
  const double cavity = double(s.void_voxels) * (1 - s.largest_component_fraction) - double(s.specks);
  EXPECT_GT(cavity, 100);
  EXPECT_LT(cavity, 20000);
  std::printf("[ measured ] sealed cavity, voxel R/20: %llu pores and %llu one-voxel specks; the cavity %.0f voxels "
              "(%.4f R^3)\n",
              (unsigned long long)s.components, (unsigned long long)s.specks, cavity,
              cavity * std::pow(opt.voxel / R, 3));
}

namespace {

using Cli = frmdem::test::CliResult;
using frmdem::test::run_cli;

// 27 touching spheres of R = 1 mm in simple cubic order, at rest, no gravity.
const char* kRun = R"(name: voids_run
gravity: [0, 0, 0]
time_step: {fixed: 1e-6 s}
particles: {from: sc.xyzr}
protocol:
  - name: rest
    stop: {steps: 20}
    output: {every: 5 us}
output:
  vtk: false
  voids: {every: 10 us, voxel: 0.05 mm, cell: 2 mm, bins: 20}
)";

std::vector<std::map<std::string, std::string>> read_csv(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> cols;
  for (std::stringstream ss(line); std::getline(ss, line, ',');) cols.push_back(line);
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    std::map<std::string, std::string> row;
    std::stringstream ss(line);
    std::string cell;
    for (std::size_t k = 0; std::getline(ss, cell, ','); ++k) row[k < cols.size() ? cols[k] : "?"] = cell;
    rows.push_back(row);
  }
  return rows;
}

fs::path scratch(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("frmdem_voids_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  std::ofstream xyzr(d / "sc.xyzr");
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) xyzr << (2 * i + 1) * 1e-3 << ' ' << (2 * j + 1) * 1e-3 << ' ' << (2 * k + 1) * 1e-3 << " 1e-3\n";
  return d;
}

}  // namespace

TEST(Voids, RunWritesVdbFramesAndCsvRows) {
  const fs::path d = scratch("run");
  std::ofstream(d / "t.yaml") << kRun;
  const auto t0 = std::chrono::steady_clock::now();
  const Cli r = run_cli("run t.yaml --out out --quiet --threads 1", d);
  const double wall = seconds_since(t0);
  ASSERT_EQ(r.code, 0) << r.out;
  // Frames at the stage start, 10 us and 20 us (the stage end is the same step as the last).
  const auto rows = read_csv(d / "out" / "voids" / "voids.csv");
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_NEAR(std::stod(rows[1].at("time")), 10e-6, 1e-12);
  EXPECT_EQ(rows[2].at("file"), "voids/voids_000002.vdb");
  // The default region is the 2 x 2 x 2 unit cells between the outer centres: porosity 1 - pi/6.
  const double phi = 1 - kPi / 6;
  const double csv_porosity = std::stod(rows[0].at("porosity"));
  EXPECT_NEAR(csv_porosity / phi, 1.0, 0.01);
  EXPECT_EQ(rows[0].at("void_components"), "1");
  EXPECT_NEAR(std::stod(rows[0].at("voxel")), 5e-5, 1e-12);
  EXPECT_NEAR(std::stod(rows[0].at("region_volume")), 64e-9, 1e-15);
  EXPECT_TRUE(fs::exists(d / "out" / "voids" / "pore_distance_000000.csv"));

  voids::initialize();
  openvdb::io::File file((d / "out" / "voids" / "voids_000000.vdb").string());
  file.open();
  std::vector<std::string> names;
  for (auto it = file.beginName(); it != file.endName(); ++it) names.push_back(it.gridName());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"level_set", "pore_distance", "porosity"}));
  auto porosity = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("porosity"));
  auto distance = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("pore_distance"));
  auto meta = file.getMetadata();
  file.close();
  ASSERT_TRUE(porosity && distance);
  // 2 mm cells = the unit cells: 8 of them, each 1 - pi/6.
  std::size_t cells = 0;
  double mean = 0;
  for (auto it = porosity->tree().cbeginValueOn(); it; ++it, ++cells) mean += *it;
  EXPECT_EQ(cells, 8u);
  EXPECT_NEAR(mean / double(cells), csv_porosity, 1e-6);
  float dmax = 0;
  std::size_t void_voxels = 0;
  for (auto it = distance->tree().cbeginValueOn(); it; ++it, ++void_voxels) dmax = std::max(dmax, *it);
  EXPECT_NEAR(dmax, std::stod(rows[0].at("pore_distance_max")), 1e-9);
  EXPECT_NEAR(double(void_voxels) / (64e-9 / std::pow(5e-5, 3)), csv_porosity, 1e-9);
  EXPECT_EQ(meta->metaValue<double>("time"), 0.0);
  std::printf("[ measured ] run with output.voids: %zu frames, %.2f s wall; porosity %.5f vs 1 - pi/6 = %.5f "
              "(%.3f %%), largest pore distance %.4f mm (file) vs %.4f mm (csv)\n",
              rows.size(), wall, csv_porosity, phi, 100 * (csv_porosity / phi - 1), dmax * 1e3,
              std::stod(rows[0].at("pore_distance_max")) * 1e3);
  fs::remove_all(d);
}

TEST(Voids, RunFileErrorsNameTheLineAndColumn) {
  const fs::path d = scratch("errors");
  auto check = [&](const std::string& voids_line) {
    std::string text = kRun;
    text.replace(text.find("  voids:"), std::string::npos, voids_line + "\n");
    std::ofstream(d / "t.yaml") << text;
    return run_cli("check t.yaml", d);
  };
  // The voids line is line 11 of the file.
  Cli r = check("  voids: {every: 10 us, voxl: 0.05 mm}");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("t.yaml:11:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("voxel"), std::string::npos) << "a did-you-mean hint: " << r.out;
  r = check("  voids: {voxel: -1 mm}");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("t.yaml:11:"), std::string::npos) << r.out;
  r = check("  voids: {region: {shape: cylinder, radius: 2 mm}}");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("t.yaml:11:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("z_min"), std::string::npos) << r.out;
  r = check("  voids: {region: {shape: box, lo: [0, 0, 0], hi: [1 mm, 1 mm, 1 mm], radius: 1 mm}}");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("radius"), std::string::npos) << r.out;
  // A region the particles do not reach, or far too many voxels, is refused before the run starts.
  r = check("  voids: {voxel: 0.01 um}");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("voxels"), std::string::npos) << r.out;
  r = check("  voids: {region: {shape: box, lo: [0, 0, 0], hi: [1 mm, 1 mm, 1 mm]}}");
  EXPECT_EQ(r.code, 0) << r.out;
  fs::remove_all(d);
}
