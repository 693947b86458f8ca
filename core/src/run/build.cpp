// Building the simulation of a run spec: particles, domain, boundaries,
// breakage, and the void fields' lattice checked before anything runs.
#include <frmdem/config/yaml.hpp>
#include <frmdem/io/packing.hpp>
#include <frmdem/io/voids_plan.hpp>
#include <frmdem/kernel/random.hpp>
#include <frmdem/run/run.hpp>

#include "run/run_voids.hpp"

#include <fmt/format.h>

#include <algorithm>

namespace frmdem {

using config::ConfigError;
namespace fs = std::filesystem;

namespace {

void load_particles(const RunSpec& spec, Particles& p) {
  const ParticleSource& src = spec.particles;
  if (src.generate) {
    try {
      generate_particles(*src.generate, p);
    } catch (const std::exception& e) {
      throw ConfigError(src.where, e.what());
    }
  } else {
    try {
      if (src.from.extension() == ".xyzr") p = io::read_xyzr(src.from, spec.kernel.material.density);
      else p = io::read_packing(src.from);
    } catch (const std::exception& e) {
      throw ConfigError(src.where, e.what());
    }
    for (std::size_t i = 0; i < p.size(); ++i) {
      p.density[i] = spec.kernel.material.density;
      p.update_mass(static_cast<Index>(i));
    }
  }
  if (p.empty()) throw ConfigError(src.section, "the run has no particles");
}

BreakageSetup breakage_setup(const RunSpec& spec, const BreakageSpec& bs, PluginRegistry& registry,
                             std::size_t particles) {
  BreakageSetup b;
  b.criterion = registry.make_criterion(bs.criterion, bs.criterion_params);
  b.layout = registry.make_layout(bs.layout, bs.layout_params);
  b.criterion_name = bs.criterion;
  b.layout_name = bs.layout;
  b.seed = mix64(spec.seed ^ 0x627265616b616765ULL);  // "breakage": apart from the generation streams
  b.min_age = bs.min_age;
  b.remove_engulfed = bs.remove_engulfed;
  b.max_particles = bs.max_particles > 0 ? bs.max_particles : 50 * particles;
  return b;
}

// The void fields' lattice on the initial particles: an empty region or an
// absurd voxel count fails here, before anything runs.
void check_voids(const VoidsOutput& v, const Particles& p) {
  try {
    const voids::Plan pl = voids::plan(p.pos, p.radius, v.region, v.options);
    if (pl.voxels() > kMaxVoidVoxels)
      throw std::invalid_argument(fmt::format(
          "the void fields would have {:.3g} voxels ({} x {} x {} of {:.4g} m) in their region, more than {:.0e}: "
          "give a larger `voxel` or a smaller `region`",
          pl.voxels(), pl.dims[0], pl.dims[1], pl.dims[2], pl.voxel, kMaxVoidVoxels));
  } catch (const std::invalid_argument& e) {
    throw ConfigError(v.where, fmt::format("output.voids: {}", e.what()));
  }
}

}  // namespace

std::unique_ptr<Simulation> build_simulation(const RunSpec& spec, PluginRegistry& registry) {
  auto sim = std::make_unique<Simulation>(spec.kernel);
  Particles& p = sim->particles;
  load_particles(spec, p);
  if (!spec.domain_given) {
    // Around the initial particles, generously: escaping this is never physical.
    Vec3 lo = p.pos[0], hi = p.pos[0];
    for (const auto& x : p.pos) {
      lo = lo.cwiseMin(x);
      hi = hi.cwiseMax(x);
    }
    const double pad = std::max((hi - lo).maxCoeff(), 20 * p.max_radius());
    sim->set_domain(lo - Vec3::Constant(pad), hi + Vec3::Constant(pad));
  }
  for (const BoundarySpec& b : spec.boundaries) sim->add_boundary(b.name, registry.make_boundary(b.type, b.params));
  if (spec.breakage) sim->set_breakage(breakage_setup(spec, *spec.breakage, registry, sim->particles.size()));
  if (spec.output.voids) check_voids(*spec.output.voids, p);
  return sim;
}

}  // namespace frmdem
