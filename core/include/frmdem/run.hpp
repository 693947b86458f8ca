// A run: a YAML file validated against the kernel's and the plugins'
// declarations, turned into a Simulation, driven through its protocol stages,
// and written to a run folder.
#pragma once
#include <frmdem/config.hpp>
#include <frmdem/registry.hpp>
#include <frmdem/simulation.hpp>
#include <frmdem/specimen.hpp>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace frmdem {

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
};

struct StageSpec {
  std::string name;
  config::Params params;                                        // the stage's own keys
  std::vector<std::pair<std::size_t, config::Params>> controls;  // boundary index -> settings
  double max_time = 0;             // s, 0: none
  std::uint64_t max_steps = 0;     // 0: none
  double settle_ke = 0;            // J per particle; 0: not a stop condition
  double settle_unbalanced = 0;    // 0: not a stop condition
  double settle_after = 0;         // s: settle checks start after this stage time
  double output_every = 0;         // s of simulated time between timeseries rows
  double vtk_every = 0;            // s between VTK frames; 0: at stage end only
  bool has_gravity = false;        // the stage sets its own gravity
  Vec3 gravity = Vec3::Zero();
  double friction = -1;            // particle friction during the stage; < 0: the material's
  double local_damping = -1;       // local damping during the stage; < 0: the material's
  double wall_friction = -1;       // friction of all boundary contacts; < 0: each boundary's own
  double grow_void_ratio = 0;      // > 0: grow radii to this void ratio of the specimen (needs `specimen`)
  std::uint64_t grow_steps = 0;    // steps over which to grow
  double axial_strain_rate = 0;    // 1/s, top platen moves to compress the specimen at this rate
  double inertial_number = 0;      // > 0: choose the rate from I = rate d50 sqrt(rho / sigma_3)
  double stop_axial_strain = 0;    // > 0: stage ends at this axial strain
  std::uint64_t stop_breakage_events = 0;  // > 0: stage ends after this many breakage events in it
  double settle_stress = 0;        // > 0: settled also needs every servo within this relative error
  std::string breakage = "auto";   // on, off, auto (on unless the stage grows radii)
  bool breaks() const { return breakage == "on" || (breakage == "auto" && grow_void_ratio == 0); }
};



// Everything a run needs, validated. Building it loads the plugins.
struct RunSpec {
  std::filesystem::path file;
  std::string name;
  std::uint64_t seed = 1;
  int threads = 1;
  KernelSettings kernel;
  bool domain_given = false;
  config::Params particles;
  std::vector<std::string> boundary_names, boundary_types;
  std::vector<config::Params> boundary_params;
  std::vector<StageSpec> stages;
  SpecimenSpec specimen;
  config::Params output;
  bool force_chains = false;      // output.force_chains
  bool section = false;           // output.section is true or a map
  double section_spacing = 0;     // m; 0: the mean particle diameter at the first frame
  double section_width = 0;       // m; 0: twice that diameter
  config::Params voids;         // output.voids, validated; empty when not given
  config::Params voids_region;  // output.voids.region, validated; empty: the default region
  std::string criterion_type, layout_type;  // empty: no breakage
  config::Params criterion_params, layout_params;
  double breakage_min_age = 0;
  std::size_t breakage_max_particles = 0;
  bool breakage_remove_engulfed = true;
  YAML::Node resolved;  // config.resolved.yaml
};

// The kernel's own declarations, for `frmdem check` and the docs.
const std::vector<config::ParamSpec>& top_level_spec();

// Parses and validates; throws config::ConfigError (file:line:column) or PluginError.
RunSpec load_run_spec(const std::filesystem::path& file, PluginRegistry& registry);

// Builds the simulation (particles, boundaries) of a spec.
std::unique_ptr<Simulation> build_simulation(const RunSpec& spec, PluginRegistry& registry);

// Runs a validated spec; writes the run folder. Returns the process exit code
// (0 done, 3 numerical blow-up, 130 interrupted). With options.resume it
// continues from the folder's checkpoint/ (made with the same configuration)
// and gives the same result as a run never stopped.
int execute_run(const RunSpec& spec, PluginRegistry& registry, const RunOptions& options);

// The folder holds a checkpoint this spec can resume from: written at an
// interrupt or periodically (not at a blow-up), with the same configuration.
bool resumable_checkpoint(const std::filesystem::path& run_folder, const RunSpec& spec);

// Search path for a run file: its plugin_path entries, then the defaults.
std::vector<std::filesystem::path> plugin_search_path(const std::filesystem::path& file);

}  // namespace frmdem
