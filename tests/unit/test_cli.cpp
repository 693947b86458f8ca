// The command line end to end: bad input is refused with file:line:column and
// writes nothing; a run writes its folder; a later run starts from its packing.
#include "../cli_support.hpp"
#include "frmdem_test/support.hpp"

#include <frmdem/config/suggest.hpp>
#include <frmdem/config/yaml.hpp>
#include <frmdem/io/packing.hpp>
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <gtest/gtest.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkXMLPolyDataReader.h>

#include <array>
#include <cmath>
#include <sstream>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <sys/wait.h>

namespace fs = std::filesystem;

namespace {

using Result = frmdem::test::CliResult;
using frmdem::test::run_cli;

fs::path scratch(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("frmdem_cli_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// A tiny deposition: 40 spheres fall 10 mm into a cylinder.
const char* kSmallRun = R"(name: small
seed: 3
material:
  density: 2790 kg/m^3
  shear_modulus: 0.08 GPa
  poisson_ratio: 0.3
  friction: 0.57
particles:
  generate:
    count: 40
    grading: {sizes: [1 mm, 3 mm], passing: [0 %, 100 %]}
    region: {shape: cylinder, radius: 9 mm, z_min: 1 mm, z_max: 12 mm}
boundaries:
  - {name: bottom, type: platen, friction: 0.2}
  - {name: wall, type: cylinder, radius: 10 mm, friction: 0.2}
protocol:
  - name: fall
    stop: {time: 20 ms}
    output: {every: 1 ms, vtk_every: 10 ms}
)";

}  // namespace

TEST(Cli, HelpListsTheCommands) {
  const auto r = run_cli("--help", fs::temp_directory_path());
  EXPECT_EQ(r.code, 0);
  for (const char* c : {"run", "check", "plugins", "bench"}) EXPECT_NE(r.out.find(c), std::string::npos) << c;
}

TEST(Cli, PluginsListsKindVersionAndEveryParameterWithUnitAndDefault) {
  const auto r = run_cli("plugins", fs::temp_directory_path());
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("boundary platen (version 1.0"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("boundary cylinder (version 1.0"), std::string::npos) << r.out;
  // name, unit, default, meaning on one line
  EXPECT_NE(r.out.find("stress           Pa         default 0              target normal stress"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("radius           m          default (required)"), std::string::npos) << r.out;
}

struct BadInput {
  const char* name;
  const char* from;  // replaced in kSmallRun
  const char* to;
  const char* expected;  // the message, after "small.yaml:"
};

// b.expected with "{boundaries}" replaced by the boundary plugins the registry
// finds, listed as the app lists them: a new boundary must not break it.
std::string expected_message(const BadInput& b) {
  std::string e = b.expected;
  const std::string key = "{boundaries}";
  if (const auto k = e.find(key); k != std::string::npos)
    e.replace(k, key.size(), frmdem::config::join(frmdem::test::registry().names(frmdem::PluginKind::Boundary)));
  return e;
}

class CliBadInput : public ::testing::TestWithParam<BadInput> {};

TEST_P(CliBadInput, CheckAndRunNameFileLineColumnAndWriteNothing) {
  const BadInput b = GetParam();
  const fs::path d = scratch(b.name);
  std::string text = kSmallRun;
  const auto pos = text.find(b.from);
  ASSERT_NE(pos, std::string::npos);
  text.replace(pos, std::string(b.from).size(), b.to);
  write(d / "small.yaml", text);
  const auto c = run_cli("check small.yaml", d);
  EXPECT_EQ(c.code, 2) << c.out;
  EXPECT_NE(c.out.find("error: small.yaml:" + expected_message(b)), std::string::npos) << c.out;
  const auto r = run_cli("run small.yaml --quiet", d);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_FALSE(fs::exists(d / "runs")) << "a refused run must not create its folder";
  fs::remove_all(d);
}

// Line and column checked by hand against kSmallRun (1-based). The YAML syntax
// error is reported where yaml-cpp detects it: the line after the open bracket.
INSTANTIATE_TEST_SUITE_P(
    Kinds, CliBadInput,
    ::testing::Values(
        BadInput{"unknown_key", "  friction: 0.57\n", "  frictoin: 0.57\n",
                 "7:3: unknown key 'frictoin' in material; did you mean 'friction'?"},
        BadInput{"bad_unit", "shear_modulus: 0.08 GPa", "shear_modulus: 0.08 m",
                 "5:18: invalid value for 'shear_modulus' in material: expected a pressure/stress in Pa"},
        BadInput{"wrong_type", "count: 40", "count: [40]", "10:12: wrong type for 'count' in particles.generate"},
        BadInput{"missing_value", "    stop: {time: 20 ms}\n", "\n",
                 "17:5: missing required key 'stop' in protocol[0]"},
        BadInput{"unknown_plugin", "type: cylinder", "type: cylindre",
                 "15:24: unknown boundary plugin 'cylindre'; available: {boundaries}"},
        BadInput{"yaml_syntax", "  density: 2790 kg/m^3\n", "  density: [2790 kg/m^3\n",
                 "5:16: YAML syntax error"}),
    [](const auto& info) { return std::string(info.param.name); });

TEST(Cli, RunWritesTheFolderAndALaterRunStartsFromItsPacking) {
  const fs::path d = scratch("run");
  write(d / "small.yaml", kSmallRun);
  const auto r = run_cli("run small.yaml --out out1 --threads 1", d);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("stage 1 'fall' ends: time limit"), std::string::npos) << r.out;
  for (const char* f : {"config.resolved.yaml", "timeseries.csv", "summary.json", "particles.pvd", "walls.pvd",
                        "packing.csv", "log.txt"})
    EXPECT_TRUE(fs::exists(d / "out1" / f)) << f;

  // Resolved config: defaults filled in, SI numbers.
  const YAML::Node res = YAML::LoadFile((d / "out1" / "config.resolved.yaml").string());
  EXPECT_DOUBLE_EQ(res["material"]["shear_modulus"].as<double>(), 8e7);
  EXPECT_DOUBLE_EQ(res["material"]["restitution"].as<double>(), 0.5);
  EXPECT_EQ(res["seed"].as<int>(), 3);

  // 20 ms at 1 ms intervals: rows at 0, 1, ..., 20 ms; the stage-end row is the 20 ms one, not repeated.
  std::ifstream ts(d / "out1" / "timeseries.csv");
  std::string line;
  int rows = -1;
  while (std::getline(ts, line)) ++rows;
  EXPECT_EQ(rows, 21);

  // Free fall for the spheres that have not landed yet: summary numbers are consistent.
  const auto summary = nlohmann::json::parse(std::ifstream(d / "out1" / "summary.json"));
  EXPECT_EQ(summary["status"], "completed");
  EXPECT_EQ(summary["particles"], 40);
  EXPECT_NEAR(summary["time"].get<double>(), 0.02, 1e-5);

  // The last VTK frame holds every particle, read back with VTK's reader.
  auto reader = vtkSmartPointer<vtkXMLPolyDataReader>::New();
  reader->SetFileName((d / "out1" / "vtk" / "particles_000002.vtp").c_str());
  reader->Update();
  ASSERT_NE(reader->GetOutput(), nullptr);
  EXPECT_EQ(reader->GetOutput()->GetNumberOfPoints(), 40);

  // A second run starts from the packing: same ids and positions at t = 0.
  const frmdem::Particles packed = frmdem::io::read_packing(d / "out1" / "packing.csv");
  std::string second = kSmallRun;
  const auto a = second.find("  generate:"), b = second.find("boundaries:");
  second.replace(a, b - a, "  from: out1/packing.csv\n");
  second.replace(second.find("stop: {time: 20 ms}"), 19, "stop: {steps: 1}");
  write(d / "second.yaml", second);
  const auto r2 = run_cli("run second.yaml --out out2 --quiet", d);
  ASSERT_EQ(r2.code, 0) << r2.out;
  const frmdem::Particles again = frmdem::io::read_packing(d / "out2" / "packing.csv");
  ASSERT_EQ(again.size(), packed.size());
  double moved = 0;
  for (std::size_t i = 0; i < again.size(); ++i) {
    const auto j = packed.index_of(again.id[i]);
    ASSERT_NE(j, frmdem::kNoIndex);
    moved = std::max(moved, (again.pos[i] - packed.pos[j]).norm());
  }
  EXPECT_LT(moved, 1e-5) << "one step moves a particle by micrometres, not more";
  fs::remove_all(d);
}

TEST(Cli, BlowUpStopsWithDiagnosisExitCode3AndACheckpoint) {
  const fs::path d = scratch("blowup");
  std::string text = kSmallRun;
  // A step 100x the stable one: spheres crash through each other and the floor.
  text.replace(text.find("particles:"), 0, "time_step: {fixed: 2e-4 s}\n");
  text.replace(text.find("stop: {time: 20 ms}"), 19, "stop: {time: 0.2 s}");
  write(d / "small.yaml", text);
  const auto r = run_cli("run small.yaml --out out --quiet", d);
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_NE(r.out.find("error: "), std::string::npos) << r.out;
  const auto summary = nlohmann::json::parse(std::ifstream(d / "out" / "summary.json"));
  EXPECT_EQ(summary["status"], "blowup");
  EXPECT_FALSE(summary["message"].get<std::string>().empty());
  EXPECT_TRUE(fs::exists(d / "out" / "checkpoint" / "packing.csv"));
  EXPECT_TRUE(fs::exists(d / "out" / "checkpoint" / "contacts.csv"));
  EXPECT_FALSE(fs::exists(d / "out" / "packing.csv")) << "a blown-up state is no settled packing";
  fs::remove_all(d);
}

TEST(Cli, InterruptFlushesOutputsAndWritesACheckpoint) {
  const fs::path d = scratch("interrupt");
  std::string text = kSmallRun;
  text.replace(text.find("stop: {time: 20 ms}"), 19, "stop: {time: 1000 s}");
  write(d / "small.yaml", text);
  const std::string cmd = "cd '" + d.string() + "' && timeout --preserve-status -s INT 2 '" FRMDEM_BINARY_DIR
                          "/bin/frmdem' run small.yaml --out out --quiet >/dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  const auto summary = nlohmann::json::parse(std::ifstream(d / "out" / "summary.json"));
  EXPECT_EQ(summary["status"], "interrupted");
  EXPECT_GT(summary["steps"].get<long>(), 0);
  const frmdem::Particles p = frmdem::io::read_packing(d / "out" / "checkpoint" / "packing.csv");
  EXPECT_EQ(p.size(), 40u);
  // Every timeseries row is complete: the last line has all its columns.
  std::ifstream ts(d / "out" / "timeseries.csv");
  std::string header, line, last;
  std::getline(ts, header);
  while (std::getline(ts, line)) last = line;
  EXPECT_EQ(std::count(last.begin(), last.end(), ','), std::count(header.begin(), header.end(), ','));
  fs::remove_all(d);
}

TEST(Cli, CheckCatchesStageSettingsAndBoundaryReferencesThatOnlyARunWouldMeet) {
  const fs::path d = scratch("refs");
  std::string text = kSmallRun;
  // Platens and cylinder that refer to each other (area from the cylinder, height between the platens).
  text.replace(text.find("boundaries:"), text.find("protocol:") - text.find("boundaries:"),
               "boundaries:\n"
               "  - {name: bottom, type: platen, area_from: wall}\n"
               "  - {name: top, type: platen, point: [0, 0, 14 mm], normal: [0, 0, -1], area_from: wall}\n"
               "  - {name: wall, type: cylinder, radius: 10 mm, height_between: \"bottom, top\"}\n");
  std::string servo_without_stress = text;
  servo_without_stress.replace(servo_without_stress.find("    stop:"), 0, "    boundaries:\n      top: {mode: servo}\n");
  write(d / "a.yaml", servo_without_stress);
  auto r = run_cli("check a.yaml", d);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("error: a.yaml:20:12: a servo-controlled platen needs a positive target stress"),
            std::string::npos) << r.out;

