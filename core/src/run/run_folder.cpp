// The run folder's writers.
#include <frmdem/io/voids.hpp>
#include <frmdem/measure/measure.hpp>

#include "run/run_folder.hpp"
#include "run/run_voids.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <cstdio>

namespace frmdem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// append: continue the files of a checkpointed run (already cut back to the checkpoint).
RunFolder::RunFolder(const fs::path& dir, const Simulation& sim, bool vtk, bool specimen, const FrameExtras& extras,
          bool append)
    : dir_(dir), vtk_(vtk), breakage_(sim.breakage_configured()), extras_(extras) {
  fs::create_directories(dir_);
  if (vtk_) fs::create_directories(dir_ / "vtk");
  log_.open(dir_ / "log.txt", append ? std::ios::app : std::ios::trunc);
  const auto mode = append ? io::CsvWriter::Mode::append : io::CsvWriter::Mode::truncate;
  columns_ = {"step", "time", "stage", "particles", "contacts", "wall_contacts", "kinetic_energy",
              "elastic_energy", "gravity_energy", "unbalanced_force_ratio", "dt", "max_overlap_ratio"};
  for (std::size_t k = 0; k < sim.boundary_count(); ++k) {
    const std::string& n = sim.boundary_name(k);
    for (const char* c : {"_stress", "_force_x", "_force_y", "_force_z", "_x", "_y", "_z", "_contacts"})
      columns_.push_back(n + c);
  }
  if (specimen)
    for (const auto& c : SpecimenProbe::columns()) columns_.push_back(c);
  if (breakage_) {
    for (const char* c : {"breakage_events", "unbroken_originals", "fragments", "volume_loss", "volume_loss_fraction",
                          "mass_loss", "mass_loss_fraction", "breakage_energy", "local_steps", "min_radius",
                          "removed_fragments", "removed_volume", "relative_breakage", "relative_breakage_present"})
      columns_.push_back(c);
    set_breakage_reference(sim);
    events_ = std::make_unique<io::CsvWriter>(
        dir_ / "events.csv",
        std::vector<std::string>{"time", "step", "stage", "parent_id", "parent_radius", "generation", "criterion",
                                 "value", "threshold", "layout", "daughters", "first_daughter_id",
                                 "min_daughter_radius", "volume_before", "volume_after", "mass_before",
                                 "mass_after", "kinetic_before", "kinetic_after", "elastic_before",
                                 "elastic_after", "energy_change", "local_steps", "max_overlap_after"},
        mode);
  }
  csv_ = std::make_unique<io::CsvWriter>(dir_ / "timeseries.csv", columns_, mode);
  if (vtk_) {
    particles_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "particles.pvd", append);
    if (sim.boundary_count()) walls_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "walls.pvd", append);
    if (extras_.force_chains) chains_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "force_chains.pvd", append);
    if (extras_.section) section_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "section.pvd", append);
  }
}

void RunFolder::log(const std::string& line, bool to_stdout) {
  if (to_stdout) { std::fputs((line + "\n").c_str(), stdout); std::fflush(stdout); }
  log_ << line << '\n';
  log_.flush();
}

// One line per breakage event of the last force pass.
void RunFolder::events(const Simulation& sim, const std::string& stage) {
  const BreakageSetup& b = sim.breakage();
  for (const BreakageRecord& e : sim.breakage_events()) {
    if (!first_event_ && !e.removed) first_event_ = e;
    const double change = (e.kinetic_after + e.elastic_after) - (e.kinetic_before + e.elastic_before);
    events_->row({io::CsvCell(e.time), io::CsvCell(e.step), io::CsvCell(stage), io::CsvCell(e.parent),
                  io::CsvCell(e.parent_radius), io::CsvCell(std::uint64_t(e.generation)),
                  io::CsvCell(e.removed ? std::string("engulfed") : b.criterion_name), io::CsvCell(e.value),
                  io::CsvCell(e.threshold), io::CsvCell(e.removed ? std::string("removed") : b.layout_name),
                  io::CsvCell(std::uint64_t(e.daughters)),
                  (e.removed ? io::CsvCell(std::string()) : io::CsvCell(e.first_daughter)), io::CsvCell(e.min_daughter_radius), io::CsvCell(e.volume_before),
                  io::CsvCell(e.volume_after), io::CsvCell(e.mass_before), io::CsvCell(e.mass_after),
                  io::CsvCell(e.kinetic_before), io::CsvCell(e.kinetic_after), io::CsvCell(e.elastic_before),
                  io::CsvCell(e.elastic_after), io::CsvCell(change), io::CsvCell(std::uint64_t(e.local_steps)),
                  io::CsvCell(e.max_overlap_after)});
  }
}

