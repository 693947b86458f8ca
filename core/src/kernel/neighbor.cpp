// Hierarchical-grid neighbour search with a Verlet skin (see neighbor.hpp).
//
// Particles are binned into levels by radius (factor 2 per level, starting at
// the smallest radius). Each level has a dense grid over its own particles'
// bounding box with cell size 2*r_max(level) + skin, filled by a counting
// sort. A particle searches a half stencil of its own level and, in every
// coarser level, the cells (at most 27) overlapping its cutoff box, so a pair
// is found exactly once (from its finer member) and the work per particle
// stays bounded however wide the size distribution is.
#include <frmdem/kernel/neighbor.hpp>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace frmdem {

namespace {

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

}  // namespace

struct NeighborList::Scratch {
  std::vector<std::uint8_t> level_of;  // compact level of each particle
  std::vector<Index> cell_of;          // cell of each particle within its level
  std::vector<Level> levels;
  std::vector<Sphere> sorted;          // particles grouped by level, then by cell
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

namespace {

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

}  // namespace

void NeighborList::restore(const Particles& p, std::span<const SavedPair> pairs, std::uint64_t builds) {
  pi.clear();
  pj.clear();
  shear.clear();
  touching.clear();
  id_at_build_.clear();
  build(p);
  for (const SavedPair& s : pairs) {
    const Index a = p.index_of(s.i), b = p.index_of(s.j);
    bool found = false;
    if (a != kNoIndex && b != kNoIndex) {
      for (std::uint32_t q = inc_offset[a]; q < inc_offset[a + 1] && !found; ++q) {
        const std::uint32_t k = inc[q] >> 1;
        if (pi[k] == a && pj[k] == b) shear[k] = s.shear;
        else if (pi[k] == b && pj[k] == a) shear[k] = -s.shear;
        else continue;
        touching[k] = 1;
        found = true;
      }
    }
    if (!found)
      throw std::runtime_error("contact of particles " + std::to_string(s.i) + " and " + std::to_string(s.j) +
                               " is not in the neighbour list of the saved particles");
  }
  builds_ = builds;
}

// The phases of a build, in order. Each reads what the one before left in the scratch.
void NeighborList::build(const Particles& p) {
  if (!(skin_ >= 0)) throw std::invalid_argument("neighbor list skin must be >= 0");
  // Copies of a list share scratch through the shared_ptr; never let two lists write one.
  if (!scratch_ || scratch_.use_count() != 1) scratch_ = std::make_shared<Scratch>();
  Scratch& sc = *scratch_;
  const std::size_t n = p.size();
  if (n >= std::size_t(kNoIndex) || n >= (std::size_t(1) << 31))
    throw std::length_error("too many particles for 32-bit neighbour indices");
  int nthreads = 1;
#ifdef _OPENMP
  if (n >= kParallelThreshold) nthreads = threads_;
#endif
  const int nlev = sort_into_levels(p, sc);
  bin_into_cells(p, sc);
  find_candidates(sc, n, nlev, nthreads);
  const std::size_t npairs = assemble_pairs(sc, n, nthreads);
  carry_history(p, sc, nthreads);
  pi.swap(sc.pi);
  pj.swap(sc.pj);
  shear.swap(sc.shear);
  touching.swap(sc.touching);
  build_incidence(sc, n, npairs);
  sort_for_locality(p, sc, nthreads);
  pos_at_build_.assign(p.pos.begin(), p.pos.end());
  radius_at_build_.assign(p.radius.begin(), p.radius.end());
  id_at_build_.assign(p.id.begin(), p.id.end());
  skin_at_build_ = skin_;
  built_pairs_ = npairs;
  built_particles_ = n;
  fresh_.clear();
  fill_to(fresh_flag_, n, std::uint8_t(0));
  local_inc_.clear();
  local_keys_.clear();
  levels_ = nlev;
  ++builds_;
  ++version_;
}


// Levels by radius (factor 2 each, from the smallest), each with its
// particles' bounding box and largest radius. Returns the number of levels.
int NeighborList::sort_into_levels(const Particles& p, Scratch& sc) const {
  const std::size_t n = p.size();
  double rmin = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i) {
    const double r = p.radius[i];
    if (!(r > 0) || !std::isfinite(r)) throw std::runtime_error("neighbor build: non-positive or non-finite radius");
    rmin = std::min(rmin, r);
  }
  sc.level_of.resize(n);
  constexpr int kMaxRawLevels = 64;
  int raw_count[kMaxRawLevels] = {};
  for (std::size_t i = 0; i < n; ++i) {
    // ilogb is the exact binary exponent: level l holds radii in [rmin 2^l, rmin 2^(l+1)).
    const int l = std::clamp(std::ilogb(p.radius[i] / rmin), 0, kMaxRawLevels - 1);
    sc.level_of[i] = static_cast<std::uint8_t>(l);
    ++raw_count[l];
  }
  std::uint8_t compact[kMaxRawLevels];
  int nlev = 0;
  for (int l = 0; l < kMaxRawLevels; ++l) compact[l] = raw_count[l] ? static_cast<std::uint8_t>(nlev++) : 0xff;
  sc.levels.resize(nlev);
  for (auto& L : sc.levels) {
    L.rmax = 0;
    L.count = 0;
    for (int d = 0; d < 3; ++d) {
      L.lo[d] = std::numeric_limits<double>::infinity();
      L.hi[d] = -std::numeric_limits<double>::infinity();
    }
  }
  double* glo = sc.glo;
  for (int d = 0; d < 3; ++d) glo[d] = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t l = compact[sc.level_of[i]];
    sc.level_of[i] = l;
    Level& L = sc.levels[l];
    ++L.count;
    L.rmax = std::max(L.rmax, p.radius[i]);
    for (int d = 0; d < 3; ++d) {
      const double x = p.pos[i][d];
      if (!std::isfinite(x)) throw std::runtime_error("neighbor build: non-finite particle position");
      L.lo[d] = std::min(L.lo[d], x);
      L.hi[d] = std::max(L.hi[d], x);
      glo[d] = std::min(glo[d], x);
    }
  }

  return nlev;
}