  std::string unknown_ref = text;
  unknown_ref.replace(unknown_ref.find("area_from: wall}"), 16, "area_from: wal}");
  write(d / "b.yaml", unknown_ref);
  r = run_cli("check b.yaml", d);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("error: b.yaml:14:45: area_from: no boundary named 'wal'"), std::string::npos) << r.out;
  r = run_cli("run b.yaml --quiet", d);
  EXPECT_EQ(r.code, 2);
  EXPECT_FALSE(fs::exists(d / "runs"));

  write(d / "c.yaml", text);
  r = run_cli("run c.yaml --quiet", d);
  ASSERT_EQ(r.code, 0) << r.out;
  // The cylinder's stress is taken over the platens' distance: 14 mm.
  const auto summary = nlohmann::json::parse(std::ifstream(d / "runs" / "c" / "summary.json"));
  EXPECT_NEAR(summary["boundaries"]["wall"]["geometry"]["height"].get<double>(), 0.014, 1e-12);
  fs::remove_all(d);
}

TEST(Cli, MissingFileIsExitCode2) {
  const auto r = run_cli("check no_such_file.yaml", fs::temp_directory_path());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("no_such_file.yaml"), std::string::npos) << r.out;
}

// A packing with deep initial overlaps: reported before the first step. Over
// the guard, the first health check stops the run with a diagnosis and a
// finite checkpoint; under it, the pair flies apart with no more kinetic
// energy than the elastic energy it started with.
TEST(Cli, DeepInitialOverlapsAreReportedAndNeverExplode) {
  const fs::path d = scratch("overlaps");
  auto scene = [&](double distance_mm, const char* stop) {
    write(d / "pair.xyzr", fmt::format("0 0 0 1e-3\n{} 0 0 1e-3\n", distance_mm * 1e-3));
    write(d / "pair.yaml", fmt::format(R"(name: pair
material: {{density: 2790 kg/m^3, shear_modulus: 0.08 GPa, poisson_ratio: 0.3, friction: 0.57, restitution: 0.5}}
gravity: [0, 0, 0]
domain: {{lo: [-1, -1, -1], hi: [1, 1, 1]}}
particles: {{from: pair.xyzr}}
protocol:
  - name: release
    stop: {{{}}}
    output: {{every: 0.01 ms}}
)",
                                       stop));
  };
  // 80 % of the radius, over the default guard of 50 %.
  scene(1.2, "time: 1 ms");
  auto r = run_cli("run pair.yaml --out deep --quiet", d);
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_NE(r.out.find("warning: largest overlap at the start: 80 % of the smaller radius (output.max_overlap 50 %): "
                       "the first health check stops the run"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("a contact overlaps by 80 %"), std::string::npos) << r.out;
  const auto s = nlohmann::json::parse(std::ifstream(d / "deep" / "summary.json"));
  EXPECT_EQ(s["status"], "blowup");
  EXPECT_EQ(s["steps"], 0) << "stopped before the first step";
  std::ifstream ck(d / "deep" / "checkpoint" / "packing.csv");
  ASSERT_TRUE(ck.good());
  for (std::string line; std::getline(ck, line);)
    EXPECT_EQ(line.find("nan"), std::string::npos) << line;

  // 30 %: under the guard, warned of, and released.
  scene(1.7, "time: 0.5 ms");
  r = run_cli("run pair.yaml --out released", d);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("warning: largest overlap at the start: 30 % of the smaller radius"), std::string::npos)
      << r.out;
  std::ifstream ts(d / "released" / "timeseries.csv");
  std::string head, line;
  std::getline(ts, head);
  auto column = [&](const std::string& name) {
    std::stringstream hs(head);
    int k = 0;
    for (std::string c; std::getline(hs, c, ','); ++k)
      if (c == name) return k;
    return -1;
  };
  const int ke = column("kinetic_energy"), el = column("elastic_energy"), ov = column("max_overlap_ratio");
  ASSERT_GE(ke, 0);
  double elastic0 = -1, ke_max = 0, last_overlap = 1;
  while (std::getline(ts, line)) {
    std::vector<double> v;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) v.push_back(std::atof(c.c_str()));
    if (elastic0 < 0) elastic0 = v[el];
    ke_max = std::max(ke_max, v[ke]);
    last_overlap = v[ov];
  }
  // Hertz: (8/15) E* sqrt(R*) delta^(5/2) with E* = G / (1 - nu) = 0.1143 GPa, R* = 0.5 mm, delta = 0.3 mm.
  const double e_star = 0.08e9 / (1 - 0.3);
  EXPECT_NEAR(elastic0, 8.0 / 15.0 * e_star * std::sqrt(0.5e-3) * std::pow(0.3e-3, 2.5), 1e-6 * elastic0);
  EXPECT_GT(ke_max, 0.05 * elastic0) << "the pair must fly apart";
  EXPECT_LE(ke_max, elastic0) << "the release may not create energy";
  EXPECT_EQ(last_overlap, 0) << "the pair ends apart";
  fs::remove_all(d);
}