// Loss fractions count from the solid present when particles start to break
// (after any growth of the radii).
void RunFolder::set_breakage_reference(const Simulation& sim) {
  solid0_ = mass0_ = 0;
  for (std::size_t i = 0; i < sim.particles.size(); ++i) {
    solid0_ += sphere_volume(sim.particles.radius[i]);
    mass0_ += sim.particles.mass[i];
  }
}
// Grading reference: the packing at the start of the first stage that does
// not grow the radii (what breakage, if any, starts from).
void RunFolder::set_grading_reference(const Simulation& sim) {
  grading_mass0_ = 0;
  for (const double m : sim.particles.mass) grading_mass0_ += m;
  bp0_ = breakage_potential(sim.particles);
  sieves_ = default_sieves(2 * sim.particles.max_radius());
  open_grading(io::CsvWriter::Mode::truncate);
}
void RunFolder::open_grading(io::CsvWriter::Mode mode) {
  fs::create_directories(dir_ / "gsd");
  gsd_index_ = std::make_unique<io::CsvWriter>(
      dir_ / "gsd" / "index.csv",
      std::vector<std::string>{"frame", "file", "time", "stage", "particles", "unbroken_originals", "fragments",
                               "mass", "breakage_potential", "relative_breakage", "relative_breakage_present"},
      mode);
  gsd_generations_ = std::make_unique<io::CsvWriter>(
      dir_ / "gsd" / "generations.csv", std::vector<std::string>{"frame", "time", "generation", "count"}, mode);
}
// Hardin's B_r against the reference: lost mass as fines (default) or ignored.
double RunFolder::relative_breakage(const Simulation& sim, bool lost_as_fines) const {
  if (!(bp0_ > 0)) return 0;
  return (bp0_ - breakage_potential(sim.particles, lost_as_fines ? grading_mass0_ : 0)) / bp0_;
}

// One grading curve (percent passing by mass at each sieve), with the
// frame's line in gsd/index.csv and its generation counts.
void RunFolder::gsd_frame(const Simulation& sim, const std::string& stage) {
  if (!gsd_index_) return;
  const std::string name = fmt::format("gsd_{:06d}.csv", gsd_frame_);
  const auto fines = grading_passing(sim.particles, sieves_, grading_mass0_);
  const auto present = grading_passing(sim.particles, sieves_);
  std::string text = fmt::format("# time: {:.17g}\n# stage: {}\nsize,passing,passing_present\n", sim.time(), stage);
  for (std::size_t k = 0; k < sieves_.size(); ++k)
    text += fmt::format("{:.9g},{:.9g},{:.9g}\n", sieves_[k], 100 * fines[k], 100 * present[k]);
  io::write_file_atomic(dir_ / "gsd" / name, text);
  const auto gens = generation_counts(sim.particles);
  double mass = 0;
  for (const double m : sim.particles.mass) mass += m;
  const std::uint64_t originals = gens.empty() ? 0 : gens[0];
  gsd_index_->row({io::CsvCell(std::uint64_t(gsd_frame_)), io::CsvCell(name), io::CsvCell(sim.time()),
                   io::CsvCell(stage), io::CsvCell(std::uint64_t(sim.particles.size())), io::CsvCell(originals),
                   io::CsvCell(std::uint64_t(sim.particles.size() - originals)), io::CsvCell(mass),
                   io::CsvCell(breakage_potential(sim.particles, grading_mass0_)),
                   io::CsvCell(relative_breakage(sim, true)), io::CsvCell(relative_breakage(sim, false))});
  for (std::size_t g = 0; g < gens.size(); ++g)
    gsd_generations_->row({io::CsvCell(std::uint64_t(gsd_frame_)), io::CsvCell(sim.time()),
                           io::CsvCell(std::uint64_t(g)), io::CsvCell(gens[g])});
  ++gsd_frame_;
}


