#include <frmdem/kernel/simulation.hpp>

#include "kernel/lap.hpp"
#include "kernel/contact/pair_eval.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <omp.h>
#include <stdexcept>

namespace frmdem {

Simulation::Simulation(const KernelSettings& s) : settings_(s) {
  set_material(s.material);
  set_threads(s.threads);
}

void Simulation::set_threads(int n) {
  settings_.threads = std::max(1, n);
  neighbors.set_threads(settings_.threads);
}

void Simulation::set_material(const Material& m) {
  settings_.material = m;
  law_ = ContactConstants::from(m, m.friction);
  for (auto& b : boundaries_) b.law = ContactConstants::from(m, b.impl->friction());
  dt_radius_ = -1;  // re-derive the step
  dt_particles_ = 0;
}

void Simulation::set_friction(double mu) {
  settings_.material.friction = mu;
  law_.friction = mu;
}

void Simulation::set_wall_friction(double mu) {
  for (auto& b : boundaries_) b.law.friction = mu >= 0 ? mu : b.impl->friction();
}

void Simulation::set_fixed_dt(double dt) {
  settings_.dt_fixed = dt;
  dt_radius_ = -1;
  dt_particles_ = 0;
}

void Simulation::add_boundary(const std::string& name, std::shared_ptr<Boundary> b) {
  if (find_boundary(name)) throw std::invalid_argument("duplicate boundary name '" + name + "'");
  BoundarySlot slot;
  slot.name = name;
  slot.law = ContactConstants::from(settings_.material, b->friction());
  slot.impl = std::move(b);
  boundaries_.push_back(std::move(slot));
  resize_wall_history();
}

std::optional<std::size_t> Simulation::find_boundary(const std::string& name) const {
  for (std::size_t k = 0; k < boundaries_.size(); ++k)
    if (boundaries_[k].name == name) return k;
  return std::nullopt;
}

void Simulation::resize_wall_history() {
  for (auto& b : boundaries_) {
    b.shear.resize(particles.size(), Vec3::Zero());
    b.stamp.resize(particles.size(), 0);
    b.facet.resize(particles.size(), 0);
  }
}

Index Simulation::add_particle(const ParticleInit& p) {
  const Index i = particles.add(p);
  for (auto& b : boundaries_) {
    b.shear.push_back(Vec3::Zero());
    b.stamp.push_back(0);
    b.facet.push_back(0);
  }
  dirty_ = true;
  floor_valid_ = false;
  return i;
}

void Simulation::remove_particle(Index i) {
  particles.remove(i);
  for (auto& b : boundaries_) {
    b.shear[i] = b.shear.back(); b.shear.pop_back();
    b.stamp[i] = b.stamp.back(); b.stamp.pop_back();
    b.facet[i] = b.facet.back(); b.facet.pop_back();
  }
  dirty_ = true;
  floor_valid_ = false;
}

void Simulation::particles_changed() {
  resize_wall_history();
  dirty_ = true;
  floor_valid_ = false;
}

void Simulation::update_dt() {
  const double rmin = particles.empty() ? 0.0 : particles.min_radius();
  if (rmin != dt_radius_ || !(dt_particles_ > 0)) {
    dt_radius_ = rmin;
    if (settings_.dt_fixed > 0) {
      dt_particles_ = settings_.dt_fixed;
    } else {
      if (!(rmin > 0)) throw std::runtime_error("cannot set a time step: no particles");
      const Material& m = settings_.material;
      dt_particles_ = settings_.dt_safety * rayleigh_dt(rmin, m.density, m.shear_modulus, m.poisson);
    }
  }
  // Boundaries with dynamics of their own (a membrane) may change their limit
  // with their mode: asked every step, one call each.
  dt_ = dt_particles_;
  for (const auto& b : boundaries_) dt_ = std::min(dt_, b.impl->stable_dt());
}

void Simulation::permute_for_locality() {
  const std::vector<Index>& order = neighbors.locality_order();
  if (order.size() != particles.size()) return;
  particles.permute(order);
  for (auto& b : boundaries_) {
    std::vector<Vec3> s(order.size());
    std::vector<std::uint64_t> st(order.size());
    std::vector<std::uint32_t> f(order.size());
    for (std::size_t k = 0; k < order.size(); ++k) {
      s[k] = b.shear[order[k]];
      st[k] = b.stamp[order[k]];
      f[k] = b.facet[order[k]];
    }
    b.shear.swap(s); b.stamp.swap(st); b.facet.swap(f);
  }
}

void Simulation::ensure_neighbors() {
  if (settings_.skin <= 0 && !particles.empty()) settings_.skin = 0.2 * particles.min_radius();
  if (neighbors.skin() != settings_.skin) neighbors.set_skin(settings_.skin);
  if (!dirty_ && !neighbors.needs_rebuild(particles)) return;
  neighbors.build(particles);
  built_at_step_ = step_;
  if (settings_.sort_every > 0 && ++rebuilds_since_sort_ >= static_cast<std::uint64_t>(settings_.sort_every)) {
    rebuilds_since_sort_ = 0;
    permute_for_locality();
    neighbors.build(particles);  // indices changed; history follows the ids
  }
  dirty_ = false;
}

void Simulation::init() {
  resize_wall_history();
  BoundaryContext ctx;
  auto lookup = [this](const std::string& n) -> const Boundary& {
    auto k = find_boundary(n);
    if (!k) throw std::invalid_argument("no boundary named '" + n + "'");
    return *boundaries_[*k].impl;
  };
  ctx.state_of = [lookup](const std::string& n) { return lookup(n).state(); };
  ctx.geometry_of = [lookup](const std::string& n, const std::string& key) { return lookup(n).geometry(key); };
  ctx.exists = [this](const std::string& n) { return find_boundary(n).has_value(); };
  ctx.domain_lo = settings_.domain_lo;
  ctx.domain_hi = settings_.domain_hi;
  for (auto& b : boundaries_) {
    ctx.name = b.name;
    b.impl->init(ctx, particles);
    b.law = ContactConstants::from(settings_.material, b.impl->friction());
  }
  update_dt();
  dirty_ = true;
  detail::Lap lap;
  ensure_neighbors();
  lap(phase_.neighbors);
  compute_forces(lap);
  initialised_ = true;
}

void Simulation::step() {
  if (!initialised_) init();
  detail::Lap lap;
  update_dt();
  const double dt = dt_, h = 0.5 * dt_;
  const std::size_t n = particles.size();
  Vec3* x = particles.pos.data();
  Vec3* v = particles.vel.data();
  Vec3* w = particles.omega.data();
  Vec3* f = particles.force.data();
  Vec3* t = particles.torque.data();
  const double* im = particles.inv_mass.data();
  const double* ii = particles.inv_inertia.data();
  const double* m = particles.mass.data();
  const Vec3 g = settings_.gravity;
  // Fixed particles have inv_mass = 0 and keep their (prescribed) velocity.
  // The forces are used here for the last time: they start the next pass as
  // gravity alone, in this loop rather than another pass over the particles.
#pragma omp parallel for schedule(static) num_threads(settings_.threads) if (n > 20000)
  for (std::size_t i = 0; i < n; ++i) {
    v[i] += (h * im[i]) * f[i];
    w[i] += (h * ii[i]) * t[i];
    x[i] += dt * v[i];
    f[i] = m[i] * g;
    t[i].setZero();
  }
  lap(phase_.integrate);
  StepInfo info{time_, dt, step_};
  for (auto& b : boundaries_) b.impl->advance(info);
  time_ += dt;
  ++step_;
  lap(phase_.boundaries);
  if (!engulfed_.empty()) {
    remove_engulfed();
    lap(phase_.engulfment);
  }
  ensure_neighbors();  // may re-sort the particles: take the array pointers again below
  lap(phase_.neighbors);
  compute_forces(lap, /*reset=*/false);
  v = particles.vel.data();
  w = particles.omega.data();
  const Vec3* fc = particles.force.data();
  const Vec3* tc = particles.torque.data();
  im = particles.inv_mass.data();
  ii = particles.inv_inertia.data();
  // Engulfed fragments removed above leave fewer particles; daughters born in
  // this pass come after n and already have their full-step velocity.
  const std::size_t n2 = std::min(n, particles.size());
#pragma omp parallel for schedule(static) num_threads(settings_.threads) if (n2 > 20000)
  for (std::size_t i = 0; i < n2; ++i) {
    v[i] += (h * im[i]) * fc[i];
    w[i] += (h * ii[i]) * tc[i];
  }
  lap(phase_.integrate);
}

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
    deep.assign(nr + 1, 0);
    fn_max.assign(nr + 1, 0.0);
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
    }
    // Pairs added by breakage since the build are in no incidence list; they
    // are evaluated here and added last, in order (below).
    const std::size_t built = neighbors.built_pairs();
    law(built, np, [&](std::size_t k, Index i, Index j, const ContactResult& res, double dist, double ft) {
      touching[k] = 1;
      if (count_deep) deep[nr] += dist < std::max(st.r[i], st.r[j]);
      fn_max[nr] = std::max(fn_max[nr], res.fn);
      if (mags) {
        fnv[k] = res.fn;
        ftv[k] = ft;
      }
      pf[k] = res.force;
      pti[k] = res.torque_i;
      ptj[k] = res.torque_j;
    });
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
    for (int r = 0; r <= nr; ++r) {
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
  for (int r = 1; r < ranges; ++r) {
    std::size_t k = std::max(split_.lo[r - 1], built * r / ranges);
    while (k > split_.lo[r - 1] && k < built && pi[k] == pi[k - 1]) ++k;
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
    wc.clear();
    if (threads > 1 && n >= settings_.parallel_min_pairs && b.impl->detect_by_particle()) {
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
        const std::size_t r = omp_get_thread_num(), nr = omp_get_num_threads();
        const std::size_t lo = n * r / nr, hi = n * (r + 1) / nr;
        WallContacts& mine = wall_part_[r];
        b.impl->detect_some(particles, std::span<const Index>(wall_range_.data() + lo, hi - lo), mine);
        law(b, mine);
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

const std::vector<double>& Simulation::magnitudes_or_throw(const std::vector<double>& v) const {
  if (!pair_magnitudes_valid_)
    throw std::logic_error("pair force magnitudes were not kept: call record_pair_magnitudes(true) before the step");
  return v;
}

double Simulation::kinetic_energy() const {
  double e = 0;
  for (std::size_t i = 0; i < particles.size(); ++i) {
    const double m = particles.mass[i];
    const double r = particles.radius[i];
    e += 0.5 * m * particles.vel[i].squaredNorm() + 0.5 * 0.4 * m * r * r * particles.omega[i].squaredNorm();
  }
  return e;
}

double Simulation::elastic_energy() const {
  double e = 0;
  const auto& p = particles;
  for (std::size_t k = 0; k < neighbors.size(); ++k) {
    const Index i = neighbors.pi[k], j = neighbors.pj[k];
    const double rs = p.radius[i] + p.radius[j];
    const double delta = rs - (p.pos[j] - p.pos[i]).norm();
    if (delta > 0) e += hertz_energy(law_.e_star, p.radius[i] * p.radius[j] / rs, delta);
  }
  for (const auto& b : boundaries_)
    for (std::size_t k = 0; k < b.contacts.size(); ++k)
      e += hertz_energy(b.law.e_star, p.radius[b.contacts.particle[k]], b.contacts.overlap[k]);
  return e;
}

double Simulation::gravity_energy() const {
  double e = 0;
  for (std::size_t i = 0; i < particles.size(); ++i)
    e -= particles.mass[i] * settings_.gravity.dot(particles.pos[i]);
  return e;
}

std::size_t Simulation::pair_contacts() const {
  std::size_t c = 0;
  for (auto tch : neighbors.touching) c += tch;
  return c;
}

std::size_t Simulation::wall_contact_count() const {
  std::size_t c = 0;
  for (const auto& b : boundaries_) c += b.contacts.size();
  return c;
}

double Simulation::unbalanced_force_ratio() const {
  double fsum = 0, csum = 0;
  std::size_t nfree = 0, ncont = 0;
  const Vec3 g = settings_.gravity;
  (void)g;
  for (std::size_t i = 0; i < particles.size(); ++i) {
    if (particles.inv_mass[i] == 0) continue;
    fsum += particles.force[i].norm();
    ++nfree;
  }
  const std::vector<double>& fn = pair_fn();
  const std::vector<double>& ft = pair_ft();
  for (std::size_t k = 0; k < fn.size(); ++k) {
    if (!neighbors.touching[k]) continue;
    csum += std::hypot(fn[k], ft[k]);
    ++ncont;
  }
  for (const auto& b : boundaries_)
    for (const auto& fw : b.contacts.force) { csum += fw.norm(); ++ncont; }
  if (nfree == 0) return 0;
  if (ncont == 0 || csum == 0) return 1;  // nothing carries load: fully out of balance
  return (fsum / nfree) / (csum / ncont);
}

double Simulation::max_overlap_ratio() const {
  double worst = 0;
  const auto& p = particles;
  const bool skip_engulfed = breakage_active_ && breakage_.remove_engulfed;
  for (std::size_t k = 0; k < neighbors.size(); ++k) {
    if (!neighbors.touching[k]) continue;
    const Index i = neighbors.pi[k], j = neighbors.pj[k];
    const double dist = (p.pos[j] - p.pos[i]).norm();
    if (skip_engulfed && engulfed_pair(i, j, dist)) continue;  // removed before the next force pass
    worst = std::max(worst, (p.radius[i] + p.radius[j] - dist) / std::min(p.radius[i], p.radius[j]));
  }
  for (const auto& b : boundaries_)
    for (std::size_t k = 0; k < b.contacts.size(); ++k) {
      const Index i = b.contacts.particle[k];
      const double r = b.contacts.overlap[k] / p.radius[i];
      if (skip_engulfed && r > 1 && p.generation[i] > 0 && !(p.flags[i] & kFlagFixed)) continue;
      worst = std::max(worst, r);
    }
  return worst;
}

double Simulation::max_contact_omega_dt() const {
  double worst = 0;  // of omega^2
  const auto& p = particles;
  for (std::size_t k = 0; k < neighbors.size(); ++k) {
    if (!neighbors.touching[k]) continue;
    const Index i = neighbors.pi[k], j = neighbors.pj[k];
    const double inv = p.inv_mass[i] + p.inv_mass[j];
    const double delta = p.radius[i] + p.radius[j] - (p.pos[j] - p.pos[i]).norm();
    if (!(delta > 0) || inv == 0) continue;
    const double r_star = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
    worst = std::max(worst, 2 * law_.e_star * std::sqrt(r_star * delta) * inv);
  }
  for (const auto& b : boundaries_)
    for (std::size_t k = 0; k < b.contacts.size(); ++k) {
      const Index i = b.contacts.particle[k];
      const double delta = b.contacts.overlap[k];
      if (delta > 0) worst = std::max(worst, 2 * b.law.e_star * std::sqrt(p.radius[i] * delta) * p.inv_mass[i]);
    }
  return std::sqrt(worst) * dt_;
}

std::optional<Blowup> Simulation::check_health() const {
  const auto& p = particles;
  if (breakage_.max_particles > 0 && p.size() > breakage_.max_particles)
    return Blowup{fmt::format("{} particles after {} events, more than breakage.max_particles = {}: raise it if "
                              "the run needs more particles; if daughters break again at once (a cascade), see "
                              "breakage.min_age",
                              p.size(), totals_.events, breakage_.max_particles)};
  const Vec3 lo = settings_.domain_lo, hi = settings_.domain_hi;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.pos[i];
    const Vec3& v = p.vel[i];
    if (!x.allFinite() || !v.allFinite() || !p.omega[i].allFinite())
      return Blowup{fmt::format("particle {} has a non-finite state: position ({}, {}, {}), velocity ({}, {}, {})",
                                p.id[i], x.x(), x.y(), x.z(), v.x(), v.y(), v.z())};
    if ((x.array() < lo.array()).any() || (x.array() > hi.array()).any())
      return Blowup{fmt::format("particle {} left the domain: position ({:.6g}, {:.6g}, {:.6g}) m, velocity "
                                "({:.4g}, {:.4g}, {:.4g}) m/s; domain [{:.4g}, {:.4g}] x [{:.4g}, {:.4g}] x "
                                "[{:.4g}, {:.4g}] m",
                                p.id[i], x.x(), x.y(), x.z(), v.x(), v.y(), v.z(), lo.x(), hi.x(), lo.y(), hi.y(),
                                lo.z(), hi.z())};
  }
  const double ov = max_overlap_ratio();
  if (ov > settings_.max_overlap)
    return Blowup{fmt::format("a contact overlaps by {:.0f} % of the smaller radius: the time step ({:.3g} s) is "
                              "too large for the loading, or a boundary moves too fast",
                              100 * ov, dt_)};
  // Before the step goes unstable (about 1.6): Rayleigh x 0.2 keeps omega dt
  // under 0.7 up to overlaps of a whole radius, so 1 is never reached by a
  // run at the default step, and a step at or above the limit stops here
  // instead of running away between two checks.
  const double wdt = max_contact_omega_dt();
  if (wdt > kMaxContactOmegaDt)
    return Blowup{fmt::format("the time step ({:.3g} s) is too large for the stiffest contact: omega dt = {:.3g}, "
                              "above {} (the explicit step goes unstable near 1.6); use a smaller time_step.safety "
                              "or fixed step",
                              dt_, wdt, kMaxContactOmegaDt)};
  return std::nullopt;
}

}  // namespace frmdem
