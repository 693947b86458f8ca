// `frmdem campaign`: the local executor. The runs of a campaign are this
// same binary in child processes, a few at a time; Ctrl-C stops starting
// new ones while the running ones checkpoint; the comparison and its
// figures (tools/campaign_plots.py) come last.
#pragma once
#include <frmdem/run/campaign.hpp>

#include <cstddef>
#include <filesystem>

namespace frmdem::app {

struct CampaignOptions {
  std::filesystem::path out_dir;     // empty: runs/<campaign file stem>
  int jobs = 0;                      // runs at once; 0: the number of cores
  std::filesystem::path frmdem_exe;  // the binary that runs each run
  bool quiet = false;
  bool dry_run = false;  // write and validate the run files, run nothing
  // Write comparison/ (tables, fits, figures) from the runs completed so far;
  // touch no run file and run nothing, so runs still going are not disturbed.
  bool compare_only = false;
  double checkpoint_every = 600;  // wall seconds between each run's checkpoints (0: none), so a kill loses little
  std::size_t max_particles = 0;  // > 0: every run's --max-particles (the run files stay as they are)
};

// Writes every run file (and validates it), runs those not already completed
// with the same file, then writes `comparison/`. Returns 0 when every run
// completed, 3 otherwise (the comparison is written from what completed).
int run_campaign(const CampaignSpec& spec, PluginRegistry& registry, const CampaignOptions& options);

// The folder of frmdem's Python tools: share/frmdem/tools beside the
// executable's bin/, in the build tree as in an installed one.
std::filesystem::path tools_dir(const std::filesystem::path& exe);

}  // namespace frmdem::app
