// Boundary plugin API: rigid or flexible walls that particles touch.
//
// A boundary finds its contacts with all particles in one call (detect), the
// kernel evaluates the same Hertz-Mindlin law as for particle pairs on that
// batch, and hands the forces back (reactions) so the boundary can measure
// its stress and servo itself. No call per contact crosses the plugin line.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/plugin/state.hpp>
#include <frmdem/kernel/particles.hpp>
#include <frmdem/kernel/types.hpp>

#include <array>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace frmdem {

// Contacts of one boundary with particles in one step (structure of arrays).
struct WallContacts {
  // Filled by Boundary::detect.
  std::vector<Index> particle;
  std::vector<double> overlap;           // > 0, m
  std::vector<Vec3> normal;              // unit, from the wall into the particle (direction of the push)
  std::vector<Vec3> wall_velocity;       // velocity of the wall surface at the contact point, m/s
  std::vector<std::uint32_t> facet;      // part of the boundary touched (0 for a plane or cylinder)
  // Filled by the kernel after the contact law.
  std::vector<Vec3> force;               // force on the particle, N

  std::size_t size() const { return particle.size(); }
  void clear() {
    particle.clear(); overlap.clear(); normal.clear(); wall_velocity.clear(); facet.clear(); force.clear();
  }
  void push(Index i, double delta, const Vec3& n, const Vec3& vw, std::uint32_t f = 0) {
    particle.push_back(i); overlap.push_back(delta); normal.push_back(n); wall_velocity.push_back(vw);
    facet.push_back(f);
  }
};

// What a boundary reports for measurements and outputs.
struct BoundaryState {
  std::string mode;            // "fixed", "velocity", "servo", ...
  Vec3 position = Vec3::Zero();  // a representative point (plane point, cylinder axis point)
  Vec3 velocity = Vec3::Zero();
  Vec3 force = Vec3::Zero();     // total force of the particles on the boundary, N
  double area = 0;               // loaded area used for the stress, m^2 (0 if not defined)
  double stress = 0;             // mean normal stress on the boundary, compression positive, Pa
  double target_stress = 0;      // servo target, Pa (0 when not servo-controlled)
  std::size_t contacts = 0;
  // Named geometric scalars (e.g. "radius", "z") for volume and strain measurements.
  std::vector<std::pair<std::string, double>> geometry;
  double get(const std::string& key, double fallback = std::numeric_limits<double>::quiet_NaN()) const {
    for (const auto& [k, v] : geometry) if (k == key) return v;
    return fallback;
  }
};

struct StepInfo {
  double time = 0;
  double dt = 0;
  std::uint64_t step = 0;
};

// Triangles of a boundary surface for VTK output.
struct SurfaceMesh {
  std::vector<Vec3> points;
  std::vector<std::array<Index, 3>> triangles;
};

// Given to Boundary::init: the run around a boundary.
struct BoundaryContext {
  std::string name;                                        // this boundary's name in the YAML
  // Another boundary's geometric scalar (its Boundary::geometry), by name;
  // throws std::invalid_argument for an unknown boundary name. Use this, not
  // state_of, inside state(): geometry never asks other boundaries, so two
  // boundaries that refer to each other cannot recurse.
  std::function<double(const std::string& boundary, const std::string& key)> geometry_of;
  std::function<BoundaryState(const std::string&)> state_of;  // another boundary's full state, by name
  std::function<bool(const std::string&)> exists;             // is there a boundary of this name
  Vec3 domain_lo = Vec3::Zero(), domain_hi = Vec3::Zero();    // box outside which particles stop the run
};

class Boundary {
 public:
  virtual ~Boundary() = default;

  // Once, after the particles exist and before the first stage.
  virtual void init(const BoundaryContext& ctx, const Particles& p) { (void)ctx; (void)p; }
  // Stage settings, validated against the plugin's declared `controls`.
  virtual void control(const config::Params& c) { (void)c; }
  // Moves the boundary over one step (prescribed motion or servo on the last reactions).
  virtual void advance(const StepInfo& s) = 0;
  // Appends every contact with a particle (overlap > 0) to out.
  virtual void detect(const Particles& p, WallContacts& out) = 0;
  // The same for the particles in `which` only, in that order (breakage: the
  // daughters of one event, without a pass over the whole specimen). Must give
  // exactly the contacts detect() would give for them. Called between
  // detect() and the next advance() (or, if detect_by_particle(), from
  // several threads at once instead of detect()); must not change the
  // boundary's state.
  virtual void detect_some(const Particles& p, std::span<const Index> which, WallContacts& out) const = 0;
  // True if detect() is a test of each particle on its own, in ascending
  // index order, that keeps no state: then detect_some over ascending ranges
  // of particles, concatenated, is detect(), and the kernel may call it on
  // ranges in parallel (several threads) without calling detect().
  virtual bool detect_by_particle() const { return false; }
  // The forces the kernel computed for the contacts this boundary detected.
  virtual void reactions(const WallContacts& c, const Particles& p) = 0;
  virtual BoundaryState state() const = 0;
  // A named geometric scalar ("radius", "x", "y", "z", ...), NaN if unknown.
  // Must not call other boundaries (see BoundaryContext::geometry_of).
  virtual double geometry(const std::string& key) const {
    (void)key;
    return std::numeric_limits<double>::quiet_NaN();
  }
  // Coulomb friction coefficient of particle contacts with this boundary.
  virtual double friction() const = 0;
  // Largest stable step of the boundary's own dynamics (flexible boundaries).
  virtual double stable_dt() const { return std::numeric_limits<double>::infinity(); }
  // Surface for VTK output (empty if the boundary has none to show).
  virtual void mesh(SurfaceMesh& out) const { (void)out; }
  // Restart support: everything needed to continue exactly.
  virtual SavedState save() const { return {}; }
  virtual void load(const SavedState& s) { (void)s; }
};

}  // namespace frmdem
