// frmdem command line: run, check, campaign, plugins, schema, bench.
#include "bench.hpp"
#include "campaign_exec.hpp"
#include "schema.hpp"

#include <frmdem/config/error.hpp>
#include <frmdem/run/registry.hpp>
#include <frmdem/run/run.hpp>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <atomic>
#include <csignal>
#include <cstdlib>
#include <filesystem>

namespace fs = std::filesystem;
using namespace frmdem;

namespace {

// A run stops at the next step it can checkpoint once this is set: Ctrl-C
// and SIGTERM flush the outputs and write a checkpoint instead of killing.
std::atomic<int> g_signal{0};
extern "C" void on_signal(int s) { g_signal.store(s); }

struct Commands {
  CLI::App* run = nullptr;
  CLI::App* check = nullptr;
  CLI::App* campaign = nullptr;
  CLI::App* plugins = nullptr;
  CLI::App* schema = nullptr;
  CLI::App* bench = nullptr;
  std::string file, out_dir;
  RunOptions run_options;
  app::CampaignOptions campaign_options;
  std::vector<std::string> plugin_dirs;
  bool markdown = false;
  BenchOptions bench_options;
};

void add_run(CLI::App& app, Commands& c) {
  RunOptions& o = c.run_options;
  c.run = app.add_subcommand("run", "run a YAML file and write its run folder");
  c.run->add_option("file", c.file, "run file (YAML)")->required()->check(CLI::ExistingFile);
  c.run->add_option("--out", c.out_dir, "run folder (default: runs/<file name without extension>)");
  c.run->add_option("--threads", o.threads, "threads (overrides the file)");
  c.run->add_flag("--quiet", o.quiet, "no progress lines");
  c.run->add_flag("--resume", o.resume, "continue from the run folder's checkpoint/ (the run file must be unchanged)");
  c.run->add_option("--checkpoint-every", o.checkpoint_every,
                    "write a checkpoint every this many wall-clock seconds (overrides output.checkpoint_every; 0: none)")
      ->check(CLI::NonNegativeNumber);
  c.run->add_option("--max-particles", o.max_particles,
                    "overrides breakage.max_particles; a run stopped on that limit resumes with a higher one");
  c.check = app.add_subcommand("check", "validate a YAML run file without running it");
  c.check->add_option("file", c.file, "run file (YAML)")->required()->check(CLI::ExistingFile);
}

void add_campaign(CLI::App& app, Commands& c) {
  app::CampaignOptions& o = c.campaign_options;
  c.campaign = app.add_subcommand("campaign", "run a matrix of runs (pressures x layouts) and compare them");
  c.campaign->add_option("file", c.file, "campaign file (YAML)")->required()->check(CLI::ExistingFile);
  c.campaign->add_option("--out", c.out_dir, "campaign folder (default: runs/<file name without extension>)");
  c.campaign->add_option("--jobs", o.jobs, "runs at once (default: cores / threads per run)");
  c.campaign->add_option("--checkpoint-every", o.checkpoint_every,
                         "wall-clock seconds between each run's checkpoints, so an interrupted run resumes (0: none)")
      ->default_val(600)
      ->check(CLI::NonNegativeNumber);
  c.campaign->add_option("--max-particles", o.max_particles,
                         "passed to every run: overrides breakage.max_particles without changing the run files, so "
                         "runs stopped on that limit resume with a higher one");
  c.campaign->add_flag("--quiet", o.quiet, "no progress lines");
  c.campaign->add_flag("--dry-run", o.dry_run, "write and validate the run files, run nothing");
  c.campaign->add_flag("--compare-only", o.compare_only,
                       "write comparison/ from the runs completed so far; write no run file, run nothing")
      ->excludes("--dry-run");
}

void add_others(CLI::App& app, Commands& c) {
  c.plugins = app.add_subcommand("plugins", "list every plugin found, with its parameters");
  c.plugins->add_option("--path", c.plugin_dirs, "extra plugin folders to search first");
  c.schema = app.add_subcommand("schema", "every run-file section's and plugin's parameters");
  c.schema->add_flag("--markdown", c.markdown, "as docs/reference.md (generated from this output)");
  BenchOptions& b = c.bench_options;
  c.bench = app.add_subcommand("bench", "time a benchmark scene (x y z r per line) with the bench physics");
  c.bench->add_option("scene", b.scene, "scene file (.xyzr)")->required()->check(CLI::ExistingFile);
  c.bench->add_option("--steps", b.steps, "steps")->default_val(1000);
  c.bench->add_option("--dt", b.dt, "time step, s")->required();
  c.bench->add_option("--threads", b.threads, "threads")->default_val(1);
  c.bench->add_option("--skin", b.skin, "Verlet skin, m")->default_val(1e-4);
}

int run(Commands& c, PluginRegistry& reg) {
  reg.scan(plugin_search_path(c.file));
  const RunSpec spec = load_run_spec(c.file, reg);
  RunOptions& o = c.run_options;
  o.out_dir = c.out_dir;
  o.stop = StopToken(&g_signal);
  // Tests stop a run at a given step as SIGTERM would, deterministically.
  if (const char* s = std::getenv("FRMDEM_STOP_AT_STEP")) o.stop_at_step = std::strtoull(s, nullptr, 10);
  auto old_int = std::signal(SIGINT, on_signal);
  auto old_term = std::signal(SIGTERM, on_signal);
  const int code = execute_run(spec, reg, o);
  std::signal(SIGINT, old_int);
  std::signal(SIGTERM, old_term);
  return code;
}

int check(const Commands& c, PluginRegistry& reg) {
  reg.scan(plugin_search_path(c.file));
  const RunSpec spec = load_run_spec(c.file, reg);
  // Everything `run` does before its first step: particles, boundaries and their references.
  auto sim = build_simulation(spec, reg);
  sim->init();
  fmt::print("{}: OK ({} particles, {} boundaries, {} stages, time step {:.4g} s)\n", c.file, sim->particles.size(),
             spec.boundaries.size(), spec.stages.size(), sim->dt());
  return 0;
}

int campaign(Commands& c, PluginRegistry& reg) {
  reg.scan(plugin_search_path(c.file));
  const CampaignSpec spec = load_campaign(c.file, reg);
  app::CampaignOptions& o = c.campaign_options;
  o.out_dir = c.out_dir;
  o.frmdem_exe = fs::read_symlink("/proc/self/exe");  // each run is this same binary
  return app::run_campaign(spec, reg, o);
}

int plugins(const Commands& c, PluginRegistry& reg) {
  reg.scan(PluginRegistry::default_search_path(std::vector<fs::path>(c.plugin_dirs.begin(), c.plugin_dirs.end())));
  fmt::print("{}", app::plugins_text(reg));
  for (const auto& problem : reg.problems()) fmt::print(stderr, "warning: {}\n", problem);
  return 0;
}

int schema(const Commands& c, PluginRegistry& reg) {
  reg.scan(PluginRegistry::default_search_path());
  fmt::print("{}", c.markdown ? app::schema_markdown(reg) : app::schema_text(reg));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"frmdem: discrete element simulation of crushable granular materials"};
  app.set_version_flag("--version", std::string("frmdem ") + FRMDEM_VERSION);
  app.require_subcommand(1);
  Commands c;
  add_run(app, c);
  add_campaign(app, c);
  add_others(app, c);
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
    if (*c.run) return run(c, reg);
    if (*c.check) return check(c, reg);
    if (*c.campaign) return campaign(c, reg);
    if (*c.plugins) return plugins(c, reg);
    if (*c.schema) return schema(c, reg);
    if (*c.bench) {
      reg.scan(PluginRegistry::default_search_path());
      return run_bench(c.bench_options, reg);
    }
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return 2;
  }
  return 0;
}
