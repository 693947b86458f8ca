// Breakage criterion plugin API: scans all particles once per check.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/plugin/state.hpp>
#include <frmdem/kernel/particles.hpp>
#include <frmdem/kernel/types.hpp>

#include <cstdint>
#include <span>
#include <vector>

namespace frmdem {

// What a criterion asks the kernel to accumulate during the force pass.
enum CriterionNeeds : std::uint32_t {
  kNeedMaxNormalForce = 1u << 0,  // largest normal contact force per particle (walls included)
  kNeedParticleStress = 1u << 1,  // average stress tensor per particle, Eq. 6: (1/V) sum l_i f_j
};

struct BreakageView {
  const Particles& particles;
  std::span<const double> max_normal_force;  // empty unless kNeedMaxNormalForce
  std::span<const Mat3> stress;              // empty unless kNeedParticleStress
  double time = 0;
};

struct FailingParticle {
  Index index = kNoIndex;
  double value = 0;      // the criterion's measure (force, equivalent stress)
  double threshold = 0;  // what it reached
};

class Criterion {
 public:
  virtual ~Criterion() = default;
  virtual std::uint32_t needs() const = 0;
  // Strength of newly created particles (Weibull draw keyed by id and seed).
  virtual void assign_strength(Particles& p, std::span<const Index> which, std::uint64_t seed) = 0;
  // Appends the particles that fail now; never those flagged kFlagUnbreakable.
  virtual void select(const BreakageView& view, std::vector<FailingParticle>& out) = 0;
  // A normal contact force below which no particle of p can fail (0: no such
  // bound, select runs every step). While a step's largest contact force stays
  // under half of it the kernel keeps no per-pair data and calls no select;
  // a force that jumps past it from there is acted on one step later. Asked
  // again whenever particles are added, removed or given strengths.
  virtual double force_floor(const Particles& p) const {
    (void)p;
    return 0;
  }
  // Restart support: state fixed during the run (e.g. a comminution limit
  // taken from the first particles given a strength), to continue exactly.
  virtual SavedState save() const { return {}; }
  virtual void load(const SavedState& s) { (void)s; }
};

}  // namespace frmdem
