// Restart from a checkpoint: a tiny crushable triaxial test (DFM breakage)
// stopped mid-shear as SIGTERM would stop it, then resumed, ends with the
// same files and numbers as the run never stopped; periodic checkpoints do
// not change a run; a changed run file, a missing and a corrupt checkpoint
// are refused with errors naming what is wrong.
#include <frmdem/kernel/simulation.hpp>
#include "../cli_support.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <fstream>
#include <sstream>
#include <string>

namespace fs = std::filesystem;
using frmdem::test::run_cli;
using frmdem::test::slurp;

namespace {

std::string replaced(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  if (at == std::string::npos) ADD_FAILURE() << "no '" << from << "' in the run file";
  else s.replace(at, from.size(), to);
  return s;
}

// tests/data/campaign/tiny_run.yaml made quick: generation of 2500 steps,
// 2 ms of consolidation, shear to 1.5 %; DFM with half the strength, so some
// ten grains break; VTK frames on.
std::string scene() {
  std::string s = slurp(FRMDEM_SOURCE_DIR "/tests/data/campaign/tiny_run.yaml");
  s = replaced(s, "grow: {void_ratio: 0.63, steps: 8000}", "grow: {void_ratio: 0.63, steps: 2000}");
  s = replaced(s, "stop: {steps: 20000, settled", "stop: {steps: 2500, settled");
  s = replaced(s, "sigma_lim_0: 500 MPa", "sigma_lim_0: 250 MPa");
  s = replaced(s, "layout: {type: expansion}", "layout: {type: dfm}");
  s = replaced(s, "stop: {time: 0.1 s, settled", "stop: {time: 2 ms, settled");
  s = replaced(s, "stop: {time: 1 s, axial_strain: 30.2 %}", "stop: {time: 1 s, axial_strain: 1.5 %}");
  s = replaced(s, "output: {every: 0.2 ms, vtk_every: 20 ms}", "output: {every: 0.2 ms, vtk_every: 1 ms}");
  s = replaced(s, "output: {vtk: false, max_overlap: 0.8}", "output: {vtk: true, max_overlap: 0.8}");
  return s;
}

// The summary without what depends on the wall clock.
nlohmann::json timeless(nlohmann::json j) {
  j.erase("wall_seconds");
  j.erase("particle_steps_per_second");
  j.erase("timing");
  for (auto& st : j["stages"]) st.erase("wall_seconds");
  return j;
}

// summary.json "timing": every part non-negative, the parts summing to the
// wall time (the remainder is "other"); the breakage parts are zero exactly
// when nothing can break.
void expect_profile_of(const nlohmann::json& summary, bool breaks) {
  const nlohmann::json& t = summary.at("timing");
  double sum = 0;
  for (const auto& [k, v] : t.items()) {
    EXPECT_GE(v.get<double>(), 0) << k;
    sum += v.get<double>();
  }
  EXPECT_NEAR(sum, summary["wall_seconds"].get<double>(), 1e-9 * sum);
  EXPECT_GT(t["pairs"].get<double>(), 0);
  EXPECT_GT(t["neighbors"].get<double>(), 0);
  for (const char* k : {"criteria", "layouts", "engulfment"}) {
    if (breaks) EXPECT_GT(t[k].get<double>(), 0) << k;
    else EXPECT_EQ(t[k].get<double>(), 0) << k;
  }
}

// `frmdem ARGS` stopped as by SIGTERM at the first step from `step` on where it can checkpoint.
frmdem::test::CliResult stopped_at(std::uint64_t step, const std::string& args, const fs::path& cwd) {
  setenv("FRMDEM_STOP_AT_STEP", std::to_string(step).c_str(), 1);
  auto r = run_cli(args, cwd);
  unsetenv("FRMDEM_STOP_AT_STEP");
  return r;
}

struct Dir {
  fs::path path;
  explicit Dir(const std::string& name)
      : path(fs::temp_directory_path() / ("frmdem_restart_" + name + "_" + std::to_string(getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~Dir() { fs::remove_all(path); }
};

}  // namespace

TEST(Restart, ResumedRunEqualsTheRunNeverStopped) {
  Dir d("equal");
  std::ofstream(d.path / "t.yaml") << scene();
  auto r = run_cli("run t.yaml --out whole --quiet", d.path);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto whole = nlohmann::json::parse(slurp(d.path / "whole" / "summary.json"));
  ASSERT_EQ(whole["stages"].size(), 3u);
  const std::uint64_t shear0 =
      whole["stages"][0]["steps"].get<std::uint64_t>() + whole["stages"][1]["steps"].get<std::uint64_t>();
  const std::uint64_t stop = shear0 + whole["stages"][2]["steps"].get<std::uint64_t>() / 2;
  ASSERT_GT(whole["breakage"]["events"].get<int>(), 0) << "nothing broke: the test would show nothing";

  // The same run stopped mid-shear as SIGTERM would stop it, at a step fixed in advance.
  r = stopped_at(stop, "run t.yaml --out cut --quiet", d.path);
  ASSERT_EQ(r.code, 130) << r.out;
  const auto cut = nlohmann::json::parse(slurp(d.path / "cut" / "summary.json"));
  EXPECT_EQ(cut["status"], "interrupted");
  // Written at the first step from `stop` on whose force pass rebuilt the neighbour list.
  const std::string state = slurp(d.path / "cut" / "checkpoint" / "state.yaml");
  const auto at = state.find("step: ");
  ASSERT_NE(at, std::string::npos) << state;
  const std::uint64_t ck_step = std::stoull(state.substr(at + 6));
  EXPECT_GE(ck_step, stop);
  EXPECT_LE(ck_step, stop + frmdem::KernelSettings{}.max_build_interval);  // a build at least that often
  EXPECT_NE(state.find("resumable: true"), std::string::npos) << state;
  const double pairs_before =
      nlohmann::json::parse(slurp(d.path / "cut" / "checkpoint" / "run.json"))["loop"]["timing"]["pairs"];
  EXPECT_GT(pairs_before, 0);
  // Grains broke on both sides of the checkpoint, so fragments, lineage and strengths cross it.
  int before = 0, after = 0;
  {
    std::istringstream ev(slurp(d.path / "whole" / "events.csv"));
    std::string line;
    std::getline(ev, line);
    while (std::getline(ev, line)) {
      const auto c = line.find(',');
      (std::stoull(line.substr(c + 1)) <= ck_step ? before : after) += 1;
    }
  }
  EXPECT_GT(before, 0);
  EXPECT_GT(after, 0);

  r = run_cli("run t.yaml --out cut --quiet --resume", d.path);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string log = slurp(d.path / "cut" / "log.txt");
  EXPECT_NE(log.find("resumed from checkpoint at step " + std::to_string(ck_step) + ", t = "), std::string::npos)
      << log;
  // Bit for bit: every row of every series, the events and the frames.
  for (const char* f : {"timeseries.csv", "events.csv", "gsd/index.csv", "gsd/generations.csv", "particles.pvd",
                        "walls.pvd", "packing.csv"}) {
    const std::string a = slurp(d.path / "whole" / f), b = slurp(d.path / "cut" / f);
    EXPECT_GT(a.size(), 100u) << f;
    EXPECT_TRUE(a == b) << f << " differs after the resume (" << a.size() << " and " << b.size() << " bytes)";
  }
  // The frames too: numbered on across the resume, the one the stopped run wrote last overwritten.
  int frames = 0;
  for (const auto& e : fs::directory_iterator(d.path / "whole" / "vtk")) {
    const fs::path other = d.path / "cut" / "vtk" / e.path().filename();
    EXPECT_TRUE(slurp(e.path()) == slurp(other)) << other;
    ++frames;
  }
  EXPECT_EQ(std::distance(fs::directory_iterator(d.path / "cut" / "vtk"), fs::directory_iterator()), frames);
  EXPECT_GT(frames, 4);
  const auto resumed = nlohmann::json::parse(slurp(d.path / "cut" / "summary.json"));
  EXPECT_EQ(timeless(resumed), timeless(whole)) << timeless(resumed).dump(1);
  EXPECT_EQ(resumed["status"], "completed");
  // The profile covers the whole run: the part before the stop is carried on,
  // and the parts add up to the wall time without overlapping.
  expect_profile_of(resumed, true);
  EXPECT_GT(resumed["timing"]["pairs"].get<double>(), pairs_before);
  expect_profile_of(whole, true);
  std::printf("[ measured ] %d steps, stopped at %llu, checkpoint at %llu, breakage events %d before and %d after, "
              "peak q %.9g Pa both ways\n",
              whole["steps"].get<int>(), (unsigned long long)stop, (unsigned long long)ck_step, before, after,
              whole["specimen"]["peak_q"].get<double>());
}

TEST(Restart, PeriodicCheckpointsDoNotChangeTheRun) {
  Dir d("periodic");
  // The generation stage only, twice: once with a checkpoint every 0.01 s of wall clock (the run takes
  // about 0.3 s on a quiet machine: a cadence near that would write none).
  std::string base = scene();
  base = base.substr(0, base.find("  - name: consolidate")) + "output: {vtk: false}\n";
  std::ofstream(d.path / "a.yaml") << base;
  std::ofstream(d.path / "b.yaml") << replaced(base, "output: {vtk: false}",
                                               "output: {vtk: false, checkpoint_every: 0.01 s}");
  auto r = run_cli("run a.yaml --out a --quiet", d.path);
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli("run b.yaml --out b --quiet", d.path);
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string log = slurp(d.path / "b" / "log.txt");
  int written = 0;
  for (auto at = log.find("(periodic)"); at != std::string::npos; at = log.find("(periodic)", at + 1)) ++written;
  EXPECT_GE(written, 1) << log;
  EXPECT_TRUE(slurp(d.path / "a" / "timeseries.csv") == slurp(d.path / "b" / "timeseries.csv"));
  EXPECT_TRUE(slurp(d.path / "a" / "packing.csv") == slurp(d.path / "b" / "packing.csv"));
  // Generation only: the breakage pipeline takes no time at all.
  expect_profile_of(nlohmann::json::parse(slurp(d.path / "a" / "summary.json")), false);
  EXPECT_GT(nlohmann::json::parse(slurp(d.path / "b" / "summary.json"))["timing"]["checkpoints"].get<double>(), 0);
  // The command line's cadence (what a campaign passes) does the same.
  r = run_cli("run a.yaml --out c --quiet --checkpoint-every 0.01", d.path);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(slurp(d.path / "c" / "log.txt").find("(periodic)"), std::string::npos);
  EXPECT_TRUE(slurp(d.path / "a" / "timeseries.csv") == slurp(d.path / "c" / "timeseries.csv"));
  // The cadence is no part of the configuration a resume checks: stopped with
  // one, resumed with another, the run still equals the one never stopped.
  r = stopped_at(1500, "run b.yaml --out s --quiet", d.path);
  ASSERT_EQ(r.code, 130) << r.out;
  r = run_cli("run a.yaml --out s --quiet --resume", d.path);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(slurp(d.path / "a" / "timeseries.csv") == slurp(d.path / "s" / "timeseries.csv"));
  std::printf("[ measured ] %d periodic checkpoints, timeseries unchanged\n", written);
}

TEST(Restart, RefusesAChangedRunFileAMissingOrACorruptCheckpoint) {
  Dir d("refuse");
  const std::string text = scene();
  std::ofstream(d.path / "t.yaml") << text;
  auto r = run_cli("run t.yaml --out none --quiet --resume", d.path);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("cannot resume: no checkpoint in none"), std::string::npos) << r.out;

  r = stopped_at(300, "run t.yaml --out r --quiet", d.path);
  ASSERT_EQ(r.code, 130) << r.out;
  const fs::path ck = d.path / "r" / "checkpoint";
  const auto rows = fs::file_size(d.path / "r" / "timeseries.csv");

  std::ofstream(d.path / "t.yaml") << replaced(text, "friction: 0.57", "friction: 0.5");
  r = run_cli("run t.yaml --out r --quiet --resume", d.path);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("the run file's configuration differs from the one the checkpoint was made with"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("run file '  friction: 0.5'"), std::string::npos) << "the differing line is shown: " << r.out;
  std::ofstream(d.path / "t.yaml") << text;

  const std::string kernel = slurp(ck / "kernel.bin");
  std::ofstream(ck / "kernel.bin", std::ios::binary) << kernel.substr(0, kernel.size() / 2);
  r = run_cli("run t.yaml --out r --quiet --resume", d.path);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("checkpoint/kernel.bin: corrupt checkpoint file"), std::string::npos) << r.out;
  EXPECT_EQ(fs::file_size(d.path / "r" / "timeseries.csv"), rows) << "a refused resume must not touch the outputs";
  std::ofstream(ck / "kernel.bin", std::ios::binary) << kernel;

  const std::string run = slurp(ck / "run.json");
  std::ofstream(ck / "run.json") << run.substr(0, run.size() / 2);
  r = run_cli("run t.yaml --out r --quiet --resume", d.path);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("checkpoint/run.json: corrupt checkpoint file"), std::string::npos) << r.out;
  std::ofstream(ck / "run.json") << run;

  // Intact again: it resumes (stopped again a little later, to stay quick).
  r = stopped_at(600, "run t.yaml --out r --quiet --resume", d.path);
  EXPECT_EQ(r.code, 130) << r.out;
}
