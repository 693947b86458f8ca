// Campaigns: a matrix of runs (confining pressures x fragment layouts) made
// from one run file, run several at once, resumable, and compared (the
// paper's Tables 3-4 and critical-state lines). `frmdem campaign FILE`.
#pragma once
#include <frmdem/registry.hpp>

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <string>
#include <vector>

namespace frmdem {

struct CampaignRun {
  std::string label;          // "<layout>_<pressure>", e.g. "dfm_1MPa"
  std::string layout;         // "none" or a layout plugin name
  std::string pressure_text;  // as written in the campaign file
  double pressure = 0;        // Pa
  // per_pressure settings of this run: dotted path in the run file, value as written.
  std::vector<std::pair<std::string, std::string>> settings;
};

struct CampaignSpec {
  std::filesystem::path file;  // the campaign file
  std::string name;
  std::filesystem::path base;  // the run file the runs are made from
  YAML::Node base_node;
  std::vector<std::string> layouts;
  int threads = 1;             // per run
  double p_a = 101325;         // Eq. 11
  double xi = 0.7;
  std::vector<std::string> per_pressure_keys;  // dotted paths, in file order
  std::vector<CampaignRun> runs;  // pressures outer, layouts inner
};

// Reads and validates a campaign file (errors name file:line:column).
CampaignSpec load_campaign(const std::filesystem::path& file, PluginRegistry& registry);

// The run file of one run: the base with every `stress` of the protocol's
// boundary settings set to the run's pressure, `breakage` dropped for
// `none` or its layout replaced by {type: layout}, `name` = label, the
// run's per_pressure settings applied (those under `breakage` skipped for
// `none`), and a relative `particles.from` made absolute.
YAML::Node campaign_run_file(const CampaignSpec& spec, const CampaignRun& run);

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

// comparison/: runs.csv, table3 (B_r), table4 (broken / unbroken), csl (fits
// per layout), each as .csv and .md, from the runs' summary.json files.
void write_campaign_comparison(const CampaignSpec& spec, const std::filesystem::path& dir);

}  // namespace frmdem
