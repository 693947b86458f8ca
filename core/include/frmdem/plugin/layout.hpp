// Fragment layout plugin API: answers one parent at a time.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/kernel/types.hpp>

#include <cstdint>
#include <vector>

namespace frmdem {

struct Parent {
  Id id = kNoId;
  Vec3 pos = Vec3::Zero(), vel = Vec3::Zero(), omega = Vec3::Zero();
  double radius = 0, density = 0;
  std::uint16_t generation = 0;
};

struct Daughter {
  Vec3 offset = Vec3::Zero();  // centre relative to the parent centre, m
  double radius = 0;           // radius at insertion, m
  double final_radius = 0;     // radius after the local relaxation (== radius if none)
  double density = 0;          // kg/m^3
  Vec3 vel = Vec3::Zero(), omega = Vec3::Zero();
};

// A local relaxation the layout asks for after insertion (the expansion method):
// `iterations` local steps over the daughters and their neighbours, growing
// radii from `radius` to `final_radius`, zeroing velocity and spin of any
// daughter faster than `velocity_limit`.
struct Relaxation {
  int iterations = 0;
  double velocity_limit = 0;
  double dt_factor = 1.0;  // local step = dt_factor * Rayleigh step of the smallest daughter
};

class Layout {
 public:
  virtual ~Layout() = default;
  // Daughters of one parent; `stream` is a counter-based random key (seed, parent id).
  virtual void fragment(const Parent& parent, std::uint64_t stream, std::vector<Daughter>& out) = 0;
  virtual Relaxation relaxation() const { return {}; }
};

}  // namespace frmdem