// A dense grid per level (cell 2 r_max + skin), and a counting sort of the
// particles into level-grouped cells.
void NeighborList::bin_into_cells(const Particles& p, Scratch& sc) const {
  const std::size_t n = p.size();
  std::size_t slot = 0;
  for (auto& L : sc.levels) {
    L.h = (2.0 * L.rmax + skin_) * kCellPad;
    const double cap = std::min(kMaxCellsPerLevel, std::max(kMinCellCap, kCellsPerParticleCap * double(L.count)));
    for (;;) {
      double cells = 1;
      for (int d = 0; d < 3; ++d) cells *= std::floor((L.hi[d] - L.lo[d]) / L.h) + 1.0;
      if (cells <= cap) break;
      L.h *= std::cbrt(cells / cap) * 1.01;
    }
    L.inv_h = 1.0 / L.h;
    for (int d = 0; d < 3; ++d) L.n[d] = static_cast<int>(std::floor((L.hi[d] - L.lo[d]) * L.inv_h)) + 1;
    const std::size_t cells = std::size_t(L.n[0]) * L.n[1] * L.n[2];
    fill_to(L.cell_start, cells + 1, Index(0));
    L.begin = slot;
    slot += L.count;
    L.end = slot;
  }
  sc.cell_of.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    Level& L = sc.levels[sc.level_of[i]];
    const Vec3& x = p.pos[i];
    const int cx = clamp_int((x[0] - L.lo[0]) * L.inv_h, 0, L.n[0] - 1);
    const int cy = clamp_int((x[1] - L.lo[1]) * L.inv_h, 0, L.n[1] - 1);
    const int cz = clamp_int((x[2] - L.lo[2]) * L.inv_h, 0, L.n[2] - 1);
    const Index c = static_cast<Index>((std::size_t(cz) * L.n[1] + cy) * L.n[0] + cx);
    sc.cell_of[i] = c;
    ++L.cell_start[c];
  }
  for (auto& L : sc.levels) {
    // Inclusive prefix over cells, offset to the level's first slot: each
    // cell's end; the last entry is the level's end.
    Index run = static_cast<Index>(L.begin);
    const std::size_t cells = L.cell_start.size() - 1;
    for (std::size_t c = 0; c < cells; ++c) {
      run += L.cell_start[c];
      L.cell_start[c] = run;
    }
    L.cell_start[cells] = run;
  }
  sc.sorted.resize(n);
  sc.sorted_idx.resize(n);
  // Scatter from the last particle down, each cell filled from its end: the
  // cell's entry ends at its first slot, and a cell holds its particles in
  // ascending index. No cursor copy of the grids (4 bytes a cell: 3 MB for
  // the fine level of `crushed`, 42 859 spheres of size ratio 13).
  for (std::size_t i = n; i-- > 0;) {
    const Index s = --sc.levels[sc.level_of[i]].cell_start[sc.cell_of[i]];
    sc.sorted[s] = Sphere{p.pos[i][0], p.pos[i][1], p.pos[i][2], p.radius[i]};
    sc.sorted_idx[s] = static_cast<Index>(i);
  }

}

