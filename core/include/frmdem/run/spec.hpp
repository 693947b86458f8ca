// A run file as typed sections. load_run_spec (run/run.hpp) parses each
// section once against its declaration (run_file_sections(): the defaults
// live there), and nothing after it reads the YAML by key.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/io/voids_plan.hpp>
#include <frmdem/kernel/simulation.hpp>
#include <frmdem/measure/fields.hpp>
#include <frmdem/measure/specimen.hpp>
#include <frmdem/run/generate.hpp>

#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace frmdem {

// `particles`: exactly one of a file and a generated specimen.
struct ParticleSource {
  std::filesystem::path from;            // a packing file or .xyzr scene (absolute); empty: generate
  std::optional<GenerateSpec> generate;  // density and seed from the run
  config::Location where;                // of `from` or `generate`: errors found while building name it
  config::Location section;              // of the particles map
};

struct BoundarySpec {
  std::string name, type;  // as in the run file; type is the plugin's name
  config::Params params;
};

struct BreakageSpec {
  std::string criterion, layout;  // plugin names
  config::Params criterion_params, layout_params;
  double min_age;
  std::size_t max_particles;  // 0: 50 x the initial count
  bool remove_engulfed;
};

enum class StageBreakage { Auto, On, Off };

struct StageSpec {
  std::string name;
  std::vector<std::pair<std::size_t, config::Params>> controls;  // boundary index -> settings
  // The top platen's setting in a stage that strains the specimen, validated
  // against its plugin's controls; the stage gives it the speed.
  std::optional<config::Params> top_drive;
  double max_time;          // s, 0: none
  std::uint64_t max_steps;  // 0: none
  double settle_ke;          // J per particle; 0: not a stop condition
  double settle_unbalanced;  // 0: not a stop condition
  double settle_stress;      // > 0: every servo within this relative error of its target
  double settle_after;       // s: settle checks start after this stage time
  double output_every;       // s of simulated time between timeseries rows; 0: 1/100 of the limit
  double vtk_every;          // s between VTK frames; 0: at stage end only
  std::optional<Vec3> gravity;  // the stage's own; none: the run's
  double friction;              // particle friction during the stage; < 0: the material's
  double local_damping;         // < 0: the material's
  double wall_friction;         // friction of all boundary contacts; < 0: each boundary's own
  double grow_void_ratio;       // > 0: grow radii to this void ratio of the specimen
  std::uint64_t grow_steps;     // steps over which to grow
  double axial_strain_rate;     // 1/s: the top platen compresses the specimen at this rate
  double inertial_number;       // > 0: the rate from I = rate d50 sqrt(rho / sigma_3)
  double stop_axial_strain;     // > 0: the stage ends at this axial strain
  std::uint64_t stop_breakage_events;  // > 0: the stage ends after this many breakage events in it
  StageBreakage breakage;

  // Particles break in this stage (auto: unless it grows the radii).
  bool breaks() const {
    return breakage == StageBreakage::On || (breakage == StageBreakage::Auto && grow_void_ratio == 0);
  }
  // The stage may end early once settled (and then does not watch its servos).
  bool settles() const { return settle_ke > 0 || settle_unbalanced > 0 || settle_stress > 0; }
};

struct SectionOutput {
  bool on;
  SectionSettings settings;  // 0: from the mean diameter at the first frame
};

struct VoidsOutput {
  double every;  // s between fields from each stage start; 0: stage ends only
  voids::Region region;
  voids::Options options;
  config::Location where;  // of output.voids
};

struct OutputSpec {
  bool vtk, force_chains;
  SectionOutput section;
  double progress_every;        // wall seconds between progress lines
  std::uint64_t health_every;   // steps between health checks
  double max_overlap;           // fraction of the smaller radius that stops the run
  double checkpoint_every;      // wall seconds between checkpoints; 0: only on a stop
  std::optional<VoidsOutput> voids;
};

// Everything a run needs, validated. Building it loads the plugins.
struct RunSpec {
  std::filesystem::path file;
  std::string name;
  std::uint64_t seed;
  int threads;
  KernelSettings kernel;
  bool domain_given;
  ParticleSource particles;
  std::vector<BoundarySpec> boundaries;
  SpecimenSpec specimen;  // given = false without a `specimen` section
  std::optional<BreakageSpec> breakage;
  std::vector<StageSpec> stages;
  OutputSpec output;
  YAML::Node resolved;  // config.resolved.yaml: every section with its defaults, in SI

  std::optional<std::size_t> boundary_index(const std::string& name) const;
};

// One section of the run file as `frmdem schema` shows it.
struct SchemaSection {
  std::string path;     // "material", "protocol[].stop.settled", ...
  std::string meaning;  // one line
  std::vector<config::ParamSpec> params;
};

// Every section the run file may hold, in the order of the reference.
const std::vector<SchemaSection>& run_file_sections();

}  // namespace frmdem
