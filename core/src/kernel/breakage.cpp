// The breakage pipeline (DESIGN.md "Breakage pipeline", the paper's Fig. 3 and
// Table 1): after the force pass the criterion selects failing particles; each
// is replaced by its layout's daughters in the parent's slot plus appended
// slots, the neighbour list and the forces are updated locally, and a layout
// may relax its daughters in local time steps while the rest waits. Every step
// here costs O(parent's and daughters' neighbours), never O(N) per event.
#include <frmdem/kernel/random.hpp>
#include <frmdem/kernel/simulation.hpp>

#include "kernel/lap.hpp"
#include "kernel/contact/pair_eval.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace frmdem {

namespace {


double kinetic(const Particles& p, Index i) {
  const double m = p.mass[i], r = p.radius[i];
  return 0.5 * m * p.vel[i].squaredNorm() + 0.2 * m * r * r * p.omega[i].squaredNorm();
}

// Layout stream of one event: distinct from the strength streams (key = id).
std::uint64_t layout_stream(std::uint64_t seed, Id parent) { return mix64(seed ^ mix64(parent ^ 0x6c61796f7574ULL)); }

}  // namespace

void Simulation::set_breakage(BreakageSetup b) {
  if (b.criterion && !b.layout) throw std::invalid_argument("breakage: a criterion needs a fragment layout");
  breakage_ = std::move(b);
  breakage_active_ = breakage_configured();
  strengths_drawn_ = false;
  floor_valid_ = false;
}

void Simulation::accumulate_needs(std::uint32_t needs) {
  const Particles& p = particles;
  const std::size_t n = p.size(), np = neighbors.size();
  const Index* pi = neighbors.pi.data();
  const Index* pj = neighbors.pj.data();
  const std::uint8_t* touching = neighbors.touching.data();
  // The largest normal force per particle: the pair pass and check_breakage
  // (the only caller, with the walls) gathered it.
  if (!(needs & kNeedMaxNormalForce)) max_fn_.clear();
  if (needs & kNeedParticleStress) {
    // Eq. 6 with compression positive: sigma = -(1/V) sum l (x) f, l from the
    // centre to the contact point, f the force on the particle.
    stress_.assign(n, Mat3::Zero());
    for (std::size_t k = 0; k < np; ++k) {
      if (!touching[k]) continue;
      const Index i = pi[k], j = pj[k];
      const Vec3 d = p.pos[j] - p.pos[i];
      const double dist = d.norm();
      const Vec3 nrm = d / dist;
      const double delta = p.radius[i] + p.radius[j] - dist;
      const Vec3& fi = pair_f_[k];
      stress_[i] -= ((p.radius[i] - 0.5 * delta) * nrm) * fi.transpose();
      stress_[j] -= ((p.radius[j] - 0.5 * delta) * nrm) * fi.transpose();  // l_j = -a_j n, f_j = -f_i
    }
    for (const auto& b : boundaries_)
      for (std::size_t k = 0; k < b.contacts.size(); ++k) {
        const Index i = b.contacts.particle[k];
        // The rigid wall's surface is the contact plane, r - delta from the centre.
        const Vec3 l = -(p.radius[i] - b.contacts.overlap[k]) * b.contacts.normal[k];
        stress_[i] -= l * b.contacts.force[k].transpose();
      }
    for (std::size_t i = 0; i < n; ++i) stress_[i] /= sphere_volume(p.radius[i]);
  } else {
    stress_.clear();
  }
}

