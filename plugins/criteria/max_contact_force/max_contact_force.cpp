// Maximum contact force breakage criterion (paper Eqs. 1-9, Table 2).
//
// A particle of radius R fails when its largest normal contact force reaches
// F' = sigma_lim * A_f with A_f = pi R^2 sin^2(theta_0) (Eqs. 4, 7). sigma_lim
// is drawn per particle from a Weibull distribution,
//   P_s(sigma) = exp(-(sigma / sigma_c)^m),  sigma_c = sigma_lim_0 (d / d_0)^(-3/m)  (Eq. 8),
// i.e. sigma = sigma_c (-ln U)^(1/m) with U uniform in (0, 1) from
// CounterRng(seed, particle id), so a strength depends only on seed, id and d.
// sigma_lim_0 is the 37 %-survival limit strength directly (Table 2: 500 MPa),
// so f(chi, nu) of Eqs. 2-3 is not needed and not used here.
//
// Comminution limit: particles with 2R < d_lim are never selected. If d_lim is
// given (> 0) it is used as is; if it is 0 (default) it becomes
// d_lim_fraction (default 0.25, Table 2) times the smallest diameter seen at
// the first assign_strength call (the initial material), and stays fixed.
#include <frmdem/plugin/plugin.hpp>
#include <frmdem/random.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace frmdem {
namespace {

class MaxContactForce final : public Criterion {
 public:
  explicit MaxContactForce(const config::Params& p)
      : sigma0_(p.quantity("sigma_lim_0")),
        d0_(p.quantity("d_0")),
        m_(p.quantity("weibull_modulus")),
        sin_theta_(std::sin(p.quantity("theta_0"))),
        d_lim_(p.quantity("d_lim")),
        d_lim_fraction_(p.quantity("d_lim_fraction")),
        d_lim_fixed_(d_lim_ > 0) {}

  std::uint32_t needs() const override { return kNeedMaxNormalForce; }

  void assign_strength(Particles& p, std::span<const Index> which, std::uint64_t seed) override {
    if (!d_lim_fixed_ && !which.empty()) {
      double dmin = std::numeric_limits<double>::infinity();
      for (Index i : which) dmin = std::min(dmin, 2 * p.radius[i]);
      d_lim_ = d_lim_fraction_ * dmin;
      d_lim_fixed_ = true;
    }
    for (Index i : which) {
      CounterRng rng(seed, p.id[i]);
      // U strictly inside (0, 1): 53 random bits plus half an ulp.
      const double u = (static_cast<double>(rng.next() >> 11) + 0.5) * 0x1.0p-53;
      const double d = 2 * p.radius[i];
      const double sigma_c = sigma0_ * std::pow(d / d0_, -3.0 / m_);
      p.strength[i] = sigma_c * std::pow(-std::log(u), 1.0 / m_);
    }
  }

  void select(const BreakageView& view, std::vector<FailingParticle>& out) override {
    const Particles& p = view.particles;
    if (view.max_normal_force.size() < p.size()) return;  // the kernel did not accumulate forces
    for (Index i = 0; i < p.size(); ++i) {
      if (p.flags[i] & kFlagUnbreakable) continue;
      const double r = p.radius[i];
      if (2 * r < d_lim_) continue;
      const double area = std::numbers::pi * r * r * sin_theta_ * sin_theta_;  // Eq. 4
      const double threshold = p.strength[i] * area;                          // Eq. 7: F' = sigma_lim A_f
      const double f = view.max_normal_force[i];
      if (threshold > 0 && f >= threshold) out.push_back({i, f, threshold});
    }
  }

 private:
  double sigma0_, d0_, m_, sin_theta_;
  double d_lim_, d_lim_fraction_;
  bool d_lim_fixed_;
};

config::ParamSpec bounded(config::ParamSpec s, std::optional<double> lo, std::optional<double> hi = std::nullopt) {
  s.min = lo;
  s.max = hi;
  return s;
}

PluginInfo info() {
  PluginInfo i;
  i.name = "max_contact_force";
  i.kind = PluginKind::Criterion;
  i.version = "1.0.0";
  i.summary = "fails when the largest normal contact force reaches sigma_lim pi R^2 sin^2(theta_0), Weibull sigma_lim";
  i.params = {
      bounded(config::quantity("sigma_lim_0", "Pa", "500 MPa", "37 %-survival limit strength at diameter d_0 (Eq. 8)"),
              0.0),
      bounded(config::quantity("d_0", "m", "2 mm", "reference diameter of sigma_lim_0"), 1e-12),
      bounded(config::quantity("weibull_modulus", "", "10", "Weibull modulus m"), 1e-3),
      bounded(config::quantity("theta_0", "deg", "30 deg", "subtended angle of the loaded area (Eq. 4)"), 1e-6,
              std::numbers::pi / 2),
      bounded(config::quantity("d_lim", "m", "0",
                               "comminution limit diameter; 0: d_lim_fraction x smallest initial diameter"),
              0.0),
      bounded(config::quantity("d_lim_fraction", "", "0.25",
                               "d_lim as a fraction of the smallest diameter at the first strength assignment"),
              0.0),
  };
  return i;
}

Criterion* make(const config::Params& p) { return new MaxContactForce(p); }

}  // namespace

const PluginEntry* entry() {
  static const PluginEntry e{kPluginApiVersion, &info, nullptr, &make, nullptr};
  return &e;
}

}  // namespace frmdem

FRMDEM_PLUGIN(frmdem::entry)