void RunFolder::row(const Simulation& sim, const std::string& stage, const SpecimenRow* specimen) {
  std::vector<io::CsvCell> r;
  r.reserve(columns_.size());
  r.insert(r.end(), {io::CsvCell(sim.step_count()), io::CsvCell(sim.time()), io::CsvCell(stage),
                     io::CsvCell(sim.particles.size()), io::CsvCell(sim.pair_contacts()),
                     io::CsvCell(sim.wall_contact_count()), io::CsvCell(sim.kinetic_energy()),
                     io::CsvCell(sim.elastic_energy()), io::CsvCell(sim.gravity_energy()),
                     io::CsvCell(sim.unbalanced_force_ratio()), io::CsvCell(sim.dt()),
                     io::CsvCell(sim.max_overlap_ratio())});
  for (std::size_t k = 0; k < sim.boundary_count(); ++k) {
    const BoundaryState s = sim.boundary(k).state();
    for (double v : {s.stress, s.force.x(), s.force.y(), s.force.z(), s.position.x(), s.position.y(), s.position.z()})
      r.emplace_back(v);
    r.emplace_back(s.contacts);
  }
  if (specimen) {
    std::vector<double> v;
    SpecimenProbe::append(*specimen, v);
    for (double x : v) r.emplace_back(x);
  }
  if (breakage_) {
    const BreakageTotals& t = sim.breakage_totals();
    std::uint64_t originals = 0;
    for (const auto g : sim.particles.generation) originals += g == 0;
    r.insert(r.end(), {io::CsvCell(t.events), io::CsvCell(originals),
                       io::CsvCell(std::uint64_t(sim.particles.size() - originals)), io::CsvCell(t.volume_lost),
                       io::CsvCell(solid0_ > 0 ? t.volume_lost / solid0_ : 0.0), io::CsvCell(t.mass_lost),
                       io::CsvCell(mass0_ > 0 ? t.mass_lost / mass0_ : 0.0), io::CsvCell(t.energy_injected),
                       io::CsvCell(t.local_steps), io::CsvCell(sim.particles.min_radius()), io::CsvCell(t.removed),
                       io::CsvCell(t.volume_removed), io::CsvCell(relative_breakage(sim, true)),
                       io::CsvCell(relative_breakage(sim, false))});
  }
  csv_->row(std::span<const io::CsvCell>(r));
}

void RunFolder::vtk_frame(const Simulation& sim) {
  if (!vtk_) return;
  const std::string base = fmt::format("{:06d}", frame_++);
  io::ParticleVtkOptions o;
  o.displacement = true;
  o.angular_velocity = true;
  o.force = true;
  o.generation = o.parent = o.strength = breakage_;  // lineage of the fragments
  // The Eq. 6 stress when a criterion had it computed; right after an event
  // the daughters have none yet, and the frame goes without.
  if (!sim.particle_stress().empty() && sim.particle_stress().size() == sim.particles.size())
    o.stress = &sim.particle_stress();
  const std::string pf = "vtk/particles_" + base + ".vtp";
  io::write_particles_vtp(dir_ / pf, sim.particles, o);
  particles_pvd_->add(sim.time(), pf);
  if (walls_pvd_) {
    SurfaceMesh mesh;
    for (std::size_t k = 0; k < sim.boundary_count(); ++k) sim.boundary(k).mesh(mesh);
    const std::string wf = "vtk/walls_" + base + ".vtp";
    io::write_mesh_vtp(dir_ / wf, mesh);
    walls_pvd_->add(sim.time(), wf);
  }
  if (chains_pvd_) {
    gather_force_chains(sim, chains_);
    const std::string cf = "vtk/force_chains_" + base + ".vtp";
    io::write_force_chains_vtp(dir_ / cf, chains_);
    chains_pvd_->add(sim.time(), cf);
  }
  if (section_pvd_) {
    if (!section_fixed_) fix_section(sim);
    coarse_grain_section(sim.particles, section_axis_x_, section_plane_y_, extras_.section_settings, section_);
    const std::string sf = "vtk/section_" + base + ".vti";
    io::write_section_vti(dir_ / sf, section_, true);
    section_pvd_->add(sim.time(), sf);
  }
}

