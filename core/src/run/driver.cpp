// A run from start to end: building and resuming, the run folder, the stages
// in order, and the summary.
#include <frmdem/io/checkpoint.hpp>
#include <frmdem/io/packing.hpp>

#include "run/driver.hpp"
#include "run/summary.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <functional>

namespace frmdem {

namespace fs = std::filesystem;

namespace {

// The spec with the command line's particle limit (a guard, not physics).
RunSpec limited(const RunSpec& spec, std::size_t max_particles) {
  RunSpec s = spec;
  if (s.breakage) s.breakage->max_particles = max_particles;
  return s;
}

}  // namespace

RunDriver::RunDriver(const RunSpec& spec, PluginRegistry& registry, const RunOptions& options)
    : spec_(spec), registry_(registry), options_(options) {
  sim_ = build_simulation(options.max_particles > 0 ? limited(spec, options.max_particles) : spec, registry);
  if (options.threads > 0) sim_->set_threads(options.threads);
  sim_->set_max_overlap(spec.output.max_overlap);
  sim_->set_breakage_active(false);  // each stage says whether particles break
  sim_->init();  // boundaries check their references here, before anything is written
  dir_ = options.out_dir.empty() ? fs::path("runs") / spec.file.stem() : options.out_dir;
  checkpoint_every_ = options.checkpoint_every >= 0 ? options.checkpoint_every : spec.output.checkpoint_every;
  config_text_ = checkpoint_config(spec);
  // One process per run folder (two would interleave their files), taken
  // before anything in it changes; a resume of a missing folder fails below.
  if (!options.resume) fs::create_directories(dir_);
  if (fs::is_directory(dir_)) lock_.emplace(dir_, "run folder");
  if (options.resume) resume_kernel();
  else write_resolved();
}

// A resume reads and checks the whole checkpoint, and loads the kernel's
// part, before any file of the folder changes.
void RunDriver::resume_kernel() {
  ck_ = read_checkpoint(dir_, config_text_);
  ckpt::Reader kernel(ck_->dir / "kernel.bin");
  sim_->load_state(kernel);
  try {
    (void)ck_->run.at("loop").at("stage").get<std::size_t>();
    (void)ck_->run.at("folder").at("files");
  } catch (const nlohmann::json::exception& e) {
    corrupt_checkpoint(*ck_, "run.json", e);
  }
  cut_back_outputs(dir_, ck_->run["folder"]["files"]);
  loop_ = &ck_->run["loop"];
}

void RunDriver::write_resolved() {
  YAML::Node resolved = YAML::Clone(spec_.resolved);
  resolved["frmdem_version"] = FRMDEM_VERSION;
  resolved["source_file"] = fs::absolute(spec_.file).lexically_normal().string();
  if (options_.threads > 0) resolved["threads"] = options_.threads;
  if (options_.max_particles > 0 && resolved["breakage"]) resolved["breakage"]["max_particles"] = options_.max_particles;
  fs::create_directories(dir_);
  YAML::Emitter em;
  em << resolved;
  io::write_file_atomic(dir_ / "config.resolved.yaml", std::string(em.c_str()) + "\n");
  // An earlier run's checkpoint would not match the files this run rewrites.
  fs::remove_all(dir_ / "checkpoint");
  fs::remove_all(dir_ / "checkpoint.resumable");
  fs::remove(dir_ / "summary.json");  // an earlier run's: a run killed before its own must leave none
}

void RunDriver::open_folder() {
  FrameExtras extras;
  extras.force_chains = spec_.output.force_chains;
  extras.section = spec_.output.section.on;
  extras.section_settings = spec_.output.section.settings;
  if (spec_.specimen.given) extras.lateral = spec_.specimen.lateral;
  out_ = std::make_unique<RunFolder>(dir_, *sim_, spec_.output.vtk, spec_.specimen.given, extras, ck_.has_value());
  if (spec_.output.voids) out_->enable_voids(*spec_.output.voids, ck_.has_value());
  attach_outputs();
  log_start();
}

// The outputs' state from the checkpoint, and the specimen's reference.
void RunDriver::attach_outputs() {
  if (ck_) {
    try {
      out_->load(ck_->run["folder"]);
      const auto& last = loop_->at("last_outputs");
      last_row_ = last.at("row").get<std::uint64_t>();
      last_frame_ = last.at("frame").get<std::uint64_t>();
      last_gsd_ = last.at("gsd").get<std::uint64_t>();
      last_voids_ = last.at("voids").get<std::uint64_t>();
      times_ = times_from(loop_->at("timing"));
      if (loop_->contains("neighbor_counts")) neighbor_counts_ = neighbor_counts_from(loop_->at("neighbor_counts"));
      wall_before_ = loop_->at("wall_seconds").get<double>();
      particle_steps_ = loop_->at("particle_steps").get<double>();
      stages_ = loop_->at("stages");
      breakage_started_ = loop_->at("breakage_started").get<bool>();
    } catch (const nlohmann::json::exception& e) {
      corrupt_checkpoint(*ck_, "run.json", e);
    }
  }
  probe_ = SpecimenProbe(spec_.specimen);
  if (spec_.specimen.given) {
    sim_->record_pair_forces(true);  // the Love-Weber stress of every row needs them
    probe_.set_reference(*sim_);
  }
  sim_->set_neighbor_counts(neighbor_counts_);
  sim_->set_phase_times(times_.kernel);  // init()'s force pass came before the wall clock starts
}

void RunDriver::log_start() {
  const bool quiet = options_.quiet;
  const Simulation& sim = *sim_;
  if (ck_) {
    out_->log(fmt::format("frmdem {} run '{}': resumed from checkpoint at step {}, t = {:.17g} s, {} particles, {} "
                          "thread(s)",
                          FRMDEM_VERSION, spec_.name, sim.step_count(), sim.time(), sim.particles.size(),
                          sim.settings().threads),
              !quiet);
  } else {
    out_->log(fmt::format("frmdem {} run '{}': {} particles, {} boundaries, {} stages, {} thread(s), output {}",
                          FRMDEM_VERSION, spec_.name, sim.particles.size(), sim.boundary_count(), spec_.stages.size(),
                          sim.settings().threads, dir_.string()),
              !quiet);
  }
  if (options_.max_particles > 0 && sim.breakage_configured())
    out_->log(fmt::format("breakage.max_particles = {} from the command line (the file says {}; 0 is 50 x the "
                          "initial count)",
                          options_.max_particles, spec_.breakage->max_particles),
              !quiet);
  wall0_ = Clock::now();
  last_checkpoint_ = wall0_;
  if (ck_) return;
  const std::string dt_how = spec_.kernel.dt_fixed > 0
                                 ? std::string("fixed")
                                 : fmt::format("Rayleigh x {} at r_min = {:.4g} m", spec_.kernel.dt_safety,
                                               sim.particles.min_radius());
  out_->log(fmt::format("time step {:.4g} s ({}), skin {:.4g} m, {} neighbour levels", sim.dt(), dt_how,
                        sim.settings().skin, sim.neighbors.levels()),
            !quiet);
  // Deep overlaps in a packing release their energy in the first steps; say
  // so before the guard stops the run, or when it will not.
  const double ov = sim.max_overlap_ratio(), guard = sim.settings().max_overlap;
  const bool deep = ov > 0.5 * guard;
  out_->log(fmt::format("{}largest overlap at the start: {:.3g} % of the smaller radius (output.max_overlap {:.3g} %){}",
                        deep ? "warning: " : "", 100 * ov, 100 * guard,
                        ov > guard ? ": the first health check stops the run" : ""),
            !quiet || deep);
}

std::size_t RunDriver::first_stage() const { return loop_ ? loop_->at("stage").get<std::size_t>() : 0; }

void RunDriver::finish() {
  const double wall = wall_before_ + std::chrono::duration<double>(Clock::now() - wall0_).count();
  if (exit_code_ == 0) {
    io::write_packing(dir_ / "packing.csv", sim_->particles,
                      {{"run", spec_.name}, {"time", fmt::format("{:.17g}", sim_->time())}});
    fs::remove_all(dir_ / "checkpoint");  // done: nothing to resume
    fs::remove_all(dir_ / "checkpoint.resumable");
  }
  times_.kernel = sim_->phase_times();
  const nlohmann::json s = summary(wall);
  if (wall > 0) {
    // Largest first: the line is read for what to optimise.
    std::vector<std::pair<double, std::string>> parts;
    for (const auto& [k, v] : s["timing"].items()) parts.emplace_back(v.get<double>(), k);
    std::sort(parts.begin(), parts.end(), std::greater<>());
    std::string shares;
    for (const auto& [v, k] : parts)
      if (v >= 0.005 * wall) shares += fmt::format("{}{} {:.1f} %", shares.empty() ? "" : ", ", k, 100 * v / wall);
    out_->log("time spent: " + shares, !options_.quiet);
  }
  io::write_json_atomic(dir_ / "summary.json", s);
  out_->log(fmt::format("run '{}' {}: {} steps, {:.1f} s wall, {:.3e} particle-steps/s", spec_.name, status_,
                        sim_->step_count(), wall, wall > 0 ? particle_steps_ / wall : 0.0),
            !options_.quiet);
}

nlohmann::json RunDriver::summary(double wall) const {
  SummaryInputs in{spec_, *sim_, *out_, status_, message_, wall, particle_steps_, stages_, times_};
  return run_summary(in);
}

// ---- Outputs -----------------------------------------------------------------

namespace {

// A stage's first row repeats the last state of the one before, with strains
// from zero: the key of a state is its step and its stage.
std::uint64_t state_key(const Simulation& sim, std::size_t stage) { return sim.step_count() * 64 + stage % 64; }

// Books the wall time of one output.
struct Timed {
  double& into;
  Clock::time_point t0 = Clock::now();
  ~Timed() { into += std::chrono::duration<double>(Clock::now() - t0).count(); }
};

}  // namespace

void RunDriver::row() {
  const std::uint64_t key = state_key(*sim_, stage_index_);
  if (key == last_row_) return;
  Timed t{times_.outputs};
  SpecimenRow r;
  if (spec_.specimen.given) r = probe_.measure(*sim_);
  out_->row(*sim_, stage_name_, spec_.specimen.given ? &r : nullptr);
  if (spec_.specimen.given && shear_) stage_rows_.push_back(r);
  last_row_ = key;
}

void RunDriver::frame() {
  const std::uint64_t key = state_key(*sim_, stage_index_);
  if (key == last_frame_) return;
  Timed t{times_.outputs};
  out_->vtk_frame(*sim_);
  last_frame_ = key;
}

void RunDriver::grading() {
  const std::uint64_t key = state_key(*sim_, stage_index_);
  if (key == last_gsd_) return;
  Timed t{times_.outputs};
  out_->gsd_frame(*sim_, stage_name_);
  last_gsd_ = key;
}

void RunDriver::void_field() {
  const std::uint64_t key = state_key(*sim_, stage_index_);
  if (key == last_voids_) return;
  Timed t{times_.outputs};
  out_->voids_frame(*sim_, stage_name_);
  last_voids_ = key;
}

int execute_run(const RunSpec& spec, PluginRegistry& registry, const RunOptions& options) {
  RunDriver run(spec, registry, options);
  run.open_folder();
  for (std::size_t k = run.first_stage(); k < spec.stages.size() && run.running(); ++k) run.stage(k);
  run.finish();
  return run.exit_code();
}

}  // namespace frmdem
