// Von Mises breakage criterion on the average particle stress (McDowell et
// al.; paper Eq. 6). A particle fails when its equivalent stress
//   q = sqrt(3 J2)
// of the symmetric part of sigma_ij = -(1/V) sum l_i f_j (compression
// positive) reaches its Weibull strength (common/weibull.hpp, Eq. 8). q is
// the uniaxial stress of the same distortion: a uniaxial sigma gives q = sigma,
// a pure shear tau gives sqrt3 tau, and a hydrostatic state gives 0 and so
// never breaks a particle on its own.
//
// Default sigma_0 = 50 MPa at d_0 = 2 mm: the order of the average-stress
// strength of a quartz sand grain (an isolated sphere loaded diametrally by F
// carries q = 3F / (2 pi R^2), about 1.9 times the usual F / d^2 crushing
// strength of 20-40 MPa); calcareous grains are several times weaker.
#include "../common/weibull.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <cmath>

namespace frmdem {
namespace {

class VonMises final : public Criterion {
 public:
  explicit VonMises(const config::Params& p) : weibull_(p.quantity("sigma_0"), p) {}

  std::uint32_t needs() const override { return kNeedParticleStress; }

  void assign_strength(Particles& p, std::span<const Index> which, std::uint64_t seed) override {
    weibull_.assign(p, which, seed);
  }

  void select(const BreakageView& view, std::vector<FailingParticle>& out) override {
    const Particles& p = view.particles;
    if (view.stress.size() < p.size()) return;  // the kernel did not accumulate stresses
    for (Index i = 0; i < p.size(); ++i) {
      if (!weibull_.eligible(p, i)) continue;
      const double q = std::sqrt(3.0 * criteria::j2(criteria::symmetric_part(view.stress[i])));
      if (q >= p.strength[i]) out.push_back({i, q, p.strength[i]});
    }
  }

 private:
  criteria::WeibullStrength weibull_;
};

PluginInfo info() {
  PluginInfo i;
  i.name = "von_mises";
  i.kind = PluginKind::Criterion;
  i.version = "1.0.0";
  i.summary = "fails when the von Mises stress sqrt(3 J2) of the average particle stress reaches a Weibull strength";
  i.params = {criteria::bounded(
      config::quantity("sigma_0", "Pa", "50 MPa", "37 %-survival von Mises stress at diameter d_0 (Eq. 8)"), 0.0)};
  for (auto& s : criteria::weibull_params()) i.params.push_back(std::move(s));
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_CRITERION_PLUGIN(frmdem::VonMises, frmdem::info)
