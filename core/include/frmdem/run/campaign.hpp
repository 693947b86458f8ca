// Campaigns: a matrix of runs (confining pressures x fragment layouts) made
// from one run file, and compared (the paper's Tables 3-4 and critical-state
// lines). `frmdem campaign FILE` runs them (apps/frmdem/campaign_exec.hpp).
#pragma once
#include <frmdem/run/registry.hpp>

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

// One run of a campaign in its folder, its run file written and validated.
struct CampaignJob {
  const CampaignRun* run = nullptr;
  std::filesystem::path folder, file;  // <campaign>/runs/<label>/ and its run.yaml
  std::filesystem::path new_file;      // where the new run file was written (run.yaml, or beside it)
  bool skip = false;     // completed with this same file
  bool resume = false;   // an unchanged run stopped with a checkpoint: continued, not restarted
  bool changed = false;  // the file differs from the one the folder's results came from
};

// Writes every run file of the campaign into dir/runs/<label>/ and validates
// it, before anything runs: a changed file goes beside the old one
// (run.yaml.new; run.yaml.dry-run in a dry run over results) until
// commit_campaign_files puts them all in place. Folders a process holds are
// refused (io::FileError).
std::vector<CampaignJob> prepare_campaign_runs(const CampaignSpec& spec, PluginRegistry& registry,
                                               const std::filesystem::path& dir, bool dry_run);
// Puts every changed run file in place; the results of an earlier file are
// kept aside as summary.superseded.json.
void commit_campaign_files(const std::vector<CampaignJob>& jobs);
// The run folder holds a summary.json of a completed run.
bool campaign_run_completed(const std::filesystem::path& folder);

// comparison/: runs.csv, table3 (B_r), table4 (broken / unbroken), csl (fits
// per layout), each as .csv and .md, from the runs' summary.json files.
void write_campaign_comparison(const CampaignSpec& spec, const std::filesystem::path& dir);

}  // namespace frmdem
