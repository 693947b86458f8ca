// The DEM kernel: particles, neighbour list, boundaries, contact law and a
// velocity Verlet integrator. Knows nothing of YAML, stages or files.
#pragma once
#include <frmdem/contact.hpp>
#include <frmdem/events.hpp>
#include <frmdem/neighbor.hpp>
#include <frmdem/particles.hpp>
#include <frmdem/plugin/boundary.hpp>

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace frmdem {

struct KernelSettings {
  Material material;
  Vec3 gravity = Vec3(0, 0, -9.81);
  double dt_safety = 0.2;  // fraction of the Rayleigh step at the smallest radius
  double dt_fixed = 0;     // > 0: use this step instead (benchmarks)
  double skin = 0;         // Verlet skin, m; 0: 0.2 x the smallest radius at init
  int threads = 1;
  int sort_every = 50;     // re-sort particles for locality every this many rebuilds (0: never)
  // Particles outside this box stop the run with a diagnosis (default: unbounded).
  Vec3 domain_lo = Vec3::Constant(-1e300), domain_hi = Vec3::Constant(1e300);
  // A contact overlapping more than this fraction of the smaller radius stops the run.
  double max_overlap = 0.5;
};

// What went wrong when the state stopped making sense.
struct Blowup {
  std::string what;  // one line: "particle 12 has a non-finite position (nan, 0, 0)"
};

class Simulation {
 public:
  explicit Simulation(const KernelSettings& s = {});

  Particles particles;
  NeighborList neighbors;
  EventBus bus;

  const KernelSettings& settings() const { return settings_; }
  void set_threads(int n);
  void set_gravity(const Vec3& g) { settings_.gravity = g; }
  void set_material(const Material& m);
  void set_fixed_dt(double dt);
  void set_domain(const Vec3& lo, const Vec3& hi) { settings_.domain_lo = lo; settings_.domain_hi = hi; }
  void set_max_overlap(double f) { settings_.max_overlap = f; }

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

  // Checks for NaN, particles outside the domain and absurd overlaps.
  std::optional<Blowup> check_health() const;

  // Per-pair force magnitudes of the last force pass (0 if not touching).
  const std::vector<double>& pair_fn() const { return pair_fn_; }
  const std::vector<double>& pair_ft() const { return pair_ft_; }
  // Force vectors on pi of each touching pair (stale for pairs not touching).
  // Kept only when asked for (fabric measurements), so the single-thread path
  // does not write them every step.
  void record_pair_forces(bool on) { record_pair_forces_ = on; }
  bool pair_forces_recorded() const { return pair_forces_valid_; }
  const std::vector<Vec3>& pair_force() const { return pair_f_; }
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

  void compute_forces();
  template <bool kRolling, bool kParallel>
  void pair_forces();
  void wall_forces();
  void local_damping();
  void update_dt();
  void ensure_neighbors();
  void resize_wall_history();
  void permute_for_locality();

  KernelSettings settings_;
  ContactConstants law_;
  std::vector<BoundarySlot> boundaries_;
  double time_ = 0, dt_ = 0, dt_radius_ = -1, dt_particles_ = 0;
  std::uint64_t step_ = 0;
  bool dirty_ = true;         // particles added/removed since the last build
  bool initialised_ = false;
  bool record_pair_forces_ = false, pair_forces_valid_ = false;
  std::uint64_t rebuilds_since_sort_ = 0;
  // Per-pair results (threaded path) and magnitudes (both paths).
  std::vector<Vec3> pair_f_, pair_ti_, pair_tj_;
  std::vector<double> pair_fn_, pair_ft_;
};

}  // namespace frmdem
