// Specimen measurements: Love-Weber stress of the contact network, stress
// invariants, coordination numbers, void ratio, grain sizes.
#pragma once
#include <frmdem/simulation.hpp>

namespace frmdem {

struct ContactFabric {
  // sigma_ij = -(1/V) sum_p sum_c (x_c - x_p)_i f_j over particle and wall
  // contacts (compression positive), symmetrised; Pa.
  Mat3 stress = Mat3::Zero();
  std::size_t pair_contacts = 0, wall_contacts = 0;
  double coordination = 0;             // 2 C / N, particle-particle contacts
  double mechanical_coordination = 0;  // (2 C - N1) / (N - N0 - N1) (Thornton 2000): rattlers out
  std::size_t rattlers = 0;            // N0 + N1: particles with fewer than two particle contacts
};

// Needs the pair forces of the last force pass (Simulation::record_pair_forces).
ContactFabric contact_fabric(const Simulation& sim, double volume);

struct StressInvariants {
  double p = 0;          // mean stress, tr/3
  double q = 0;          // deviatoric, sqrt(3 J2)
  Vec3 principal;        // descending
};
StressInvariants invariants(const Mat3& s);

double solid_volume(const Particles& p);
// Diameter below which half the mass lies (interpolated in the cumulative mass).
double mass_median_diameter(const Particles& p);
// Mass fraction passing each sieve size.
std::vector<double> grading_passing(const Particles& p, const std::vector<double>& sizes);

}  // namespace frmdem