void Simulation::check_breakage(detail::Lap& lap) {
  Criterion& crit = *breakage_.criterion;
  if (!strengths_drawn_) {
    std::vector<Index> all(particles.size());
    for (Index i = 0; i < all.size(); ++i) all[i] = i;
    crit.assign_strength(particles, all, breakage_.seed);
    strengths_drawn_ = true;
    fragments_present_ = std::any_of(particles.generation.begin(), particles.generation.end(),
                                     [](std::uint16_t g) { return g > 0; });
    floor_valid_ = false;
  }
  if (!floor_valid_) {
    force_floor_ = crit.force_floor(particles);
    floor_valid_ = true;
  }
  // The step's largest normal force (the pair pass found the pairs' part) and,
  // if the pair pass gathered it per particle, the walls' part of that too.
  double fmax = max_fn_pass_;
  for (const auto& b : boundaries_)
    for (std::size_t k = 0; k < b.contacts.size(); ++k) {
      const double fn = b.contacts.force[k].dot(b.contacts.normal[k]);
      fmax = std::max(fmax, fn);
      if (max_fn_in_pairs_) {
        const Index i = b.contacts.particle[k];
        max_fn_[i] = std::max(max_fn_[i], fn);
      }
    }
  max_fn_last_ = fmax;
  failing_.clear();
  if (!armed_) {
    // Nothing was kept to break with: if the force has reached the floor, the
    // next step (armed by this force) makes the check.
    max_fn_.clear();
    stress_.clear();
    if (fmax >= force_floor_) ++totals_.deferred_checks;
    lap(phase_.criteria);
    return;
  }
  const std::uint32_t needs = crit.needs();
  accumulate_needs(needs);
  // Under the floor select would find nobody.
  if (!(force_floor_ > 0) || fmax >= force_floor_)
    crit.select(BreakageView{particles, max_fn_, stress_, time_}, failing_);
  // Fixed particles are boundary pieces, never grains.
  const double min_age = breakage_.min_age;
  std::erase_if(failing_, [&](const FailingParticle& f) {
    return f.index >= particles.size() || (particles.flags[f.index] & (kFlagFixed | kFlagUnbreakable)) ||
           (min_age > 0 && particles.generation[f.index] > 0 && time_ - particles.born[f.index] < min_age);
  });
  lap(phase_.criteria);
  if (failing_.empty()) return;
  // Refuse a cascade before it fills the memory: the run stops with a checkpoint.
  // The limit is also reached by steady breakage (1 event at a time at 2 MPa),
  // so the message names both ways on.
  if (breakage_.max_particles > 0 && particles.size() + 13 * failing_.size() > breakage_.max_particles)
    throw std::runtime_error(fmt::format(
        "breakage.max_particles = {} reached: {} particle(s) failing at {} particles after {} events would pass "
        "it. If the run needs more particles, raise breakage.max_particles (0: 50 x the initial count); if "
        "daughters break again at once (a cascade), see breakage.min_age",
        breakage_.max_particles, failing_.size(), particles.size(), totals_.events));
  break_particles(failing_);
  broke_this_pass_ = true;
  lap(phase_.layouts);
}

// Takes the parent's pair contacts off its neighbours (the force pass put them
// there) and clears their history; sums their elastic energy.
void Simulation::drop_pairs_of(Index i, double& elastic) {
  const Particles& p = particles;
  scratch_pairs_.clear();
  neighbors.pairs_of(i, scratch_pairs_);
  for (const std::uint32_t k : scratch_pairs_) {
    if (!neighbors.touching[k]) continue;
    const Index a = neighbors.pi[k], b = neighbors.pj[k];
    const double rs = p.radius[a] + p.radius[b];
    elastic += hertz_energy(law_.e_star, p.radius[a] * p.radius[b] / rs, rs - (p.pos[b] - p.pos[a]).norm());
    if (a == i) {
      particles.force[b] += pair_f_[k];
      particles.torque[b] -= pair_tj_[k];
    } else {
      particles.force[a] -= pair_f_[k];
      particles.torque[a] -= pair_ti_[k];
    }
    neighbors.touching[k] = 0;
    neighbors.shear[k].setZero();
    pair_fn_[k] = pair_ft_[k] = 0;
  }
}

