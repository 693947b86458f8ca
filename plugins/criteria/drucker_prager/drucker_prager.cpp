// Drucker-Prager breakage criterion on the average particle stress (Ben-Nun
// et al.; paper Eq. 6). With the symmetric part of
// sigma_ij = -(1/V) sum l_i f_j (compression positive), I1 = trace and J2 the
// second deviatoric invariant, a particle fails when
//   sqrt(J2) >= k + alpha I1,   k = its Weibull strength (common/weibull.hpp, Eq. 8),
// so mean pressure strengthens a grain and mean tension weakens it; beyond
// the apex (k + alpha I1 <= 0) any state fails. value = sqrt(J2),
// threshold = k + alpha I1.
//
// Defaults: alpha = 0.2 is the compression cone of a Mohr-Coulomb
// phi = 26.3 deg (alpha = 2 sin(phi) / (sqrt3 (3 - sin(phi)))); sigma_0
// (k at d_0 = 2 mm) = 18.87 MPa makes the uniaxial compressive strength
// k / (1/sqrt3 - alpha) 50 MPa, the von_mises default, i.e. a quartz sand grain.
#include "../common/weibull.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <cmath>

namespace frmdem {
namespace {

class DruckerPrager final : public criteria::StressCriterion<DruckerPrager> {
 public:
  explicit DruckerPrager(const config::Params& p) : StressCriterion(p), alpha_(p.quantity("alpha")) {}

  // sqrt(J2) against k + alpha I1 (I1 compression positive: pressure strengthens).
  bool test(const Mat3& s, double strength, double& value, double& threshold) const {
    value = std::sqrt(criteria::j2(s));
    threshold = strength + alpha_ * s.trace();
    return value >= threshold;
  }

 private:
  double alpha_;
};

PluginInfo info() {
  using criteria::bounded;
  PluginInfo i;
  i.name = "drucker_prager";
  i.kind = PluginKind::Criterion;
  i.version = "1.0.0";
  i.summary = "fails when sqrt(J2) of the average particle stress reaches k + alpha I1, k a Weibull strength";
  i.params = {
      bounded(config::quantity("sigma_0", "Pa", "18.87 MPa", "37 %-survival strength k at diameter d_0 (Eq. 8)"),
              0.0),
      bounded(config::quantity("alpha", "", "0.2",
                               "pressure sensitivity: limit k + alpha I1 (I1 compression positive)"),
              0.0),
  };
  for (auto& s : criteria::weibull_params()) i.params.push_back(std::move(s));
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_CRITERION_PLUGIN(frmdem::DruckerPrager, frmdem::info)
