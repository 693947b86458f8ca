// summary.json, part by part.
#include <frmdem/measure/measure.hpp>

#include "run/summary.hpp"

#include <algorithm>
#include <cmath>

namespace frmdem {

namespace {

nlohmann::json timing(const SummaryInputs& in) {
  nlohmann::json t = times_json(in.times);
  // Set-up (reading, generating), run control, health checks and logging.
  t["other"] = in.wall - in.times.kernel.sum() - in.times.outputs - in.times.checkpoints;
  return t;
}

nlohmann::json boundaries(const Simulation& sim) {
  nlohmann::json bounds = nlohmann::json::object();
  for (std::size_t k = 0; k < sim.boundary_count(); ++k) {
    const BoundaryState s = sim.boundary(k).state();
    nlohmann::json b = {{"mode", s.mode}, {"stress", s.stress}, {"force", {s.force.x(), s.force.y(), s.force.z()}},
                        {"position", {s.position.x(), s.position.y(), s.position.z()}}, {"contacts", s.contacts}};
    for (const auto& [key, v] : s.geometry) b["geometry"][key] = v;
    bounds[sim.boundary_name(k)] = b;
  }
  return bounds;
}

nlohmann::json grading(const Simulation& sim, const RunFolder& out) {
  nlohmann::json gens = nlohmann::json::array();
  for (const auto c : generation_counts(sim.particles)) gens.push_back(c);
  return {{"cutoff", kHardinCutoff},
          {"reference_mass", out.grading_reference_mass()},
          {"breakage_potential_initial", out.breakage_potential_initial()},
          {"breakage_potential", breakage_potential(sim.particles, out.grading_reference_mass())},
          {"relative_breakage", out.relative_breakage(sim, true)},
          {"relative_breakage_present", out.relative_breakage(sim, false)},
          {"generation_counts", gens},
          {"frames", out.gsd_frames()},
          {"folder", "gsd"}};
}

nlohmann::json breakage(const Simulation& sim, const RunFolder& out) {
  const BreakageTotals& bt = sim.breakage_totals();
  std::uint64_t originals = 0;
  int max_gen = 0;
  for (const auto g : sim.particles.generation) {
    originals += g == 0;
    max_gen = std::max(max_gen, int(g));
  }
  const double v0 = out.initial_solid_volume(), m0 = out.initial_mass();
  nlohmann::json b = {{"criterion", sim.breakage().criterion_name},
                      {"layout", sim.breakage().layout_name},
                      {"events", bt.events},
                      {"unbroken_originals", originals},
                      {"fragments", sim.particles.size() - originals},
                      {"max_generation", max_gen},
                      {"removed_fragments", bt.removed},
                      {"removed_volume", bt.volume_removed},
                      {"removed_mass", bt.mass_removed},
                      {"volume_lost", bt.volume_lost},
                      {"volume_loss_fraction", v0 > 0 ? bt.volume_lost / v0 : 0.0},
                      {"mass_lost", bt.mass_lost},
                      {"mass_loss_fraction", m0 > 0 ? bt.mass_lost / m0 : 0.0},
                      {"energy_injected", bt.energy_injected},
                      {"local_steps", bt.local_steps},
                      {"deferred_checks", bt.deferred_checks},
                      {"min_radius", sim.particles.min_radius()},
                      {"events_file", "events.csv"}};
  if (const auto& e = out.first_event()) {
    // The criterion's measure at the first break: the force for max_contact_force (crush tests).
    b["first_event"] = {{"time", e->time},           {"step", e->step},   {"parent_id", e->parent},
                        {"parent_radius", e->parent_radius}, {"value", e->value}, {"threshold", e->threshold}};
  }
  return b;
}

// The headline numbers of a triaxial test, gathered from the stages.
nlohmann::json specimen(const SummaryInputs& in) {
  nlohmann::json sp = nlohmann::json::object();
  for (const auto& stg : in.stages) {
    if (!stg.contains("specimen")) continue;
    const auto& x = stg["specimen"];
    if (x.contains("void_ratio_grown") && !sp.contains("initial_void_ratio")) {
      sp["initial_void_ratio"] = x["void_ratio_grown"];
      if (x.contains("grading")) sp["grading"] = x["grading"];
      sp["generation_stage"] = stg["name"];
    }
    if (x.contains("peak_q")) {
      sp["shear_stage"] = stg["name"];
      for (const char* k : {"peak_q", "peak_q_axial_strain", "peak_stress_ratio", "max_inertial_number",
                            "axial_strain_rate", "critical_state", "void_ratio_start", "volumetric_strain_end"})
        if (x.contains(k)) sp[k] = x[k];
      sp["sigma_3"] = in.sim.boundary(in.spec.specimen.lateral).state().target_stress;
    }
  }
  if (!sp.contains("initial_void_ratio")) {
    const auto& first = in.stages.front();
    const bool has = first.contains("specimen") && first["specimen"].contains("void_ratio_start");
    sp["initial_void_ratio"] = has ? first["specimen"]["void_ratio_start"] : nlohmann::json();
  }
  return sp;
}

}  // namespace

nlohmann::json run_summary(const SummaryInputs& in) {
  const Simulation& sim = in.sim;
  nlohmann::json summary = {
      {"frmdem_version", FRMDEM_VERSION},
      {"name", in.spec.name},
      {"status", in.status},
      {"message", in.message},
      {"seed", in.spec.seed},
      {"threads", sim.settings().threads},
      {"particles", sim.particles.size()},
      {"steps", sim.step_count()},
      {"time", sim.time()},
      {"dt", sim.dt()},
      {"kinetic_energy", sim.kinetic_energy()},
      {"contacts", sim.pair_contacts()},
      {"wall_contacts", sim.wall_contact_count()},
      {"neighbor_builds", sim.neighbors.builds()},
      {"neighbor_counts", neighbor_counts_json(sim.neighbor_counts())},
      {"wall_seconds", in.wall},
      {"particle_steps_per_second", in.wall > 0 ? in.particle_steps / in.wall : 0.0},
      {"stages", in.stages},
  };
  summary["timing"] = timing(in);
  if (in.status == "completed") summary["packing"] = "packing.csv";
  summary["boundaries"] = boundaries(sim);
  if (in.out.grading_reference_set()) summary["grading"] = grading(sim, in.out);
  if (sim.breakage_configured()) summary["breakage"] = breakage(sim, in.out);
  if (in.spec.specimen.given && !in.stages.empty()) summary["specimen"] = specimen(in);
  // Packing height and solid fraction help judge a deposition at a glance.
  if (!sim.particles.empty()) {
    double zmax = -1e300, zmin = 1e300;
    for (std::size_t i = 0; i < sim.particles.size(); ++i) {
      zmax = std::max(zmax, sim.particles.pos[i].z() + sim.particles.radius[i]);
      zmin = std::min(zmin, sim.particles.pos[i].z() - sim.particles.radius[i]);
    }
    summary["packing_z_range"] = {zmin, zmax};
    summary["solid_volume"] = solid_volume(sim.particles);
  }
  return summary;
}

// Peak and critical state (mean over 29-30 % axial strain, as the paper) of a straining stage.
void summarise_shear(const std::vector<SpecimenRow>& rows, nlohmann::json& out) {
  const SpecimenRow* peak = &rows.front();
  for (const auto& r : rows)
    if (r.q_boundary > peak->q_boundary) peak = &r;
  out["peak_q"] = peak->q_boundary;
  out["peak_q_axial_strain"] = peak->axial_strain;
  out["peak_stress_ratio"] = peak->stress_ratio;
  double n = 0, p = 0, q = 0, e = 0, z = 0, pl = 0, ql = 0, inertial = 0;
  for (const auto& r : rows) {
    inertial = std::max(inertial, r.inertial_number);
    if (r.axial_strain < 0.29 || r.axial_strain > 0.30 + 1e-9) continue;
    n += 1;
    p += r.p_boundary;
    q += r.q_boundary;
    e += r.void_ratio;
    z += r.mechanical_coordination;
    pl += r.p;
    ql += r.q;
  }
  out["max_inertial_number"] = inertial;
  if (n > 0) {
    out["critical_state"] = {{"rows", n},
                             {"p", p / n},
                             {"q", q / n},
                             {"q_over_p", q / p},
                             {"void_ratio", e / n},
                             {"mechanical_coordination", z / n},
                             {"p_love_weber", pl / n},
                             {"q_love_weber", ql / n}};
  }
}

// What a VTK frame holds besides particles and walls (all off by default).

}  // namespace frmdem