// The section's grid and plane are chosen once, at the first frame, so all
// frames share them (a breaking specimen's mean diameter keeps falling).
void RunFolder::fix_section(const Simulation& sim) {
  SectionSettings& s = extras_.section_settings;
  const double d = mean_diameter(sim.particles);
  if (s.spacing == 0) s.spacing = d;
  if (s.width == 0) s.width = 2 * d;
  if (extras_.lateral) {
    const Vec3 c = sim.boundary(*extras_.lateral).state().position;
    section_axis_x_ = c.x();
    section_plane_y_ = c.y();
  } else if (!sim.particles.empty()) {
    // No specimen: the middle of the particles' x-y extent.
    Vec3 lo = sim.particles.pos[0], hi = lo;
    for (const Vec3& x : sim.particles.pos) { lo = lo.cwiseMin(x); hi = hi.cwiseMax(x); }
    section_axis_x_ = 0.5 * (lo.x() + hi.x());
    section_plane_y_ = 0.5 * (lo.y() + hi.y());
  }
  section_fixed_ = true;
  log(fmt::format("section: plane y = {:.6g} m through x = {:.6g} m, spacing {:.4g} m, width {:.4g} m "
                  "(mean diameter {:.4g} m)",
                  section_plane_y_, section_axis_x_, s.spacing, s.width, d),
      false);
}

// Restart: the references, the frame counters and how far each appended
// file and .pvd series had got, so that a resume cuts them back there.
nlohmann::json RunFolder::save() const {
  nlohmann::json j;
  j["solid0"] = solid0_;
  j["mass0"] = mass0_;
  j["grading"] = gsd_index_ != nullptr;
  j["grading_mass0"] = grading_mass0_;
  j["bp0"] = bp0_;
  j["sieves"] = sieves_;
  j["gsd_frame"] = gsd_frame_;
  j["frame"] = frame_;
  j["voids_frame"] = voids_frame_;
  j["section"] = {{"fixed", section_fixed_},
                  {"axis_x", section_axis_x_},
                  {"plane_y", section_plane_y_},
                  {"spacing", extras_.section_settings.spacing},
                  {"width", extras_.section_settings.width}};
  if (first_event_) {
    const BreakageRecord& e = *first_event_;
    j["first_event"] = {{"time", e.time},   {"step", e.step},   {"parent", e.parent},
                        {"parent_radius", e.parent_radius}, {"value", e.value}, {"threshold", e.threshold}};
  }
  nlohmann::json files = nlohmann::json::object();
  files["log.txt"] = fs::file_size(dir_ / "log.txt");
  for (const io::CsvWriter* w :
       {csv_.get(), events_.get(), gsd_index_.get(), gsd_generations_.get(), voids_csv_.get()})
    if (w) files[fs::relative(w->path(), dir_).generic_string()] = fs::file_size(w->path());
  j["files"] = files;
  nlohmann::json pvd = nlohmann::json::object();
  for (const io::PvdSeries* s : {particles_pvd_.get(), walls_pvd_.get(), chains_pvd_.get(), section_pvd_.get()})
    if (s) pvd[s->path().filename().string()] = s->entries().size();
  j["pvd"] = pvd;
  return j;
}

// After the files were cut back (cut_back_outputs) and opened for appending.
void RunFolder::load(const nlohmann::json& j) {
  solid0_ = j.at("solid0").get<double>();
  mass0_ = j.at("mass0").get<double>();
  grading_mass0_ = j.at("grading_mass0").get<double>();
  bp0_ = j.at("bp0").get<double>();
  sieves_ = j.at("sieves").get<std::vector<double>>();
  if (j.at("grading").get<bool>()) open_grading(io::CsvWriter::Mode::append);
  gsd_frame_ = j.at("gsd_frame").get<std::size_t>();
  frame_ = j.at("frame").get<int>();
  voids_frame_ = j.at("voids_frame").get<int>();
  const auto& sec = j.at("section");
  section_fixed_ = sec.at("fixed").get<bool>();
  section_axis_x_ = sec.at("axis_x").get<double>();
  section_plane_y_ = sec.at("plane_y").get<double>();
  extras_.section_settings.spacing = sec.at("spacing").get<double>();
  extras_.section_settings.width = sec.at("width").get<double>();
  if (j.contains("first_event")) {
    const auto& e = j["first_event"];
    BreakageRecord r;
    r.time = e.at("time").get<double>();
    r.step = e.at("step").get<std::uint64_t>();
    r.parent = e.at("parent").get<Id>();
    r.parent_radius = e.at("parent_radius").get<double>();
    r.value = e.at("value").get<double>();
    r.threshold = e.at("threshold").get<double>();
    first_event_ = r;
  }
  const auto& pvd = j.at("pvd");
  for (io::PvdSeries* s : {particles_pvd_.get(), walls_pvd_.get(), chains_pvd_.get(), section_pvd_.get()})
    if (s) s->keep_first(pvd.value(s->path().filename().string(), std::size_t(0)));
}

