// The DEM kernel: particles, neighbour list, boundaries, contact law and a
// velocity Verlet integrator. Knows nothing of YAML, stages or files.
#pragma once
#include <frmdem/kernel/contact/law.hpp>
#include <frmdem/kernel/neighbor.hpp>
#include <frmdem/kernel/particles.hpp>
#include <frmdem/plugin/boundary.hpp>
#include <frmdem/plugin/criterion.hpp>
#include <frmdem/plugin/layout.hpp>

#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace frmdem {

namespace detail {
class Lap;
}
namespace ckpt {
class Reader;  // frmdem/io/checkpoint.hpp: the kernel's state is saved by the io room
class Writer;
}

struct KernelSettings {
  Material material;
  Vec3 gravity = Vec3(0, 0, -9.81);
  double dt_safety = 0.2;  // fraction of the Rayleigh step at the smallest radius
  double dt_fixed = 0;     // > 0: use this step instead (benchmarks)
  double skin = 0;         // Verlet skin, m; 0: 0.2 x the smallest radius at init
  int threads = 1;
  // Fewer pairs than this take the one-thread pair pass (the same bits), and
  // fewer particles than this the one-thread wall pass: waking threads costs
  // tens of microseconds, far more on a busy machine.
  std::size_t parallel_min_pairs = 4096;
  // Fewer particles than this integrate (and test their skin) on one thread.
  std::size_t parallel_min_particles = 4096;
  int sort_every = 50;     // re-sort particles for locality every this many rebuilds (0: never)
  // When no more than this share of the particles has moved past its skin,
  // only those are re-referenced (NeighborList::refresh) and the list is not
  // built again (0: every skin crossing builds the whole list).
  double refresh_share = 1.0 / 64;
  // A build at least this often (steps; 0: only when needed): a checkpoint
  // waits for a build (checkpointable), so it comes within this many steps.
  int max_build_interval = 1000;
  // Particles outside this box stop the run with a diagnosis (default: unbounded).
  Vec3 domain_lo = Vec3::Constant(-1e300), domain_hi = Vec3::Constant(1e300);
  // A contact overlapping more than this fraction of the smaller radius stops the run.
  double max_overlap = 0.5;
};

// Why the neighbour list was built, and how often a refresh of the particles
// past their skin did instead (logs, summary.json, benchmarks).
struct NeighborCounts {
  std::uint64_t moved = 0;      // builds: more particles past their skin than refresh_share
  std::uint64_t changed = 0;    // builds: particles added or removed, the first build, a skin change
  std::uint64_t overflow = 0;   // builds: too many pairs added locally since the last build
  std::uint64_t scheduled = 0;  // builds: max_build_interval steps since the last
  std::uint64_t sorted = 0;     // builds after a re-sort for locality
  std::uint64_t refreshes = 0;  // steps that re-referenced the particles past their skin instead
  std::uint64_t refreshed = 0;  // particles so re-referenced, summed
};

// What went wrong when the state stopped making sense.
struct Blowup {
  std::string what;  // one line: "particle 12 has a non-finite position (nan, 0, 0)"
};

// The breakage pipeline's plugins (the paper's Fig. 3). No criterion: no breakage.
struct BreakageSetup {
  std::shared_ptr<Criterion> criterion;
  std::shared_ptr<Layout> layout;
  std::string criterion_name, layout_name;
  std::uint64_t seed = 0;  // strengths and orientations: keyed by (seed, particle id)
  // A daughter may break only this long after it was created (0: at once).
  // The max contact force criterion scales with R^2, so a daughter left in
  // its parent's force chain fails at once; without a delay one event can
  // comminute a grain down to d_lim in as many steps as generations.
  double min_age = 0;
  // More particles than this stops the run (a breakage cascade), 0: no limit.
  std::size_t max_particles = 0;
  // A fragment whose centre lies inside another grain or beyond a wall (with
  // the paper's soft Hertz contacts a fragment far smaller than its neighbours
  // is pressed into them by the chain it sits in) is removed as fines before
  // the next force pass; its volume and mass are booked as a removal record.
  bool remove_engulfed = true;
  // Keep the per-pair data and the largest force per particle every step,
  // even when the criterion's force floor is far (for callers that break
  // particles themselves with break_particles).
  bool always_armed = false;
};

// Wall-clock seconds spent in each part of step(), summed since the start of
// the run (a run's profile, in summary.json). Two clock reads per part and
// step: about 0.2 us a step, under 0.1 % of a step of a few thousand grains.
struct PhaseTimes {
  double integrate = 0;   // the two Verlet half-kicks and drift, gravity, local damping
  double boundaries = 0;  // advancing walls and servos
  double neighbors = 0;   // skin checks, rebuilds and locality sorts
  double pairs = 0;       // the particle-pair contact law
  double walls = 0;       // wall detection and wall contacts
  double criteria = 0;    // what the criterion needs (max force, stress) and its selection
  double layouts = 0;     // replacing parents by daughters, local relaxation
  double engulfment = 0;  // finding and removing engulfed fragments
  double sum() const {
    return integrate + boundaries + neighbors + pairs + walls + criteria + layouts + engulfment;
  }
};

