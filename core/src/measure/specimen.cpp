#include <frmdem/measure/specimen.hpp>

#include <cmath>

namespace frmdem {

SpecimenGeometry SpecimenProbe::geometry(const Simulation& sim) const {
  SpecimenGeometry g;
  const Boundary& lat = sim.boundary(spec_.lateral);
  g.height = std::abs(sim.boundary(spec_.top).geometry("z") - sim.boundary(spec_.bottom).geometry("z"));
  g.radius = lat.geometry("radius");
  const double v = lat.geometry("volume");
  g.volume = std::isfinite(v) && v > 0 ? v : M_PI * g.radius * g.radius * g.height;
  return g;
}

void SpecimenProbe::set_reference(const Simulation& sim) {
  const SpecimenGeometry g = geometry(sim);
  h0_ = g.height;
  v0_ = g.volume;
  d50_ = mass_median_diameter(sim.particles);
}

double SpecimenProbe::void_ratio(const Simulation& sim) const {
  const double vs = solid_volume(sim.particles);
  return vs > 0 ? geometry(sim).volume / vs - 1 : 0.0;
}

SpecimenRow SpecimenProbe::measure(const Simulation& sim) const {
  SpecimenRow r;
  const SpecimenGeometry g = geometry(sim);
  r.axial_strain = h0_ > 0 ? (h0_ - g.height) / h0_ : 0.0;
  r.volumetric_strain = v0_ > 0 ? (v0_ - g.volume) / v0_ : 0.0;
  const double vs = solid_volume(sim.particles);
  r.void_ratio = vs > 0 ? g.volume / vs - 1 : 0.0;
  const BoundaryState top = sim.boundary(spec_.top).state(), bottom = sim.boundary(spec_.bottom).state();
  // The loading platen's stress, as a load cell on the ram measures it; with
  // wall friction the bottom platen carries less (Janssen), see bottom_stress.
  r.sigma_1 = top.stress;
  r.sigma_3 = sim.boundary(spec_.lateral).state().stress;
  r.stress_ratio = r.sigma_3 != 0 ? (r.sigma_1 - r.sigma_3) / r.sigma_3 : 0.0;
  r.p_boundary = (r.sigma_1 + 2 * r.sigma_3) / 3;
  r.q_boundary = r.sigma_1 - r.sigma_3;
  if (sim.pair_forces_recorded() || sim.pair_contacts() == 0) {
    const ContactFabric f = contact_fabric(sim, g.volume);
    r.love_weber = f.stress;
    const StressInvariants inv = invariants(f.stress);
    r.p = inv.p;
    r.q = inv.q;
    r.q_over_p = inv.p != 0 ? inv.q / inv.p : 0.0;
    r.coordination = f.coordination;
    r.mechanical_coordination = f.mechanical_coordination;
    r.rattlers = static_cast<double>(f.rattlers);
  }
  r.axial_rate = g.height > 0 ? -top.velocity.z() / g.height * (top.position.z() > bottom.position.z() ? 1 : -1) : 0.0;
  const double rho = sim.settings().material.density;
  r.inertial_number = r.p_boundary > 0 ? std::abs(r.axial_rate) * d50_ * std::sqrt(rho / r.p_boundary) : 0.0;
  return r;
}

std::vector<std::string> SpecimenProbe::columns() {
  return {"axial_strain", "volumetric_strain", "void_ratio", "sigma_1", "sigma_3", "stress_ratio", "p_boundary",
          "q_boundary", "lw_xx", "lw_yy", "lw_zz", "lw_xy", "lw_xz", "lw_yz", "p", "q", "q_over_p",
          "coordination", "mechanical_coordination", "rattlers", "axial_strain_rate", "inertial_number"};
}

void SpecimenProbe::append(const SpecimenRow& r, std::vector<double>& o) {
  const Mat3& s = r.love_weber;
  o.insert(o.end(), {r.axial_strain, r.volumetric_strain, r.void_ratio, r.sigma_1, r.sigma_3, r.stress_ratio,
                     r.p_boundary, r.q_boundary, s(0, 0), s(1, 1), s(2, 2), s(0, 1), s(0, 2), s(1, 2), r.p, r.q,
                     r.q_over_p, r.coordination, r.mechanical_coordination, r.rattlers, r.axial_rate,
                     r.inertial_number});
}

}  // namespace frmdem
