// Driving a validated run through its stages and writing the run folder.
#include <frmdem/fields.hpp>
#include <frmdem/io.hpp>
#include <frmdem/run.hpp>
#include <frmdem/specimen.hpp>
#include <frmdem/voids.hpp>

#include "run_voids.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <optional>

namespace frmdem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

std::atomic<int> g_signal{0};
extern "C" void on_signal(int s) { g_signal.store(s); }

std::string hms(double s) {
  if (!(s >= 0) || s > 1e7) return "--:--";
  const long t = static_cast<long>(s + 0.5);
  return t >= 3600 ? fmt::format("{}:{:02d}:{:02d}", t / 3600, (t / 60) % 60, t % 60)
                   : fmt::format("{}:{:02d}", t / 60, t % 60);
}

// Peak and critical state (mean over 29-30 % axial strain, as the paper) of a straining stage.
void summarise_shear(const std::vector<SpecimenRow>& rows, nlohmann::json& out) {
  const SpecimenRow* peak = &rows.front();
  for (const auto& r : rows)
    if (r.q_boundary > peak->q_boundary) peak = &r;
  out["peak_q"] = peak->q_boundary;
  out["peak_q_axial_strain"] = peak->axial_strain;
  out["peak_stress_ratio"] = peak->stress_ratio;
  double n = 0, p = 0, q = 0, e = 0, z = 0, pl = 0, ql = 0, inertial = 0;
  for (const auto& r : rows) {
    inertial = std::max(inertial, r.inertial_number);
    if (r.axial_strain < 0.29 || r.axial_strain > 0.30 + 1e-9) continue;
    n += 1;
    p += r.p_boundary;
    q += r.q_boundary;
    e += r.void_ratio;
    z += r.mechanical_coordination;
    pl += r.p;
    ql += r.q;
  }
  out["max_inertial_number"] = inertial;
  if (n > 0) {
    out["critical_state"] = {{"rows", n},
                             {"p", p / n},
                             {"q", q / n},
                             {"q_over_p", q / p},
                             {"void_ratio", e / n},
                             {"mechanical_coordination", z / n},
                             {"p_love_weber", pl / n},
                             {"q_love_weber", ql / n}};
  }
}

// What a VTK frame holds besides particles and walls (all off by default).
struct FrameExtras {
  bool force_chains = false;
  bool section = false;
  SectionSettings section_settings;  // 0: from the mean diameter at the first frame
  std::optional<std::size_t> lateral;  // the specimen's lateral boundary: its axis carries the section
};