// One parent replaced by its daughters.
struct BreakageRecord {
  double time = 0;
  std::uint64_t step = 0;
  Id parent = kNoId;
  double parent_radius = 0;
  std::uint16_t generation = 0;  // of the parent
  double value = 0, threshold = 0;  // the criterion's measure and what it reached
  Id first_daughter = kNoId;        // daughters have consecutive ids from here
  int daughters = 0;
  double min_daughter_radius = 0;
  double volume_before = 0, volume_after = 0, mass_before = 0, mass_after = 0;
  // Parent (before) against daughters (after, relaxation done): kinetic energy
  // and the elastic energy of their contacts, pairs among daughters included.
  double kinetic_before = 0, kinetic_after = 0, elastic_before = 0, elastic_after = 0;
  int local_steps = 0;
  double max_overlap_after = 0;  // largest overlap / smaller radius among the new contacts
  bool removed = false;          // an engulfed fragment taken out as fines: no daughters, value = overlap / radius
};

struct BreakageTotals {
  std::uint64_t events = 0, local_steps = 0;
  double volume_lost = 0, mass_lost = 0;  // sums of before - after
  double energy_injected = 0;             // sum of (kinetic + elastic) after - before, J
  // Engulfed fragments removed as fines (not counted in `events`; their volume
  // and mass are in volume_lost and mass_lost too).
  std::uint64_t removed = 0;
  double volume_removed = 0, mass_removed = 0;
  // Steps whose largest contact force jumped from under half the criterion's
  // force floor to over it: their check was made one step later.
  std::uint64_t deferred_checks = 0;
};

class Simulation {
 public:
  explicit Simulation(const KernelSettings& s = {});

  Particles particles;
  NeighborList neighbors;

  const KernelSettings& settings() const { return settings_; }
  void set_threads(int n);
  void set_gravity(const Vec3& g) { settings_.gravity = g; }
  void set_material(const Material& m);
  void set_fixed_dt(double dt);
  void set_domain(const Vec3& lo, const Vec3& hi) { settings_.domain_lo = lo; settings_.domain_hi = hi; }
  void set_max_overlap(double f) { settings_.max_overlap = f; }
  void set_parallel_min_pairs(std::size_t n) { settings_.parallel_min_pairs = n; }

  // Boundaries are evaluated in the order they were added.
  void add_boundary(const std::string& name, std::shared_ptr<Boundary> b);
  std::size_t boundary_count() const { return boundaries_.size(); }
  Boundary& boundary(std::size_t k) { return *boundaries_[k].impl; }
  const Boundary& boundary(std::size_t k) const { return *boundaries_[k].impl; }
  const std::string& boundary_name(std::size_t k) const { return boundaries_[k].name; }
  std::optional<std::size_t> find_boundary(const std::string& name) const;
  const WallContacts& wall_contacts(std::size_t k) const { return boundaries_[k].contacts; }

  // Adds/removes particles keeping wall history arrays in step; the neighbour
  // list is rebuilt and the time step re-derived before the next force pass.
  Index add_particle(const ParticleInit& p);
  void remove_particle(Index i);
  // Call after changing particles directly (radii, positions in bulk).
  void particles_changed();

  // Initialises boundaries, the time step, neighbours and the first forces.
  void init();
  // One velocity Verlet step.
  void step();

  double time() const { return time_; }
  std::uint64_t step_count() const { return step_; }
  double dt() const { return dt_; }
  void set_time(double t, std::uint64_t step) { time_ = t; step_ = step; }

  // Measurements (deterministic: the same with any thread count).
  double kinetic_energy() const;      // translational + rotational, J
  double elastic_energy() const;      // normal Hertz springs, pairs and walls, J
  double gravity_energy() const;      // -sum m g.x, J
  std::size_t pair_contacts() const;  // touching particle pairs
  std::size_t wall_contact_count() const;
  // Mean |net force| over free particles / mean |contact force| over contacts.
  double unbalanced_force_ratio() const;
  double max_overlap_ratio() const;   // largest overlap / smaller radius over pair contacts
  // Largest omega dt over the touching contacts, omega = sqrt(k_n / m*) with
  // the Hertz tangent stiffness k_n = 2 E* sqrt(R* delta): the explicit step
  // is stable below about 1.6 for restitution 0.5.
  double max_contact_omega_dt() const;
  static constexpr double kMaxContactOmegaDt = 1.0;  // check_health stops a run above this

