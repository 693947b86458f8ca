// Basic numeric types shared by the kernel and the plugins.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <cstdint>
#include <limits>

namespace frmdem {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Id = std::uint64_t;       // stable particle id, never reused within a run
using Index = std::uint32_t;    // position in the particle arrays (changes on remove/re-sort)

inline constexpr Index kNoIndex = std::numeric_limits<Index>::max();
inline constexpr Id kNoId = std::numeric_limits<Id>::max();

}  // namespace frmdem
