// Strength model shared by every breakage criterion (paper Eq. 8).
//
// Each particle gets one strength, drawn from a Weibull distribution
//   P_s(s) = exp(-(s / s_c)^m),   s_c = s_0 (d / d_0)^(-3/m),
// so 37 % (1/e) of particles of diameter d survive s_c, and s_0 is that
// value at d_0. The draw is s = s_c (-ln U)^(1/m) with U from
// CounterRng(seed, id): a strength depends only on seed, id and d, never on
// thread count or on the order particles are assigned in. The expression
// order below is the one max_contact_force 1.0 used; keep it, or earlier
// runs stop reproducing bit for bit.
//
// Comminution limit: particles with d < d_lim are never selected. d_lim > 0
// is used as given; d_lim = 0 (default) becomes d_lim_fraction x the smallest
// grain diameter in the first assign_strength call that has a grain (the
// initial material) and then stays fixed, so fragments cannot move it.
// Fixed particles are boundary pieces, not grains: they neither set d_lim
// nor are ever selected.
#pragma once
#include <frmdem/config/params.hpp>
#include <frmdem/kernel/particles.hpp>
#include <frmdem/plugin/criterion.hpp>
#include <frmdem/kernel/random.hpp>
#include <frmdem/kernel/types.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace frmdem::criteria {

using config::bounded;

// The parameters of the shared model, so every criterion spells them alike.
// The characteristic value s_0 is the plugin's own (its name and meaning
// differ: a limit contact stress, an equivalent stress, a cohesion).
inline std::vector<config::ParamSpec> weibull_params() {
  return {
      bounded(config::quantity("weibull_modulus", "", "10", "Weibull modulus m (Eq. 8)"), 1e-3),
      bounded(config::quantity("d_0", "m", "2 mm", "reference diameter of the characteristic strength"), 1e-12),
      bounded(config::quantity("d_lim", "m", "0",
                               "comminution limit diameter; 0: d_lim_fraction x smallest initial diameter"),
              0.0),
      bounded(config::quantity("d_lim_fraction", "", "0.25",
                               "d_lim as a fraction of the smallest diameter at the first strength assignment"),
              0.0),
      config::choice("scatter", {"weibull", "none"}, "weibull",
                     "none: every particle gets the characteristic strength of its size (single-grain checks)"),
  };
}

class WeibullStrength {
 public:
  // sigma_0: the characteristic value at d_0, in the plugin's own unit.
  WeibullStrength(double sigma_0, const config::Params& p)
      : sigma0_(sigma_0),
        d0_(p.quantity("d_0")),
        m_(p.quantity("weibull_modulus")),
        d_lim_(p.quantity("d_lim")),
        d_lim_fraction_(p.quantity("d_lim_fraction")),
        d_lim_fixed_(d_lim_ > 0),
        scatter_(p.string("scatter") == "weibull") {}

  // U strictly inside (0, 1): 53 random bits plus half an ulp, so ln U is finite.
  static double uniform(std::uint64_t seed, Id id) {
    CounterRng rng(seed, id);
    return (static_cast<double>(rng.next() >> 11) + 0.5) * 0x1.0p-53;
  }

  double characteristic(double d) const { return sigma0_ * std::pow(d / d0_, -3.0 / m_); }

  double draw(double d, std::uint64_t seed, Id id) const {
    if (!scatter_) return characteristic(d);
    return characteristic(d) * std::pow(-std::log(uniform(seed, id)), 1.0 / m_);
  }

  void assign(Particles& p, std::span<const Index> which, std::uint64_t seed) {
    if (!d_lim_fixed_) {
      double dmin = std::numeric_limits<double>::infinity();
      for (Index i : which)
        if (!(p.flags[i] & kFlagFixed)) dmin = std::min(dmin, 2 * p.radius[i]);
      if (dmin < std::numeric_limits<double>::infinity()) {
        d_lim_ = d_lim_fraction_ * dmin;
        d_lim_fixed_ = true;
      }
    }
    for (Index i : which) p.strength[i] = draw(2 * p.radius[i], seed, p.id[i]);
  }

  // May particle i be selected at all? Not if unbreakable or fixed, below the
  // comminution limit, or never given a strength (0 would make every stress
  // criterion fire).
  bool eligible(const Particles& p, Index i) const {
    return !(p.flags[i] & (kFlagUnbreakable | kFlagFixed)) && 2 * p.radius[i] >= d_lim_ && p.strength[i] > 0;
  }

  double sigma_0() const { return sigma0_; }
  double modulus() const { return m_; }
  double d_lim() const { return d_lim_; }
  // The limit taken at the first assignment, for a restart.
  SavedState save() const {
    SavedState s;
    s.set("d_lim", d_lim_);
    s.set("d_lim_fixed", d_lim_fixed_);
    return s;
  }
  void load(const SavedState& s) {
    d_lim_ = s.number("d_lim");
    d_lim_fixed_ = s.flag("d_lim_fixed");
  }

 private:
  double sigma0_, d0_, m_;
  double d_lim_, d_lim_fraction_;
  bool d_lim_fixed_;
  bool scatter_;
};

// Symmetric part of a per-particle stress (Eq. 6 is only approximately
// symmetric: contact forces on a particle need not balance its moments).
inline Mat3 symmetric_part(const Mat3& s) { return 0.5 * (s + s.transpose()); }

// Second invariant of the deviator of a symmetric tensor; written from the
// differences so a hydrostatic state gives exactly 0.
inline double j2(const Mat3& s) {
  const double a = s(0, 0) - s(1, 1), b = s(1, 1) - s(2, 2), c = s(2, 2) - s(0, 0);
  return (a * a + b * b + c * c) / 6.0 + s(0, 1) * s(0, 1) + s(1, 2) * s(1, 2) + s(2, 0) * s(2, 0);
}

// What the stress criteria share: a Weibull strength, the particle stress as
// their input, and one scan. Derived::test(symmetric stress, strength,
// value, threshold) says whether a particle fails and with what measure.
template <class Derived>
class StressCriterion : public Criterion {
 public:
  explicit StressCriterion(const config::Params& p) : weibull_(p.quantity("sigma_0"), p) {}

  std::uint32_t needs() const override { return kNeedParticleStress; }

  void assign_strength(Particles& p, std::span<const Index> which, std::uint64_t seed) override {
    weibull_.assign(p, which, seed);
  }
  SavedState save() const override { return weibull_.save(); }
  void load(const SavedState& s) override { weibull_.load(s); }

  void select(const BreakageView& view, std::vector<FailingParticle>& out) override {
    const Particles& p = view.particles;
    if (view.stress.size() < p.size()) return;  // the kernel did not accumulate stresses
    auto& self = static_cast<Derived&>(*this);
    for (Index i = 0; i < p.size(); ++i) {
      if (!weibull_.eligible(p, i)) continue;
      double value = 0, threshold = 0;
      if (self.test(symmetric_part(view.stress[i]), p.strength[i], value, threshold))
        out.push_back({i, value, threshold});
    }
  }

 private:
  WeibullStrength weibull_;
};

}  // namespace frmdem::criteria
