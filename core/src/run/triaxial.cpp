// The triaxial specimen in a stage: its references, the top platen's drive
// at a strain rate or inertial number, growing the radii to a void ratio,
// and the stage's specimen numbers for summary.json.
#include <frmdem/measure/measure.hpp>

#include "run/driver.hpp"
#include "run/summary.hpp"

#include <fmt/format.h>

#include <cmath>

namespace frmdem {

// The top platen moves towards the specimen at rate x its initial height.
void RunDriver::drive_top(const StageSpec& st, double velocity) {
  sim_->boundary(spec_.specimen.top).control(st.top_drive->with_quantity("velocity", velocity));
}

void RunDriver::begin_specimen_stage(StageRun& s) {
  const StageSpec& st = s.spec;
  Simulation& sim = *sim_;
  probe_.set_reference(sim);
  s.extra["void_ratio_start"] = probe_.void_ratio(sim);
  if (st.grow_void_ratio > 0) {
    s.progress.grow_left = st.grow_steps;
    s.progress.grow_target = st.grow_void_ratio;
  }
  double rate = st.axial_strain_rate;
  if (st.inertial_number > 0) {
    // I = rate d50 sqrt(rho / p), taken at the confining stress of the lateral boundary.
    const BoundaryState lat = sim.boundary(spec_.specimen.lateral).state();
    const double p = lat.target_stress > 0 ? lat.target_stress : lat.stress;
    if (!(p > 0))
      throw std::runtime_error(fmt::format("stage '{}': inertial_number needs a confining stress; the lateral "
                                           "boundary carries none",
                                           st.name));
    // The platen speed is constant, so the true rate grows as 1 / (1 - strain): take the
    // end of the stage, so that I stays at or below the request throughout.
    const double end = st.stop_axial_strain > 0 && st.stop_axial_strain < 1 ? 1 - st.stop_axial_strain : 1.0;
    rate = st.inertial_number * end / (probe_.d50() * std::sqrt(spec_.kernel.material.density / p));
  }
  if (rate == 0) return;
  const double velocity = rate * probe_.reference_height();
  drive_top(st, velocity);
  s.extra["axial_strain_rate"] = rate;
  s.extra["platen_velocity"] = velocity;
  s.extra["d50"] = probe_.d50();
  shear_ = true;
  out_->log(fmt::format("stage '{}': axial strain rate {:.4g} 1/s (top platen {:.4g} m/s, d50 {:.4g} m)", st.name, rate,
                        velocity, probe_.d50()),
            !options_.quiet);
}

// Scales every radius by the same factor so that, after grow_left more steps,
// the solid volume gives the target void ratio of the current specimen volume.
void RunDriver::grow_radii(StageRun& s) {
  StageProgress& pr = s.progress;
  if (pr.grow_left == 0) return;
  Particles& pp = sim_->particles;
  const double vs = solid_volume(pp);
  const double want = probe_.geometry(*sim_).volume / (1 + pr.grow_target);
  const double f = std::pow(want / vs, 1.0 / (3.0 * pr.grow_left));
  for (std::size_t i = 0; i < pp.size(); ++i) {
    pp.radius[i] *= f;
    pp.update_mass(static_cast<Index>(i));
  }
  if (--pr.grow_left > 0) return;
  s.extra["void_ratio_grown"] = probe_.void_ratio(*sim_);
  // The grading achieved, by mass, at the sieve sizes the file asked for.
  if (const auto& gen = spec_.particles.generate) {
    const auto& sizes = gen->grading.sizes;
    s.extra["grading"] = {{"sizes", sizes},
                          {"passing_requested", gen->grading.passing},
                          {"passing_achieved", grading_passing(pp, sizes)}};
  }
}

void RunDriver::end_specimen_stage(StageRun& s) {
  const SpecimenRow end = probe_.measure(*sim_);
  s.extra["void_ratio_end"] = end.void_ratio;
  s.extra["axial_strain_end"] = end.axial_strain;
  s.extra["volumetric_strain_end"] = end.volumetric_strain;
  s.extra["sigma_1_end"] = end.sigma_1;
  s.extra["sigma_3_end"] = end.sigma_3;
  s.extra["mechanical_coordination_end"] = end.mechanical_coordination;
  if (!stage_rows_.empty()) summarise_shear(stage_rows_, s.extra);
}

}  // namespace frmdem
