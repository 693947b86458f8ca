// The kernel's set-up and its velocity Verlet step; the measures and the
// health check of its state. The force pass is in force_pass.cpp.
#include <frmdem/kernel/simulation.hpp>

#include "kernel/lap.hpp"
#include "kernel/contact/pair_eval.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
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
  neighbors.set_threads(settings_.threads, settings_.parallel_min_particles);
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
  NeighborCounts& nc = neighbor_counts_;
  const bool due = settings_.max_build_interval > 0 && built_at_step_ != UINT64_MAX &&
                   step_ >= built_at_step_ + static_cast<std::uint64_t>(settings_.max_build_interval);
  if (due) {
    ++nc.scheduled;
  } else if (!dirty_ && !neighbors.stale(particles)) {
    const std::size_t moved = neighbors.past_skin(particles, past_skin_);
    if (moved == 0) return;
    // A few fast particles (new fragments) re-referenced alone; the bulk's
    // crossing, or too many local updates, builds the list again. Each costs
    // about its neighbours' count: a few dozen are cheap in any scene.
    const double limit = settings_.refresh_share * static_cast<double>(particles.size()) + 16;
    if (settings_.refresh_share > 0 && static_cast<double>(moved) <= limit && !neighbors.local_overflow()) {
      neighbors.refresh(particles, past_skin_);
      fit_pair_arrays();
      ++nc.refreshes;
      nc.refreshed += moved;
      return;
    }
    ++(neighbors.local_overflow() ? nc.overflow : nc.moved);
  } else {
    ++(neighbors.builds() > 0 && !neighbors.stale(particles) && neighbors.local_overflow() ? nc.overflow : nc.changed);
  }
  neighbors.build(particles);
  built_at_step_ = step_;
  if (settings_.sort_every > 0 && ++rebuilds_since_sort_ >= static_cast<std::uint64_t>(settings_.sort_every)) {
    rebuilds_since_sort_ = 0;
    permute_for_locality();
    neighbors.build(particles);  // indices changed; history follows the ids
    ++nc.sorted;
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
  const std::size_t pmin = settings_.parallel_min_particles;
#pragma omp parallel for schedule(static) num_threads(settings_.threads) if (n >= pmin)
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
#pragma omp parallel for schedule(static) num_threads(settings_.threads) if (n2 >= pmin)
  for (std::size_t i = 0; i < n2; ++i) {
    v[i] += (h * im[i]) * fc[i];
    w[i] += (h * ii[i]) * tc[i];
  }
  lap(phase_.integrate);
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
