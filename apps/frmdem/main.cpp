// frmdem command line: run, check, campaign, plugins, bench.
#include "bench.hpp"

#include <frmdem/campaign.hpp>
#include <frmdem/config.hpp>
#include <frmdem/registry.hpp>
#include <frmdem/run.hpp>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <filesystem>
#include <iostream>

namespace fs = std::filesystem;
using namespace frmdem;

namespace {

void print_specs(const std::vector<config::ParamSpec>& specs, const char* indent) {
  for (const auto& s : specs) {
    fmt::print("{}{:<16} {:<10} default {:<14} {}\n", indent, s.name, s.unit.empty() ? "-" : s.unit,
               s.default_value ? *s.default_value : "(required)", s.meaning);
    // Choices and bounds, as the validator states them.
    if (s.kind == config::Kind::Choice || s.min || s.max)
      fmt::print("{}{:<16} {:<10}         {}\n", indent, "", "", config::describe(s));
  }
}

int cmd_plugins(const std::vector<std::string>& extra) {
  PluginRegistry reg;
  std::vector<fs::path> ex(extra.begin(), extra.end());
  reg.scan(PluginRegistry::default_search_path(ex));
  if (reg.plugins().empty()) fmt::print("no plugins found\n");
  for (PluginKind kind : {PluginKind::Boundary, PluginKind::Criterion, PluginKind::Layout}) {
    for (const auto& p : reg.plugins()) {
      if (p.info.kind != kind) continue;
      fmt::print("{} {} (version {}, {})\n  {}\n", to_string(kind), p.info.name, p.info.version, p.path.string(),
                 p.info.summary);
      if (!p.info.params.empty()) {
        fmt::print("  parameters:\n");
        print_specs(p.info.params, "    ");
      }
      if (!p.info.controls.empty()) {
        fmt::print("  stage settings (protocol[].boundaries.<name>):\n");
        print_specs(p.info.controls, "    ");
      }
    }
  }
  for (const auto& problem : reg.problems()) fmt::print(stderr, "warning: {}\n", problem);
  return 0;
}

int report(const std::exception& e) {
  fmt::print(stderr, "error: {}\n", e.what());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"frmdem: discrete element simulation of crushable granular materials"};
  app.set_version_flag("--version", std::string("frmdem ") + FRMDEM_VERSION);
  app.require_subcommand(1);

  std::string run_file, out_dir;
  int threads = 0;
  bool quiet = false;
  auto* run = app.add_subcommand("run", "run a YAML file and write its run folder");
  run->add_option("file", run_file, "run file (YAML)")->required()->check(CLI::ExistingFile);
  run->add_option("--out", out_dir, "run folder (default: runs/<file name without extension>)");
  run->add_option("--threads", threads, "threads (overrides the file)");
  run->add_flag("--quiet", quiet, "no progress lines");
  bool resume = false;
  run->add_flag("--resume", resume, "continue from the run folder's checkpoint/ (the run file must be unchanged)");
  double checkpoint_every = -1;
  run->add_option("--checkpoint-every", checkpoint_every,
                  "write a checkpoint every this many wall-clock seconds (overrides output.checkpoint_every; 0: none)")
      ->check(CLI::NonNegativeNumber);
  std::size_t max_particles = 0;
  run->add_option("--max-particles", max_particles,
                  "overrides breakage.max_particles; a run stopped on that limit resumes with a higher one");

  std::string check_file;
  auto* check = app.add_subcommand("check", "validate a YAML run file without running it");
  check->add_option("file", check_file, "run file (YAML)")->required()->check(CLI::ExistingFile);