std::size_t Simulation::break_particles(std::span<const FailingParticle> which) {
  if (!breakage_configured()) throw std::logic_error("break_particles without a breakage setup");
  if (!pair_torques_valid_)
    throw std::logic_error("break_particles: the last force pass kept no per-pair data (far below the criterion's "
                           "force floor); set BreakageSetup::always_armed to break particles from outside");
  if (neighbors.builds() == 0) ensure_neighbors();
  Layout& layout = *breakage_.layout;
  const Relaxation rel = layout.relaxation();
  std::size_t count = 0;
  std::vector<Index> didx;
  std::vector<double> reach;
  for (const FailingParticle& fp : which) {
    const Index i = fp.index;
    BreakageRecord rec;
    rec.time = time_;
    rec.step = step_;
    rec.parent = particles.id[i];
    rec.parent_radius = particles.radius[i];
    rec.generation = particles.generation[i];
    rec.value = fp.value;
    rec.threshold = fp.threshold;
    rec.volume_before = sphere_volume(particles.radius[i]);
    rec.mass_before = particles.mass[i];
    rec.kinetic_before = kinetic(particles, i);

    drop_pairs_of(i, rec.elastic_before);
    const Index one[1] = {i};
    for (auto& b : boundaries_) {
      scratch_wc_.clear();
      b.impl->detect_some(particles, one, scratch_wc_);
      for (std::size_t k = 0; k < scratch_wc_.size(); ++k)
        rec.elastic_before += hertz_energy(b.law.e_star, particles.radius[i], scratch_wc_.overlap[k]);
      b.shear[i].setZero();  // the stamp stays: it tells local_forces the list holds slot i
    }

    Parent par;
    par.id = particles.id[i];
    par.pos = particles.pos[i];
    par.vel = particles.vel[i];
    par.omega = particles.omega[i];
    par.radius = particles.radius[i];
    par.density = particles.density[i];
    par.generation = particles.generation[i];
    const Vec3 pos0 = particles.pos0[i];
    const std::uint16_t material = particles.material[i];
    daughters_.clear();
    layout.fragment(par, layout_stream(breakage_.seed, par.id), daughters_);
    if (daughters_.empty())
      throw std::runtime_error(breakage_.layout_name + " returned no daughters for particle " + std::to_string(par.id));

    didx.clear();
    reach.clear();
    const bool was_dirty = dirty_;
    rec.first_daughter = particles.next_id();
    rec.daughters = static_cast<int>(daughters_.size());
    rec.min_daughter_radius = std::numeric_limits<double>::infinity();
    for (std::size_t q = 0; q < daughters_.size(); ++q) {
      const Daughter& d = daughters_[q];
      ParticleInit init;
      init.pos = par.pos + d.offset;
      init.vel = d.vel;
      init.omega = d.omega;
      init.radius = d.radius;
      init.density = d.density;
      init.material = material;
      init.parent = par.id;
      init.generation = static_cast<std::uint16_t>(par.generation + 1);
      init.born = time_;
      Index k;
      if (q == 0) {
        particles.replace(i, init);
        k = i;
      } else {
        k = add_particle(init);
      }
      particles.pos0[k] = pos0 + d.offset;
      didx.push_back(k);
      rec.min_daughter_radius = std::min(rec.min_daughter_radius, d.radius);
    }
    dirty_ = was_dirty;  // add_particle marks the list dirty; it is updated locally below
    resize_wall_history();
    breakage_.criterion->assign_strength(particles, didx, breakage_.seed);

    // The reference radius covers the growth to come; a relaxation re-references
    // whatever moves further than the skin allows.
    for (const Daughter& d : daughters_) reach.push_back(std::max(d.radius, d.final_radius));
    neighbors.insert_local(particles, didx, reach);
    fit_pair_arrays();

    std::vector<Index> movers(didx.begin(), didx.end());
    if (rel.iterations > 0) {
      // The first ring of neighbours relaxes with the daughters; what it held
      // before counts in the event's energy balance.
      scratch_pairs_.clear();
      for (const Index k : didx) neighbors.pairs_of(k, scratch_pairs_);
      std::vector<Index> ring;
      for (const std::uint32_t k : scratch_pairs_)
        for (const Index j : {neighbors.pi[k], neighbors.pj[k]})
          if (std::find(didx.begin(), didx.end(), j) == didx.end() && particles.inv_mass[j] > 0) ring.push_back(j);
      std::sort(ring.begin(), ring.end());
      ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
      local_energy(ring, rec.kinetic_before, rec.elastic_before);
      movers.insert(movers.end(), ring.begin(), ring.end());
      rec.local_steps = rel.iterations;
      relax(movers, didx.size(), daughters_, rel);
    }
    last_overlap_ = 0;
    rec.elastic_after = local_forces(movers);
    rec.max_overlap_after = last_overlap_;
    for (const Index k : movers) rec.kinetic_after += kinetic(particles, k);
    for (const Index k : didx) {
      rec.volume_after += sphere_volume(particles.radius[k]);
      rec.mass_after += particles.mass[k];
    }
    totals_.events += 1;
    fragments_present_ = true;
    totals_.local_steps += rec.local_steps;
    totals_.volume_lost += rec.volume_before - rec.volume_after;
    totals_.mass_lost += rec.mass_before - rec.mass_after;
    totals_.energy_injected += (rec.kinetic_after + rec.elastic_after) - (rec.kinetic_before + rec.elastic_before);
    events_.push_back(rec);
    ++count;
  }
  // Many local pairs make the next force passes slower than a build would.
  if (neighbors.local_overflow()) dirty_ = true;
  dt_particles_ = 0;  // the smallest radius may have changed: re-derive the step
  return count;
}

