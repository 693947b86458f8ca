// Mohr-Coulomb breakage criterion on the average particle stress (Zhou et
// al.; paper Eq. 6), with a tension cutoff.
//
// s1 >= s2 >= s3 are the principal values of the symmetric part of
// sigma_ij = -(1/V) sum l_i f_j (compression positive). With cohesion c = the
// particle's Weibull strength (common/weibull.hpp, Eq. 8) and friction angle phi:
//   shear:   fails when s1 - s3 >= 2 c cos(phi) + (s1 + s3) sin(phi);
//            value = s1 - s3, threshold = the right-hand side;
//   tension: fails when s3 <= -t, t = tension_cutoff_ratio x c;
//            value = -s3, threshold = t.
// Tension is checked first and wins when both hold, since a grain pulled
// apart splits whatever its shear state. tension_cutoff_ratio = 0 turns the
// cutoff off (plain Mohr-Coulomb, whose own uniaxial tensile strength is
// 2 c cos(phi) / (1 + sin(phi)) = 1.155 c at 30 deg). s2 plays no part.
//
// Default sigma_0 (c at d_0 = 2 mm) = 14.43 MPa: at phi = 30 deg the
// uniaxial compressive strength 2 c cos(phi) / (1 - sin(phi)) is then 50 MPa,
// the von_mises default, i.e. a quartz sand grain.
#include "../common/weibull.hpp"

#include <frmdem/plugin/plugin.hpp>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <numbers>

namespace frmdem {
namespace {

class MohrCoulomb final : public criteria::StressCriterion<MohrCoulomb> {
 public:
  explicit MohrCoulomb(const config::Params& p)
      : StressCriterion(p),
        sin_phi_(std::sin(p.quantity("friction_angle"))),
        cos_phi_(std::cos(p.quantity("friction_angle"))),
        tension_ratio_(p.quantity("tension_cutoff_ratio")) {}

  // Tension cutoff first (-s3 against ratio x c), then the shear line
  // (s1 - s3 against 2 c cos(phi) + (s1 + s3) sin(phi)).
  bool test(const Mat3& s, double c, double& value, double& threshold) {
    eig_.compute(s, Eigen::EigenvaluesOnly);
    const Vec3& ev = eig_.eigenvalues();  // ascending
    const double s1 = ev(2), s3 = ev(0);
    const double t = tension_ratio_ * c;
    if (t > 0 && s3 <= -t) {
      value = -s3;
      threshold = t;
      return true;
    }
    value = s1 - s3;
    threshold = 2 * c * cos_phi_ + (s1 + s3) * sin_phi_;
    return value >= threshold;
  }

 private:
  double sin_phi_, cos_phi_, tension_ratio_;
  Eigen::SelfAdjointEigenSolver<Mat3> eig_;
};

PluginInfo info() {
  using criteria::bounded;
  PluginInfo i;
  i.name = "mohr_coulomb";
  i.kind = PluginKind::Criterion;
  i.version = "1.0.0";
  i.summary = "fails on the Mohr-Coulomb line of the average particle stress, cohesion a Weibull strength, "
              "with a tension cutoff";
  i.params = {
      bounded(config::quantity("sigma_0", "Pa", "14.43 MPa", "37 %-survival cohesion c at diameter d_0 (Eq. 8)"),
              0.0),
      bounded(config::quantity("friction_angle", "deg", "30 deg", "friction angle phi of the failure line"), 0.0,
              89.0 * std::numbers::pi / 180),
      bounded(config::quantity("tension_cutoff_ratio", "", "0.1",
                               "fails when the minor principal stress s3 <= -ratio x c; 0: no cutoff"),
              0.0),
  };
  for (auto& s : criteria::weibull_params()) i.params.push_back(std::move(s));
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_CRITERION_PLUGIN(frmdem::MohrCoulomb, frmdem::info)