// Every pair within the cutoff once: the own level's half stencil and every
// coarser level, one list of (owner << 32 | other) per thread.
void NeighborList::find_candidates(Scratch& sc, std::size_t n, int nlev, int nthreads) const {
  if (sc.thread_pairs.size() < std::size_t(nthreads)) sc.thread_pairs.resize(nthreads);
  const Sphere* S = sc.sorted.data();
  const Index* SI = sc.sorted_idx.data();
  const double skin = skin_;
  const Level* LV = sc.levels.data();
#pragma omp parallel num_threads(nthreads) if (nthreads > 1)
  {
    int tid = 0;
#ifdef _OPENMP
    tid = omp_get_thread_num();
#endif
    std::vector<std::uint64_t>& out = sc.thread_pairs[tid];
    out.clear();
#pragma omp for schedule(dynamic, 512)
    for (std::size_t s = 0; s < n; ++s) {
      int a = 0;
      while (s >= LV[a].end) ++a;
      const Index qi = SI[s];
      // Owner is the lower particle index so the force loop streams pi ascending.
      auto emit = [&](Index j) {
        const Index lo = std::min(qi, j), hi = std::max(qi, j);
        out.push_back((std::uint64_t(lo) << 32) | hi);
      };
      search_own_level(LV[a], S, SI, s, skin, emit);
      for (int b = a + 1; b < nlev; ++b) search_coarser_level(LV[b], S, SI, S[s], skin, emit);
    }
  }
  for (int t = nthreads; t < int(sc.thread_pairs.size()); ++t) sc.thread_pairs[t].clear();

}

// The pairs grouped by owner (counting sort), each owner's short run sorted
// by its other particle, with a zero history. Returns the pair count.
std::size_t NeighborList::assemble_pairs(Scratch& sc, std::size_t n, int nthreads) const {
  const Index N = static_cast<Index>(n);
  std::size_t npairs = 0;
  for (const auto& v : sc.thread_pairs) npairs += v.size();
  if (npairs >= (std::size_t(1) << 31)) throw std::length_error("too many neighbour pairs for 32-bit incidence");
  fill_to(sc.owner_off, n + 1, Index(0));
  for (const auto& v : sc.thread_pairs)
    for (std::uint64_t k : v) ++sc.owner_off[(k >> 32) + 1];
  for (std::size_t i = 0; i < n; ++i) sc.owner_off[i + 1] += sc.owner_off[i];
  sc.pi.resize(npairs);
  sc.pj.resize(npairs);
  sc.cursor.assign(sc.owner_off.begin(), sc.owner_off.end() - 1);
  for (const auto& v : sc.thread_pairs) {
    for (std::uint64_t k : v) {
      const Index a = static_cast<Index>(k >> 32);
      sc.pj[sc.cursor[a]++] = static_cast<Index>(k & 0xffffffffu);
    }
  }
  // Each owner's run on its own: threads cannot change the result. The
  // history starts at zero here, run by run, rather than in another pass.
  grow_capacity(sc.shear, npairs);
  grow_capacity(sc.touching, npairs);
  sc.shear.resize(npairs);
  sc.touching.resize(npairs);
  {
    Index* spi = sc.pi.data();
    Index* spj = sc.pj.data();
    Vec3* ssh = sc.shear.data();
    std::uint8_t* sto = sc.touching.data();
    const Index* off = sc.owner_off.data();
#pragma omp parallel for schedule(static) num_threads(nthreads) if (nthreads > 1)
    for (Index i = 0; i < N; ++i) {
      const Index b = off[i], e = off[i + 1];
      std::fill(spi + b, spi + e, i);
      sort_run(spj + b, e - b);
      std::fill(ssh + b, ssh + e, Vec3::Zero());
      std::fill(sto + b, sto + e, std::uint8_t(0));
    }
  }

  return npairs;
}