// A time step at and above the stable limit: 120 spheres falling onto a platen
// with fixed steps of 1, 1.5, 2, 4 and 8 Rayleigh steps. Each run either
// completes with the reference's result (safety 0.2) or stops with a
// diagnosis, exit 3 and a checkpoint; never a completed run with wrong
// numbers. Before the omega dt check, 2e-5 s (2 x) completed with 6.7 x the
// reference's final kinetic energy and 18 % more gravitational energy.
TEST(Cli, TimeStepAtAndAboveTheStableLimitStopsWithADiagnosis) {
  const fs::path d = scratch("timestep");
  std::string base = kSmallRun;
  base.replace(base.find("count: 40"), 9, "count: 120");
  base.replace(base.find("z_max: 12 mm"), 12, "z_max: 20 mm");
  base.replace(base.find("stop: {time: 20 ms}"), 19, "stop: {time: 60 ms}");
  struct Outcome {
    int code;
    std::string message;
    double ke, gravity;
  };
  auto run = [&](const std::string& step, const std::string& name) {
    std::string text = base;
    text.replace(text.find("particles:"), 0, "time_step: " + step + "\n");
    write(d / (name + ".yaml"), text);
    const auto r = run_cli("run " + name + ".yaml --out " + name + " --quiet", d);
    const auto s = nlohmann::json::parse(std::ifstream(d / name / "summary.json"));
    std::ifstream ts(d / name / "timeseries.csv");
    std::string head, line, last;
    std::getline(ts, head);
    while (std::getline(ts, line)) last = line;
    std::vector<std::string> h, v;
    for (std::stringstream hs(head); std::getline(hs, line, ',');) h.push_back(line);
    for (std::stringstream ls(last); std::getline(ls, line, ',');) v.push_back(line);
    auto at = [&](const char* c) { return std::atof(v[std::find(h.begin(), h.end(), c) - h.begin()].c_str()); };
    return Outcome{r.code, s.value("message", ""), at("kinetic_energy"), at("gravity_energy")};
  };
  const Outcome ref = run("{safety: 0.2}", "ref");
  ASSERT_EQ(ref.code, 0);
  const std::string log = [&] {
    std::ifstream in(d / "ref" / "log.txt");
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }();
  const auto pos = log.find("time step ");
  ASSERT_NE(pos, std::string::npos);
  const double rayleigh = std::atof(log.c_str() + pos + 10) / 0.2;
  int stopped = 0;
  for (const double k : {1.0, 1.5, 2.0, 4.0, 8.0}) {
    const Outcome o = run(fmt::format("{{fixed: {:.6g} s}}", k * rayleigh), fmt::format("x{}", k));
    // Up to 1.5 x the run is accurate and must not be refused (a check every step with the
    // same limit of 1 would stop both: impacts reach omega dt 1.0 and 1.02 there).
    if (k <= 1.5) {
      EXPECT_EQ(o.code, 0) << k << " x Rayleigh was refused: " << o.message;
    }
    if (o.code == 0) {
      // A settled pile differs by chaos between valid steps (measured +1.3 % at 1 x, -2.7 % at 1.5 x); the
      // run that completed unstable was +18 %.
      EXPECT_NEAR(o.gravity / ref.gravity, 1.0, 0.05) << k << " x Rayleigh completed with another result";
      EXPECT_LT(o.ke, 2 * ref.ke + 1e-9) << k << " x Rayleigh completed with another result";
    } else {
      ++stopped;
      EXPECT_EQ(o.code, 3) << k;
      EXPECT_FALSE(o.message.empty()) << k;
      EXPECT_TRUE(fs::exists(d / fmt::format("x{}", k) / "checkpoint" / "packing.csv")) << k;
    }
    std::printf("[ measured ] %g x Rayleigh (%.3g s): exit %d %s; final kinetic %.3e J (reference %.3e), gravity "
                "%.4e J (reference %.4e)\n",
                k, k * rayleigh, o.code, o.message.substr(0, 100).c_str(), o.ke, ref.ke, o.gravity, ref.gravity);
  }
  EXPECT_GE(stopped, 3) << "the steps from 1.5 x Rayleigh on must be caught, or the test shows nothing";
  fs::remove_all(d);
}
