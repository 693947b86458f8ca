// Void fields of a sphere packing, built with OpenVDB: a narrow-band level set
// of the solid (tools::ParticlesToLevelSet), the distance from every void
// voxel to the nearest solid, a coarse-grained porosity field and the
// connected components of the void, inside a box or cylinder region.
//
// Kept apart from the run driver so it can be tested on arrangements with
// known answers. Including this header needs OpenVDB's headers; link
// OpenVDB::openvdb as well when using the grids.
#pragma once
#include <frmdem/io/voids_plan.hpp>

#include <openvdb/openvdb.h>

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace frmdem::voids {

struct Stats {
  double voxel = 0, cell = 0;
  std::uint64_t region_voxels = 0, solid_voxels = 0, void_voxels = 0;
  double region_volume = 0;  // region voxels x voxel^3
  double solid_volume = 0;   // solid voxels (centre inside a sphere) x voxel^3
  double void_volume = 0;
  double porosity = 0;  // void / region voxels
  // Distance from a void voxel centre to the nearest sphere surface (m), over the void voxels.
  double distance_mean = 0, distance_median = 0, distance_p10 = 0, distance_p25 = 0, distance_p75 = 0,
         distance_p90 = 0, distance_max = 0;
  // Void voxels farther from the solid than the exact band (one largest radius + 2 voxels),
  // whose distance comes from fast sweeping (first-order accurate) instead.
  std::uint64_t extended_voxels = 0;
  // Histogram of that distance: bins of equal width over [0, distance_max].
  std::vector<double> histogram_edges;      // bins + 1 edges
  std::vector<std::uint64_t> histogram;     // void voxels per bin
  // Face-connected components of the void voxels with at least
  // Options::min_component_voxels, and the smaller ones (specks).
  std::uint64_t components = 0;
  std::uint64_t specks = 0;
  double largest_component_volume = 0;
  double largest_component_fraction = 0;  // of all void
};

struct Fields {
  openvdb::FloatGrid::Ptr level_set;      // "level_set": narrow band, negative inside the spheres
  openvdb::FloatGrid::Ptr porosity;       // "porosity": void fraction per cell (voxel size = cell)
  openvdb::FloatGrid::Ptr pore_distance;  // "pore_distance": active on the void voxels of the region
  Stats stats;
};

// Calls openvdb::initialize() once; compute() and write_vdb() do it themselves.
void initialize();

Fields compute(std::span<const Vec3> pos, std::span<const double> radius, const Region& region,
               const Options& options);

// Writes the three grids; `time` (s) goes into the file's metadata.
void write_vdb(const std::filesystem::path& file, const Fields& fields, double time);

}  // namespace frmdem::voids