  std::string campaign_file, campaign_out;
  int jobs = 0;
  auto* campaign = app.add_subcommand("campaign", "run a matrix of runs (pressures x layouts) and compare them");
  campaign->add_option("file", campaign_file, "campaign file (YAML)")->required()->check(CLI::ExistingFile);
  campaign->add_option("--out", campaign_out, "campaign folder (default: runs/<file name without extension>)");
  campaign->add_option("--jobs", jobs, "runs at once (default: cores / threads per run)");
  double campaign_checkpoint = 600;
  campaign->add_option("--checkpoint-every", campaign_checkpoint,
                       "wall-clock seconds between each run's checkpoints, so an interrupted run resumes (0: none)")
      ->default_val(600)
      ->check(CLI::NonNegativeNumber);
  campaign->add_option("--max-particles", max_particles,
                       "passed to every run: overrides breakage.max_particles without changing the run files, so "
                       "runs stopped on that limit resume with a higher one");
  bool dry_run = false;
  campaign->add_flag("--quiet", quiet, "no progress lines");
  campaign->add_flag("--dry-run", dry_run, "write and validate the run files, run nothing");
  bool compare_only = false;
  campaign->add_flag("--compare-only", compare_only,
                     "write comparison/ from the runs completed so far; write no run file, run nothing")
      ->excludes("--dry-run");

  std::vector<std::string> plugin_dirs;
  auto* plugins = app.add_subcommand("plugins", "list every plugin found, with its parameters");
  plugins->add_option("--path", plugin_dirs, "extra plugin folders to search first");

  BenchOptions bo;
  auto* bench = app.add_subcommand("bench", "time a benchmark scene (x y z r per line) with the bench physics");
  bench->add_option("scene", bo.scene, "scene file (.xyzr)")->required()->check(CLI::ExistingFile);
  bench->add_option("--steps", bo.steps, "steps")->default_val(1000);
  bench->add_option("--dt", bo.dt, "time step, s")->required();
  bench->add_option("--threads", bo.threads, "threads")->default_val(1);
  bench->add_option("--skin", bo.skin, "Verlet skin, m")->default_val(1e-4);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; any usage error is bad input like any other: 2.
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }

  // Outlives every object and exception that came from a plugin library.
  PluginRegistry reg;
  try {
    if (*run) {
      reg.scan(plugin_search_path(run_file));
      RunSpec spec = load_run_spec(run_file, reg);
      RunOptions opt;
      opt.out_dir = out_dir;
      opt.threads = threads;
      opt.quiet = quiet;
      opt.resume = resume;
      opt.checkpoint_every = checkpoint_every;
      opt.max_particles = max_particles;
      return execute_run(spec, reg, opt);
    }
    if (*check) {
      reg.scan(plugin_search_path(check_file));
      RunSpec spec = load_run_spec(check_file, reg);
      // Everything `run` does before its first step: particles, boundaries and their references.
      auto sim = build_simulation(spec, reg);
      sim->init();
      fmt::print("{}: OK ({} particles, {} boundaries, {} stages, time step {:.4g} s)\n", check_file,
                 sim->particles.size(), spec.boundary_names.size(), spec.stages.size(), sim->dt());
      return 0;
    }
    if (*campaign) {
      reg.scan(plugin_search_path(campaign_file));
      const CampaignSpec spec = load_campaign(campaign_file, reg);
      CampaignOptions opt;
      opt.out_dir = campaign_out;
      opt.jobs = jobs;
      opt.checkpoint_every = campaign_checkpoint;
      opt.max_particles = max_particles;
      opt.quiet = quiet;
      opt.dry_run = dry_run;
      opt.compare_only = compare_only;
      opt.frmdem_exe = fs::read_symlink("/proc/self/exe");  // each run is this same binary
      return run_campaign(spec, reg, opt);
    }
    if (*plugins) return cmd_plugins(plugin_dirs);
    if (*bench) {
      reg.scan(PluginRegistry::default_search_path());
      return run_bench(bo, reg);
    }
  } catch (const config::ConfigError& e) {
    return report(e);
  } catch (const PluginError& e) {
    return report(e);
  } catch (const std::exception& e) {
    return report(e);
  }
  return 0;
}