void Simulation::fit_pair_arrays() {
  const std::size_t np = neighbors.size();
  pair_fn_.resize(np, 0.0);
  pair_ft_.resize(np, 0.0);
  pair_f_.resize(np, Vec3::Zero());
  pair_ti_.resize(np, Vec3::Zero());
  pair_tj_.resize(np, Vec3::Zero());
}

// Every pair with a member in `which`, each once, ascending.
void Simulation::pairs_touching(std::span<const Index> which, std::vector<std::uint32_t>& out) const {
  out.clear();
  for (const Index k : which) neighbors.pairs_of(k, out);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
}

// Kinetic energy of `which` and the elastic energy of their contacts as the
// force pass left them (each touching pair once, walls included).
void Simulation::local_energy(std::span<const Index> which, double& kinetic_sum, double& elastic) {
  const Particles& p = particles;
  for (const Index k : which) kinetic_sum += kinetic(p, k);
  pairs_touching(which, scratch_pairs_);
  for (const std::uint32_t k : scratch_pairs_) {
    if (!neighbors.touching[k]) continue;
    const Index a = neighbors.pi[k], b = neighbors.pj[k];
    const double rs = p.radius[a] + p.radius[b];
    elastic += hertz_energy(law_.e_star, p.radius[a] * p.radius[b] / rs, rs - (p.pos[b] - p.pos[a]).norm());
  }
  for (auto& b : boundaries_) {
    scratch_wc_.clear();
    b.impl->detect_some(p, which, scratch_wc_);
    for (std::size_t k = 0; k < scratch_wc_.size(); ++k)
      elastic += hertz_energy(b.law.e_star, p.radius[scratch_wc_.particle[k]], scratch_wc_.overlap[k]);
  }
}

