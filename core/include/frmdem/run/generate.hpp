// Specimen generation: diameters drawn from a grading curve (percent passing
// by mass), placed without overlap at random in a region.
#pragma once
#include <frmdem/kernel/particles.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace frmdem {

// A grading curve: sieve sizes (m, ascending) and mass fraction passing (0..1,
// non-decreasing, first 0 and last 1). Within a sieve interval the mass is
// taken as uniform in d, so the number density there goes as d^-3.
struct Grading {
  std::vector<double> sizes;
  std::vector<double> passing;
  // Throws std::invalid_argument saying what is wrong.
  void check() const;
  // Diameter for two uniform numbers in [0,1) (interval, then position in it).
  double sample(double u_interval, double u_position) const;
  // Mass fraction passing `d` for a set of diameters (for reporting the achieved grading).
  static double passing_of(const std::vector<double>& diameters, double d);
};

struct Region {
  enum class Shape { Cylinder, Box } shape = Shape::Cylinder;
  Vec3 center = Vec3::Zero();  // cylinder: axis along z through center (x, y)
  double radius = 0;
  double z_min = 0, z_max = 0;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();  // box
};

struct GenerateSpec {
  std::size_t count = 0;
  Grading grading;
  Region region;
  double density = 2790;
  std::uint64_t seed = 1;
  int attempts = 200;  // placement tries per particle before giving up
  double scale = 1;    // diameters are placed at this fraction of the drawn size
};

// Appends `count` non-overlapping spheres (largest first) to p; throws
// std::runtime_error saying how many fitted when the region is too small.
void generate_particles(const GenerateSpec& spec, Particles& p);

}  // namespace frmdem
