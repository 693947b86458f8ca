// Where and how finely a void field is computed: the region, the options and
// the voxel lattice they give (frmdem/io/voids.hpp computes the fields).
// Needs no OpenVDB headers.
#pragma once
#include <frmdem/kernel/types.hpp>

#include <cstdint>
#include <span>

namespace frmdem::voids {

struct Region {
  enum class Shape {
    Auto,      // the particles' bounding box shrunk by the largest radius (walls are not void)
    Box,       // lo, hi
    Cylinder,  // vertical axis through center (x, y), radius, z_min .. z_max
  };
  Shape shape = Shape::Auto;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();
  Vec3 center = Vec3::Zero();
  double radius = 0, z_min = 0, z_max = 0;
};

struct Options {
  double voxel = 0;       // m; 0: the smallest diameter / 5
  double cell = 0;        // m, edge of the porosity cells; 0: twice the largest diameter
  int bins = 50;          // pore-distance histogram bins over [0, largest distance]
  // Components of fewer voxels are digitisation specks (a voxel centre just
  // outside where spheres nearly meet), counted apart from the pores.
  std::uint64_t min_component_voxels = 8;
  double half_width = 3;  // narrow band of the written level set, voxels each side
};

// The voxel lattice a computation will use: index (0, 0, 0) is centred at
// origin + voxel / 2, and the region's voxels lie in [0, dims - 1].
struct Plan {
  double voxel = 0, cell = 0;
  Vec3 origin = Vec3::Zero();  // lower corner of the region's bounding box
  std::int64_t dims[3] = {0, 0, 0};
  double voxels() const { return double(dims[0]) * double(dims[1]) * double(dims[2]); }
};

// Resolves the defaults and the region's bounds; throws std::invalid_argument
// on an empty or degenerate region, or on no particles with Shape::Auto.
Plan plan(std::span<const Vec3> pos, std::span<const double> radius, const Region& region, const Options& options);

}  // namespace frmdem::voids