// Forces on the movers (daughters, and the ring that relaxed with them) from
// all their contacts, from scratch; particles outside get the change of
// reaction. Contacts are re-evaluated at the new geometry without advancing
// their history (dt = 0): the force pass of this step already did. Returns the
// elastic energy of those contacts.
double Simulation::local_forces(std::span<const Index> movers) {
  Particles& p = particles;
  const Vec3 g = settings_.gravity;
  auto moving = [&](Index j) { return std::find(movers.begin(), movers.end(), j) != movers.end(); };
  pairs_touching(movers, scratch_pairs_);
  // Take the old contributions off the particles that stay.
  for (const std::uint32_t k : scratch_pairs_) {
    if (!neighbors.touching[k]) continue;
    const Index a = neighbors.pi[k], b = neighbors.pj[k];
    if (!moving(a)) {
      p.force[a] -= pair_f_[k];
      p.torque[a] -= pair_ti_[k];
    }
    if (!moving(b)) {
      p.force[b] += pair_f_[k];
      p.torque[b] -= pair_tj_[k];
    }
  }
  for (const Index k : movers) {
    p.force[k] = p.mass[k] * g;
    p.torque[k].setZero();
  }
  const bool rolling = settings_.material.rolling_friction > 0;
  const detail::PairState st{p.pos.data(), p.vel.data(), p.omega.data(), p.radius.data(), p.inv_mass.data()};
  double elastic = 0;
  for (const std::uint32_t k : scratch_pairs_) {
    const Index a = neighbors.pi[k], b = neighbors.pj[k];
    ContactResult res;
    Vec3 nrm;
    const bool on = rolling ? detail::eval_pair<true>(law_, st, a, b, neighbors.shear[k], 0.0, res, nrm)
                            : detail::eval_pair<false>(law_, st, a, b, neighbors.shear[k], 0.0, res, nrm);
    if (!on) {
      neighbors.touching[k] = 0;
      pair_fn_[k] = pair_ft_[k] = 0;
      continue;
    }
    neighbors.touching[k] = 1;
    pair_fn_[k] = res.fn;
    pair_ft_[k] = (res.force + res.fn * nrm).norm();
    pair_f_[k] = res.force;
    pair_ti_[k] = res.torque_i;
    pair_tj_[k] = res.torque_j;
    p.force[a] += res.force;
    p.force[b] -= res.force;
    p.torque[a] += res.torque_i;
    p.torque[b] += res.torque_j;
    const double rs = p.radius[a] + p.radius[b];
    const double delta = rs - (p.pos[b] - p.pos[a]).norm();
    elastic += hertz_energy(law_.e_star, p.radius[a] * p.radius[b] / rs, delta);
    last_overlap_ = std::max(last_overlap_, delta / std::min(p.radius[a], p.radius[b]));
  }
  std::vector<Index> sorted(movers.begin(), movers.end());
  std::sort(sorted.begin(), sorted.end());
  for (auto& b : boundaries_) {
    // The boundary's contact list (measurements read it) loses the movers'
    // old contacts and gets their new ones.
    WallContacts& wl = b.contacts;
    // Only a mover stamped this step can be in the list: most events, away
    // from the walls, skip the O(wall contacts) compaction.
    bool listed = false;
    for (const Index m : movers) listed = listed || b.stamp[m] == step_ + 1;
    std::size_t keep = listed ? 0 : wl.size();
    for (std::size_t k = 0; listed && k < wl.size(); ++k) {
      if (std::binary_search(sorted.begin(), sorted.end(), wl.particle[k])) continue;
      wl.particle[keep] = wl.particle[k];
      wl.overlap[keep] = wl.overlap[k];
      wl.normal[keep] = wl.normal[k];
      wl.wall_velocity[keep] = wl.wall_velocity[k];
      wl.facet[keep] = wl.facet[k];
      wl.force[keep] = wl.force[k];
      ++keep;
    }
    for (auto* v : {&wl.normal, &wl.wall_velocity, &wl.force}) v->resize(keep);
    wl.particle.resize(keep);
    wl.overlap.resize(keep);
    wl.facet.resize(keep);
    scratch_wc_.clear();
    b.impl->detect_some(p, movers, scratch_wc_);
    for (std::size_t k = 0; k < scratch_wc_.size(); ++k) {
      const Index i = scratch_wc_.particle[k];
      wl.push(i, scratch_wc_.overlap[k], scratch_wc_.normal[k], scratch_wc_.wall_velocity[k], scratch_wc_.facet[k]);
      wl.force.push_back(Vec3::Zero());
      if (p.inv_mass[i] == 0) continue;
      // History survives from this step's pass or the last one, on the same facet.
      const bool same = (b.stamp[i] == step_ || b.stamp[i] == step_ + 1) && b.facet[i] == scratch_wc_.facet[k];
      if (!same) b.shear[i].setZero();
      b.stamp[i] = step_ + 1;
      b.facet[i] = scratch_wc_.facet[k];
      const ContactResult res = detail::eval_wall(b.law, rolling, st, p.mass.data(), scratch_wc_, k, b.shear[i], 0.0);
      wl.force.back() = res.force;
      p.force[i] += res.force;
      p.torque[i] += res.torque_i;
      elastic += hertz_energy(b.law.e_star, p.radius[i], scratch_wc_.overlap[k]);
      last_overlap_ = std::max(last_overlap_, scratch_wc_.overlap[k] / p.radius[i]);
    }
  }
  return elastic;
}

