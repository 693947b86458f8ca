// Specimen measurements: Love-Weber stress of the contact network, stress
// invariants, coordination numbers, void ratio, grain sizes.
#pragma once
#include <frmdem/kernel/simulation.hpp>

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
// Mass fraction passing each sieve size (a sphere passes when d <= size), of
// `reference_mass` when it is > 0 (mass lost since counts as passing every
// sieve: fines), else of the mass present.
std::vector<double> grading_passing(const Particles& p, const std::vector<double>& sizes, double reference_mass = 0);

// Hardin's (1985) cutoff: the No. 200 sieve.
inline constexpr double kHardinCutoff = 0.074e-3;  // m

// Hardin's breakage potential: the area between the grading curve (fraction
// passing on a log10 size axis), the cutoff and 100 % passing, which for
// spheres is sum_i m_i max(0, log10(d_i / cutoff)) / M. M is
// `reference_mass` when > 0 (lost mass then counts as fines, potential 0),
// else the mass present. B_r (Eq. 10) = (B_p0 - B_p) / B_p0.
double breakage_potential(const Particles& p, double reference_mass = 0, double cutoff = kHardinCutoff);

// Sieve sizes for grading curves: 10 per decade from 0.01 mm to the first
// size at or above the largest diameter, with Hardin's 0.074 mm, ascending.
std::vector<double> default_sieves(double max_diameter);

// Particles per generation (index = generation).
std::vector<std::uint64_t> generation_counts(const Particles& p);

}  // namespace frmdem
