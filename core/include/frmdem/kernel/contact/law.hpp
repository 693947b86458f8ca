// Hertz-Mindlin contact law, shared by particle pairs and walls.
//
// Normal:  F_n = 4/3 E* sqrt(R*) d^(3/2) + c_n v_n,  c_n = eta sqrt(2/3 m* S_n)
// Tangent: F_t = -S_t xi - c_t v_t (Coulomb-limited), S_t = 8 G* sqrt(R* d),
//          c_t = eta sqrt(2/3 m* S_t); xi is the tangential spring history,
//          rotated into the current tangent plane each step.
// eta is set from the coefficient of restitution by solving the dimensionless
// impact u'' = -u^(3/2) - eta u^(1/4) u' (restitution is velocity-independent
// for this damping), so the requested e is what an impact gives.
#pragma once
#include <frmdem/kernel/types.hpp>

#include <cmath>

namespace frmdem {

struct Material {
  double density = 2790;        // kg/m^3
  double shear_modulus = 8e7;   // G, Pa
  double poisson = 0.3;         // nu
  double friction = 0.57;       // particle-particle Coulomb coefficient
  double restitution = 0.5;     // normal coefficient of restitution (1 = elastic)
  double rolling_friction = 0;  // dimensionless rolling resistance coefficient (0 = off)
  double local_damping = 0;     // Cundall non-viscous damping coefficient (0 = off)

  double youngs() const { return 2 * shear_modulus * (1 + poisson); }
  // Effective moduli of a contact between two bodies of this material.
  double e_star() const { return youngs() / (2 * (1 - poisson * poisson)); }
  double g_star() const { return shear_modulus / (2 * (2 - poisson)); }
};

// Dimensionless damping eta giving restitution e (0 < e <= 1) for the law above.
double damping_for_restitution(double e);
// Restitution of one dimensionless impact with damping eta (for tests and the inversion).
double restitution_for_damping(double eta);

// Rayleigh time step for the smallest radius.
inline double rayleigh_dt(double r_min, double density, double shear_modulus, double poisson) {
  return M_PI * r_min * std::sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766);
}

// Precomputed constants of one material's contacts (all of frmdem's particles
// share one material for now; walls use it too, with their own friction).
struct ContactConstants {
  double e_star = 0, g_star = 0, eta = 0, friction = 0, rolling = 0;
  double t_over_n = 0;  // sqrt(S_t / S_n) = sqrt(4 G* / E*): c_t = c_n t_over_n, one sqrt less per contact
  static ContactConstants from(const Material& m, double friction) {
    ContactConstants c;
    c.e_star = m.e_star();
    c.g_star = m.g_star();
    c.t_over_n = std::sqrt(4 * c.g_star / c.e_star);
    c.eta = damping_for_restitution(m.restitution);
    c.friction = friction;
    c.rolling = m.rolling_friction;
    return c;
  }
};

// Result of one contact, forces and torques on body i (force on j is -force).
struct ContactResult {
  Vec3 force;      // on i
  Vec3 torque_i;   // on i
  Vec3 torque_j;   // on j
  double fn;       // normal force magnitude (>= 0)
};

// One Hertz-Mindlin contact. n points from i to j; delta > 0 is the overlap;
// a_i, a_j are the lever arms from the centres to the contact point; v_rel is
// the velocity of i's contact point relative to j's; w_rel = omega_i - omega_j
// (rolling resistance only). xi is the tangential history, updated in place.
// core/src/kernel/contact/pair_kernel.cpp repeats this law (without rolling) vectorized over
// pairs; the PairKernel test holds the two bit-identical.
template <bool kRolling>
[[gnu::always_inline]] inline ContactResult hertz_mindlin(const ContactConstants& c, const Vec3& n, double delta, double r_star,
                                   double m_star, double a_i, double a_j, const Vec3& v_rel,
                                   const Vec3& w_rel, Vec3& xi, double dt) {
  const double a = std::sqrt(r_star * delta);  // contact radius
  const double sn = 2.0 * c.e_star * a;
  const double st = 8.0 * c.g_star * a;
  const double vn = v_rel.dot(n);  // > 0 approaching
  const Vec3 vt = v_rel - vn * n;
  const double cn = c.eta * std::sqrt((2.0 / 3.0) * m_star * sn);
  double fn = (2.0 / 3.0) * sn * delta + cn * vn;
  if (fn < 0) fn = 0;  // no attraction at the end of a damped impact

  // Rotate the history into the current tangent plane, keeping its length.
  const double xi2 = xi.squaredNorm();
  if (xi2 > 0) {
    xi -= xi.dot(n) * n;
    const double p2 = xi.squaredNorm();
    if (p2 > 0) xi *= std::sqrt(xi2 / p2);
  }
  xi += vt * dt;
  Vec3 ft = -st * xi - (cn * c.t_over_n) * vt;
  const double ft2 = ft.squaredNorm();
  const double limit = c.friction * fn;
  if (ft2 > limit * limit) {
    ft *= limit / std::sqrt(ft2);
    xi = st > 0 ? Vec3(-ft / st) : Vec3::Zero();  // the spring holds the sliding force
  }
  ContactResult r;
  r.fn = fn;
  r.force = ft - fn * n;
  const Vec3 nxft = n.cross(ft);
  r.torque_i = a_i * nxft;
  r.torque_j = a_j * nxft;
  if constexpr (kRolling) {
    // Constant-torque rolling resistance (Zhou et al. 1999) on the rolling part of w_rel.
    Vec3 wr = w_rel - w_rel.dot(n) * n;
    const double wn = wr.norm();
    if (wn > 1e-12 && c.rolling > 0) {
      const Vec3 mr = (-c.rolling * r_star * fn / wn) * wr;
      r.torque_i += mr;
      r.torque_j -= mr;
    }
  }
  return r;
}

// Elastic energy stored in the normal Hertz spring, J.
inline double hertz_energy(double e_star, double r_star, double delta) {
  return delta > 0 ? (8.0 / 15.0) * e_star * std::sqrt(r_star) * std::pow(delta, 2.5) : 0.0;
}

}  // namespace frmdem
