// The run driver's side of output.voids: the validated keys as a region and
// options for voids::compute. Internal to libfrmdem.
#pragma once
#include <frmdem/run.hpp>
#include <frmdem/voids.hpp>

#include <utility>

namespace frmdem {

// Above this many region voxels a void output is refused (before the run
// starts) or skipped (later, when breakage has shrunk the default voxel):
// its grids would need gigabytes.
inline constexpr double kMaxVoidVoxels = 1e9;

std::pair<voids::Region, voids::Options> voids_setup(const RunSpec& spec);

}  // namespace frmdem
