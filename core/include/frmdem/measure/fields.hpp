// Fields for visualisation, built from a simulation's state only when an
// output asks for them: force chains (one line per contact with its forces)
// and the coarse-grained displacement and velocity on the central
// longitudinal section (the paper's Figs. 15 and 16). io.hpp writes them.
#pragma once
#include <frmdem/kernel/particles.hpp>
#include <frmdem/kernel/types.hpp>

#include <cstdint>
#include <vector>

namespace frmdem {

class Simulation;

// Contact lines of one frame, structure of arrays. Points are the particle
// centres (index = particle index) followed by one point per wall contact;
// line c joins points a[c] and b[c].
struct ForceChains {
  std::vector<Vec3> points;
  std::vector<std::uint32_t> a, b;
  std::vector<double> normal_force;      // N, >= 0
  std::vector<double> tangential_force;  // N, magnitude
  std::vector<std::uint8_t> strong;      // 1: normal_force > mean over the frame's pair contacts
  std::vector<std::uint8_t> kind;        // 0 particle pair, 1 particle-wall
  std::size_t pairs = 0, walls = 0;      // lines of each kind (pairs first)
  double mean_pair_normal_force = 0;     // N; 0 when there is no pair contact

  std::size_t size() const { return a.size(); }
  void clear();
};

// The contacts of the last force pass: every touching pair (centre to
// centre) and every wall contact (centre to the wall surface, x - (r - delta) n).
// Wall lines are `strong` against the same pair mean; with no pair contact
// nothing is strong. Buffers of `out` are reused.
void gather_force_chains(const Simulation& sim, ForceChains& out);

// Coarse-graining settings of the section.
struct SectionSettings {
  double spacing = 0;  // m between grid samples
  double width = 0;    // m, support radius w of the linear-hat weight
};

// Mass-weighted mean fields on the plane y = plane_y, sampled at
// x = axis_x + i h and z = k h (i, k integers) over the particles' extent:
//   u(X) = sum_p m_p phi(|X - x_p|) u_p / sum_p m_p phi(|X - x_p|),
//   phi(r) = max(0, 1 - r / w)  (a linear hat in 3D distance, support w).
// A linear field is reproduced exactly where the particles around a sample
// are symmetric about it; otherwise its error is at most |grad u| w.
// Sample (i, k) is index i + nx k.
struct SectionField {
  double axis_x = 0, plane_y = 0;  // the plane through the specimen axis
  double x0 = 0, z0 = 0;           // first sample
  double spacing = 0, width = 0;
  int nx = 0, nz = 0;
  std::vector<Vec3> displacement;  // m, pos - pos0 (since the stage start); 0 where empty
  std::vector<Vec3> velocity;      // m/s; 0 where empty
  std::vector<double> weight;      // kg, sum m phi; 0 where no particle reaches
  std::vector<std::int32_t> count; // particles with phi > 0

  std::size_t size() const { return displacement.size(); }
};

// Number-mean particle diameter (0 for no particles); the section's defaults derive from it.
double mean_diameter(const Particles& p);

// Fills `out` (buffers reused). Throws std::invalid_argument unless spacing
// and width are positive, or if the grid would exceed 1e8 samples.
void coarse_grain_section(const Particles& p, double axis_x, double plane_y, const SectionSettings& s,
                          SectionField& out);

}  // namespace frmdem
