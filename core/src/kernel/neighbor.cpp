// Hierarchical-grid neighbour search with a Verlet skin (see neighbor.hpp).
//
// Particles are binned into levels by radius (factor 2 per level, starting at
// the smallest radius). Each level has a dense grid over its own particles'
// bounding box with cell size 2*r_max(level) + skin, filled by a counting
// sort. A particle searches a half stencil of its own level and, in every
// coarser level, the cells (at most 27) overlapping its cutoff box, so a pair
// is found exactly once (from its finer member) and the work per particle
// stays bounded however wide the size distribution is.
#include "kernel/neighbor_grid.hpp"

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

using namespace detail::grid;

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


}  // namespace frmdem
