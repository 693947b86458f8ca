#include "bench.hpp"

#include <frmdem/config/yaml.hpp>
#include <frmdem/io/packing.hpp>
#include <frmdem/kernel/simulation.hpp>

#include <chrono>
#include <fmt/format.h>

namespace frmdem {

int run_bench(const BenchOptions& o, PluginRegistry& registry) {
  KernelSettings k;
  k.material.density = 2790;
  k.material.shear_modulus = 8e7;
  k.material.poisson = 0.3;
  k.material.friction = 0.57;
  k.material.restitution = 0.5;
  k.gravity = Vec3(0, 0, -1000);
  k.skin = o.skin;
  k.threads = o.threads;
  k.dt_fixed = o.dt;
  Simulation sim(k);
  sim.particles = io::read_xyzr(o.scene, k.material.density);
  // The bench README's walls: the plane z = 0 and the cylinder r = 25 mm, friction 0.2.
  YAML::Node plane = YAML::Load("{point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2}");
  YAML::Node cyl = YAML::Load("{radius: 0.025, friction: 0.2}");
  const auto& pp = registry.find(PluginKind::Boundary, "platen").info.params;
  const auto& cp = registry.find(PluginKind::Boundary, "cylinder").info.params;
  sim.add_boundary("bottom", registry.make_boundary("platen", config::validate(plane, pp, "<bench>", "bottom")));
  sim.add_boundary("wall", registry.make_boundary("cylinder", config::validate(cyl, cp, "<bench>", "wall")));
  sim.init();
  // Nothing here reads the pairs' force magnitudes (no output, breakage or
  // balance check), and LAMMPS keeps none either.
  sim.record_pair_magnitudes(false);
  sim.set_phase_times({});  // the stepping loop only
  const auto t0 = std::chrono::steady_clock::now();
  for (long s = 0; s < o.steps; ++s) sim.step();
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (auto bad = sim.check_health()) {
    fmt::print(stderr, "error: the bench run blew up: {}\n", bad->what);
    return 3;
  }
  const double n = static_cast<double>(sim.particles.size());
  fmt::print("  dt {:.3g} s, skin {:.3g} m, {} neighbour levels, {} builds, {} pairs, {} contacts, {} wall contacts, KE {:.4e} J\n",
             sim.dt(), sim.settings().skin, sim.neighbors.levels(), sim.neighbors.builds(), sim.neighbors.size(), sim.pair_contacts(),
             sim.wall_contact_count(), sim.kinetic_energy());
  const PhaseTimes& ph = sim.phase_times();
  fmt::print("  time: pairs {:.1f} %, walls {:.1f} %, neighbors {:.1f} %, integrate {:.1f} %, boundaries {:.1f} %\n",
             100 * ph.pairs / secs, 100 * ph.walls / secs, 100 * ph.neighbors / secs, 100 * ph.integrate / secs,
             100 * ph.boundaries / secs);
  fmt::print("frmdem threads={} skin={}: {} particles, {} steps, {:.2f} s, {:.3e} particle-steps/s\n", o.threads,
             o.skin, sim.particles.size(), o.steps, secs, n * o.steps / secs);
  return 0;
}

}  // namespace frmdem