// The old pairs with state (a spring or a contact) into their new slots,
// matched by particle ids.
void NeighborList::carry_history(const Particles& p, Scratch& sc, int nthreads) const {
  const std::size_t n = p.size();
  const Index N = static_cast<Index>(n);
  const std::size_t nold_pairs = std::min({pi.size(), pj.size(), shear.size(), touching.size()});
  const std::size_t nold = id_at_build_.size();
  if (nold_pairs > 0 && nold > 0) {
    sc.old_to_new.resize(nold);
    if (nold == n && std::memcmp(id_at_build_.data(), p.id.data(), n * sizeof(Id)) == 0) {
      for (Index k = 0; k < N; ++k) sc.old_to_new[k] = k;
    } else {
      Id idmin = kNoId, idmax = 0;
      for (Id v : p.id) {
        idmin = std::min(idmin, v);
        idmax = std::max(idmax, v);
      }
      // Ids are handed out sequentially, so a dense table is usually small; a
      // scattered id range falls back to the container's map (once per particle).
      const bool dense = n > 0 && idmax - idmin < 4 * std::uint64_t(n) + 1024;
      if (dense) {
        fill_to(sc.id_table, std::size_t(idmax - idmin) + 1, kNoIndex);
        for (Index k = 0; k < N; ++k) sc.id_table[p.id[k] - idmin] = k;
        for (std::size_t k = 0; k < nold; ++k) {
          const Id v = id_at_build_[k];
          sc.old_to_new[k] = (n > 0 && v >= idmin && v <= idmax) ? sc.id_table[v - idmin] : kNoIndex;
        }
      } else {
        for (std::size_t k = 0; k < nold; ++k) sc.old_to_new[k] = p.index_of(id_at_build_[k]);
      }
    }
    // Distinct old pairs land in distinct new slots: any split over threads gives the same arrays.
#pragma omp parallel for schedule(static) num_threads(nthreads) if (nthreads > 1)
    for (std::size_t k = 0; k < nold_pairs; ++k) {
      if (!touching[k] && shear[k].isZero(0.0)) continue;
      if (pi[k] >= nold || pj[k] >= nold) continue;
      const Index a = sc.old_to_new[pi[k]], b = sc.old_to_new[pj[k]];
      if (a == kNoIndex || b == kNoIndex || a == b) continue;
      const Index lo = std::min(a, b), hi = std::max(a, b);
      const Index* first = sc.pj.data() + sc.owner_off[lo];
      const Index* last = sc.pj.data() + sc.owner_off[lo + 1];
      const Index* it = std::lower_bound(first, last, hi);
      if (it == last || *it != hi) continue;
      const std::size_t slot_new = static_cast<std::size_t>(it - sc.pj.data());
      // Shear is oriented from pi to pj; a swapped owner sees it reversed.
      sc.shear[slot_new] = (a < b) ? shear[k] : Vec3(-shear[k]);
      sc.touching[slot_new] = touching[k];
    }
  }
}

// The pairs incident to each particle, in ascending pair index.
void NeighborList::build_incidence(Scratch& sc, std::size_t n, std::size_t npairs) {
  fill_to(inc_offset, n + 1, std::uint32_t(0));
  for (std::size_t k = 0; k < npairs; ++k) {
    ++inc_offset[pi[k] + 1];
    ++inc_offset[pj[k] + 1];
  }
  for (std::size_t i = 0; i < n; ++i) inc_offset[i + 1] += inc_offset[i];
  inc.resize(2 * npairs);
  sc.cursor.assign(inc_offset.begin(), inc_offset.end() - 1);
  for (std::size_t k = 0; k < npairs; ++k) {
    const std::uint32_t e = static_cast<std::uint32_t>(k) << 1;
    inc[sc.cursor[pi[k]]++] = e;
    inc[sc.cursor[pj[k]]++] = e | 1u;
  }

}

