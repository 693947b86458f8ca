// Particles as a structure of arrays with stable ids.
//
// Every per-particle attribute is one contiguous array; index i in each array
// is the same particle. Removal is swap-and-pop, so indices change; ids never
// do. The id->index map is touched only when particles are added or removed,
// never in a per-contact loop.
#pragma once
#include <frmdem/kernel/types.hpp>

#include <cstddef>
#include <cstdint>
#include <numbers>
#include <unordered_map>
#include <vector>

namespace frmdem {

// The volume of a sphere, the one formula of frmdem (masses, volume balances,
// stresses per volume all agree to the bit).
inline double sphere_volume(double r) { return 4.0 / 3.0 * std::numbers::pi * r * r * r; }

enum ParticleFlags : std::uint32_t {
  kFlagNone = 0,
  kFlagFixed = 1u << 0,        // infinite mass: forces do not accelerate it; it moves at its set velocity
  kFlagUnbreakable = 1u << 1,  // below the comminution limit or excluded by the user
};

struct ParticleInit {
  Vec3 pos = Vec3::Zero();
  Vec3 vel = Vec3::Zero();
  Vec3 omega = Vec3::Zero();
  double radius = 0;
  double density = 0;
  std::uint16_t material = 0;
  Id parent = kNoId;
  std::uint16_t generation = 0;
  double strength = 0;
  double born = 0;  // simulated time of creation (daughters: the breakage time)
  std::uint32_t flags = kFlagNone;
  Id id = kNoId;  // kNoId: the container assigns the next free id
};

class Particles {
 public:
  // Per-particle arrays (public for bulk loops; sizes always equal size()).
  std::vector<Vec3> pos, vel, omega, force, torque;
  std::vector<Vec3> pos0;  // reference position for displacement (the run driver resets it at each stage start)
  std::vector<double> radius, mass, inv_mass, inv_inertia, density, strength, born;
  std::vector<std::uint16_t> material, generation;
  std::vector<std::uint32_t> flags;
  std::vector<Id> id, parent;

  std::size_t size() const { return id.size(); }
  bool empty() const { return id.empty(); }

  // Appends one particle; returns its index. Mass and inertia follow from radius and density.
  Index add(const ParticleInit& p);
  // Removes the particle at index i by moving the last particle into its slot.
  // Returns the index that moved into i (kNoIndex if i was the last).
  Index remove(Index i);
  // Puts a new particle (new id) into slot i in place of the one there, so no
  // other index moves (breakage: the first daughter takes the parent's slot).
  void replace(Index i, const ParticleInit& p);
  // Index of a particle id, or kNoIndex.
  Index index_of(Id pid) const;
  // Reorders all arrays: new index k holds old index perm[k].
  void permute(const std::vector<Index>& perm);
  void reserve(std::size_t n);
  void clear();

  // Recomputes mass, inv_mass and inv_inertia of index i (after a radius or density change).
  void update_mass(Index i);

  Id next_id() const { return next_id_; }
  void set_next_id(Id n) { next_id_ = n; }

  double min_radius() const;
  double max_radius() const;

 private:
  std::unordered_map<Id, Index> index_of_;
  Id next_id_ = 0;
};

}  // namespace frmdem
