// A run: a YAML file validated against the kernel's and the plugins'
// declarations (run/spec.hpp), turned into a Simulation, driven through its
// protocol stages, and written to a run folder.
#pragma once
#include <frmdem/kernel/simulation.hpp>
#include <frmdem/run/registry.hpp>
#include <frmdem/run/spec.hpp>

#include <atomic>
#include <filesystem>
#include <memory>
#include <vector>

namespace frmdem {

// A request to stop a run, from outside it (the app's signal handlers): a
// run that sees it writes a checkpoint at the next step that can be
// resumed exactly, and returns 130. The value says why: SIGINT or SIGTERM.
class StopToken {
 public:
  StopToken() = default;
  explicit StopToken(const std::atomic<int>* signal) : signal_(signal) {}
  int requested() const { return signal_ ? signal_->load(std::memory_order_relaxed) : 0; }

 private:
  const std::atomic<int>* signal_ = nullptr;
};

struct RunOptions {
  std::filesystem::path out_dir;  // empty: runs/<yaml stem>
  int threads = 0;                // > 0 overrides the file
  bool quiet = false;             // no progress lines on stdout
  bool resume = false;            // continue from <out_dir>/checkpoint/
  double checkpoint_every = -1;   // wall seconds; >= 0 overrides output.checkpoint_every
  // > 0 overrides breakage.max_particles. A guard, not physics: like threads
  // it is not part of the configuration a checkpoint must match, so a run
  // stopped on the limit can resume with a higher one.
  std::size_t max_particles = 0;
  StopToken stop;
  // > 0: stop as a SIGTERM would once the run reaches this step (tests).
  std::uint64_t stop_at_step = 0;
};

// Parses and validates; throws config::ConfigError (file:line:column) or PluginError.
RunSpec load_run_spec(const std::filesystem::path& file, PluginRegistry& registry);

// Builds the simulation (particles, boundaries, breakage) of a spec.
std::unique_ptr<Simulation> build_simulation(const RunSpec& spec, PluginRegistry& registry);

// Runs a validated spec; writes the run folder. Returns the process exit code
// (0 done, 3 numerical blow-up, 130 stopped). With options.resume it
// continues from the folder's checkpoint/ (made with the same configuration)
// and gives the same result as a run never stopped.
int execute_run(const RunSpec& spec, PluginRegistry& registry, const RunOptions& options);

// The folder holds a checkpoint this spec can resume from: written at a stop
// or periodically (not at a blow-up), with the same configuration.
bool resumable_checkpoint(const std::filesystem::path& run_folder, const RunSpec& spec);

// Search path for a run file: its plugin_path entries, then the defaults.
std::vector<std::filesystem::path> plugin_search_path(const std::filesystem::path& file);

}  // namespace frmdem