// A suggested order of the particles: Morton order of the finest level's cells.
void NeighborList::sort_for_locality(const Particles& p, Scratch& sc, int nthreads) {
  const std::size_t n = p.size();
  const Index N = static_cast<Index>(n);
  order_.resize(n);
  if (n > 0) {
    const double* glo = sc.glo;
    const double inv_h = sc.levels[0].inv_h;
    std::uint64_t cmax = 0;
    auto coord = [&](std::size_t i, int d) {
      return static_cast<std::uint64_t>(std::min((p.pos[i][d] - glo[d]) * inv_h, 4.0e18));
    };
#pragma omp parallel for schedule(static) num_threads(nthreads) if (nthreads > 1) reduction(max : cmax)
    for (std::size_t i = 0; i < n; ++i)
      for (int d = 0; d < 3; ++d) cmax = std::max(cmax, coord(i, d));
    sc.keys.resize(n);
    // Coarsen the coordinates if the box exceeds 21 bits per axis.
    const int bits = std::max(1, int(std::bit_width(cmax)));
    const int shift = std::max(0, bits - 21);
#pragma omp parallel for schedule(static) num_threads(nthreads) if (nthreads > 1)
    for (std::size_t i = 0; i < n; ++i) {
      std::uint64_t k = 0;
      for (int d = 0; d < 3; ++d) {
        k |= spread3(coord(i, d) >> shift) << d;
      }
      sc.keys[i] = k;
    }
    for (Index k = 0; k < N; ++k) order_[k] = k;
    // LSD radix sort on the significant key bits; stable, so ties keep index order.
    const int key_bits = 3 * std::min(bits, 21);
    constexpr int kDigit = 11;
    sc.keys_tmp.resize(n);
    sc.ord_tmp.resize(n);
    std::vector<Index>& cnt = sc.cursor;
    for (int sh = 0; sh < key_bits; sh += kDigit) {
      cnt.assign((1u << kDigit) + 1, 0);
      for (std::size_t i = 0; i < n; ++i) ++cnt[((sc.keys[i] >> sh) & ((1u << kDigit) - 1)) + 1];
      for (std::size_t d = 1; d < cnt.size(); ++d) cnt[d] += cnt[d - 1];
      for (std::size_t i = 0; i < n; ++i) {
        const Index dst = cnt[(sc.keys[i] >> sh) & ((1u << kDigit) - 1)]++;
        sc.keys_tmp[dst] = sc.keys[i];
        sc.ord_tmp[dst] = order_[i];
      }
      sc.keys.swap(sc.keys_tmp);
      order_.swap(sc.ord_tmp);
    }
  }

}

