// The hierarchical grid of the neighbour search (private to kernel/): levels,
// cells, the candidate searches and the build's scratch, shared by the build
// (neighbor.cpp) and the local updates between builds (neighbor_local.cpp).
#pragma once
#include <frmdem/kernel/neighbor.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace frmdem {
namespace detail::grid {


// A dense level grid costs 4 bytes per cell and is cleared on every build:
// cap it absolutely, and relative to its particle count so that a sparse
// level (a few fragments in a big box) is not paying for empty cells.
constexpr double kMaxCellsPerLevel = double(std::size_t(1) << 26);  // ~64M
constexpr double kMinCellCap = double(std::size_t(1) << 20);
constexpr double kCellsPerParticleCap = 512.0;
// Below this many particles threads cost more than they save.
constexpr std::size_t kParallelThreshold = 4096;
// Cell sizes are padded so that a pair exactly at the cutoff can never land
// two cells apart through rounding of (x - lo) / h.
constexpr double kCellPad = 1.0 + 1e-9;

// Spreads the low 21 bits of v so that two zero bits follow each bit (Morton).
inline std::uint64_t spread3(std::uint64_t v) {
  v &= 0x1fffffULL;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

inline int clamp_int(double f, int lo, int hi) {
  // Clamp in floating point first so huge values never overflow the cast.
  f = std::clamp(f, double(lo), double(hi));
  return static_cast<int>(f);
}

// Room for n elements, growing the capacity by half again when it must grow:
// the pair count creeps up build after build as a specimen compacts, and an
// exact reallocation each time costs fresh pages (544 page faults a build for
// the shear of cylinder30k, a quarter of the build's time).
template <class V>
void grow_capacity(V& v, std::size_t n) {
  if (v.capacity() < n) v.reserve(std::max(n, v.capacity() + v.capacity() / 2));
}

// v.assign(n, x) with that growth.
template <class V, class T>
void fill_to(V& v, std::size_t n, const T& x) {
  grow_capacity(v, n);
  v.assign(n, x);
}

// Sorts the short run v[0..n) ascending (neighbour runs are typically < 20).
inline void sort_run(Index* v, std::size_t n) {
  if (n > 32) {
    std::sort(v, v + n);
    return;
  }
  for (std::size_t a = 1; a < n; ++a) {
    const Index x = v[a];
    std::size_t b = a;
    for (; b > 0 && v[b - 1] > x; --b) v[b] = v[b - 1];
    v[b] = x;
  }
}

// Position and radius together: one 32-byte load per candidate.
struct alignas(32) Sphere {
  double x, y, z, r;
};

struct Level {
  double rmax = 0;
  double h = 0, inv_h = 0;
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  int n[3] = {1, 1, 1};
  std::size_t count = 0;
  std::size_t begin = 0, end = 0;  // slots in the level-grouped sorted arrays
  std::vector<Index> cell_start;   // absolute slots, size cells + 1
};


}  // namespace detail::grid

struct NeighborList::Scratch {
  std::vector<std::uint8_t> level_of;  // compact level of each particle
  std::vector<Index> cell_of;          // cell of each particle within its level
  std::vector<detail::grid::Level> levels;
  std::vector<detail::grid::Sphere> sorted;          // particles grouped by level, then by cell
  std::vector<Index> sorted_idx;       // particle index of each sorted slot
  std::vector<std::vector<std::uint64_t>> thread_pairs;  // (owner << 32) | other
  std::vector<Index> owner_off, cursor;
  // The next list is assembled here and then swapped with the public arrays,
  // so the previous list stays readable for the history carry.
  std::vector<Index> pi, pj;
  std::vector<Vec3> shear;
  std::vector<std::uint8_t> touching;
  std::vector<Index> old_to_new, id_table;
  std::vector<std::uint64_t> keys, keys_tmp;
  std::vector<Index> ord_tmp;
  double glo[3] = {0, 0, 0};  // the lower corner of all particles
};

namespace detail::grid {


// Half stencil of the own level (own cell after this slot, +x neighbour, the
// +y row and the three +z rows) as contiguous slot ranges of the row-major grid.
template <class Emit>
inline void search_own_level(const Level& L, const Sphere* S, const Index* idx, std::size_t s, double skin,
                             Emit&& emit) {
  const Sphere q = S[s];
  const int cx = clamp_int((q.x - L.lo[0]) * L.inv_h, 0, L.n[0] - 1);
  const int cy = clamp_int((q.y - L.lo[1]) * L.inv_h, 0, L.n[1] - 1);
  const int cz = clamp_int((q.z - L.lo[2]) * L.inv_h, 0, L.n[2] - 1);
  const int nx = L.n[0], ny = L.n[1], nz = L.n[2];
  const Index* cs = L.cell_start.data();
  const int x0 = std::max(cx - 1, 0), x1 = std::min(cx + 1, nx - 1);
  const double rs = q.r + skin;
  auto scan = [&](std::size_t a, std::size_t b) {
    for (std::size_t t = a; t < b; ++t) {
      const double dx = S[t].x - q.x, dy = S[t].y - q.y, dz = S[t].z - q.z;
      const double cut = rs + S[t].r;
      if (dx * dx + dy * dy + dz * dz < cut * cut) emit(idx[t]);
    }
  };
  const std::size_t row0 = (std::size_t(cz) * ny + cy) * nx;
  scan(s + 1, cs[row0 + x1 + 1]);
  if (cy + 1 < ny) {
    const std::size_t row = row0 + nx;
    scan(cs[row + x0], cs[row + x1 + 1]);
  }
  if (cz + 1 < nz) {
    for (int y = std::max(cy - 1, 0); y <= std::min(cy + 1, ny - 1); ++y) {
      const std::size_t row = (std::size_t(cz + 1) * ny + y) * nx;
      scan(cs[row + x0], cs[row + x1 + 1]);
    }
  }
}

// Cells of a coarser level overlapping the box x +- (r + rmax + skin): a
// subset of the 27-cell stencil, usually 2 cells per axis, since the cutoff to
// a coarse grain is about half that level's cell size. The point may lie
// outside the level's box; then only overlapping cells (possibly none) are read.
template <class Emit>
inline void search_coarser_level(const Level& L, const Sphere* S, const Index* idx, const Sphere& q, double skin,
                                 Emit&& emit) {
  int lo[3], hi[3];
  const double qc[3] = {q.x, q.y, q.z};
  const double w = (q.r + L.rmax + skin) * kCellPad;
  for (int d = 0; d < 3; ++d) {
    const double a = (qc[d] - w - L.lo[d]) * L.inv_h, b = (qc[d] + w - L.lo[d]) * L.inv_h;
    if (!(b >= 0.0 && a < double(L.n[d]))) return;
    lo[d] = a <= 0.0 ? 0 : static_cast<int>(a);
    hi[d] = b >= double(L.n[d] - 1) ? L.n[d] - 1 : static_cast<int>(b);
  }
  const Index* cs = L.cell_start.data();
  const double rs = q.r + skin;
  for (int z = lo[2]; z <= hi[2]; ++z) {
    for (int y = lo[1]; y <= hi[1]; ++y) {
      const std::size_t row = (std::size_t(z) * L.n[1] + y) * L.n[0];
      const std::size_t a = cs[row + lo[0]], b = cs[row + hi[0] + 1];
      for (std::size_t t = a; t < b; ++t) {
        const double dx = S[t].x - q.x, dy = S[t].y - q.y, dz = S[t].z - q.z;
        const double cut = rs + S[t].r;
        if (dx * dx + dy * dy + dz * dz < cut * cut) emit(idx[t]);
      }
    }
  }
}


}  // namespace detail::grid
}  // namespace frmdem