// output.voids: voids/voids.csv gets one row per frame.
void RunFolder::enable_voids(const VoidsOutput& setup, bool append) {
  voids_ = setup;
  fs::create_directories(dir_ / "voids");
  voids_csv_ = std::make_unique<io::CsvWriter>(
      dir_ / "voids" / "voids.csv",
      std::vector<std::string>{"time", "step", "stage", "file", "voxel", "cell", "region_voxels", "region_volume",
                               "solid_volume", "void_volume", "porosity", "pore_distance_mean",
                               "pore_distance_median", "pore_distance_p10", "pore_distance_p25",
                               "pore_distance_p75", "pore_distance_p90", "pore_distance_max", "extended_voxels",
                               "void_components", "void_specks", "largest_component_volume",
                               "largest_component_fraction"},
      append ? io::CsvWriter::Mode::append : io::CsvWriter::Mode::truncate);
}

void RunFolder::voids_frame(const Simulation& sim, const std::string& stage) {
  if (!voids_csv_) return;
  const auto t0 = Clock::now();
  const Particles& p = sim.particles;
  const voids::Region& region = voids_->region;
  const voids::Options& options = voids_->options;
  try {
    // The default voxel follows the smallest fragment: refuse a frame that would not fit in memory.
    const voids::Plan pl = voids::plan(p.pos, p.radius, region, options);
    if (pl.voxels() > kMaxVoidVoxels)
      throw std::invalid_argument(fmt::format("{:.3g} voxels of {:.4g} m, more than {:.0e}", pl.voxels(), pl.voxel,
                                              kMaxVoidVoxels));
  } catch (const std::invalid_argument& e) {
    log(fmt::format("voids: no frame at t = {:.6g} s: {}", sim.time(), e.what()), true);
    return;
  }
  const voids::Fields f = voids::compute(p.pos, p.radius, region, options);
  const voids::Stats& s = f.stats;
  const std::string base = fmt::format("{:06d}", voids_frame_++);
  const std::string file = "voids/voids_" + base + ".vdb";
  voids::write_vdb(dir_ / file, f, sim.time());
  {
    io::CsvWriter hist(dir_ / "voids" / ("pore_distance_" + base + ".csv"),
                       {"distance_lo", "distance_hi", "voxels", "fraction"});
    for (std::size_t b = 0; b < s.histogram.size(); ++b)
      hist.row({io::CsvCell(s.histogram_edges[b]), io::CsvCell(s.histogram_edges[b + 1]),
                io::CsvCell(s.histogram[b]),
                io::CsvCell(s.void_voxels ? double(s.histogram[b]) / double(s.void_voxels) : 0.0)});
  }
  voids_csv_->row({io::CsvCell(sim.time()), io::CsvCell(sim.step_count()), io::CsvCell(stage), io::CsvCell(file),
                   io::CsvCell(s.voxel), io::CsvCell(s.cell), io::CsvCell(s.region_voxels),
                   io::CsvCell(s.region_volume), io::CsvCell(s.solid_volume), io::CsvCell(s.void_volume),
                   io::CsvCell(s.porosity), io::CsvCell(s.distance_mean), io::CsvCell(s.distance_median),
                   io::CsvCell(s.distance_p10), io::CsvCell(s.distance_p25), io::CsvCell(s.distance_p75),
                   io::CsvCell(s.distance_p90), io::CsvCell(s.distance_max), io::CsvCell(s.extended_voxels),
                   io::CsvCell(s.components), io::CsvCell(s.specks), io::CsvCell(s.largest_component_volume),
                   io::CsvCell(s.largest_component_fraction)});
  log(fmt::format("{} at t = {:.6g} s: porosity {:.4f}, {} void component(s), largest {:.4f} of the void, "
                  "{:.3g} voxels, {:.1f} s",
                  file, sim.time(), s.porosity, s.components, s.largest_component_fraction,
                  double(s.region_voxels), std::chrono::duration<double>(Clock::now() - t0).count()),
      false);
}

}  // namespace frmdem