bool NeighborList::needs_rebuild(const Particles& p) const {
  if (builds_ == 0 || !(skin_ > 0) || skin_ != skin_at_build_) return true;
  const std::size_t n = p.size();
  if (n != id_at_build_.size()) return true;
  if (n == 0) return false;
  if (std::memcmp(p.id.data(), id_at_build_.data(), n * sizeof(Id)) != 0) return true;
  // A pair is safe while the skin covers both members' displacement plus radius
  // growth, i.e. while each particle's share stays within skin/2.
  const double half = 0.5 * skin_, half2 = half * half;
  auto moved = [&](std::size_t i) {
    const double d2 = (p.pos[i] - pos_at_build_[i]).squaredNorm();
    const double growth = p.radius[i] - radius_at_build_[i];
    // Negated so that NaN positions also rebuild (and fail loudly there).
    return growth > 0 ? !(std::sqrt(d2) + growth <= half) : !(d2 <= half2);
  };
  if (threads_ > 1 && n > 20000) {
    // On the integrator's static halves: each thread reads the positions it
    // has just written. Read by the main thread alone, every line of the
    // other half had to be taken back by its core on the next drift (which
    // took the second thread 4x the first one's time: 0.240 s against 0.062 s
    // over 1000 steps of cylinder30k).
    bool any = false;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(|| : any)
    for (std::size_t i = 0; i < n; ++i) any = any || moved(i);
    return any;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (moved(i)) return true;
  return false;
}

void NeighborList::candidates(const Vec3& x, double r, std::vector<Index>& out) const {
  if (builds_ == 0) throw std::logic_error("neighbor candidates before the first build");
  const Scratch& sc = *scratch_;
  const Sphere q{x[0], x[1], x[2], r};
  // Every level is searched as a coarser one: the query may be finer than all of them.
  auto emit = [&](Index j) {
    if (!fresh_flag_[j]) out.push_back(j);
  };
  for (const Level& L : sc.levels) search_coarser_level(L, sc.sorted.data(), sc.sorted_idx.data(), q, skin_, emit);
  for (const Index f : fresh_) {
    const double cut = r + radius_at_build_[f] + skin_;
    if ((x - pos_at_build_[f]).squaredNorm() < cut * cut) out.push_back(f);
  }
}

bool NeighborList::has_pair(Index a, Index b) const {
  const Index lo = std::min(a, b), hi = std::max(a, b);
  if (local_keys_.count((std::uint64_t(lo) << 32) | hi)) return true;
  // A built pair is in both members' incidence lists: scan the one that has a list.
  const Index s = a < built_particles_ ? a : b, o = s == a ? b : a;
  if (s >= built_particles_) return false;
  for (std::uint32_t q = inc_offset[s]; q < inc_offset[s + 1]; ++q) {
    const std::uint32_t k = inc[q] >> 1;
    if (((inc[q] & 1u) ? pi[k] : pj[k]) == o) return true;
  }
  return false;
}

void NeighborList::insert_local(const Particles& p, std::span<const Index> which, std::span<const double> reach) {
  if (builds_ == 0) throw std::logic_error("local neighbour update before the first build");
  if (reach.size() != which.size()) throw std::invalid_argument("insert_local: one reach per particle");
  for (std::size_t k = 0; k < which.size(); ++k) {
    const Index d = which[k];
    if (d == id_at_build_.size()) {
      pos_at_build_.push_back(p.pos[d]);
      radius_at_build_.push_back(reach[k]);
      id_at_build_.push_back(p.id[d]);
      fresh_flag_.push_back(0);
      inc_offset.push_back(inc_offset.back());  // no built pairs
    } else if (d > id_at_build_.size()) {
      throw std::invalid_argument("insert_local: appended particles must come in index order");
    } else {
      pos_at_build_[d] = p.pos[d];
      radius_at_build_[d] = reach[k];
      id_at_build_[d] = p.id[d];
    }
    if (!fresh_flag_[d]) {
      fresh_flag_[d] = 1;
      fresh_.push_back(d);
    }
  }
  std::vector<Index> cand;
  for (std::size_t k = 0; k < which.size(); ++k) {
    const Index d = which[k];
    cand.clear();
    candidates(p.pos[d], reach[k], cand);
    for (const Index j : cand) {
      if (j == d || has_pair(d, j)) continue;
      const auto e = static_cast<std::uint32_t>(pi.size());
      pi.push_back(d);
      pj.push_back(j);
      shear.push_back(Vec3::Zero());
      touching.push_back(0);
      local_inc_[d].push_back(e);
      local_inc_[j].push_back(e);
      local_keys_.insert((std::uint64_t(std::min(d, j)) << 32) | std::max(d, j));
    }
  }
}

void NeighborList::pairs_of(Index i, std::vector<std::uint32_t>& out) const {
  if (i < built_particles_)
    for (std::uint32_t q = inc_offset[i]; q < inc_offset[i + 1]; ++q) out.push_back(inc[q] >> 1);
  if (auto it = local_inc_.find(i); it != local_inc_.end()) out.insert(out.end(), it->second.begin(), it->second.end());
}

std::vector<std::pair<Id, Id>> brute_force_pairs(const Particles& p, double skin) {
  std::vector<std::pair<Id, Id>> out;
  const std::size_t n = p.size();
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      const double cut = p.radius[i] + p.radius[j] + skin;
      if ((p.pos[i] - p.pos[j]).squaredNorm() < cut * cut)
        out.emplace_back(std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j]));
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace frmdem
