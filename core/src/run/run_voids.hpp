// The run layer's limit on void fields (internal to libfrmdem).
#pragma once

namespace frmdem {

// Above this many region voxels a void output is refused (before the run
// starts) or skipped (later, when breakage has shrunk the default voxel):
// its grids would need gigabytes.
inline constexpr double kMaxVoidVoxels = 1e9;

}  // namespace frmdem