  // Checks for NaN, particles outside the domain and absurd overlaps.
  std::optional<Blowup> check_health() const;

  // Per-pair force magnitudes of the last force pass (0 if not touching). Kept
  // unless record_pair_magnitudes(false) (a bare scene with no output, breakage
  // or unbalanced-force check: two stores a pair a step less); then these throw.
  const std::vector<double>& pair_fn() const { return magnitudes_or_throw(pair_fn_); }
  const std::vector<double>& pair_ft() const { return magnitudes_or_throw(pair_ft_); }
  void record_pair_magnitudes(bool on) { record_pair_magnitudes_ = on; }
  // Force vectors on pi of each touching pair (stale for pairs not touching).
  // Kept only when asked for (fabric measurements), so the single-thread path
  // does not write them every step.
  void record_pair_forces(bool on) { record_pair_forces_ = on; }
  bool pair_forces_recorded() const { return pair_forces_valid_; }
  const std::vector<Vec3>& pair_force() const { return pair_f_; }
  // --- breakage ---------------------------------------------------------------
  // Installs the criterion and layout; strengths of all particles are drawn
  // before the next force pass. Breakage happens only while active.
  void set_breakage(BreakageSetup b);
  bool breakage_configured() const { return static_cast<bool>(breakage_.criterion); }
  void set_breakage_active(bool on) { breakage_active_ = on && breakage_configured(); }
  bool breakage_active() const { return breakage_active_; }
  const BreakageSetup& breakage() const { return breakage_; }
  // Events of the last force pass, and sums over the run.
  const std::vector<BreakageRecord>& breakage_events() const { return events_; }
  const BreakageTotals& breakage_totals() const { return totals_; }
  void set_breakage_totals(const BreakageTotals& t) { totals_ = t; }
  // Replaces these particles by their layout's daughters now, with local
  // neighbour and force updates (the force pass calls it; tests may too, right
  // after a force pass that kept its per-pair data: see always_armed). Returns
  // the number of events.
  std::size_t break_particles(std::span<const FailingParticle> which);
  // What the criterion asked for, from the last force pass (empty otherwise,
  // and empty in a step far below the force floor).
  const std::vector<double>& max_normal_force() const { return max_fn_; }
  const std::vector<Mat3>& particle_stress() const { return stress_; }

  // --- restart -----------------------------------------------------------------
  // True when the state can be saved and continued bit for bit: the neighbour
  // list was built in this step's force pass from the present positions (no
  // breakage event or removal since), so a fresh build of the restored
  // particles gives the same pairs in the same order.
  bool checkpointable() const {
    return initialised_ && built_at_step_ == step_ && events_.empty() && engulfed_.empty() &&
           neighbors.built_pairs() == neighbors.size();
  }
  // Rebuild the neighbour list in the next step even if the skin does not ask.
  void request_rebuild() { dirty_ = true; }
  // The kernel's state: particles (every array), time, step, time step,
  // neighbour builds, the springs of touching pairs by ids, the wall
  // histories and the breakage totals. Boundaries and the criterion save
  // their own state (Boundary::save, Criterion::save).
  void save_state(ckpt::Writer& w) const;
  // After init() of the same run: replaces the state by a saved one and
  // rebuilds the neighbour list from it. The next step() continues exactly.
  void load_state(ckpt::Reader& r);

  // Where step() spent its time; restored on resume so that it covers the run.
  const PhaseTimes& phase_times() const { return phase_; }
  void set_phase_times(const PhaseTimes& t) { phase_ = t; }
  const NeighborCounts& neighbor_counts() const { return neighbor_counts_; }
  void set_neighbor_counts(const NeighborCounts& c) { neighbor_counts_ = c; }

  // Temporarily changes the particle friction (generation at reduced friction).
  void set_friction(double mu);
  void set_local_damping(double alpha) { settings_.material.local_damping = alpha; }
  // Friction of every boundary contact; a negative value restores each boundary's own.
  void set_wall_friction(double mu);

 private:
  struct BoundarySlot {
    std::string name;
    std::shared_ptr<Boundary> impl;
    WallContacts contacts;
    std::vector<Vec3> shear;              // per particle
    std::vector<std::uint64_t> stamp;     // step of the last contact + 1 (0: never)
    std::vector<std::uint32_t> facet;     // facet touched then
    ContactConstants law;
  };

