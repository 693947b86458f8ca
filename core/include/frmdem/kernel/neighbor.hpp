// Neighbour search for wide size distributions: a hierarchical grid (one
// level per size class, cell = twice the largest radius of the level plus the
// skin), searched from each particle's level to the coarser ones, so the work
// stays O(N) for size ratios of 12 and more. A Verlet skin decides when to
// rebuild; tangential history is carried across rebuilds by particle ids.
#pragma once
#include <frmdem/kernel/particles.hpp>
#include <frmdem/kernel/types.hpp>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <span>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

namespace frmdem {

class NeighborList {
 public:
  NeighborList() = default;
  explicit NeighborList(double skin) : skin_(skin) {}

  void set_skin(double skin) { skin_ = skin; }
  double skin() const { return skin_; }
  // Threads of the candidate search in build() (from 4096 particles on; the
  // list is the same with any count). The owner's count, not OpenMP's
  // default: a one-thread run next to others must not wake a second thread.
  // The skin tests go threaded from `min_particles` on (the integrator's
  // threshold: each thread reads the positions it has just written).
  void set_threads(int n, std::size_t min_particles = 20000) {
    threads_ = std::max(1, n);
    skin_test_min_ = min_particles;
  }
  int threads() const { return threads_; }

  // Every pair with |x_i - x_j| < r_i + r_j + skin, each pair once.
  // Pairs that were in the previous list keep their `shear` (matched by ids,
  // not indices, so adds, removes and re-sorts in between are fine).
  void build(const Particles& p);
  // True if a particle moved more than skin/2 since the last build, the
  // particle count changed, or a radius grew past what the skin covers.
  bool needs_rebuild(const Particles& p) const;
  // The list is not of these particles any more (count or ids changed since
  // the build and its local updates) or the skin changed: only a build helps.
  bool stale(const Particles& p) const;
  // The particles whose motion plus radius growth since their reference
  // passed skin/2 (beyond_skin), ascending, into `out`; returns their count.
  // Threaded as needs_rebuild, on the integrator's halves.
  std::size_t past_skin(const Particles& p, std::vector<Index>& out) const;
  // Re-references the particles `which` (ascending, from past_skin) at their
  // present position and radius and appends their missing pairs, as
  // insert_local does: the list stays complete without a build when a few
  // fast particles, not the bulk, have moved.
  void refresh(const Particles& p, std::span<const Index> which);

  std::size_t size() const { return pi.size(); }

  // Restart: a build of p with no history carried from this list, then the
  // springs of the touching pairs put back by ids (touching = 1). The build
  // count is set to `builds`. Throws std::runtime_error for a pair the new
  // list lacks (the pairs do not belong to these particles).
  struct SavedPair {
    Id i, j;  // i owned the pair (its shear is oriented from i to j)
    Vec3 shear;
  };
  void restore(const Particles& p, std::span<const SavedPair> pairs, std::uint64_t builds);

  // --- local updates between builds (breakage) ------------------------------
  // The particles at `which` were put into an existing slot (Particles::replace)
  // or appended, in index order, since the last build. Records their reference
  // state (position now, radius `reach`, which must cover any growth to come)
  // and appends every pair with a particle whose reference sphere lies within
  // reach + r_ref + skin. Costs O(their neighbours), not O(N): the grid of the
  // last build is reused. Appended pairs are not in the incidence lists; they
  // follow the built ones (index >= built_pairs()).
  void insert_local(const Particles& p, std::span<const Index> which, std::span<const double> reach);
  // Particles whose reference sphere (as the skin test sees it) lies within
  // r + r_ref + skin of x.
  void candidates(const Vec3& x, double r, std::vector<Index>& out) const;
  // The skin no longer covers particle i's motion and growth since its
  // reference (the test needs_rebuild applies to every particle).
  bool beyond_skin(const Particles& p, Index i) const {
    const double growth = std::max(0.0, p.radius[i] - radius_at_build_[i]);
    return !((p.pos[i] - pos_at_build_[i]).norm() + growth <= 0.5 * skin_);
  }
  // Particle i's reference (position and radius the skin test measures
  // from): pairs absent from the list are at least r + r' + skin apart there.
  const Vec3& reference_position(Index i) const { return pos_at_build_[i]; }
  double reference_radius(Index i) const { return radius_at_build_[i]; }
  // Pair indices incident to particle i, built and local.
  void pairs_of(Index i, std::vector<std::uint32_t>& out) const;
  std::size_t built_pairs() const { return built_pairs_; }
  // So many local pairs, or re-referenced particles (each query scans them),
  // that a full build is the cheaper way on.
  bool local_overflow() const {
    return size() - built_pairs_ > std::max<std::size_t>(4096, built_pairs_ / 4) ||
           fresh_.size() > std::max<std::size_t>(1024, built_particles_ / 32);
  }

