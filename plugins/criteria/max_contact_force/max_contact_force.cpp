// Maximum contact force breakage criterion (paper Eqs. 1-9, Table 2).
//
// A particle of radius R fails when its largest normal contact force reaches
// F' = sigma_lim * A_f with A_f = pi R^2 sin^2(theta_0) (Eqs. 4, 7). sigma_lim
// is the particle's Weibull strength (common/weibull.hpp, Eq. 8) with
// characteristic value sigma_lim_0 at d_0, which comes from one of:
//   - sigma_lim_0 itself (default 500 MPa, Table 2);
//   - sigma_n_0, the characteristic tensile strength under diametral loading:
//     sigma_lim_0 = 0.9 sigma_n_0 (Eq. 9);
//   - kappa with chi (and poisson, nu): sigma_lim_0 = kappa / f(chi, nu) (Eq. 7).
// Giving more than one of them is refused rather than silently ranked.
//
// f(chi, nu), Eq. 3: the extracted text is garbled; we read it as
//   f = sqrt3 (1 + chi^2) [3/32 + sqrt2/24 + (sqrt2/12 - 1/4) nu + (1/2 - sqrt2/3) nu^2]
//       / (chi (2 - sqrt2) (1 + nu)),
// the bracket as in Russell & Muir Wood (2009), the prefactor as the paper
// prints it (DESIGN.md, "Notes on the paper's formulas"). E.g. chi = 10,
// nu = 0.3 gives f = 2.6557.
#include "../common/weibull.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace frmdem {
namespace {

double f_chi_nu(double chi, double nu) {
  const double s2 = std::numbers::sqrt2, s3 = std::numbers::sqrt3;
  const double bracket = 3.0 / 32 + s2 / 24 + (s2 / 12 - 0.25) * nu + (0.5 - s2 / 3) * nu * nu;
  return s3 * (1 + chi * chi) * bracket / (chi * (2 - s2) * (1 + nu));
}

std::string at(const config::Params& p, const std::string& name) {
  return name + " (" + p.where(name).str() + ")";
}

// The characteristic limit strength at d_0 from whichever alternative was given.
double characteristic_limit(const config::Params& p) {
  const bool lim = p.given("sigma_lim_0");
  const double sigma_n = p.quantity("sigma_n_0"), kappa = p.quantity("kappa"), chi = p.quantity("chi");
  const std::string ctx = "max_contact_force: ";
  if (kappa > 0 && chi <= 0)
    throw std::invalid_argument(ctx + at(p, "kappa") + " needs chi > 0 for f(chi, nu) of Eq. 3");
  if (kappa <= 0 && chi > 0)
    throw std::invalid_argument(ctx + at(p, "chi") + " is used only with kappa (Eq. 7); give kappa too");
  if (kappa <= 0 && p.given("poisson"))
    throw std::invalid_argument(ctx + at(p, "poisson") + " is used only with kappa (Eq. 7); give kappa too");
  std::vector<std::string> given;
  if (lim) given.push_back(at(p, "sigma_lim_0"));
  if (sigma_n > 0) given.push_back(at(p, "sigma_n_0"));
  if (kappa > 0) given.push_back(at(p, "kappa"));
  if (given.size() > 1) {
    std::string list;
    for (const auto& g : given) list += (list.empty() ? "" : ", ") + g;
    throw std::invalid_argument(ctx + "give only one of sigma_lim_0, sigma_n_0 (Eq. 9) or kappa with chi (Eq. 7); " +
                                "got " + list);
  }
  if (sigma_n > 0) return 0.9 * sigma_n;                                // Eq. 9
  if (kappa > 0) return kappa / f_chi_nu(chi, p.quantity("poisson"));  // Eq. 7
  return p.quantity("sigma_lim_0");
}

class MaxContactForce final : public Criterion {
 public:
  explicit MaxContactForce(const config::Params& p)
      : weibull_(characteristic_limit(p), p), sin_theta_(std::sin(p.quantity("theta_0"))) {}

  std::uint32_t needs() const override { return kNeedMaxNormalForce; }

  void assign_strength(Particles& p, std::span<const Index> which, std::uint64_t seed) override {
    weibull_.assign(p, which, seed);
  }
  SavedState save() const override { return weibull_.save(); }
  void load(const SavedState& s) override { weibull_.load(s); }

  void select(const BreakageView& view, std::vector<FailingParticle>& out) override {
    const Particles& p = view.particles;
    if (view.max_normal_force.size() < p.size()) return;  // the kernel did not accumulate forces
    const double* fmax = view.max_normal_force.data();
    for (Index i = 0; i < p.size(); ++i) {
      const double t = threshold(p, i);
      // The force test first: it rejects nearly every grain, and it is the cheap one.
      if (fmax[i] < t || !weibull_.eligible(p, i)) continue;
      out.push_back({i, fmax[i], t});
    }
  }

  // The weakest eligible grain's F': the same expression as select, so that a
  // force under it fails nobody, bit for bit.
  double force_floor(const Particles& p) const override {
    double floor = std::numeric_limits<double>::infinity();
    for (Index i = 0; i < p.size(); ++i)
      if (weibull_.eligible(p, i)) floor = std::min(floor, threshold(p, i));
    return floor;
  }

 private:
  double threshold(const Particles& p, Index i) const {
    const double r = p.radius[i];
    const double area = std::numbers::pi * r * r * sin_theta_ * sin_theta_;  // Eq. 4
    return p.strength[i] * area;                                             // Eq. 7: F' = sigma_lim A_f
  }

  criteria::WeibullStrength weibull_;
  double sin_theta_;
};

PluginInfo info() {
  using criteria::bounded;
  PluginInfo i;
  i.name = "max_contact_force";
  i.kind = PluginKind::Criterion;
  i.version = "1.1.0";
  i.summary = "fails when the largest normal contact force reaches sigma_lim pi R^2 sin^2(theta_0), Weibull sigma_lim";
  i.params = {
      bounded(config::quantity("sigma_lim_0", "Pa", "500 MPa", "37 %-survival limit strength at diameter d_0 (Eq. 8)"),
              0.0),
      bounded(config::quantity("sigma_n_0", "Pa", "0",
                               "instead of sigma_lim_0: characteristic tensile strength, sigma_lim_0 = 0.9 sigma_n_0 "
                               "(Eq. 9); 0: not given"),
              0.0),
      bounded(config::quantity("kappa", "Pa", "0",
                               "instead of sigma_lim_0: intrinsic strength, sigma_lim_0 = kappa / f(chi, poisson) "
                               "(Eq. 7); 0: not given"),
              0.0),
      bounded(config::quantity("chi", "", "0", "microstructure parameter of f(chi, nu) (Eq. 3); needed with kappa"),
              0.0),
      bounded(config::quantity("poisson", "", "0.3", "Poisson ratio nu of f(chi, nu) (Eq. 3); used only with kappa"),
              0.0, 0.5),
      bounded(config::quantity("theta_0", "deg", "30 deg", "subtended angle of the loaded area (Eq. 4)"), 1e-6,
              std::numbers::pi / 2),
  };
  for (auto& s : criteria::weibull_params()) i.params.push_back(std::move(s));
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_CRITERION_PLUGIN(frmdem::MaxContactForce, frmdem::info)