  // reset: start from gravity alone (step() does it in its drift loop).
  void compute_forces(detail::Lap& lap, bool reset = true);
  void accumulate_needs(std::uint32_t needs);
  void check_breakage(detail::Lap& lap);
  void find_engulfed();     // after the force pass: fragments pressed past their centre
  void remove_engulfed();   // before the next one: takes them out, records them
  bool engulfed_pair(Index a, Index b, double dist) const;
  // Breakage helpers (breakage.cpp).
  ContactResult wall_contact(BoundarySlot& b, const WallContacts& wc, std::size_t k, bool rolling);
  std::vector<Index> wall_range_;          // 0, 1, 2, ...: the particle ranges of the threaded wall pass
  std::vector<WallContacts> wall_part_;    // each thread's contacts there
  std::vector<std::size_t> wall_cut_;      // the ranges' bounds in particles
  void cut_wall_ranges(const WallContacts& last, std::size_t n, int ranges);
  void relax(std::vector<Index>& movers, std::size_t n_daughters, const std::vector<Daughter>& spec,
             const Relaxation& rel);
  double local_forces(std::span<const Index> movers);
  void drop_pairs_of(Index i, double& elastic);
  void local_energy(std::span<const Index> which, double& kinetic, double& elastic);
  void fit_pair_arrays();
  void pairs_touching(std::span<const Index> which, std::vector<std::uint32_t>& out) const;
  // What the pair pass keeps for breakage (see pair_forces).
  enum class PairBook { kNone, kMaxOnly, kFull };
  template <bool kRolling, bool kParallel, PairBook kBook>
  void pair_forces();
  void wall_forces();
  void local_damping();
  void update_dt();
  void ensure_neighbors();
  void resize_wall_history();
  void permute_for_locality();

  KernelSettings settings_;
  ContactConstants law_;
  PhaseTimes phase_;
  NeighborCounts neighbor_counts_;
  std::vector<Index> past_skin_;  // scratch of ensure_neighbors
  std::vector<BoundarySlot> boundaries_;
  double time_ = 0, dt_ = 0, dt_radius_ = -1, dt_particles_ = 0;
  std::uint64_t step_ = 0;
  bool dirty_ = true;         // particles added/removed since the last build
  bool initialised_ = false;
  bool record_pair_forces_ = false, pair_forces_valid_ = false;
  bool record_pair_magnitudes_ = true, pair_magnitudes_valid_ = true;
  const std::vector<double>& magnitudes_or_throw(const std::vector<double>& v) const;
  bool max_fn_in_pairs_ = false;  // this force pass's pair loop filled max_fn_
  // Touching pairs of this force pass with a centre inside the other grain, and
  // whether parents broke since (their daughters' pairs were not counted).
  std::size_t deep_pairs_ = 0;
  bool broke_this_pass_ = false;
  // The criterion's force floor (valid until particles change), this step's
  // largest normal contact force (pairs, then walls) and the last step's, and
  // whether this step keeps per-pair data for breakage ("armed").
  double force_floor_ = 0, max_fn_pass_ = 0, max_fn_last_ = std::numeric_limits<double>::infinity();
  bool floor_valid_ = false, armed_ = true, pair_torques_valid_ = false;
  bool count_deep_ = false;  // this pass counts the deep pairs (fragments may be engulfed)
  std::uint64_t rebuilds_since_sort_ = 0;
  std::uint64_t built_at_step_ = UINT64_MAX;  // step of the last neighbour build
  // Per-pair results (threaded path) and magnitudes (both paths).
  std::vector<Vec3> pair_f_, pair_ti_, pair_tj_;
  // The threaded pair pass's split of the built pairs (see pair_forces): one
  // range of owners per thread, cut where a particle's owned pairs end, and
  // the particles that also get forces from another range's pairs
  // ("gathered": summed from per-pair buffers afterwards, in pair order).
  struct PairSplit {
    std::uint64_t version = ~std::uint64_t(0);
    int ranges = 0;
    std::vector<std::size_t> lo;         // ranges + 1 pair bounds
    std::vector<std::uint8_t> gathered;  // per particle of the build
    std::vector<Index> gather;           // the gathered particles, ascending
    std::vector<std::size_t> deep;       // per range (and the pairs since the build): deep pairs found
    std::vector<double> fn_max;          // per range: largest normal force
  } split_;
  void prepare_split(int ranges);
  std::vector<double> pair_fn_, pair_ft_;
  // Breakage.
  BreakageSetup breakage_;
  bool breakage_active_ = false, strengths_drawn_ = false;
  std::vector<BreakageRecord> events_;
  bool fragments_present_ = false;               // any generation > 0 (the engulfment scan is skipped before)
  std::vector<std::pair<Id, double>> engulfed_;  // fragments to remove before the next force pass, with overlap / radius
  std::vector<BreakageRecord> removals_;         // records of the removals of this step, until the force pass
  BreakageTotals totals_;
  std::vector<double> max_fn_;
  std::vector<Mat3> stress_;
  std::vector<FailingParticle> failing_;
  double last_overlap_ = 0;
  std::vector<Daughter> daughters_;
  std::vector<std::uint32_t> scratch_pairs_;
  WallContacts scratch_wc_;
};

}  // namespace frmdem