  // Pair arrays (structure of arrays).
  std::vector<Index> pi, pj;   // pi is the owner; both valid indices into the particles
  std::vector<Vec3> shear;     // tangential spring displacement (history), m
  std::vector<std::uint8_t> touching;  // 1 if in contact at the last force pass

  // For a deterministic force gather: the pairs incident to each particle, in
  // a fixed order. inc[inc_offset[i] .. inc_offset[i+1]) holds
  // (pair index << 1) | side, side 0 if i == pi[pair], 1 if i == pj[pair].
  std::vector<std::uint32_t> inc_offset, inc;

  // Statistics for logs and benchmarks.
  std::uint64_t builds() const { return builds_; }
  // Changes with every build or restore, and only then (builds() is set back
  // by restore): what is derived from the built pairs is stale when it moves.
  std::uint64_t version() const { return version_; }
  int levels() const { return levels_; }
  // Suggested order of particles for memory locality (cell order of the last
  // build); the owner of the particles may apply it with Particles::permute
  // and must then call build() again.
  const std::vector<Index>& locality_order() const { return order_; }

 private:
  double skin_ = 0;
  int threads_ = 1;
  std::size_t skin_test_min_ = 20000;
  double skin_at_build_ = 0;  // set_skin() after a build forces the next rebuild
  std::vector<Vec3> pos_at_build_;
  std::vector<double> radius_at_build_;
  std::vector<Id> id_at_build_;
  std::vector<Index> order_;
  std::uint64_t builds_ = 0, version_ = 0;
  int levels_ = 0;
  // Local-update state, reset by build().
  std::size_t built_pairs_ = 0, built_particles_ = 0;
  std::vector<Index> fresh_;               // slots replaced or appended since the build
  std::vector<std::uint8_t> fresh_flag_;   // per particle: its grid entry is stale
  std::unordered_map<Index, std::vector<std::uint32_t>> local_inc_;  // local pairs per particle
  std::unordered_set<std::uint64_t> local_keys_;                      // (lo << 32) | hi of local pairs
  bool has_pair(Index a, Index b) const;
  // Scratch of past_skin (per thread), refresh and insert_local: they run
  // step after step, so nothing is allocated there.
  mutable std::vector<std::vector<Index>> past_part_;
  std::vector<double> refresh_reach_;
  std::vector<Index> cand_;
  // Scratch kept between builds to avoid reallocation.
  struct Scratch;
  std::shared_ptr<Scratch> scratch_;
  // The phases of build(), in order.
  int sort_into_levels(const Particles& p, Scratch& sc) const;
  void bin_into_cells(const Particles& p, Scratch& sc) const;
  void find_candidates(Scratch& sc, std::size_t n, int nlev, int nthreads) const;
  std::size_t assemble_pairs(Scratch& sc, std::size_t n, int nthreads) const;
  void carry_history(const Particles& p, Scratch& sc, int nthreads) const;
  void build_incidence(Scratch& sc, std::size_t n, std::size_t npairs);
  void sort_for_locality(const Particles& p, Scratch& sc, int nthreads);
};

// All pairs with |x_i - x_j| < r_i + r_j + skin by brute force (tests).
std::vector<std::pair<Id, Id>> brute_force_pairs(const Particles& p, double skin);

}  // namespace frmdem
