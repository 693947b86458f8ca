// A run's checkpoint folder: the kernel's state (kernel.bin), the plugins'
// (plugins.bin), the run loop's (run.json, named records), the configuration
// it belongs to (config.yaml), and for reading by eye state.yaml, packing.csv
// and contacts.csv. Internal to libfrmdem.
#pragma once
#include <frmdem/kernel/simulation.hpp>
#include <frmdem/measure/specimen.hpp>
#include <frmdem/run/spec.hpp>

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <string>

namespace frmdem {

// The resolved configuration a checkpoint belongs to (threads and the
// checkpoint interval left out: they do not change the results).
std::string checkpoint_config(const RunSpec& spec);

// Writes dir/checkpoint/ whole: into a new folder first, swapped into place
// at the end, so a kill while writing leaves the previous checkpoint intact.
// A checkpoint that is not resumable (a blow-up's, for diagnosis) keeps the
// resumable one it replaces as checkpoint.resumable/.
void write_checkpoint(const std::filesystem::path& dir, const Simulation& sim, const std::string& why,
                      bool resumable, const nlohmann::json& run, const std::string& config);

struct Checkpoint {
  std::filesystem::path dir;  // the run folder's checkpoint/
  YAML::Node state;           // state.yaml
  nlohmann::json run;         // run.json
};

// Reads and checks a run folder's checkpoint before anything is changed:
// whole, resumable, of this configuration and of this format.
Checkpoint read_checkpoint(const std::filesystem::path& run_dir, const std::string& config);
// The boundaries' and the criterion's saved states (plugins.bin).
void load_plugin_states(const Checkpoint& ck, Simulation& sim);
// Cuts every appended file back to its size at the checkpoint.
void cut_back_outputs(const std::filesystem::path& run_dir, const nlohmann::json& files);
// A checkpoint file that reads but lacks what it should: named as corrupt.
[[noreturn]] void corrupt_checkpoint(const Checkpoint& ck, const std::string& file, const std::exception& e);

// Where the wall time went (summary.json "timing"): the kernel's phases, and
// the run's outputs and checkpoints; carried through checkpoints so that a
// resumed run reports the whole run.
struct RunTimes {
  PhaseTimes kernel;
  double outputs = 0, checkpoints = 0;
};
nlohmann::json times_json(const RunTimes& t);
RunTimes times_from(const nlohmann::json& j);
// The neighbour list's build causes and refreshes (summary.json, run.json).
nlohmann::json neighbor_counts_json(const NeighborCounts& c);
NeighborCounts neighbor_counts_from(const nlohmann::json& j);

// A specimen row as bit patterns (a row may hold NaN or inf), by name.
nlohmann::json row_json(const SpecimenRow& r);
SpecimenRow row_from(const nlohmann::json& j);

nlohmann::json totals_json(const BreakageTotals& t);
BreakageTotals totals_from(const nlohmann::json& j);

}  // namespace frmdem