// The expansion method's local loop (Table 1), while the rest of the specimen
// waits: the daughters (movers[0, nd)) and the first ring of neighbours
// (movers[nd, ...)) move in local steps sized for the smallest daughter,
// against the particles beyond and the walls, which are held. Velocities are
// relative to each mover's motion before the loop (the parent's rigid-body
// motion for a daughter), given back at the end. The daughters grow in
// I_e equal increments. A mover whose speed passes the limit moves at the
// limit and then has its velocity and spin zeroed (Table 1 zeroes and skips
// the move; with the contact forces of a confined fragment that would stop
// it in every step and leave the full overlap, see docs/validation.md). A
// mover that leaves its skin is re-referenced in the neighbour list, so no
// contact is missed.
void Simulation::relax(std::vector<Index>& movers, std::size_t nd, const std::vector<Daughter>& spec,
                       const Relaxation& rel) {
  Particles& p = particles;
  const Material& mat = settings_.material;
  double rmin = std::numeric_limits<double>::infinity();
  for (std::size_t q = 0; q < nd; ++q) rmin = std::min(rmin, p.radius[movers[q]]);
  const double dt = rel.dt_factor * rayleigh_dt(rmin, mat.density, mat.shear_modulus, mat.poisson);
  const bool rolling = mat.rolling_friction > 0;
  const std::size_t nm = movers.size();
  auto slot = [&](Index j) -> std::size_t {
    return static_cast<std::size_t>(std::find(movers.begin(), movers.end(), j) - movers.begin());
  };

  // The local system's contacts, and the held particles at their far ends
  // (their velocities read as zero in the loop).
  std::vector<std::uint32_t> pairs;
  std::vector<std::size_t> pa, pb;
  std::vector<Vec3> shear;
  std::vector<Index> held;
  std::vector<Vec3> held_v, held_w;
  auto add_pairs = [&](std::vector<std::uint32_t> ks) {
    std::sort(ks.begin(), ks.end());
    ks.erase(std::unique(ks.begin(), ks.end()), ks.end());
    for (const std::uint32_t k : ks) {
      if (std::binary_search(pairs.begin(), pairs.end(), k)) continue;
      const auto at = std::lower_bound(pairs.begin(), pairs.end(), k) - pairs.begin();
      pairs.insert(pairs.begin() + at, k);
      pa.insert(pa.begin() + at, slot(neighbors.pi[k]));
      pb.insert(pb.begin() + at, slot(neighbors.pj[k]));
      shear.insert(shear.begin() + at, Vec3::Zero());
      for (const Index j : {neighbors.pi[k], neighbors.pj[k]}) {
        if (slot(j) < nm || std::find(held.begin(), held.end(), j) != held.end()) continue;
        held.push_back(j);
        held_v.push_back(p.vel[j]);
        held_w.push_back(p.omega[j]);
        p.vel[j].setZero();
        p.omega[j].setZero();
      }
    }
  };
  {
    std::vector<std::uint32_t> ks;
    pairs_touching(movers, ks);
    add_pairs(std::move(ks));
  }
  std::vector<Vec3> inherit_v(nm), inherit_w(nm), f(nm), t(nm);
  for (std::size_t q = 0; q < nm; ++q) {
    inherit_v[q] = p.vel[movers[q]];
    inherit_w[q] = p.omega[movers[q]];
    p.vel[movers[q]].setZero();
    p.omega[movers[q]].setZero();
  }
  std::vector<Vec3> wshear(boundaries_.size() * nm, Vec3::Zero());
  WallContacts wc;
  const detail::PairState st{p.pos.data(), p.vel.data(), p.omega.data(), p.radius.data(), p.inv_mass.data()};
  const double vlim2 = rel.velocity_limit * rel.velocity_limit;
  for (int it = 1; it <= rel.iterations; ++it) {
    for (std::size_t q = 0; q < nm; ++q) {
      f[q].setZero();
      t[q].setZero();
    }
    for (std::size_t q = 0; q < pairs.size(); ++q) {
      const std::uint32_t k = pairs[q];
      ContactResult res;
      Vec3 nrm;
      const bool on = rolling
                          ? detail::eval_pair<true>(law_, st, neighbors.pi[k], neighbors.pj[k], shear[q], dt, res, nrm)
                          : detail::eval_pair<false>(law_, st, neighbors.pi[k], neighbors.pj[k], shear[q], dt, res, nrm);
      if (!on) continue;
      if (pa[q] < nm) {
        f[pa[q]] += res.force;
        t[pa[q]] += res.torque_i;
      }
      if (pb[q] < nm) {
        f[pb[q]] -= res.force;
        t[pb[q]] += res.torque_j;
      }
    }
    for (std::size_t b = 0; b < boundaries_.size(); ++b) {
      wc.clear();
      boundaries_[b].impl->detect_some(p, movers, wc);
      for (std::size_t k = 0; k < wc.size(); ++k) {
        const std::size_t q = slot(wc.particle[k]);
        const ContactResult res =
            detail::eval_wall(boundaries_[b].law, rolling, st, p.mass.data(), wc, k, wshear[b * nm + q], dt);
        f[q] += res.force;
        t[q] += res.torque_i;
      }
    }
    for (std::size_t q = 0; q < nm; ++q) {
      const Index k = movers[q];
      p.vel[k] += (dt * p.inv_mass[k]) * f[q];
      p.omega[k] += (dt * p.inv_inertia[k]) * t[q];
      const double r = p.radius[k];
      const double v2 = p.vel[k].squaredNorm();
      if (v2 > vlim2 || r * r * p.omega[k].squaredNorm() > vlim2) {
        // Too fast: it moves at the limit along its velocity, then loses all
        // velocity and spin, so no kinetic energy builds up in the loop.
        if (v2 > vlim2) p.pos[k] += (dt * rel.velocity_limit / std::sqrt(v2)) * p.vel[k];
        else p.pos[k] += dt * p.vel[k];
        p.vel[k].setZero();
        p.omega[k].setZero();
      } else {
        p.pos[k] += dt * p.vel[k];
      }
      if (q < nd) {
        p.radius[k] = spec[q].radius + (spec[q].final_radius - spec[q].radius) * (double(it) / rel.iterations);
        p.update_mass(k);
      }
      if (neighbors.beyond_skin(p, k)) {
        const Index which[1] = {k};
        const double reach[1] = {q < nd ? std::max(p.radius[k], spec[q].final_radius) : p.radius[k]};
        const std::size_t before = neighbors.size();
        neighbors.insert_local(p, which, reach);
        fit_pair_arrays();
        std::vector<std::uint32_t> ks;
        for (std::size_t e = before; e < neighbors.size(); ++e) ks.push_back(static_cast<std::uint32_t>(e));
        add_pairs(std::move(ks));
      }
    }
  }
  for (std::size_t q = 0; q < nm; ++q) {
    const Index k = movers[q];
    if (q < nd && p.radius[k] != spec[q].final_radius) {
      p.radius[k] = spec[q].final_radius;  // exactly, whatever the rounding of the increments
      p.update_mass(k);
    }
    p.vel[k] += inherit_v[q];
    p.omega[k] += inherit_w[q];
  }
  for (std::size_t q = 0; q < held.size(); ++q) {
    p.vel[held[q]] = held_v[q];
    p.omega[held[q]] = held_w[q];
  }
}

}  // namespace frmdem

