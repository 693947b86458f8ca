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

class VonMises final : public criteria::StressCriterion<VonMises> {
 public:
  explicit VonMises(const config::Params& p) : StressCriterion(p) {}

  // sqrt(3 J2) against the strength.
  static bool test(const Mat3& s, double strength, double& value, double& threshold) {
    value = std::sqrt(3.0 * criteria::j2(s));
    threshold = strength;
    return value >= threshold;
  }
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
