// The files of a run folder and the writers that own them: log.txt,
// timeseries.csv, events.csv, gsd/, the VTK series and voids/ (internal to
// libfrmdem). The stage loop calls them directly when an output is due.
#pragma once
#include <frmdem/io/files.hpp>
#include <frmdem/io/vtk.hpp>
#include <frmdem/kernel/simulation.hpp>
#include <frmdem/measure/fields.hpp>
#include <frmdem/measure/specimen.hpp>
#include <frmdem/run/spec.hpp>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace frmdem {

// What a VTK frame holds besides particles and walls.
struct FrameExtras {
  bool force_chains = false;
  bool section = false;
  SectionSettings section_settings;    // 0: from the mean diameter at the first frame
  std::optional<std::size_t> lateral;  // the specimen's lateral boundary: its axis carries the section
};

class RunFolder {
 public:
  // append: continue the files of a checkpointed run (already cut back to the checkpoint).
  RunFolder(const std::filesystem::path& dir, const Simulation& sim, bool vtk, bool specimen,
            const FrameExtras& extras, bool append);

  void log(const std::string& line, bool to_stdout);
  // One line per breakage event of the last force pass.
  void events(const Simulation& sim, const std::string& stage);
  void row(const Simulation& sim, const std::string& stage, const SpecimenRow* specimen);
  void vtk_frame(const Simulation& sim);
  void gsd_frame(const Simulation& sim, const std::string& stage);
  void voids_frame(const Simulation& sim, const std::string& stage);
  // output.voids: voids/voids.csv gets one row per frame.
  void enable_voids(const VoidsOutput& setup, bool append);

  // Loss fractions count from the solid present when particles start to break
  // (after any growth of the radii).
  void set_breakage_reference(const Simulation& sim);
  // Grading reference: the packing at the start of the first stage that does
  // not grow the radii (what breakage, if any, starts from).
  void set_grading_reference(const Simulation& sim);
  bool grading_reference_set() const { return gsd_index_ != nullptr; }
  // Hardin's B_r against the reference: lost mass as fines (default) or ignored.
  double relative_breakage(const Simulation& sim, bool lost_as_fines) const;
  double breakage_potential_initial() const { return bp0_; }
  double grading_reference_mass() const { return grading_mass0_; }
  std::size_t gsd_frames() const { return gsd_frame_; }
  const std::optional<BreakageRecord>& first_event() const { return first_event_; }
  double initial_solid_volume() const { return solid0_; }
  double initial_mass() const { return mass0_; }
  const std::filesystem::path& dir() const { return dir_; }

  // Restart: the references, the frame counters and how far each appended
  // file and .pvd series had got, so that a resume cuts them back there.
  nlohmann::json save() const;
  // After the files were cut back (cut_back_outputs) and opened for appending.
  void load(const nlohmann::json& j);

 private:
  void open_grading(io::CsvWriter::Mode mode);
  // The section's grid and plane are chosen once, at the first frame, so all
  // frames share them (a breaking specimen's mean diameter keeps falling).
  void fix_section(const Simulation& sim);

  std::filesystem::path dir_;
  bool vtk_, breakage_;
  std::ofstream log_;
  std::vector<std::string> columns_;
  std::unique_ptr<io::CsvWriter> csv_, events_;
  double solid0_ = 0, mass0_ = 0;
  std::optional<BreakageRecord> first_event_;
  // Grading.
  double grading_mass0_ = 0, bp0_ = 0;
  std::vector<double> sieves_;
  std::size_t gsd_frame_ = 0;
  std::unique_ptr<io::CsvWriter> gsd_index_, gsd_generations_;
  // Frames.
  std::unique_ptr<io::PvdSeries> particles_pvd_, walls_pvd_, chains_pvd_, section_pvd_;
  int frame_ = 0;
  FrameExtras extras_;
  ForceChains chains_;  // buffers reused from frame to frame
  SectionField section_;
  bool section_fixed_ = false;
  double section_axis_x_ = 0, section_plane_y_ = 0;
  // Void fields.
  std::optional<VoidsOutput> voids_;
  std::unique_ptr<io::CsvWriter> voids_csv_;
  int voids_frame_ = 0;
};

}  // namespace frmdem