namespace frmdem {

// The smaller of a touching pair is engulfed when it is a fragment whose
// centre lies inside the other (dist < the other's radius).
bool Simulation::engulfed_pair(Index a, Index b, double dist) const {
  const Particles& p = particles;
  const Index s = p.radius[a] <= p.radius[b] ? a : b;
  const Index o = s == a ? b : a;
  return p.generation[s] > 0 && !(p.flags[s] & kFlagFixed) && dist < p.radius[o];
}

// After the force pass: the fragments pressed past their centre into another
// grain or beyond a wall. With Table 2's G = 0.08 GPa a fragment of tens of
// micrometres carries at most a fraction of a newton before that happens,
// far less than the chain it sits in, and below d_lim it cannot break: it
// would be swallowed whole and keep pushing with a phantom force.
void Simulation::find_engulfed() {
  engulfed_.clear();
  if (!breakage_.remove_engulfed || !fragments_present_) return;
  const Particles& p = particles;
  // The pair pass counted the pairs with a centre inside the other grain; only
  // pairs made by this pass's events were not seen.
  const std::size_t np = deep_pairs_ > 0 || broke_this_pass_ ? neighbors.size() : 0;
  for (std::size_t k = 0; k < np; ++k) {
    if (!neighbors.touching[k]) continue;
    const Index a = neighbors.pi[k], b = neighbors.pj[k];
    if (p.generation[a] == 0 && p.generation[b] == 0) continue;
    const double dist = (p.pos[b] - p.pos[a]).norm();
    if (!engulfed_pair(a, b, dist)) continue;
    const Index s = p.radius[a] <= p.radius[b] ? a : b;
    engulfed_.emplace_back(p.id[s], (p.radius[a] + p.radius[b] - dist) / p.radius[s]);
  }
  for (const auto& b : boundaries_)
    for (std::size_t k = 0; k < b.contacts.size(); ++k) {
      const Index i = b.contacts.particle[k];
      if (p.generation[i] > 0 && !(p.flags[i] & kFlagFixed) && b.contacts.overlap[k] > p.radius[i])
        engulfed_.emplace_back(p.id[i], b.contacts.overlap[k] / p.radius[i]);
    }
  if (engulfed_.size() < 2) return;
  // One entry per fragment, its deepest overlap.
  std::sort(engulfed_.begin(), engulfed_.end(),
            [](const auto& x, const auto& y) { return x.first != y.first ? x.first < y.first : x.second > y.second; });
  engulfed_.erase(std::unique(engulfed_.begin(), engulfed_.end(),
                              [](const auto& x, const auto& y) { return x.first == y.first; }),
                  engulfed_.end());
}

// Before the next force pass (positions have drifted one step; the neighbour
// list is rebuilt right after, carrying history by id): each engulfed
// fragment leaves with its kinetic energy and the elastic energy of its
// contacts, booked in a removal record.
void Simulation::remove_engulfed() {
  std::vector<Index> gone;
  for (const auto& [pid, ratio] : engulfed_) {
    const Index i = particles.index_of(pid);
    if (i == kNoIndex) continue;
    BreakageRecord rec;
    rec.time = time_;
    rec.step = step_;
    rec.parent = pid;
    rec.parent_radius = particles.radius[i];
    rec.generation = particles.generation[i];
    rec.value = ratio;
    rec.threshold = 1;
    rec.removed = true;
    rec.volume_before = sphere_volume(particles.radius[i]);
    rec.mass_before = particles.mass[i];
    const Index one[1] = {i};
    local_energy(one, rec.kinetic_before, rec.elastic_before);
    totals_.removed += 1;
    totals_.volume_removed += rec.volume_before;
    totals_.mass_removed += rec.mass_before;
    totals_.volume_lost += rec.volume_before;
    totals_.mass_lost += rec.mass_before;
    totals_.energy_injected -= rec.kinetic_before + rec.elastic_before;
    removals_.push_back(rec);
    gone.push_back(i);
  }
  engulfed_.clear();
  // Swap-and-pop from the highest index down: no index still to go is moved.
  std::sort(gone.begin(), gone.end(), std::greater<>());
  for (const Index i : gone) remove_particle(i);
  if (!gone.empty()) dt_particles_ = 0;  // the smallest radius may have grown
}

}  // namespace frmdem
