// The kernel's part of a checkpoint: every particle array, the clock, the
// neighbour list's springs by ids, the wall histories and breakage totals.
#include <frmdem/io/checkpoint.hpp>
#include <frmdem/kernel/simulation.hpp>

#include <fmt/format.h>

namespace frmdem {

namespace {
// 2 adds the last step's largest contact force and the deferred checks; a
// version 1 state loads with the next step armed (as the old kernel was).
constexpr std::uint64_t kKernelMagicV1 = 0x314c4e524b4d5246ULL;  // "FRMKRNL1"
constexpr std::uint64_t kKernelMagic = 0x324c4e524b4d5246ULL;    // "FRMKRNL2"
constexpr std::uint64_t kKernelEnd = 0x20444e454c4e524bULL;    // "KRNLEND "
}  // namespace

void Simulation::save_state(ckpt::Writer& w) const {
  w.put(kKernelMagic);
  w.put(time_);
  w.put(step_);
  w.put(dt_);
  w.put(dt_radius_);
  w.put(dt_particles_);
  w.put(settings_.skin);
  w.put(rebuilds_since_sort_);
  w.put(neighbors.builds());
  w.put<std::uint8_t>(strengths_drawn_);
  w.put<std::uint8_t>(fragments_present_);
  const BreakageTotals& t = totals_;
  w.put(t.events);
  w.put(t.local_steps);
  w.put(t.volume_lost);
  w.put(t.mass_lost);
  w.put(t.energy_injected);
  w.put(t.removed);
  w.put(t.volume_removed);
  w.put(t.mass_removed);
  w.put(t.deferred_checks);
  w.put(max_fn_last_);
  const Particles& p = particles;
  w.put(p.next_id());
  w.put(p.pos);
  w.put(p.vel);
  w.put(p.omega);
  w.put(p.force);
  w.put(p.torque);
  w.put(p.pos0);
  w.put(p.radius);
  w.put(p.mass);
  w.put(p.inv_mass);
  w.put(p.inv_inertia);
  w.put(p.density);
  w.put(p.strength);
  w.put(p.born);
  w.put(p.material);
  w.put(p.generation);
  w.put(p.flags);
  w.put(p.id);
  w.put(p.parent);
  std::vector<Id> ids;
  std::vector<Vec3> springs;
  for (std::size_t k = 0; k < neighbors.size(); ++k) {
    if (!neighbors.touching[k]) continue;
    ids.push_back(p.id[neighbors.pi[k]]);
    ids.push_back(p.id[neighbors.pj[k]]);
    springs.push_back(neighbors.shear[k]);
  }
  w.put(ids);
  w.put(springs);
  w.put<std::uint64_t>(boundaries_.size());
  for (const auto& b : boundaries_) {
    w.put(b.name);
    w.put(b.shear);
    w.put(b.stamp);
    w.put(b.facet);
  }
  w.put(kKernelEnd);
}

void Simulation::load_state(ckpt::Reader& r) {
  const auto magic = r.get<std::uint64_t>();
  if (magic != kKernelMagic && magic != kKernelMagicV1) r.fail("bad kernel magic word (neither FRMKRNL2 nor FRMKRNL1)");
  time_ = r.get<double>();
  step_ = r.get<std::uint64_t>();
  dt_ = r.get<double>();
  dt_radius_ = r.get<double>();
  dt_particles_ = r.get<double>();
  settings_.skin = r.get<double>();
  rebuilds_since_sort_ = r.get<std::uint64_t>();
  const auto builds = r.get<std::uint64_t>();
  strengths_drawn_ = r.get<std::uint8_t>() != 0;
  fragments_present_ = r.get<std::uint8_t>() != 0;
  BreakageTotals& t = totals_;
  t.events = r.get<std::uint64_t>();
  t.local_steps = r.get<std::uint64_t>();
  t.volume_lost = r.get<double>();
  t.mass_lost = r.get<double>();
  t.energy_injected = r.get<double>();
  t.removed = r.get<std::uint64_t>();
  t.volume_removed = r.get<double>();
  t.mass_removed = r.get<double>();
  t.deferred_checks = magic == kKernelMagic ? r.get<std::uint64_t>() : 0;
  max_fn_last_ = magic == kKernelMagic ? r.get<double>() : std::numeric_limits<double>::infinity();
  const Id next = r.get<Id>();
  Particles q;
  r.get(q.pos);
  const std::size_t n = q.pos.size();
  auto sized = [&](auto& v, const char* what) {
    r.get(v);
    if (v.size() != n) r.fail(fmt::format("{} has {} entries for {} particles", what, v.size(), n));
  };
  sized(q.vel, "vel");
  sized(q.omega, "omega");
  sized(q.force, "force");
  sized(q.torque, "torque");
  sized(q.pos0, "pos0");
  sized(q.radius, "radius");
  sized(q.mass, "mass");
  sized(q.inv_mass, "inv_mass");
  sized(q.inv_inertia, "inv_inertia");
  sized(q.density, "density");
  sized(q.strength, "strength");
  sized(q.born, "born");
  sized(q.material, "material");
  sized(q.generation, "generation");
  sized(q.flags, "flags");
  sized(q.id, "id");
  sized(q.parent, "parent");
  std::vector<Id> ids;
  std::vector<Vec3> springs;
  r.get(ids);
  r.get(springs);
  if (ids.size() != 2 * springs.size()) r.fail("contact ids and springs differ in number");
  const auto nb = r.get<std::uint64_t>();
  if (nb != boundaries_.size()) r.fail(fmt::format("{} boundaries saved, the run has {}", nb, boundaries_.size()));
  for (auto& b : boundaries_) {
    const std::string name = r.get_string();
    if (name != b.name) r.fail(fmt::format("boundary '{}' saved where the run has '{}'", name, b.name));
    r.get(b.shear);
    r.get(b.stamp);
    r.get(b.facet);
    if (b.shear.size() != n || b.stamp.size() != n || b.facet.size() != n)
      r.fail(fmt::format("wall history of '{}' does not have one entry per particle", b.name));
  }
  r.expect(kKernelEnd, "end mark");

  // The particles through add(), so ids are indexed; then every saved array as saved.
  particles.clear();
  particles.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    ParticleInit pi;
    pi.pos = q.pos[i];
    pi.radius = q.radius[i];
    pi.density = q.density[i];
    pi.id = q.id[i];
    particles.add(pi);
  }
  particles.vel.swap(q.vel);
  particles.omega.swap(q.omega);
  particles.force.swap(q.force);
  particles.torque.swap(q.torque);
  particles.pos0.swap(q.pos0);
  particles.mass.swap(q.mass);
  particles.inv_mass.swap(q.inv_mass);
  particles.inv_inertia.swap(q.inv_inertia);
  particles.strength.swap(q.strength);
  particles.born.swap(q.born);
  particles.material.swap(q.material);
  particles.generation.swap(q.generation);
  particles.flags.swap(q.flags);
  particles.parent.swap(q.parent);
  particles.set_next_id(next);

  std::vector<NeighborList::SavedPair> pairs(springs.size());
  for (std::size_t k = 0; k < pairs.size(); ++k) pairs[k] = {ids[2 * k], ids[2 * k + 1], springs[k]};
  neighbors.set_skin(settings_.skin);
  try {
    neighbors.restore(particles, pairs, builds);
  } catch (const std::runtime_error& e) {
    r.fail(e.what());
  }
  built_at_step_ = step_;
  dirty_ = false;
  initialised_ = true;
  // What the last force pass left for measurements is recomputed by the next one.
  pair_fn_.assign(neighbors.size(), 0.0);
  pair_ft_.assign(neighbors.size(), 0.0);
  pair_forces_valid_ = false;
  pair_torques_valid_ = false;
  floor_valid_ = false;
  for (auto& b : boundaries_) b.contacts.clear();
  events_.clear();
  engulfed_.clear();
  removals_.clear();
  max_fn_.clear();
  stress_.clear();
}

}  // namespace frmdem