// Writes a run's files; owns the open streams.
class RunFolder {
 public:
  RunFolder(const fs::path& dir, const Simulation& sim, bool vtk, bool specimen, const FrameExtras& extras = {})
      : dir_(dir), vtk_(vtk), breakage_(sim.breakage_configured()), extras_(extras) {
    fs::create_directories(dir_);
    if (vtk_) fs::create_directories(dir_ / "vtk");
    log_.open(dir_ / "log.txt", std::ios::trunc);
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
                                   "elastic_after", "energy_change", "local_steps", "max_overlap_after"});
    }
    csv_ = std::make_unique<io::CsvWriter>(dir_ / "timeseries.csv", columns_);
    if (vtk_) {
      particles_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "particles.pvd");
      if (sim.boundary_count()) walls_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "walls.pvd");
      if (extras_.force_chains) chains_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "force_chains.pvd");
      if (extras_.section) section_pvd_ = std::make_unique<io::PvdSeries>(dir_ / "section.pvd");
    }
  }

  void log(const std::string& line, bool to_stdout) {
    if (to_stdout) { std::fputs((line + "\n").c_str(), stdout); std::fflush(stdout); }
    log_ << line << '\n';
    log_.flush();
  }

  // One line per breakage event of the last force pass.
  void events(const Simulation& sim, const std::string& stage) {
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
  void set_breakage_reference(const Simulation& sim) {
    solid0_ = mass0_ = 0;
    for (std::size_t i = 0; i < sim.particles.size(); ++i) {
      solid0_ += 4.0 / 3.0 * M_PI * std::pow(sim.particles.radius[i], 3);
      mass0_ += sim.particles.mass[i];
    }
  }
  // Grading reference: the packing at the start of the first stage that does
  // not grow the radii (what breakage, if any, starts from).
  void set_grading_reference(const Simulation& sim) {
    grading_mass0_ = 0;
    for (const double m : sim.particles.mass) grading_mass0_ += m;
    bp0_ = breakage_potential(sim.particles);
    sieves_ = default_sieves(2 * sim.particles.max_radius());
    fs::create_directories(dir_ / "gsd");
    gsd_index_ = std::make_unique<io::CsvWriter>(
        dir_ / "gsd" / "index.csv",
        std::vector<std::string>{"frame", "file", "time", "stage", "particles", "unbroken_originals", "fragments",
                                 "mass", "breakage_potential", "relative_breakage", "relative_breakage_present"});
    gsd_generations_ = std::make_unique<io::CsvWriter>(dir_ / "gsd" / "generations.csv",
                                                       std::vector<std::string>{"frame", "time", "generation", "count"});
  }
  bool grading_reference_set() const { return gsd_index_ != nullptr; }
  // Hardin's B_r against the reference: lost mass as fines (default) or ignored.
  double relative_breakage(const Simulation& sim, bool lost_as_fines) const {
    if (!(bp0_ > 0)) return 0;
    return (bp0_ - breakage_potential(sim.particles, lost_as_fines ? grading_mass0_ : 0)) / bp0_;
  }
  double breakage_potential_initial() const { return bp0_; }
  double grading_reference_mass() const { return grading_mass0_; }
  std::size_t gsd_frames() const { return gsd_frame_; }

  // One grading curve (percent passing by mass at each sieve), with the
  // frame's line in gsd/index.csv and its generation counts.
  void gsd_frame(const Simulation& sim, const std::string& stage) {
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

  const std::optional<BreakageRecord>& first_event() const { return first_event_; }
  double initial_solid_volume() const { return solid0_; }
  double initial_mass() const { return mass0_; }

  void row(const Simulation& sim, const std::string& stage, const SpecimenRow* specimen) {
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

  void vtk_frame(const Simulation& sim, const std::string& stage) {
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
    (void)stage;
  }

  // The section's grid and plane are chosen once, at the first frame, so all
  // frames share them (a breaking specimen's mean diameter keeps falling).
  void fix_section(const Simulation& sim) {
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

  // Packing plus contact history: enough to look at and to start from.
  void checkpoint(const Simulation& sim, const fs::path& sub, const std::string& why) {
    const fs::path d = dir_ / sub;
    fs::create_directories(d);
    io::write_packing(d / "packing.csv", sim.particles,
                      {{"time", fmt::format("{:.17g}", sim.time())},
                       {"step", std::to_string(sim.step_count())}, {"reason", why}});
    std::string hist = "id_i,id_j,shear_x,shear_y,shear_z\n";
    const auto& nb = sim.neighbors;
    for (std::size_t k = 0; k < nb.size(); ++k) {
      if (!nb.touching[k]) continue;
      hist += fmt::format("{},{},{:.17g},{:.17g},{:.17g}\n", sim.particles.id[nb.pi[k]], sim.particles.id[nb.pj[k]],
                          nb.shear[k].x(), nb.shear[k].y(), nb.shear[k].z());
    }
    io::write_file_atomic(d / "contacts.csv", hist);
    YAML::Node st;
    st["time"] = sim.time();
    st["step"] = sim.step_count();
    st["reason"] = why;
    for (std::size_t k = 0; k < sim.boundary_count(); ++k) st["boundaries"][sim.boundary_name(k)] = sim.boundary(k).save();
    YAML::Emitter em;
    em << st;
    io::write_file_atomic(d / "state.yaml", std::string(em.c_str()) + "\n");
  }

  // output.voids: voids/voids.csv gets one row per frame.
  void enable_voids(const std::pair<voids::Region, voids::Options>& setup) {
    voids_setup_ = setup;
    fs::create_directories(dir_ / "voids");
    voids_csv_ = std::make_unique<io::CsvWriter>(
        dir_ / "voids" / "voids.csv",
        std::vector<std::string>{"time", "step", "stage", "file", "voxel", "cell", "region_voxels", "region_volume",
                                 "solid_volume", "void_volume", "porosity", "pore_distance_mean",
                                 "pore_distance_median", "pore_distance_p10", "pore_distance_p25",
                                 "pore_distance_p75", "pore_distance_p90", "pore_distance_max", "extended_voxels",
                                 "void_components", "void_specks", "largest_component_volume",
                                 "largest_component_fraction"});
  }

  void voids_frame(const Simulation& sim, const std::string& stage) {
    if (!voids_csv_) return;
    const auto t0 = Clock::now();
    const Particles& p = sim.particles;
    const auto& [region, options] = voids_setup_;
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

  const fs::path& dir() const { return dir_; }

 private:
  std::pair<voids::Region, voids::Options> voids_setup_;
  std::unique_ptr<io::CsvWriter> voids_csv_;
  int voids_frame_ = 0;
  fs::path dir_;
  bool vtk_, breakage_;
  double solid0_ = 0, mass0_ = 0;
  double grading_mass0_ = 0, bp0_ = 0;
  std::vector<double> sieves_;
  std::size_t gsd_frame_ = 0;
  std::unique_ptr<io::CsvWriter> gsd_index_, gsd_generations_;
  std::unique_ptr<io::CsvWriter> events_;
  std::optional<BreakageRecord> first_event_;
  std::ofstream log_;
  std::vector<std::string> columns_;
  std::unique_ptr<io::CsvWriter> csv_;
  std::unique_ptr<io::PvdSeries> particles_pvd_, walls_pvd_, chains_pvd_, section_pvd_;
  int frame_ = 0;
  FrameExtras extras_;
  ForceChains chains_;    // buffers reused from frame to frame
  SectionField section_;
  bool section_fixed_ = false;
  double section_axis_x_ = 0, section_plane_y_ = 0;
};

}  // namespace

int execute_run(const RunSpec& spec, PluginRegistry& registry, const RunOptions& options) {
  // Everything that can fail on input fails before the folder is touched.
  std::unique_ptr<Simulation> sim = build_simulation(spec, registry);
  if (options.threads > 0) sim->set_threads(options.threads);
  sim->set_max_overlap(spec.output.quantity("max_overlap"));
  sim->set_breakage_active(false);  // each stage says whether particles break
  sim->init();  // boundaries check their references here, before anything is written
  const fs::path dir = options.out_dir.empty() ? fs::path("runs") / spec.file.stem() : options.out_dir;
  const bool vtk = spec.output.boolean("vtk");
  const double progress_every = spec.output.quantity("progress_every");
  const auto health_every = static_cast<std::uint64_t>(spec.output.integer("health_every"));

  YAML::Node resolved = YAML::Clone(spec.resolved);
  resolved["frmdem_version"] = FRMDEM_VERSION;
  resolved["source_file"] = fs::absolute(spec.file).lexically_normal().string();
  if (options.threads > 0) resolved["threads"] = options.threads;
  fs::create_directories(dir);
  {
    YAML::Emitter em;
    em << resolved;
    io::write_file_atomic(dir / "config.resolved.yaml", std::string(em.c_str()) + "\n");
  }
  FrameExtras extras;
  extras.force_chains = spec.force_chains;
  extras.section = spec.section;
  extras.section_settings = {spec.section_spacing, spec.section_width};
  if (spec.specimen.given) extras.lateral = spec.specimen.lateral;
  RunFolder out(dir, *sim, vtk, spec.specimen.given, extras);
  const bool voids_on = spec.output.given("voids");  // nothing is computed unless asked for
  const double voids_every = voids_on ? spec.voids.quantity("every") : 0;
  if (voids_on) out.enable_voids(voids_setup(spec));
  SpecimenProbe probe(spec.specimen);
  if (spec.specimen.given) {
    sim->record_pair_forces(true);  // the Love-Weber stress of every row needs them
    probe.set_reference(*sim);
  }
  SpecimenRow last_row_values;
  const bool quiet = options.quiet;
  // The writers are subscribers: the loop only says when output is due.
  std::string stage_name;
  std::size_t stage_index = 0;
  std::vector<SpecimenRow>* shear_log = nullptr;  // rows of the current straining stage, for the summary
  std::vector<SpecimenRow> stage_rows;
  // A stage that ends on a due output would write the same state twice.
  std::uint64_t last_row = UINT64_MAX, last_frame = UINT64_MAX, last_gsd = UINT64_MAX, last_voids = UINT64_MAX;
  sim->bus.subscribe<OutputDue>([&](const OutputDue& e) {
    // Keyed by stage too: a stage's first row repeats the last state of the one before, with strains from zero.
    const std::uint64_t step = e.sim.step_count() * 64 + stage_index % 64;
    if (e.what == "timeseries" && step != last_row) {
      if (spec.specimen.given) last_row_values = probe.measure(e.sim);
      out.row(e.sim, stage_name, spec.specimen.given ? &last_row_values : nullptr);
      if (spec.specimen.given && shear_log) shear_log->push_back(last_row_values);
      last_row = step;
    } else if (e.what == "vtk" && step != last_frame) {
      out.vtk_frame(e.sim, stage_name);
      last_frame = step;
    } else if (e.what == "gsd" && step != last_gsd) {
      out.gsd_frame(e.sim, stage_name);
      last_gsd = step;
    } else if (e.what == "voids" && step != last_voids) {
      out.voids_frame(e.sim, stage_name);
      last_voids = step;
    }
  });
  if (sim->breakage_configured())
    sim->bus.subscribe<Breakage>([&](const Breakage& e) { out.events(e.sim, stage_name); });
  out.log(fmt::format("frmdem {} run '{}': {} particles, {} boundaries, {} stages, {} thread(s), output {}",
                      FRMDEM_VERSION, spec.name, sim->particles.size(), sim->boundary_count(), spec.stages.size(),
                      sim->settings().threads, dir.string()),
          !quiet);

  g_signal.store(0);
  auto old_int = std::signal(SIGINT, on_signal);
  auto old_term = std::signal(SIGTERM, on_signal);
  struct Restore {
    decltype(old_int) a, b;
    ~Restore() { std::signal(SIGINT, a); std::signal(SIGTERM, b); }
  } restore{old_int, old_term};

  const auto wall0 = Clock::now();
  double particle_steps = 0;
  const std::string dt_how = spec.kernel.dt_fixed > 0 ? std::string("fixed")
                                                     : fmt::format("Rayleigh x {} at r_min = {:.4g} m",
                                                                   spec.kernel.dt_safety, sim->particles.min_radius());
  out.log(fmt::format("time step {:.4g} s ({}), skin {:.4g} m, {} neighbour levels", sim->dt(), dt_how,
                      sim->settings().skin, sim->neighbors.levels()),
          !quiet);
  nlohmann::json stages = nlohmann::json::array();
  std::string status = "completed", message;
  int exit_code = 0;

  bool breakage_started = false;
  for (std::size_t si = 0; si < spec.stages.size() && exit_code == 0; ++si) {
    const StageSpec& st = spec.stages[si];
    for (const auto& [bi, ctl] : st.controls) sim->boundary(bi).control(ctl);
    sim->set_gravity(st.has_gravity ? st.gravity : spec.kernel.gravity);
    stage_name = st.name;
    stage_index = si;
    sim->particles.pos0 = sim->particles.pos;  // VTK displacement counts from the start of the stage
    sim->set_friction(st.friction >= 0 ? st.friction : spec.kernel.material.friction);
    sim->set_local_damping(st.local_damping >= 0 ? st.local_damping : spec.kernel.material.local_damping);
    sim->set_wall_friction(st.wall_friction);
    sim->set_breakage_active(st.breaks());
    if (sim->breakage_active() && !breakage_started) {
      breakage_started = true;
      out.set_breakage_reference(*sim);
    }
    if (st.grow_void_ratio == 0 && !out.grading_reference_set()) {
      out.set_grading_reference(*sim);
      sim->bus.publish(OutputDue{*sim, "gsd"});  // frame 0: the reference grading
    }
    std::uint64_t grow_left = 0;
    double grow_target = 0;
    nlohmann::json stage_extra = nlohmann::json::object();
    stage_rows.clear();
    shear_log = nullptr;
    if (spec.specimen.given) {
      probe.set_reference(*sim);
      stage_extra["void_ratio_start"] = probe.void_ratio(*sim);
      if (st.grow_void_ratio > 0) {
        grow_left = st.grow_steps;
        grow_target = st.grow_void_ratio;
      }
      double rate = st.axial_strain_rate;
      if (st.inertial_number > 0) {
        // I = rate d50 sqrt(rho / p), taken at the confining stress of the lateral boundary.
        const BoundaryState lat = sim->boundary(spec.specimen.lateral).state();
        const double p = lat.target_stress > 0 ? lat.target_stress : lat.stress;
        if (!(p > 0))
          throw std::runtime_error(fmt::format("stage '{}': inertial_number needs a confining stress; the lateral "
                                               "boundary carries none",
                                               st.name));
        // The platen speed is constant, so the true rate grows as 1 / (1 - strain): take the
        // end of the stage, so that I stays at or below the request throughout.
        const double end = st.stop_axial_strain > 0 && st.stop_axial_strain < 1 ? 1 - st.stop_axial_strain : 1.0;
        rate = st.inertial_number * end / (probe.d50() * std::sqrt(spec.kernel.material.density / p));
      }
      if (rate != 0) {
        // The top platen moves towards the specimen at rate x its initial height.
        const std::size_t ti = spec.specimen.top;
        const auto& info = registry.find(PluginKind::Boundary, spec.boundary_types[ti]).info;
        YAML::Node c;
        c["mode"] = "velocity";
        c["velocity"] = rate * probe.reference_height();
        sim->boundary(ti).control(config::validate(c, info.controls, spec.file.string(), st.name + " (shear)"));
        stage_extra["axial_strain_rate"] = rate;
        stage_extra["platen_velocity"] = rate * probe.reference_height();
        stage_extra["d50"] = probe.d50();
        shear_log = &stage_rows;
        out.log(fmt::format("stage '{}': axial strain rate {:.4g} 1/s (top platen {:.4g} m/s, d50 {:.4g} m)",
                            st.name, rate, rate * probe.reference_height(), probe.d50()),
                !quiet);
      }
    }
    sim->bus.publish(StageBegin{*sim, si, st.name});
    const double t0 = sim->time();
    const std::uint64_t s0 = sim->step_count();
    const auto stage_wall0 = Clock::now();
    const double out_every = st.output_every > 0 ? st.output_every : (st.max_time > 0 ? st.max_time / 100 : 0);
    const std::uint64_t out_steps = out_every > 0 ? 0 : std::max<std::uint64_t>(1, st.max_steps / 100);
    double next_out = t0, next_vtk = t0, next_voids = t0;
    std::uint64_t next_out_step = s0;
    auto last_progress = Clock::now();
    std::string reason;
    out.log(fmt::format("stage {} '{}' begins at t = {:.6g} s{}", si + 1, st.name, t0,
                        sim->breakage_configured()
                            ? (sim->breakage_active() ? ", particles break (" + sim->breakage().criterion_name + ", " +
                                                            sim->breakage().layout_name + ")"
                                                      : ", no breakage")
                            : ""),
            !quiet);
    const BreakageTotals stage_breakage0 = sim->breakage_totals();
    for (;;) {
      const double ts = sim->time() - t0;
      const std::uint64_t ns = sim->step_count() - s0;
      if (out_every > 0 ? sim->time() >= next_out - 1e-12 * out_every : ns >= next_out_step - s0) {
        sim->bus.publish(OutputDue{*sim, "timeseries"});
        if (out_every > 0) next_out += out_every;
        else next_out_step += out_steps;
      }
      if (st.vtk_every > 0 && sim->time() >= next_vtk - 1e-12 * st.vtk_every) {
        if (vtk) sim->bus.publish(OutputDue{*sim, "vtk"});
        sim->bus.publish(OutputDue{*sim, "gsd"});  // grading curves with the frames, VTK or not
        next_vtk += st.vtk_every;
      }
      if (voids_every > 0 && sim->time() >= next_voids - 1e-12 * voids_every) {
        sim->bus.publish(OutputDue{*sim, "voids"});
        next_voids += voids_every;
      }
      if (st.max_time > 0 && ts >= st.max_time * (1 - 1e-12)) { reason = "time limit"; break; }
      if (st.max_steps > 0 && ns >= st.max_steps) { reason = "step limit"; break; }
      if (st.stop_breakage_events > 0 &&
          sim->breakage_totals().events - stage_breakage0.events >= st.stop_breakage_events) {
        reason = "breakage events reached";
        break;
      }
      if (st.stop_axial_strain > 0 && probe.measure_axial_strain(*sim) >= st.stop_axial_strain) {
        reason = "axial strain reached";
        break;
      }
      const bool settling = st.settle_ke > 0 || st.settle_unbalanced > 0 || st.settle_stress > 0;
      if (settling && grow_left == 0 && ts >= st.settle_after && ns % 100 == 0 && ns > 0) {
        const bool ke_ok = st.settle_ke == 0 || sim->kinetic_energy() / sim->particles.size() < st.settle_ke;
        const bool ub_ok = st.settle_unbalanced == 0 || sim->unbalanced_force_ratio() < st.settle_unbalanced;
        bool stress_ok = true;
        for (std::size_t b = 0; b < sim->boundary_count() && st.settle_stress > 0; ++b) {
          const BoundaryState bs = sim->boundary(b).state();
          if (bs.target_stress > 0 && std::abs(bs.stress - bs.target_stress) > st.settle_stress * bs.target_stress)
            stress_ok = false;
        }
        if (ke_ok && ub_ok && stress_ok) { reason = "settled"; break; }
      }
      if (const int sig = g_signal.load()) {
        reason = sig == SIGINT ? "interrupted (SIGINT)" : "terminated (SIGTERM)";
        status = "interrupted";
        exit_code = 130;
        break;
      }
      if (ns % health_every == 0) {
        if (auto bad = sim->check_health()) {
          reason = "numerical blow-up";
          status = "blowup";
          message = bad->what;
          exit_code = 3;
          break;
        }
      }
      if (grow_left > 0) {
        // Scale every radius by the same factor so that, after grow_left more
        // steps, the solid volume gives the target void ratio of the current specimen volume.
        const double vs = solid_volume(sim->particles);
        const double want = probe.geometry(*sim).volume / (1 + grow_target);
        const double f = std::pow(want / vs, 1.0 / (3.0 * grow_left));
        Particles& pp = sim->particles;
        for (std::size_t i = 0; i < pp.size(); ++i) {
          pp.radius[i] *= f;
          pp.update_mass(static_cast<Index>(i));
        }
        if (--grow_left == 0) {
          stage_extra["void_ratio_grown"] = probe.void_ratio(*sim);
          // The grading achieved, by mass, at the sieve sizes the file asked for.
          const YAML::Node gen = spec.resolved["particles"]["generate"];
          if (gen) {
            const auto sizes = gen["grading"]["sizes"].as<std::vector<double>>();
            stage_extra["grading"] = {{"sizes", sizes},
                                      {"passing_requested", gen["grading"]["passing"].as<std::vector<double>>()},
                                      {"passing_achieved", grading_passing(sim->particles, sizes)}};
          }
        }
      }
      try {
        sim->step();
      } catch (const std::exception& e) {
        // A state the kernel cannot go on from (non-finite positions reach the
        // neighbour search before the next health check): a blow-up, diagnosed.
        auto bad = sim->check_health();
        reason = "numerical blow-up";
        status = "blowup";
        message = bad ? bad->what + " (" + e.what() + ")" : e.what();
        exit_code = 3;
        break;
      }
      particle_steps += static_cast<double>(sim->particles.size());
      const auto now = Clock::now();
      if (!quiet && std::chrono::duration<double>(now - last_progress).count() >= progress_every) {
        last_progress = now;
        const double el = std::chrono::duration<double>(now - stage_wall0).count();
        double frac = 0;
        if (st.max_time > 0) frac = (sim->time() - t0) / st.max_time;
        if (st.max_steps > 0) frac = std::max(frac, double(sim->step_count() - s0) / st.max_steps);
        if (st.stop_axial_strain > 0)
          frac = std::max(frac, probe.measure_axial_strain(*sim) / st.stop_axial_strain);
        const double eta = frac > 0 ? el * (1 - frac) / frac : -1;
        out.log(fmt::format("{:>10}  step {:>9}  t {:.5f} s  particles {}  contacts {}  KE {:.3e} J  "
                            "unbalanced {:.3g}  {:.0f}%  ETA {}{}",
                            st.name, sim->step_count(), sim->time(), sim->particles.size(),
                            sim->pair_contacts() + sim->wall_contact_count(), sim->kinetic_energy(),
                            sim->unbalanced_force_ratio(), 100 * frac, hms(eta),
                            st.settle_ke > 0 || st.settle_unbalanced > 0 || st.settle_stress > 0
                                ? " (or when settled)"
                                : ""),
                true);
      }
    }
    sim->bus.publish(OutputDue{*sim, "timeseries"});
    if (vtk && (exit_code == 0 || exit_code == 130)) sim->bus.publish(OutputDue{*sim, "vtk"});
    if (exit_code == 0 || exit_code == 130) sim->bus.publish(OutputDue{*sim, "gsd"});
    if (voids_on && (exit_code == 0 || exit_code == 130)) sim->bus.publish(OutputDue{*sim, "voids"});
    const double stage_wall = std::chrono::duration<double>(Clock::now() - stage_wall0).count();
    sim->bus.publish(StageEnd{*sim, si, st.name, reason});
    out.log(fmt::format("stage {} '{}' ends: {} at t = {:.6g} s after {} steps ({:.1f} s wall)", si + 1, st.name,
                        reason, sim->time(), sim->step_count() - s0, stage_wall),
            !quiet);
    if (exit_code == 3) out.log("error: " + message, true);
    stages.push_back({{"name", st.name},
                      {"end_reason", reason},
                      {"start_time", t0},
                      {"end_time", sim->time()},
                      {"steps", sim->step_count() - s0},
                      {"wall_seconds", stage_wall},
                      {"kinetic_energy", sim->kinetic_energy()},
                      {"unbalanced_force_ratio", sim->unbalanced_force_ratio()}});
    if (sim->breakage_configured()) {
      const BreakageTotals& bt = sim->breakage_totals();
      stages.back()["breakage"] = {{"active", sim->breakage_active()},
                                   {"events", bt.events - stage_breakage0.events},
                                   {"volume_lost", bt.volume_lost - stage_breakage0.volume_lost},
                                   {"mass_lost", bt.mass_lost - stage_breakage0.mass_lost},
                                   {"energy_injected", bt.energy_injected - stage_breakage0.energy_injected},
                                   {"removed_fragments", bt.removed - stage_breakage0.removed},
                                   {"removed_volume", bt.volume_removed - stage_breakage0.volume_removed}};
    }
    if (spec.specimen.given) {
      const SpecimenRow end = probe.measure(*sim);
      stage_extra["void_ratio_end"] = end.void_ratio;
      stage_extra["axial_strain_end"] = end.axial_strain;
      stage_extra["volumetric_strain_end"] = end.volumetric_strain;
      stage_extra["sigma_1_end"] = end.sigma_1;
      stage_extra["sigma_3_end"] = end.sigma_3;
      stage_extra["mechanical_coordination_end"] = end.mechanical_coordination;
      if (!stage_rows.empty()) summarise_shear(stage_rows, stage_extra);
      stages.back()["specimen"] = stage_extra;
    }
  }

  const double wall = std::chrono::duration<double>(Clock::now() - wall0).count();
  if (exit_code == 0) {
    io::write_packing(dir / "packing.csv", sim->particles,
                      {{"run", spec.name}, {"time", fmt::format("{:.17g}", sim->time())}});
  } else {
    out.checkpoint(*sim, "checkpoint", status);
    out.log(fmt::format("checkpoint written to {}", (dir / "checkpoint").string()), true);
  }
  sim->bus.publish(RunEnd{*sim, status});
  nlohmann::json summary = {
      {"frmdem_version", FRMDEM_VERSION},
      {"name", spec.name},
      {"status", status},
      {"message", message},
      {"seed", spec.seed},
      {"threads", sim->settings().threads},
      {"particles", sim->particles.size()},
      {"steps", sim->step_count()},
      {"time", sim->time()},
      {"dt", sim->dt()},
      {"kinetic_energy", sim->kinetic_energy()},
      {"contacts", sim->pair_contacts()},
      {"wall_contacts", sim->wall_contact_count()},
      {"neighbor_builds", sim->neighbors.builds()},
      {"wall_seconds", wall},
      {"particle_steps_per_second", wall > 0 ? particle_steps / wall : 0.0},
      {"stages", stages},
  };
  if (exit_code == 0) summary["packing"] = "packing.csv";
  nlohmann::json bounds = nlohmann::json::object();
  for (std::size_t k = 0; k < sim->boundary_count(); ++k) {
    const BoundaryState s = sim->boundary(k).state();
    nlohmann::json b = {{"mode", s.mode}, {"stress", s.stress}, {"force", {s.force.x(), s.force.y(), s.force.z()}},
                        {"position", {s.position.x(), s.position.y(), s.position.z()}}, {"contacts", s.contacts}};
    for (const auto& [key, v] : s.geometry) b["geometry"][key] = v;
    bounds[sim->boundary_name(k)] = b;
  }
  summary["boundaries"] = bounds;
  if (out.grading_reference_set()) {
    nlohmann::json gens = nlohmann::json::array();
    for (const auto c : generation_counts(sim->particles)) gens.push_back(c);
    summary["grading"] = {{"cutoff", kHardinCutoff},
                          {"reference_mass", out.grading_reference_mass()},
                          {"breakage_potential_initial", out.breakage_potential_initial()},
                          {"breakage_potential", breakage_potential(sim->particles, out.grading_reference_mass())},
                          {"relative_breakage", out.relative_breakage(*sim, true)},
                          {"relative_breakage_present", out.relative_breakage(*sim, false)},
                          {"generation_counts", gens},
                          {"frames", out.gsd_frames()},
                          {"folder", "gsd"}};
  }
  if (sim->breakage_configured()) {
    const BreakageTotals& bt = sim->breakage_totals();
    std::uint64_t originals = 0;
    int max_gen = 0;
    for (const auto g : sim->particles.generation) {
      originals += g == 0;
      max_gen = std::max(max_gen, int(g));
    }
    summary["breakage"] = {{"criterion", sim->breakage().criterion_name},
                           {"layout", sim->breakage().layout_name},
                           {"events", bt.events},
                           {"unbroken_originals", originals},
                           {"fragments", sim->particles.size() - originals},
                           {"max_generation", max_gen},
                           {"removed_fragments", bt.removed},
                           {"removed_volume", bt.volume_removed},
                           {"removed_mass", bt.mass_removed},
                           {"volume_lost", bt.volume_lost},
                           {"volume_loss_fraction", out.initial_solid_volume() > 0 ? bt.volume_lost / out.initial_solid_volume() : 0.0},
                           {"mass_lost", bt.mass_lost},
                           {"mass_loss_fraction", out.initial_mass() > 0 ? bt.mass_lost / out.initial_mass() : 0.0},
                           {"energy_injected", bt.energy_injected},
                           {"local_steps", bt.local_steps},
                           {"min_radius", sim->particles.min_radius()},
                           {"events_file", "events.csv"}};
    if (const auto& e = out.first_event()) {
      // The criterion's measure at the first break: the force for max_contact_force (crush tests).
      summary["breakage"]["first_event"] = {{"time", e->time},
                                            {"step", e->step},
                                            {"parent_id", e->parent},
                                            {"parent_radius", e->parent_radius},
                                            {"value", e->value},
                                            {"threshold", e->threshold}};
    }
  }
  if (spec.specimen.given && !stages.empty()) {
    // The headline numbers of a triaxial test, gathered from the stages.
    nlohmann::json sp = nlohmann::json::object();
    for (const auto& stg : stages) {
      if (!stg.contains("specimen")) continue;
      const auto& x = stg["specimen"];
      if (x.contains("void_ratio_grown") && !sp.contains("initial_void_ratio")) {
        sp["initial_void_ratio"] = x["void_ratio_grown"];
        if (x.contains("grading")) sp["grading"] = x["grading"];
        sp["generation_stage"] = stg["name"];
      }
      if (x.contains("peak_q")) {
        sp["shear_stage"] = stg["name"];
        for (const char* k : {"peak_q", "peak_q_axial_strain", "peak_stress_ratio", "max_inertial_number",
                              "axial_strain_rate", "critical_state", "void_ratio_start", "volumetric_strain_end"})
          if (x.contains(k)) sp[k] = x[k];
        sp["sigma_3"] = sim->boundary(spec.specimen.lateral).state().target_stress;
      }
    }
    if (!sp.contains("initial_void_ratio")) sp["initial_void_ratio"] = stages.front()["specimen"]["void_ratio_start"];
    summary["specimen"] = sp;
  }
  // Packing height and solid fraction help judge a deposition at a glance.
  if (!sim->particles.empty()) {
    double zmax = -1e300, zmin = 1e300, vol = 0;
    for (std::size_t i = 0; i < sim->particles.size(); ++i) {
      zmax = std::max(zmax, sim->particles.pos[i].z() + sim->particles.radius[i]);
      zmin = std::min(zmin, sim->particles.pos[i].z() - sim->particles.radius[i]);
      const double r = sim->particles.radius[i];
      vol += 4.0 / 3.0 * M_PI * r * r * r;
    }
    summary["packing_z_range"] = {zmin, zmax};
    summary["solid_volume"] = vol;
  }
  io::write_json_atomic(dir / "summary.json", summary);
  out.log(fmt::format("run '{}' {}: {} steps, {:.1f} s wall, {:.3e} particle-steps/s", spec.name, status,
                      sim->step_count(), wall, wall > 0 ? particle_steps / wall : 0.0),
          !quiet);
  return exit_code;
}

}  // namespace frmdem
