// The force pass: gravity, the particle pairs through the contact law (one
// thread or several, the same bits), the walls, breakage and local damping.
#include <frmdem/kernel/simulation.hpp>

#include "kernel/lap.hpp"
#include "kernel/contact/pair_eval.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <omp.h>
#include <stdexcept>


namespace frmdem {

void Simulation::compute_forces(detail::Lap& lap, bool reset) {
  const std::size_t n = particles.size();
  if (reset) {
    const Vec3 g = settings_.gravity;
    Vec3* f = particles.force.data();
    Vec3* t = particles.torque.data();
    const double* m = particles.mass.data();
    for (std::size_t i = 0; i < n; ++i) {
      f[i] = m[i] * g;
      t[i].setZero();
    }
    lap(phase_.integrate);
  }
  const bool rolling = settings_.material.rolling_friction > 0;
  const bool parallel = settings_.threads > 1 && neighbors.size() >= settings_.parallel_min_pairs;
  // Far below the criterion's force floor (the last step's largest force under
  // half of it) nothing can break: the pass keeps only its largest force.
  armed_ = breakage_active_ && (breakage_.always_armed || !floor_valid_ || !(force_floor_ > 0) ||
                                max_fn_last_ >= 0.5 * force_floor_);
  // A criterion of the largest normal force gets it from the pair pass itself
  // (one pass over the pairs less per step); walls are added in check_breakage.
  max_fn_in_pairs_ = armed_ && (breakage_.criterion->needs() & kNeedMaxNormalForce);
  if (max_fn_in_pairs_) max_fn_.assign(n, 0.0);
  // Without fragments find_engulfed does not look; if this pass makes the
  // first ones, it scans all pairs anyway (broke_this_pass_). Before the
  // strengths are drawn fragments_present_ is not known yet.
  count_deep_ = breakage_active_ && breakage_.remove_engulfed && (fragments_present_ || !strengths_drawn_);
  // One thread: breakage bookkeeping if armed or fragments are present; the
  // largest force only if breakage is on; else the plain pass.
  const PairBook book = parallel ? PairBook::kFull
                        : armed_ || count_deep_ ? PairBook::kFull
                        : breakage_active_ ? PairBook::kMaxOnly
                                           : PairBook::kNone;
  auto pass = [&]<bool kRolling>() {
    if (parallel) return pair_forces<kRolling, true, PairBook::kFull>();
    switch (book) {
      case PairBook::kFull: return pair_forces<kRolling, false, PairBook::kFull>();
      case PairBook::kMaxOnly: return pair_forces<kRolling, false, PairBook::kMaxOnly>();
      case PairBook::kNone: return pair_forces<kRolling, false, PairBook::kNone>();
    }
  };
  rolling ? pass.template operator()<true>() : pass.template operator()<false>();
  lap(phase_.pairs);
  wall_forces();
  lap(phase_.walls);
  // Before damping: the daughters' and neighbours' forces are corrected
  // locally and then damped like all others.
  events_.clear();
  events_.insert(events_.end(), removals_.begin(), removals_.end());
  removals_.clear();
  if (breakage_active_) {
    broke_this_pass_ = false;
    check_breakage(lap);
    find_engulfed();
    lap(phase_.engulfment);
  }
  if (settings_.material.local_damping > 0) {
    local_damping();
    lap(phase_.integrate);
  }
}

// Each pair is evaluated once. With one thread its force goes straight onto
// both particles in pair order. With several, each thread takes one range of
// owners (pairs are sorted by owner, so a contiguous range of pairs) and adds
// straight onto the particles that only its own pairs touch; the few others
// ("gathered": a pair of an earlier range reaches them) get their pairs'
// results from per-pair buffers afterwards, summed in ascending pair order.
// Every particle thus sums its pairs in the one-thread order: the answer is
// bit-identical whatever the thread count.
// kBook, with breakage on: kMaxOnly finds the pass's largest normal force
// (for the criterion's floor); kFull also gathers each particle's largest if
// the criterion asks, and counts the pairs deep enough for an engulfed
// fragment (centre inside the other grain), so that find_engulfed need not
// scan the pairs when there is none. The threaded path is always kFull.
// house: long function. The per-pair loop and its threaded split are one
// template so that each of its variants compiles to one tight loop with no
// call or branch per pair on what the variant does not need.
template <bool kRolling, bool kParallel, Simulation::PairBook kBook>
void Simulation::pair_forces() {
  const std::size_t np = neighbors.size();
  pair_fn_.resize(np);
  pair_ft_.resize(np);
  // Breakage takes a parent's contacts back off its neighbours: it needs every
  // pair's force and torques. The threaded path also keeps them for the pairs
  // of a gathered particle.
  const bool torques = armed_;
  const bool store = torques || record_pair_forces_;
  if (store || kParallel) pair_f_.resize(np);
  if (torques || kParallel) {
    pair_ti_.resize(np);
    pair_tj_.resize(np);
  }
  pair_forces_valid_ = store;
  pair_torques_valid_ = torques;
  // Breakage keeps them for its local passes (and the threaded gather reads
  // them for the criterion's largest force, which needs breakage on).
  const bool mags = record_pair_magnitudes_ || breakage_active_ || store;
  pair_magnitudes_valid_ = mags;
  const Index* pi = neighbors.pi.data();
  const Index* pj = neighbors.pj.data();
  Vec3* shear = neighbors.shear.data();
  std::uint8_t* touching = neighbors.touching.data();
  const detail::PairState st{particles.pos.data(), particles.vel.data(), particles.omega.data(),
                             particles.radius.data(), particles.inv_mass.data()};
  Vec3* f = particles.force.data();
  Vec3* t = particles.torque.data();
  double* fnv = pair_fn_.data();
  double* ftv = pair_ft_.data();
  Vec3* pf = pair_f_.data();
  Vec3* pti = pair_ti_.data();
  Vec3* ptj = pair_tj_.data();
  const ContactConstants c = law_;
  const double dt = dt_;
  double* mf = max_fn_in_pairs_ ? max_fn_.data() : nullptr;
  const bool count_deep = count_deep_;

  // The law over pairs [k0, k1): `take(k, i, j, res, dist, ft)` for each
  // touching pair in order; the others are marked apart. Without rolling
  // resistance, on a CPU with AVX2, it runs vectorized over blocks of pairs
  // (bit-identical results), each block's touching pairs then taken in order.
  auto law = [&](std::size_t k0, std::size_t k1, auto&& take) {
    if (!kRolling && detail::pair_block_vectorized()) {
      constexpr std::size_t kB = detail::PairBlock::kSize, kAhead = 8;
      detail::PairBlock blk;
      for (std::size_t b0 = k0; b0 < k1; b0 += kB) {
        const std::size_t m = std::min(kB, k1 - b0);
        detail::pair_block(c, st, pi + b0, pj + b0, shear + b0, m, dt, blk, k1 - b0);
        // All marked apart first, then the touching ones taken in order: no
        // branch on which pairs touch (a fifth of them do not, at random).
        std::fill_n(touching + b0, m, std::uint8_t(0));
        if (mags) {
          std::fill_n(fnv + b0, m, 0.0);
          std::fill_n(ftv + b0, m, 0.0);
        }
        for (std::size_t q = 0; q < blk.m; ++q) {
          // The force and torque of j, not i's neighbour in memory, miss the cache
          // most: fetched a few pairs ahead.
          if (q + kAhead < blk.m) {
            __builtin_prefetch(f + blk.qk[q + kAhead], 1, 3);
            __builtin_prefetch(t + blk.qk[q + kAhead], 1, 3);
          }
          const std::size_t k = b0 + std::size_t(blk.idx[q]);
          ContactResult res;
          res.force = Vec3(blk.fx[q], blk.fy[q], blk.fz[q]);
          res.torque_i = Vec3(blk.tix[q], blk.tiy[q], blk.tiz[q]);
          res.torque_j = Vec3(blk.tjx[q], blk.tjy[q], blk.tjz[q]);
          res.fn = blk.fn[q];
          take(k, Index(blk.pk[q]), Index(blk.qk[q]), res, blk.dist[q], blk.ft[q]);
        }
      }
    } else {
      for (std::size_t k = k0; k < k1; ++k) {
        const Index i = pi[k], j = pj[k];
        ContactResult res;
        Vec3 nrm;
        double dist = 0;
        if (!detail::eval_pair<kRolling>(c, st, i, j, shear[k], dt, res, nrm, &dist)) {
          touching[k] = 0;
          if (mags) fnv[k] = ftv[k] = 0;
          continue;  // the gather skips pairs that do not touch: their buffers stay stale
        }
        take(k, i, j, res, dist, (res.force + res.fn * nrm).norm());
      }
    }
  };

  if constexpr (!kParallel) {
    std::size_t deep = 0;
    double fn_max = 0;
    // Pointers and flags by value: by reference, each store through f or t made
    // the compiler load them again from the closure.
    law(0, np, [=, &deep, &fn_max](std::size_t k, Index i, Index j, const ContactResult& res, double dist, double ft) {
      touching[k] = 1;
      if constexpr (kBook == PairBook::kFull)
        if (count_deep) deep += dist < std::max(st.r[i], st.r[j]);
      if constexpr (kBook != PairBook::kNone) fn_max = std::max(fn_max, res.fn);
      if (mags) {
        fnv[k] = res.fn;
        ftv[k] = ft;
      }
      if (store) pf[k] = res.force;
      if (torques) {
        pti[k] = res.torque_i;
        ptj[k] = res.torque_j;
      }
      f[i] += res.force;
      f[j] -= res.force;
      t[i] += res.torque_i;
      t[j] += res.torque_j;
      if (kBook == PairBook::kFull && mf) {
        mf[i] = std::max(mf[i], res.fn);
        mf[j] = std::max(mf[j], res.fn);
      }
    });
    deep_pairs_ = deep;
    max_fn_pass_ = fn_max;
  } else {
    const int nr = settings_.threads;
    prepare_split(nr);
    const std::uint8_t* gathered = split_.gathered.data();
    const std::size_t* lo = split_.lo.data();
    // Reused from step to step: no allocation in the pass.
    std::vector<std::size_t>& deep = split_.deep;
    std::vector<double>& fn_max = split_.fn_max;
    // One slot per range, then one per thread for the pairs added since the build.
    deep.assign(2 * nr, 0);
    fn_max.assign(2 * nr, 0.0);
    const std::size_t built = neighbors.built_pairs();
#pragma omp parallel num_threads(nr)
    {
      const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
      // OpenMP may give fewer threads than asked: a thread then takes several ranges.
      for (int r = tid; r < nr; r += nt) {
        std::size_t dr = 0;
        double fr = 0;
        law(lo[r], lo[r + 1], [&](std::size_t k, Index i, Index j, const ContactResult& res, double dist, double ft) {
          touching[k] = 1;
          if (count_deep) dr += dist < std::max(st.r[i], st.r[j]);
          fr = std::max(fr, res.fn);
          if (mags) {
            fnv[k] = res.fn;
            ftv[k] = ft;
          }
          const bool gi = gathered[i], gj = gathered[j];
          if (store || gi || gj) pf[k] = res.force;
          if (torques || gi || gj) {
            pti[k] = res.torque_i;
            ptj[k] = res.torque_j;
          }
          if (!gi) {
            f[i] += res.force;
            t[i] += res.torque_i;
            if (mf) mf[i] = std::max(mf[i], res.fn);
          }
          if (!gj) {
            f[j] -= res.force;
            t[j] += res.torque_j;
            if (mf) mf[j] = std::max(mf[j], res.fn);
          }
        });
        deep[r] = dr;
        fn_max[r] = fr;
      }
      // Pairs added since the build (breakage, refreshed particles) are in no
      // incidence list: each thread evaluates its share into the buffers, and
      // they are added last, in order (below).
      const std::size_t nl = np - built;
      std::size_t dl = 0;
      double fl = 0;
      law(built + nl * tid / nt, built + nl * (tid + 1) / nt,
          [&](std::size_t k, Index i, Index j, const ContactResult& res, double dist, double ft) {
            touching[k] = 1;
            if (count_deep) dl += dist < std::max(st.r[i], st.r[j]);
            fl = std::max(fl, res.fn);
            if (mags) {
              fnv[k] = res.fn;
              ftv[k] = ft;
            }
            pf[k] = res.force;
            pti[k] = res.torque_i;
            ptj[k] = res.torque_j;
          });
      deep[nr + tid] = dl;
      fn_max[nr + tid] = fl;
    }
    const std::uint32_t* off = neighbors.inc_offset.data();
    const std::uint32_t* inc = neighbors.inc.data();
    const Index* gl = split_.gather.data();
    const std::size_t ng = split_.gather.size();
#pragma omp parallel for schedule(static) num_threads(nr)
    for (std::size_t q = 0; q < ng; ++q) {
      const Index i = gl[q];
      Vec3 fi = f[i], ti = t[i];
      double fmax = 0;
      for (std::uint32_t e = off[i]; e < off[i + 1]; ++e) {
        const std::uint32_t k = inc[e] >> 1;
        if (!touching[k]) continue;
        fmax = std::max(fmax, fnv[k]);
        if (inc[e] & 1u) {
          fi -= pf[k];
          ti += ptj[k];
        } else {
          fi += pf[k];
          ti += pti[k];
        }
      }
      f[i] = fi;
      t[i] = ti;
      if (mf) mf[i] = fmax;
    }
    // They come after all built pairs, so adding them last, in order, keeps
    // each particle's sum in ascending pair order, as with one thread.
    for (std::size_t k = built; k < np; ++k) {
      if (!touching[k]) continue;
      f[pi[k]] += pf[k];
      t[pi[k]] += pti[k];
      f[pj[k]] -= pf[k];
      t[pj[k]] += ptj[k];
      if (mf) {
        mf[pi[k]] = std::max(mf[pi[k]], fnv[k]);
        mf[pj[k]] = std::max(mf[pj[k]], fnv[k]);
      }
    }
    std::size_t d = 0;
    double fm = 0;
    for (int r = 0; r < 2 * nr; ++r) {
      d += deep[r];
      fm = std::max(fm, fn_max[r]);
    }
    deep_pairs_ = d;
    max_fn_pass_ = fm;
  }
}

// The threaded pass's ranges for this build: `ranges` runs of owners with
// about equal numbers of built pairs, each cut where an owner's pairs end,
// and the particles some pair of an earlier range reaches. Recomputed only
// when the list was built again (or the thread count changed).
void Simulation::prepare_split(int ranges) {
  if (split_.version == neighbors.version() && split_.ranges == ranges) return;
  const std::size_t built = neighbors.built_pairs();
  const std::size_t n = neighbors.inc_offset.empty() ? 0 : neighbors.inc_offset.size() - 1;
  const Index* pi = neighbors.pi.data();
  const Index* pj = neighbors.pj.data();
  split_.lo.assign(ranges + 1, built);
  split_.lo[0] = 0;
  // Equal work, not equal pairs: a touching pair (the history carried into
  // this build says which) costs about kTouchCost pairs apart. Touching
  // pairs crowd where the specimen is densest (fragments at a platen), and
  // equal pair counts left a thread waiting for the other.
  constexpr std::size_t kTouchCost = 3;
  const std::uint8_t* touch = neighbors.touching.data();
  std::size_t total = 0;
  for (std::size_t k = 0; k < built; ++k) total += 1 + kTouchCost * touch[k];
  std::size_t k = 0, acc = 0;
  for (int r = 1; r < ranges; ++r) {
    const std::size_t target = total * r / ranges;
    while (k < built && acc < target) acc += 1 + kTouchCost * touch[k++];
    while (k > split_.lo[r - 1] && k < built && pi[k] == pi[k - 1]) acc += 1 + kTouchCost * touch[k++];
    split_.lo[r] = k;
  }
  split_.gathered.assign(n, 0);
  for (int r = 0; r < ranges; ++r) {
    // The owners of range r end before pi[lo[r+1]]: a pj past them is another range's particle.
    const Index end = split_.lo[r + 1] < built ? pi[split_.lo[r + 1]] : static_cast<Index>(n);
    for (std::size_t k = split_.lo[r]; k < split_.lo[r + 1]; ++k)
      if (pj[k] >= end) split_.gathered[pj[k]] = 1;
  }
  split_.gather.clear();
  for (std::size_t i = 0; i < n; ++i)
    if (split_.gathered[i]) split_.gather.push_back(static_cast<Index>(i));
  split_.version = neighbors.version();
  split_.ranges = ranges;
}

ContactResult Simulation::wall_contact(BoundarySlot& b, const WallContacts& wc, std::size_t k, bool rolling) {
  const Index i = wc.particle[k];
  // History continues only if this particle touched the same facet last step.
  if (b.stamp[i] != step_ || b.facet[i] != wc.facet[k]) b.shear[i].setZero();
  b.stamp[i] = step_ + 1;
  b.facet[i] = wc.facet[k];
  const detail::PairState st{particles.pos.data(), particles.vel.data(), particles.omega.data(),
                             particles.radius.data(), particles.inv_mass.data()};
  return detail::eval_wall(b.law, rolling, st, particles.mass.data(), wc, k, b.shear[i], dt_);
}

void Simulation::wall_forces() {
  const double* im = particles.inv_mass.data();
  Vec3* f = particles.force.data();
  Vec3* t = particles.torque.data();
  const bool rolling = settings_.material.rolling_friction > 0;
  const std::size_t n = particles.size();
  const int threads = settings_.threads;
  // The law of the contacts in wc onto their particles.
  auto law = [&](BoundarySlot& b, WallContacts& wc) {
    wc.force.resize(wc.size());
    // Particles at a wall are far apart in memory: their per-particle data and
    // wall history are fetched a few contacts ahead.
    constexpr std::size_t kAhead = 8;
    for (std::size_t k = 0; k < wc.size(); ++k) {
      if (k + kAhead < wc.size()) {
        const Index a = wc.particle[k + kAhead];
        __builtin_prefetch(&b.shear[a], 1, 3);
        __builtin_prefetch(&b.stamp[a], 1, 3);
        __builtin_prefetch(&b.facet[a], 1, 3);
        __builtin_prefetch(&particles.pos[a], 0, 3);
        __builtin_prefetch(&particles.vel[a], 0, 3);
        __builtin_prefetch(&particles.omega[a], 0, 3);
        __builtin_prefetch(&f[a], 1, 3);
        __builtin_prefetch(&t[a], 1, 3);
      }
      const Index i = wc.particle[k];
      if (im[i] == 0) { wc.force[k].setZero(); continue; }
      const ContactResult res = wall_contact(b, wc, k, rolling);
      wc.force[k] = res.force;
      f[i] += res.force;
      t[i] += res.torque_i;
    }
  };
  for (auto& b : boundaries_) {
    WallContacts& wc = b.contacts;
    const bool threaded = threads > 1 && n >= settings_.parallel_min_pairs && b.impl->detect_by_particle();
    if (threaded) cut_wall_ranges(wc, n, threads);
    wc.clear();
    if (threaded) {
      // Each thread detects and computes the contacts of its own range of
      // particles (their forces, histories and stamps are its alone); the
      // ranges, joined in order, are detect()'s list: the same bits as one thread.
      for (std::size_t i = wall_range_.size(); i < n; ++i) wall_range_.push_back(static_cast<Index>(i));
      // All parts cleared here: OpenMP may give fewer threads than asked, and
      // a part no thread fills this step must not bring back the last one's.
      wall_part_.resize(threads);
      for (WallContacts& part : wall_part_) part.clear();
#pragma omp parallel num_threads(threads)
      {
        const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
        // OpenMP may give fewer threads than asked: a thread then takes several ranges.
        for (int r = tid; r < threads; r += nt) {
          const std::size_t lo = wall_cut_[r], hi = wall_cut_[r + 1];
          WallContacts& mine = wall_part_[r];
          b.impl->detect_some(particles, std::span<const Index>(wall_range_.data() + lo, hi - lo), mine);
          law(b, mine);
        }
      }
      for (const WallContacts& part : wall_part_) {
        wc.particle.insert(wc.particle.end(), part.particle.begin(), part.particle.end());
        wc.overlap.insert(wc.overlap.end(), part.overlap.begin(), part.overlap.end());
        wc.normal.insert(wc.normal.end(), part.normal.begin(), part.normal.end());
        wc.wall_velocity.insert(wc.wall_velocity.end(), part.wall_velocity.begin(), part.wall_velocity.end());
        wc.facet.insert(wc.facet.end(), part.facet.begin(), part.facet.end());
        wc.force.insert(wc.force.end(), part.force.begin(), part.force.end());
      }
    } else {
      b.impl->detect(particles, wc);
      law(b, wc);
    }
    b.impl->reactions(wc, particles);
  }
}

// The threaded wall pass's particle ranges, one per thread, cut so that each
// has about the same work: a unit per particle tested, and kLawCost per
// contact (the law costs about that many tests), counted from the last
// step's contacts, which hardly change in a step. Contacts crowd where a
// wall is (particles are in cell order): equal counts of particles left one
// thread with most of a platen's contacts. Any cut gives the same contacts.
void Simulation::cut_wall_ranges(const WallContacts& last, std::size_t n, int ranges) {
  constexpr double kLawCost = 16;
  const std::vector<Index>& c = last.particle;  // ascending, as detect() lists them
  auto work_below = [&](std::size_t s) {
    return double(s) + kLawCost * double(std::lower_bound(c.begin(), c.end(), Index(s)) - c.begin());
  };
  const double total = work_below(n);
  wall_cut_.assign(ranges + 1, n);
  wall_cut_[0] = 0;
  for (int r = 1; r < ranges; ++r) {
    const double target = total * r / ranges;
    std::size_t a = wall_cut_[r - 1], b = n;  // the first s with work_below(s) >= target
    while (a < b) {
      const std::size_t mid = a + (b - a) / 2;
      if (work_below(mid) < target) a = mid + 1;
      else b = mid;
    }
    wall_cut_[r] = a;
  }
}

void Simulation::local_damping() {
  const double a = settings_.material.local_damping;
  const std::size_t n = particles.size();
  Vec3* f = particles.force.data();
  Vec3* t = particles.torque.data();
  const Vec3* v = particles.vel.data();
  const Vec3* w = particles.omega.data();
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      // Cundall: oppose the velocity with a fraction of the out-of-balance force.
      f[i][c] -= a * std::abs(f[i][c]) * (v[i][c] > 0 ? 1.0 : (v[i][c] < 0 ? -1.0 : 0.0));
      t[i][c] -= a * std::abs(t[i][c]) * (w[i][c] > 0 ? 1.0 : (w[i][c] < 0 ? -1.0 : 0.0));
    }
  }
}


}  // namespace frmdem
