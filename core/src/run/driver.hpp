// The run driver: execute_run's parts, each doing one thing, in the order a
// run goes (internal to libfrmdem).
//
//   RunDriver run(spec, registry, options);  // builds the simulation, reads a checkpoint
//   run.open_folder();                        // the run folder's files, fresh or cut back
//   for each stage from run.first_stage(): run.stage(k)
//   run.finish();                             // packing.csv and summary.json
#pragma once
#include <frmdem/io/files.hpp>
#include <frmdem/measure/specimen.hpp>
#include <frmdem/run/run.hpp>

#include "run/run_checkpoint.hpp"
#include "run/run_folder.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace frmdem {

using Clock = std::chrono::steady_clock;

// What a stage keeps from step to step (a checkpoint saves it).
struct StageProgress {
  double t0 = 0;
  std::uint64_t s0 = 0;
  std::uint64_t grow_left = 0;
  double grow_target = 0;
  double next_out = 0, next_vtk = 0, next_voids = 0;
  std::uint64_t next_out_step = 0;
  BreakageTotals breakage0;  // totals at the stage start
  double wall_before = 0;    // wall seconds of the stage before a resume
};

nlohmann::json progress_json(const StageProgress& p);
StageProgress progress_from(const nlohmann::json& j);

// One stage under way.
struct StageRun {
  StageRun(std::size_t i, const StageSpec& s, bool from_checkpoint) : index(i), spec(s), resumed(from_checkpoint) {}
  std::size_t index;
  const StageSpec& spec;
  bool resumed;  // continues from the checkpoint
  StageProgress progress;
  nlohmann::json extra = nlohmann::json::object();  // the stage's specimen block of summary.json
  Clock::time_point wall0 = Clock::now(), last_progress = Clock::now();
  double out_every = 0;          // s between rows; 0: every out_steps steps
  std::uint64_t out_steps = 0;
  std::vector<double> servo_worst;  // per boundary: the worst relative servo error so far
  std::string reason;               // why it ended
};

class RunDriver {
 public:
  // Everything that can fail on input fails here, before the folder is touched.
  RunDriver(const RunSpec& spec, PluginRegistry& registry, const RunOptions& options);

  void open_folder();
  std::size_t first_stage() const;
  bool running() const { return exit_code_ == 0; }
  void stage(std::size_t index);
  void finish();
  int exit_code() const { return exit_code_; }

 private:
  // driver.cpp: set-up and the end of the run.
  void resume_kernel();
  void write_resolved();
  void attach_outputs();
  void log_start();
  nlohmann::json summary(double wall) const;
  // stage.cpp: a stage's beginning, loop and end.
  StageRun begin_stage(std::size_t index);
  void resume_stage(StageRun& s);
  void start_stage(StageRun& s);
  bool step_once(StageRun& s, bool entering);
  void outputs_due(StageRun& s);
  bool stop_condition(StageRun& s) const;
  bool stopped_or_checkpointed(StageRun& s);
  void watch_servos(StageRun& s);
  void progress_line(const StageRun& s, Clock::time_point now);
  void end_stage(StageRun& s);
  nlohmann::json stage_record(const StageRun& s, double wall) const;
  void save_checkpoint(const StageRun& s, const std::string& why, bool resumable);
  void blowup(StageRun& s, const std::string& what);
  // triaxial.cpp: the specimen's references, the platen drive and growth.
  void begin_specimen_stage(StageRun& s);
  void drive_top(const StageSpec& st, double velocity);
  void grow_radii(StageRun& s);
  void end_specimen_stage(StageRun& s);
  // Outputs, each written once per state (a stage that ends on a due output
  // would write the same state twice).
  void row();
  void frame();
  void grading();
  void void_field();

  const RunSpec& spec_;
  PluginRegistry& registry_;
  const RunOptions& options_;
  std::unique_ptr<Simulation> sim_;
  std::filesystem::path dir_;
  double checkpoint_every_;
  std::string config_text_;
  std::optional<io::FolderLock> lock_;
  std::optional<Checkpoint> ck_;
  const nlohmann::json* loop_ = nullptr;  // the checkpoint's run loop record
  std::unique_ptr<RunFolder> out_;
  SpecimenProbe probe_;

  // The stage under way, as the outputs see it.
  std::string stage_name_;
  std::size_t stage_index_ = 0;
  bool shear_ = false;                  // the stage strains: its rows go to its summary
  std::vector<SpecimenRow> stage_rows_;
  // The last state each output was written for (step x 64 + stage).
  std::uint64_t last_row_ = UINT64_MAX, last_frame_ = UINT64_MAX, last_gsd_ = UINT64_MAX, last_voids_ = UINT64_MAX;

  RunTimes times_;
  NeighborCounts neighbor_counts_;  // restored from a checkpoint
  Clock::time_point wall0_ = Clock::now();
  double wall_before_ = 0, particle_steps_ = 0;
  nlohmann::json stages_ = nlohmann::json::array();
  std::string status_ = "completed", message_;
  int exit_code_ = 0;
  Clock::time_point last_checkpoint_ = Clock::now();
  int stop_signal_ = 0;            // a stop asked for, waiting for a step that can be checkpointed
  std::uint64_t stop_waited_ = 0;  // steps waited so far
  bool breakage_started_ = false;
};

}  // namespace frmdem
